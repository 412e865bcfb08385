"""The shim's main loop: physics, FC controllers, sensors and the MAVLink/UDP endpoint.

Two clocks:

- lockstep (default): after each IMU period the shim sends its due messages (HIGHRES_IMU
  last) and waits until a SET_ATTITUDE_TARGET tagged with that sample's time
  (``time_boot_ms == time_usec // 1000``) has arrived. Every datagram is processed in arrival
  order before physics resumes, so the same seed gives the same run, as fast as the CPU allows.
  Until the client first answers, a wait ends after ``lockstep_timeout_s`` (50 ms) and a client
  that does not stream setpoints (a ground station, MAVSDK) is detected after
  ``FREE_RUN_AFTER_TIMEOUTS`` such timeouts: the shim then paces itself at real time until
  tagged setpoints come back. Once the client answers (engaged), the shim resends the IMU
  datagram every ``LOCKSTEP_RESEND_S`` without an answer (a lost IMU sample costs no sim time;
  not sooner: a client starved by a loaded machine would see the copy as a second sample)
  and moves on after ``LOCKSTEP_GIVE_UP_S`` (a lost setpoint costs one IMU period of sim time;
  counted as ``lockstep_timeouts``); it never returns to real-time pacing while the client lives
  (it has sent anything within ``CLIENT_SILENT_S`` of wall time) and the FC stays in OFFBOARD:
  a loaded machine slows the run, it does not change it. Datagrams lost or delayed on purpose
  (``sim.link``, :mod:`.impair`) are known here and never waited for.
- realtime: physics is paced by the wall clock; setpoints apply when they arrive.
"""

from __future__ import annotations

import gc
import json
import math
import os
import select
import signal
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from scenario_schema import Scenario, Vehicle

from sitl_shim.fc.endpoint import PX4_MAIN_OFFBOARD, Px4Endpoint  # noqa: F401 (PX4_MAIN_OFFBOARD re-exported)
from sitl_shim.link_io import (  # noqa: F401 (re-exported: the runner's constants before the split)
    CLIENT_SILENT_S, CLIENT_STOPPED_S, DATAGRAM_MAX, DUPLICATE_ANSWER_S, FREE_RUN_AFTER_TIMEOUTS, LOCKSTEP_GIVE_UP_S,
    LOCKSTEP_RESEND_S, LinkIO, _LoopState,
)
from sitl_shim.physics.shim_math import heading as yaw_of
from sitl_shim.fc.impair import channels
from sitl_shim.fc.wire import Signing, mavlink
from sitl_shim.physics.groundtruth import GroundTruthLog
from sitl_shim.fc.inner_loop import InnerLoop, PositionController
from sitl_shim.physics.sensors import Sensors
from sitl_shim.physics.world import SimWorld, TrueState

PARENT_POLL_S = 0.1  # --parent-pid: how often (wall) the parent is checked besides PR_SET_PDEATHSIG
SPIN_WAIT_S = 0.0  # lockstep: poll this long (sched_yield) before sleeping in select(); see tests/bench_lockstep.py
BATTERY_V = 24.0  # 6S pack, constant (no battery model)


@dataclass
class ShimStats:
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    physics_steps: int = 0
    lockstep_waits: int = 0
    lockstep_timeouts: int = 0  # waits that ended without the setpoint (engaged: the shim moved on one IMU period)
    lockstep_resends: int = 0  # IMU datagrams sent again after lockstep_timeout_s without an answer
    lockstep_skipped: int = 0  # IMU samples not waited for: lost or delayed by sim.link
    lockstep_wait_s: float = 0.0  # wall time spent waiting for the client's setpoints
    reason: str = ""


class ShimRunner(LinkIO):
    def __init__(self, scenario: Scenario, vehicle: Vehicle, *, target: tuple[str, int],
                 bind: tuple[str, int] = ("127.0.0.1", 0), out_dir: Path | None = None,
                 lockstep: bool = True, gui: bool = False, seed: int | None = None,
                 time_limit_s: float | None = None, allowed_senders: frozenset[tuple[int, int]] | None = None,
                 signing_key: bytes | None = None, parent_pid: int | None = None,
                 spin_wait_s: float = SPIN_WAIT_S) -> None:
        self.scenario, self.vehicle = scenario, vehicle
        sim = scenario.sim
        self.seed = sim.seed if seed is None else seed
        self.world = SimWorld(scenario, vehicle, gui=gui, seed=self.seed)
        self.sensors = Sensors(sim, vehicle, seed=self.seed + 7919)
        self.inner = InnerLoop(vehicle)
        self.pos_ctl = PositionController(vehicle)
        self.ep = Px4Endpoint(vehicle, sim, seed=self.seed, allowed_senders=allowed_senders,
                              signing=Signing(signing_key) if signing_key is not None else None)
        self.lockstep = lockstep
        self.time_limit_s = sim.time_limit_s + 5.0 if time_limit_s is None else time_limit_s
        self.steps_per_imu = sim.physics_hz // sim.imu_hz
        self.inner_div = sim.physics_hz // sim.inner_loop_hz
        if self.steps_per_imu * sim.imu_hz != sim.physics_hz or self.inner_div * sim.inner_loop_hz != sim.physics_hz:
            raise ValueError("imu_hz and inner_loop_hz must divide physics_hz")
        self.dt_inner = 1.0 / sim.inner_loop_hz
        self._open_sockets(bind, target)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.out_dir = out_dir
        self.gt = (GroundTruthLog(out_dir, scenario, vehicle, self.world.obstacle_names + self.world.push_names,
                                  sim.physics_hz)
                   if out_dir else None)
        self._gt_pending: list[tuple] = []
        self._events = open(out_dir / "shim_events.jsonl", "w") if out_dir else None
        self._n_status = 0
        self._last_mode = None
        self._rotor_cmd = (0.0,) * len(vehicle.rotors)
        cage = vehicle.cage
        self._cage_bottom_d = cage.center_m[2] + cage.size_m[2] / 2.0
        self.stats = ShimStats()
        self._stop = False
        self.spin_wait_s = spin_wait_s
        self._impair = channels(sim.link, self.seed)  # (to_client, from_client) or None
        self._init_link_state()
        self.parent_pid = parent_pid
        self._next_parent_check = 0.0
        if parent_pid is not None:
            exit_with_parent(parent_pid)
            self._parent_alive()

    def _open_sockets(self, bind: tuple[str, int], target: tuple[str, int]) -> None:
        """The UDP socket (non-blocking) and the wake-up pair a signal writes to."""
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        # a signal (stop request) wakes any select(): signal.set_wakeup_fd writes to _wake_w
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._rlist = [self.sock, self._wake_r]
        self.peer = target  # where telemetry goes: the target until the client speaks, then the client's address
        self._client_addr: tuple[str, int] | None = None  # fixed at the client's first admitted frame
        self.foreign_addresses: dict[str, int] = {}  # datagrams from other addresses once it is known

    def _init_link_state(self) -> None:
        """The lockstep's view of the link: what arrived, what went on the wire."""
        self._t_s = 0.0  # sim time for the impairment's clock
        self._impair_live = False  # from the first IMU period on (the handshake before it is not impaired)
        self._arrived_tag = -1  # time_boot_ms of the last SET_ATTITUDE_TARGET that reached the socket
        self._arrived_n = 0  # how many with that tag
        self._wire_imu_n = 0  # copies of the tag-carrying IMU datagram on the wire (sim.link duplicates)
        self._wire_imu_tag: int | None = None  # tag of the last HIGHRES_IMU put on the wire this period
        self._imu_datagram = b""  # that datagram (resent when its answer does not come)
        self._last_datagram = b""
        self._parent_gone = False
        self._last_rx_wall = 0.0

    # ------------------------------------------------------------------ events
    def _event(self, t_s: float, kind: str, **kw) -> None:
        if self._events:
            self._events.write(json.dumps({"t_s": round(t_s, 6), "event": kind, **kw}) + "\n")
            self._events.flush()

    # ------------------------------------------------------------------ control
    def _control(self, st) -> tuple[float, ...]:
        ep = self.ep
        target = ep.control_target(st.p_ned, yaw_of(st.q_ned_frd), st.t_s)
        n = len(self.vehicle.rotors)
        if target.kind == "off":
            self.inner.reset()
            self.pos_ctl.reset()
            return (0.0,) * n
        if target.kind == "idle":
            self.inner.reset()
            self.pos_ctl.reset()
            return (self.vehicle.motor.min_speed_rad_s,) * n
        q_est, w_est = self.sensors.read_attitude(st)
        if target.kind == "position":
            p_est, v_est = self.sensors.read_position(st)
            q_sp, thrust_n = self.pos_ctl.update(self.dt_inner, p_est, v_est, target.p_sp_ned, target.yaw_sp, q_est)
            return self.inner.update(self.dt_inner, q_est, w_est, q_sp, None, thrust_n)
        self.pos_ctl.reset()
        sp = target.setpoint
        # PX4 (mavlink_receiver.cpp): the normalized thrust goes to the allocator as it is; the inner
        # loop's own ThrustMap turns actuator values into rotor thrust
        return self.inner.update(self.dt_inner, q_est, w_est, sp.q_ned_frd, sp.rates_frd, sp.thrust_n, sp.yaw_rate_ff,
                                 thrust_norm=sp.thrust_norm)

    def _gt_capture(self, st) -> None:
        """Take this step's ground truth cheaply; :meth:`_gt_flush` formats it off the critical path."""
        ep = self.ep
        self._gt_pending.append((st, self.world.contact_snapshot(), ep.main_mode, ep.sub_mode, ep.armed,
                                 self.world.wind_ned(), self.world.external_wrench_frd(), self.world.push_snapshot()))

    def _gt_flush(self) -> None:
        for item in self._gt_pending:
            self.gt.append(self._gt_row(*item))
        self._gt_pending.clear()

    def _gt_row(self, st, snapshot, main_mode, sub_mode, armed, wind, ext, pushes) -> list[float]:
        contacts, f_c, m_c = self.world.contacts_from(snapshot)
        row = [st.t_s, *st.p_ned, *st.v_ned, *st.q_ned_frd, *st.omega_frd, *st.acc_ned, *st.rotor_speed_rad_s,
               float(main_mode), float(sub_mode), float(armed), *wind, *f_c, *m_c, *ext[0], *ext[1]]
        nan3 = (math.nan, math.nan, math.nan)
        for c in contacts:
            row.append(1.0 if c.in_contact else 0.0)
            row.extend(c.force_ned)
            row.extend(c.point_ned if c.point_ned is not None else nan3)
        for f, pt in pushes:  # scripted pushes, as obstacles after the real ones (GroundTruthLog's columns)
            row.append(0.0 if pt is None else 1.0)
            row.extend(f)
            row.extend(pt if pt is not None else nan3)
        return row

    # ------------------------------------------------------------------ loop
    def request_stop(self, *_args) -> None:
        self._stop = True

    def run(self) -> ShimStats:
        """The lockstep loop: physics for one IMU period, the FC's messages, then wait for (or pace without) the answer."""
        wall0 = time.perf_counter()
        ls = _LoopState()
        st = self.world.state()
        self._physics_steps = 0
        self._await_client(st)
        gc.collect()
        gc.freeze()  # start-up objects (pybullet, numpy, pymavlink) leave the collector's working set
        self._impair_live = True  # sim time runs from here: sim.link's delays can be released
        ls.pace_wall0 = time.perf_counter()  # wall time at sim time 0 for real-time pacing
        reason = "stopped"
        try:
            while not self._stop:
                st = self._physics_period(st)
                t = st.t_s
                yaw = yaw_of(st.q_ned_frd)
                imu_due = self._publish(st, t, yaw)
                # bookkeeping while the client computes its setpoint (mode changes made here
                # show in the next period's messages, 1/imu_hz later)
                self._supervise(st, t, yaw)
                if t >= self.time_limit_s:
                    reason = "time_limit"
                    break
                if not self._parent_alive():
                    reason = "parent_died"
                    break
                self._sync(ls, st, t, yaw, imu_due)
        finally:
            self._finish(st, reason, wall0)
        return self.stats

    def _await_client(self, st: TrueState) -> None:
        """Before any client speaks, hold time at zero and announce ourselves (like PX4 at boot)."""
        last_hb = -1.0
        while not self.ep.client_seen and not self._stop and self._parent_alive():
            now = time.perf_counter()
            if now - last_hb > 0.5:
                self._send([self.ep.heartbeat_bytes()])
                last_hb = now
            r, _, _ = select.select(self._rlist, [], [], 0.1)
            if r:
                self._drain(st.t_s, st.p_ned, yaw_of(st.q_ned_frd))

    def _physics_period(self, st: TrueState) -> TrueState:
        """One IMU period of physics steps (the inner loop every ``inner_div`` steps); the last state."""
        for _ in range(self.steps_per_imu):
            if self._physics_steps % self.inner_div == 0:
                self._rotor_cmd = self._control(st)
            self.world.step(self._rotor_cmd)
            st = self.world.state()
            self.sensors.accumulate(st)
            if self.gt:
                self._gt_capture(st)
            self._physics_steps += 1
        return st

    def _publish(self, st: TrueState, t: float, yaw: float) -> bool:
        """Read the client's datagrams, then send this period's FC messages; True if a HIGHRES_IMU was due
        (its wire tag, if it went out unimpaired, is the answer to wait for)."""
        imu = self.sensors.read_imu(t)
        att = self.sensors.read_attitude(st)
        pos = self.sensors.read_position(st)
        esc = self.sensors.read_esc_rpm(st)
        self._t_s = t
        self._drain(t, st.p_ned, yaw)
        imu_due = self.ep.highres_imu_due_next(t)
        self._wire_imu_tag, self._wire_imu_n = None, 0
        if self._impair:
            self._flush_out()  # delayed datagrams due by now go first
        self._send(self.ep.outgoing(t, imu, att, pos, esc, BATTERY_V, sum(self.sensors.accel_clipping)))
        if not self._impair and imu_due:
            self._wire_imu_tag, self._imu_datagram = imu.time_usec // 1000, self._last_datagram
        elif self.lockstep and imu_due and self._wire_imu_tag is None:
            self.stats.lockstep_skipped += 1  # lost or delayed on purpose: no answer to wait for
        return imu_due

    def _supervise(self, st: TrueState, t: float, yaw: float) -> None:
        """Ground truth to disk, the FC's supervision (landing, failsafes) and its logged changes."""
        if self.gt:
            self._gt_flush()
        height_m = -(st.p_ned[2] + self._cage_bottom_d)  # cage bottom above the floor
        on_ground = height_m < 0.08 and abs(st.v_ned[2]) < 0.5
        self.ep.supervise(t, st.p_ned, st.v_ned, yaw, on_ground, height_m)
        self._log_fc_changes(t)

    def _finish(self, st: TrueState, reason: str, wall0: float) -> None:
        """End of the run: the client's last words, the stats, the ``shim_exit`` event, close."""
        # last words of the client (e.g. a hand-over to AUTO.LOITER sent just before it stopped us)
        try:
            self._drain(st.t_s, st.p_ned, yaw_of(st.q_ned_frd))
            self._log_fc_changes(st.t_s)
        except OSError:
            pass
        self.stats.sim_time_s = st.t_s
        self.stats.wall_time_s = time.perf_counter() - wall0
        self.stats.physics_steps = self._physics_steps
        if self._parent_gone:
            reason = "parent_died"
        self.stats.reason = reason
        self._event(st.t_s, "shim_exit", reason=reason, wall_time_s=self.stats.wall_time_s,
                    lockstep_waits=self.stats.lockstep_waits, lockstep_timeouts=self.stats.lockstep_timeouts,
                    lockstep_resends=self.stats.lockstep_resends, lockstep_skipped=self.stats.lockstep_skipped,
                    link={c.direction: c.stats.as_dict() for c in self._impair} if self._impair else None,
                    lockstep_wait_s=round(self.stats.lockstep_wait_s, 3),
                    accel_clipping=list(self.sensors.accel_clipping),
                    link_stats=self.link_stats())
        self.close()

    def _parent_alive(self) -> bool:
        """False once the process ``parent_pid`` is no longer our parent (checked every PARENT_POLL_S)."""
        if self.parent_pid is None:
            return True
        now = time.perf_counter()
        if now < self._next_parent_check:
            return True
        self._next_parent_check = now + PARENT_POLL_S
        if os.getppid() != self.parent_pid:
            self._stop = self._parent_gone = True
            return False
        return True

    def _log_fc_changes(self, t_s: float) -> None:
        mode = (self.ep.armed, self.ep.mode_name)
        if mode != self._last_mode:
            self._event(t_s, "fc_mode", armed=mode[0], mode=mode[1])
            self._last_mode = mode
        log = self.ep.statustext_log
        while self._n_status < len(log):
            ts, sev, text = log[self._n_status]
            self._event(ts, "statustext", severity=sev, text=text)
            self._n_status += 1

    def close(self) -> None:
        if self.gt:
            self._gt_flush()
            self.gt.close()
        if self._events and not self._events.closed:
            self._events.close()
        self.world.close()
        self.sock.close()
        self._wake_r.close()
        self._wake_w.close()


def exit_with_parent(parent_pid: int) -> None:
    """Ask the kernel for SIGTERM when our parent dies (Linux PR_SET_PDEATHSIG; elsewhere the
    runner's getppid() poll does it). SIGTERM stops the loop cleanly, like Ctrl-C."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass  # the poll remains


def install_signal_handlers(runner: ShimRunner) -> None:
    """SIGINT/SIGTERM end the loop cleanly (and at once, even mid-wait) so the ground truth is flushed."""
    signal.signal(signal.SIGTERM, runner.request_stop)
    signal.signal(signal.SIGINT, runner.request_stop)
    signal.set_wakeup_fd(runner._wake_w.fileno(), warn_on_full_buffer=False)
