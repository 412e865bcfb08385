"""The asyncio shell: moves data between the UDP link, the codec and the pure core.

Tasks (one asyncio.TaskGroup, nothing fire-and-forget):

- receive: datagrams -> codec -> queue of typed messages, in wire order;
- tick: applies each message to the TelemetryStore in order and, on each
  HIGHRES_IMU, runs ``core.step`` at the IMU's FC time, then sends the tick's
  COMMAND_LONGs and STATUSTEXTs and *last* the SET_ATTITUDE_TARGET stamped
  ``time_boot_ms = imu time_usec // 1000`` (:meth:`Codec.encode_setpoint`) (the lockstep contract with the SITL shim:
  exactly one setpoint per IMU sample, after that tick's commands; none when the
  core has no setpoint). The store is updated in the tick task, not the receive task,
  so a step sees exactly the messages that preceded its IMU sample;
- heartbeat: 1 Hz wall clock, MAV_TYPE_ONBOARD_CONTROLLER; also flushes the tlog;
- silence watch: the watchdog judges staleness on the FC's clock (a message whose FC time shows
  the IMU or position older than its timeouts trips it; such messages step the core too, so an
  IMU stream that stops while others go on is caught at once). When *nothing* arrives, the FC's
  clock cannot be read: after ``link_timeout_s`` of wall-clock silence (no datagram, nothing
  queued) the core is stepped with ``link_lost`` and the watchdog trips. A lockstep simulator
  starved by a busy machine stands still (its clock too) for up to ~0.8 s measured on PX4 SITL:
  the default, PX4's own COM_OF_LOSS_T (1 s), rides that through, and in that time the companion
  sends nothing anyway (it commands only on a fresh IMU sample). This and the heartbeat are the
  only wall-clock dependencies.
- TIMESYNC: the FC's requests are answered (tc1 = the companion's monotonic clock in ns).

Stops, flushing logs, on: a terminal phase (landed, disarmed, could not start), mission complete
(if ``stop_when`` asks), ``time_limit_s`` of FC time after the first IMU sample, cancellation or Ctrl-C
(CancelledError/KeyboardInterrupt propagate after the logs and ``result.json`` are written).
"""

from __future__ import annotations

import asyncio
import gc
import logging
import os
import socket
import time
from pathlib import Path
from typing import Any, Callable

from companion.io.codec import Codec
from companion.config import CompanionConfig, Mission, Vehicle
from companion.core import CompanionCore, StepOutput
from companion.io.link import UdpLink
from companion.io.runlog import RunLog
from companion.mission.sequencer import Phase
from companion.telemetry import TelemetryStore
from companion.types import Event, ImuMsg, Telemetry
from companion.mission.watchdog import FcPacing
from companion.run_end import RunResult, shutdown  # noqa: F401  (RunResult re-exported)

log = logging.getLogger("companion.io.link")

SILENCE_POLL_S = 0.005
HEARTBEAT_PERIOD_S = 1.0

StopWhen = None | str | Callable[[StepOutput], bool]


class _Stop(Exception):
    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


class _Runner:
    def __init__(self, vehicle: Vehicle, mission: Mission, cfg: CompanionConfig, link: UdpLink,
                 runlog: RunLog | None, stop_when: StopWhen, time_limit_s: float | None,
                 contact_handling: bool = True, silence_timeout_s: float | None = None,
                 signing_key: bytes | None = None):
        self.cfg = cfg
        self.silence_timeout_s = silence_timeout_s
        self.core = CompanionCore(vehicle, mission, cfg, contact_handling=contact_handling)
        self.codec = Codec.from_config(cfg, signing_key)
        self.store = TelemetryStore(autopilot_component=cfg.target_component or 1)
        self.link = link
        self.runlog = runlog
        self.stop_when = stop_when
        self.time_limit_s = time_limit_s
        self._fc_t0_s: float | None = None  # FC time of the first IMU sample (time_limit_s counts from it)
        self.msgs: asyncio.Queue[Telemetry] = asyncio.Queue()
        self.tick_us: list[float] = []
        self.setpoints_sent = 0
        self.last_imu_mono: float | None = None
        self.pacing = FcPacing()  # does the FC's clock follow the wall clock (silence_watch)
        self.last_rx_mono: float | None = None  # local monotonic time of the last datagram
        self.encode_refusals = 0

    # ---------------------------------------------------------------- helpers

    def _log(self, out: StepOutput, tick_us: float | None) -> None:
        if self.runlog is None:
            return
        self.runlog.events(out.events)
        if out.diag is not None:
            self.runlog.tick(out.diag, tick_us)

    def _encode_commands(self, out: StepOutput) -> list[bytes]:
        pk = [self.codec.encode_command_long(c) for c in out.commands]
        pk += [self.codec.encode_status(s) for s in out.statustexts]
        return pk

    def _should_stop(self, out: StepOutput) -> str | None:
        if self.core.finished:
            return f"finished: {out.phase.value}"
        sw = self.stop_when
        if sw is None:
            return None
        if isinstance(sw, str):
            if sw == "mission_complete" and any(e.kind == "mission_complete" for e in out.events):
                return "mission_complete"
            if sw == "done_or_failsafe" and out.phase in (Phase.DONE, Phase.FAILSAFE, Phase.PILOT):
                return "mission_complete" if out.phase is Phase.DONE else f"stop_when: {out.phase.value}"
            return None
        return "stop_when" if sw(out) else None

    # ---------------------------------------------------------------- tasks

    async def receive(self) -> None:
        codec = self.codec
        while True:
            data = await self.link.recv()
            msgs = codec.parse(data)
            if msgs:  # the FC's frames (a stranger's, or garbage, do not keep the link alive)
                self.last_rx_mono = time.monotonic()
            for m in msgs:
                self.msgs.put_nowait(m)
            if msgs and self.link.peer is None:  # FC frames in it: answer that address, and no other
                self.link.confirm_peer(self.link.last_sender)
            if codec.notices:
                self._notices(codec.notices)

    def _notices(self, notices: list) -> None:
        """Log what the codec or the store started dropping (first occurrence of each source or reason)."""
        t = self.store.fc_time_s or 0.0
        for kind, text, data in notices:
            log.log(logging.INFO if kind == "fc_identified" else logging.WARNING, "%s", text)
            if self.runlog is not None:
                self.runlog.event(Event(t, kind, text, data))
        notices.clear()

    def link_stats(self) -> dict[str, Any]:
        d = self.codec.link_stats()
        d.update(self.store.time_stats())
        d["foreign_addresses"] = dict(self.link.rx_foreign_addr)
        return d

    async def tick(self) -> None:
        """One core step per IMU sample; other messages only update the store (and answer TIMESYNC)."""
        while True:
            m = await self.msgs.get()
            if not self._accept(m):
                continue
            if isinstance(m, ImuMsg):
                self._step_imu(m)
            else:
                self._between_imu()

    def _accept(self, m: Telemetry) -> bool:
        """Put ``m`` into the store (False: dropped by its time checks); adopt the FC's system id on its
        first heartbeat."""
        store = self.store
        hb_before = store.heartbeat
        if not store.update(m):  # dropped by the time checks (counted in the store)
            if store.time_events:
                self._notices(store.time_events)
            return False
        if store.time_events:
            self._notices(store.time_events)
        if hb_before is None and store.heartbeat is not None:
            self.codec.adopt_system(store.heartbeat.src_system)
        return True

    def _between_imu(self) -> None:
        """After a message other than IMU: answer TIMESYNC requests, step the watchdog if the IMU went stale."""
        store = self.store
        if store.timesync_requests:
            for req in store.timesync_requests:
                self.link.send(self.codec.encode_timesync_reply(req, time.monotonic_ns()))
            store.timesync_requests.clear()
        if self._imu_stale():  # the FC's clock runs on, its IMU stream does not
            self._step_without_imu(store.fc_time_s)

    def _step_imu(self, m: ImuMsg) -> None:
        """The tick: core step on IMU sample ``m``, one datagram with its commands and setpoint, the log."""
        self.last_imu_mono = time.monotonic()
        self.pacing.update(self.last_imu_mono, m.t_fc_s)
        t0 = time.perf_counter_ns()
        out = self.core.step(m.t_fc_s, self.store)
        packets = self._encode_commands(out)
        self._encode_debug(m, out, packets)
        sp_bytes = self._encode_setpoint(m, out)
        tick_us = (time.perf_counter_ns() - t0) / 1000.0
        if sp_bytes is not None:
            packets.append(sp_bytes)  # last: the shim's lockstep waits for it
            self.setpoints_sent += 1
        if packets:
            self.link.send(b"".join(packets))  # one datagram per tick, in order
        self.tick_us.append(tick_us)
        self._log(out, tick_us)
        reason = self._should_stop(out)
        if reason:
            raise _Stop(reason)
        if self.time_limit_s is not None and self._past_time_limit(m.t_fc_s):
            raise _Stop("time_limit")

    def _encode_debug(self, m: ImuMsg, out: StepOutput, packets: list[bytes]) -> None:
        """The core's debug vectors as DEBUG_VECT, appended to ``packets`` (non-finite ones skipped)."""
        for name, xyz in out.debug:
            try:
                packets.append(self.codec.encode_debug_vect_at(m, name, xyz))
            except ValueError:
                pass  # a non-finite estimate is not sent (it is in the run log)

    def _encode_setpoint(self, m: ImuMsg, out: StepOutput) -> bytes | None:
        """The tick's SET_ATTITUDE_TARGET, None without a setpoint or if the codec refuses it (a warning event)."""
        sp = out.setpoint
        if sp is None:
            return None
        try:
            return self.codec.encode_setpoint(m, sp.q_ned_frd, sp.thrust_norm)
        except ValueError as e:  # the core must not produce these; never send them
            self.encode_refusals += 1
            out.events.append(Event(m.t_fc_s, "warning", f"setpoint refused by codec: {e}"))
            return None

    async def heartbeat(self) -> None:
        while True:
            if self.link.peer is None:  # nobody to talk to yet: send the first one as soon as the FC speaks
                await asyncio.sleep(SILENCE_POLL_S)
                continue
            self.link.send(self.codec.encode_heartbeat())
            if self.link.tlog is not None:
                self.link.tlog.flush()
            await asyncio.sleep(HEARTBEAT_PERIOD_S)

    async def busy_poll(self) -> None:
        """Keep the event loop spinning (poll the socket without sleeping). Lowest latency from a
        datagram to the tick, at the cost of one CPU core; ``companion sim`` uses it in lockstep,
        where the simulated FC waits for every setpoint."""
        while True:
            os.sched_yield()  # give the CPU away if another process is runnable (sweeps, CI)
            await asyncio.sleep(0)

    def _step_without_imu(self, now_fc_s: float, link_lost: str = "") -> None:
        """The watchdog and the sequencer at ``now_fc_s`` without a new IMU sample (no setpoint)."""
        out = self.core.step(now_fc_s, self.store, new_imu=False, link_lost=link_lost)
        for p in self._encode_commands(out):
            self.link.send(p)
        self._log(out, None)
        reason = self._should_stop(out)
        if reason:
            raise _Stop(reason)

    def _imu_stale(self) -> bool:
        st = self.store
        return (st.fc_time_s is not None and st.imu_fc_s is not None
                and st.fc_time_s - st.imu_fc_s > self.cfg.watchdog.imu_timeout_s)

    async def silence_watch(self) -> None:
        # The FC's clock is only known from its messages, so silence is judged on the wall clock: for an
        # FC whose clock follows it (FcPacing), from the last IMU sample with the IMU timeout, early
        # enough for the hold request to leave within it; otherwise (a lockstep simulator) from the last
        # datagram with the link timeout
        link_timeout = self.silence_timeout_s or self.cfg.watchdog.link_timeout_s
        imu_timeout = self.cfg.watchdog.imu_timeout_s - 2.0 * SILENCE_POLL_S
        while True:
            await asyncio.sleep(SILENCE_POLL_S)
            st = self.store
            if self.last_rx_mono is None or st.fc_time_s is None:
                continue  # nothing heard yet
            now = time.monotonic()
            if self.pacing.realtime and self.last_imu_mono is not None:
                silent_s = now - self.last_imu_mono
                if silent_s <= imu_timeout:
                    continue
                why = f"IMU silent {1e3 * silent_s:.0f} ms (wall clock: the FC's clock follows it)"
            else:
                silent_s = now - self.last_rx_mono
                if silent_s <= link_timeout:
                    continue
                why = f"link silent {1e3 * silent_s:.0f} ms"
            if not self.msgs.empty() or self.link.pending():
                continue  # data arrived but is not processed yet (this process was busy): not silence
            est = st.fc_time_s  # the FC's clock as last heard (it cannot be read while silent)
            self._step_without_imu(est, why)
            if self.time_limit_s is not None and self._past_time_limit(est):
                raise _Stop("time_limit")

    def _past_time_limit(self, fc_s: float) -> bool:
        """FC time since the first IMU sample heard beyond ``time_limit_s`` (a real FC has been up a while)."""
        if self._fc_t0_s is None:
            self._fc_t0_s = fc_s
        return fc_s - self._fc_t0_s > self.time_limit_s


async def run_companion(
    vehicle: Vehicle,
    mission: Mission,
    cfg: CompanionConfig,
    *,
    bind: tuple[str, int] | socket.socket = ("0.0.0.0", 14540),
    out_dir: Path | None = None,
    tlog: bool = False,
    stop_when: StopWhen = None,
    time_limit_s: float | None = None,
    on_bound: Callable[[int], None] | None = None,
    busy_poll: bool = False,
    contact_handling: bool = True,
    silence_timeout_s: float | None = None,
    signing_key: bytes | None = None,
) -> RunResult:
    """Fly ``mission`` with the FC that talks to ``bind``; see the module docstring.

    ``stop_when``: None (run until time limit / cancellation), "mission_complete"
    (stop on the mission_complete event, i.e. after the settle time),
    "done_or_failsafe" (also stop on FAILSAFE or PILOT), or a callable receiving each
    StepOutput and returning True to stop. ``busy_poll`` spins the event loop instead of
    sleeping between datagrams (see :meth:`_Runner.busy_poll`). ``contact_handling=False`` keeps
    plain mission tracking on contact (the estimator and detector still run and log).
    ``silence_timeout_s`` is how long the link may be completely silent (wall clock) before the
    watchdog judges telemetry stale: default the watchdog's own timeouts (real flight); a lockstep
    simulator, whose clock stops whenever the machine is busy, passes a longer one. ``out_dir`` receives events.jsonl,
    ticks.csv, result.json and, with ``tlog``, mavlink.tlog. ``signing_key`` (32 bytes) turns on MAVLink 2
    signing: every frame sent is signed, unsigned or badly signed frames are dropped. What the link
    dropped (foreign sources, signatures, timestamps) is in ``RunResult.link_stats`` and the
    ``link_stats`` event at the end of events.jsonl (first drops of each kind are logged as they happen).
    """
    out_path = Path(out_dir) if out_dir is not None else None
    if out_path is not None:
        out_path.mkdir(parents=True, exist_ok=True)
    link = UdpLink(tlog_path=(out_path / "mavlink.tlog") if (tlog and out_path is not None) else None,
                   confirm_peer=True)
    runlog: RunLog | None = None
    runner: _Runner | None = None
    reason = "cancelled"
    try:
        await link.open(bind)
        if on_bound is not None:
            on_bound(int(link.local_port or 0))
        runlog = RunLog(out_path) if out_path is not None else None
        runner = _Runner(vehicle, mission, cfg, link, runlog, stop_when, time_limit_s, contact_handling,
                         silence_timeout_s, signing_key)
        gc.collect()
        gc.freeze()  # start-up objects leave the collector's working set: shorter pauses in the tick
        try:
            await _run_tasks(runner, busy_poll)
        except* _Stop as eg:
            reason = eg.exceptions[0].reason  # type: ignore[attr-defined]
        except* Exception as eg:
            reason = f"error: {eg.exceptions[0]!r}"
            raise
    finally:
        result = shutdown(runner, link, runlog, reason, out_path)
    return result


async def _run_tasks(runner: _Runner, busy_poll: bool) -> None:
    """The app's tasks until one ends the run (``_Stop``) or fails: receive, tick, heartbeat, silence watch."""
    async with asyncio.TaskGroup() as tg:
        tg.create_task(runner.receive(), name="receive")
        tg.create_task(runner.tick(), name="tick")
        tg.create_task(runner.heartbeat(), name="heartbeat")
        tg.create_task(runner.silence_watch(), name="silence_watch")
        if busy_poll:
            tg.create_task(runner.busy_poll(), name="busy_poll")
