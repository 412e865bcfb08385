"""The shim's side of the UDP link (:class:`sitl_shim.runner.ShimRunner`): reading and admitting
datagrams, sending in batches through sim.link's impairment, the lockstep's wait for the answer or the
real-time pacing at the end of each IMU period (the clocks: :mod:`sitl_shim.runner`'s doc)."""

from __future__ import annotations

import os
import select
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from sitl_shim.fc.endpoint import PX4_MAIN_OFFBOARD
from sitl_shim.fc.impair import MSG_HIGHRES_IMU, MSG_SET_ATTITUDE_TARGET, peek_time
from sitl_shim.fc.wire import split_frames

if TYPE_CHECKING:
    from sitl_shim.physics.world import TrueState

FREE_RUN_AFTER_TIMEOUTS = 5  # timeouts before the client first answers: it does not stream setpoints
LOCKSTEP_RESEND_S = 0.2  # engaged: wall time without the tagged setpoint after which the IMU datagram is resent
DUPLICATE_ANSWER_S = 0.01  # engaged: wall time an answer to a duplicated IMU datagram is waited for
LOCKSTEP_GIVE_UP_S = 0.5  # engaged: wall time without the tagged setpoint after which the shim moves on
CLIENT_SILENT_S = 3.0  # engaged: wall time without any datagram after which the client is gone
CLIENT_STOPPED_S = 0.2  # sim time without setpoints after which a client outside OFFBOARD has stopped
DATAGRAM_MAX = 1200  # bytes of MAVLink per UDP datagram (below a 1500-byte MTU)


@dataclass
class _LoopState:
    """The main loop's view of the client (see the module doc)."""

    consecutive_timeouts: int = 0
    engaged: bool = False  # the client has answered IMU samples with tagged setpoints
    answers_paused: bool = False  # outside OFFBOARD the client stopped answering: do not wait for it
    pace_wall0: float = 0.0  # wall time at sim time 0 for real-time pacing


class LinkIO:
    """ShimRunner's datagrams in and out (a mixin: the sockets, the impairment and the counters are the runner's)."""

    def _drain(self, t_s: float, p_ned, yaw: float) -> None:
        imp = self._impair[1] if self._impair and self._impair_live else None
        if imp is not None:
            for data in imp.due(t_s):  # delayed earlier, due now
                self._handle_datagram(data, None, t_s, p_ned, yaw)
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:  # ICMP from a closed peer port
                continue
            if self._client_addr is not None and addr != self._client_addr:
                # once the client is known, nothing from another address is taken (not even frames with
                # the client's ids: without signing, ids are easy to copy); counted per address
                key = f"{addr[0]}:{addr[1]}"
                self.foreign_addresses[key] = self.foreign_addresses.get(key, 0) + 1
                continue
            self._last_rx_wall = time.perf_counter()
            tag = peek_time(data, MSG_SET_ATTITUDE_TARGET)
            if tag is not None:  # lockstep: the client has answered (whatever sim.link does to it)
                self._arrived_n = self._arrived_n + 1 if tag == self._arrived_tag else 1
                self._arrived_tag = tag
            if imp is None:
                self._handle_datagram(data, addr, t_s, p_ned, yaw)
            elif imp.submit(data, t_s):
                for d in imp.due(t_s):
                    self._handle_datagram(d, addr, t_s, p_ned, yaw)

    def link_stats(self) -> dict:
        """The endpoint's counters and the datagrams dropped for their address (the 32 busiest)."""
        d = self.ep.link_stats()
        d["foreign_addresses"] = dict(sorted(self.foreign_addresses.items(), key=lambda kv: -kv[1])[:32])
        d["foreign_address_datagrams"] = sum(self.foreign_addresses.values())
        return d

    def _handle_datagram(self, data: bytes, addr, t_s: float, p_ned, yaw: float) -> None:
        ep = self.ep
        from_client = False
        for frame in split_frames(data):
            if not ep.admit(frame):  # bad signature or a stranger: dropped, counted
                continue
            if not ep.handle_frame(frame, t_s):
                for msg in self.parser.parse_buffer(frame) or ():
                    ep.handle(msg, t_s, p_ned, yaw)
            from_client = from_client or ep.is_client(frame)
        if from_client and self._client_addr is None and addr is not None:
            # telemetry goes to the client's address, fixed once known: never to a stranger's
            self._client_addr = self.peer = addr

    def _send(self, packets: list[bytes]) -> None:
        """Send packets in order, several per datagram (as PX4 does), up to DATAGRAM_MAX bytes each."""
        batch: list[bytes] = []
        size = 0
        for b in packets:
            if batch and size + len(b) > DATAGRAM_MAX:
                self._sendto(b"".join(batch))
                batch, size = [], 0
            batch.append(b)
            size += len(b)
        if batch:
            self._last_datagram = b"".join(batch)
            self._sendto(self._last_datagram)

    def _sendto(self, data: bytes) -> None:
        imp = self._impair[0] if self._impair and self._impair_live else None
        if imp is None:
            self._wire(data)
        elif imp.submit(data, self._t_s):
            self._flush_out()

    def _flush_out(self) -> None:
        """Put the datagrams sim.link has let through by now on the wire."""
        for d in self._impair[0].due(self._t_s):
            tag = peek_time(d, MSG_HIGHRES_IMU)
            if tag is not None:
                self._wire_imu_n = self._wire_imu_n + 1 if d is self._imu_datagram else 1
                self._wire_imu_tag, self._imu_datagram = tag // 1000, d
            self._wire(d)

    def _wire(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.peer)
        except (BlockingIOError, ConnectionRefusedError):
            pass

    def _wait_engaged(self, tag: int, t_s: float, p_ned, yaw: float, resend_after_s: float) -> bool:
        """Wait for the answer to ``tag``; resend its IMU datagram every ``resend_after_s`` (it may
        have been lost: the client then answers the copy) and give up after LOCKSTEP_GIVE_UP_S."""
        give_up = time.perf_counter() + LOCKSTEP_GIVE_UP_S
        while True:
            if self._wait_for_tag(tag, t_s, p_ned, yaw, min(resend_after_s, give_up - time.perf_counter())):
                # sim.link delivered the IMU twice: take the answer to the copy too if it comes at
                # once, so that it cannot land in a later period (a client that drops duplicated
                # timestamps, as the companion does, never answers it: no long wait for it)
                extra_end = time.perf_counter() + min(resend_after_s, DUPLICATE_ANSWER_S)
                while (self._arrived_n < self._wire_imu_n and not self._stop
                       and (left := extra_end - time.perf_counter()) > 0):
                    if select.select(self._rlist, [], [], left)[0]:
                        self._drain(t_s, p_ned, yaw)
                return True
            if self._stop or time.perf_counter() >= give_up or not self._parent_alive():
                return False
            self.stats.lockstep_resends += 1
            self._wire(self._imu_datagram)

    def _wait_for_tag(self, tag: int, t_s: float, p_ned, yaw: float, timeout_s: float) -> bool:
        now = time.perf_counter()
        deadline = now + timeout_s
        # optionally poll first (SPIN_WAIT_S): a sleeping select() adds a scheduler wake-up to
        # every tick, a spinning one takes the CPU from the client on a loaded machine
        spin_end = now + self.spin_wait_s
        while self._arrived_tag != tag and time.perf_counter() < spin_end:
            self._drain(t_s, p_ned, yaw)
            os.sched_yield()  # a runnable client on a busy machine gets the CPU
        while self._arrived_tag != tag:
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0 or self._stop:
                return False
            r, _, _ = select.select(self._rlist, [], [], remaining)
            if r:
                self._drain(t_s, p_ned, yaw)
        return True

    def _sync(self, ls: _LoopState, st: TrueState, t: float, yaw: float, imu_due: bool) -> None:
        """End of a period: wait for the client's answer (lockstep), run on, or pace at real time."""
        sim = self.scenario.sim
        tag = self._wire_imu_tag  # the answer to wait for (None: no IMU sample reached the client)
        sp = self.ep.setpoint
        off_offboard = self.ep.main_mode != PX4_MAIN_OFFBOARD
        # outside OFFBOARD the FC does not fly the setpoints: once one period went unanswered there
        # (the client stopped streaming, e.g. for AUTO.LAND) nothing is waited for until it answers
        # again, instead of a LOCKSTEP_GIVE_UP_S wait per period until CLIENT_STOPPED_S has passed
        if sp is not None and sp.t_s >= t - 2.0 / sim.imu_hz:
            ls.answers_paused = False
        client_stopped = off_offboard and (ls.answers_paused or (sp is not None and t - sp.t_s > CLIENT_STOPPED_S))
        if self.lockstep and client_stopped:
            # setpoints stopped and not needed (FC not in OFFBOARD): run on as fast as possible
            ls.pace_wall0 = time.perf_counter() - t
        elif (self.lockstep and self._impair and imu_due and tag is None
              and (ls.engaged or ls.consecutive_timeouts < FREE_RUN_AFTER_TIMEOUTS)):
            ls.pace_wall0 = time.perf_counter() - t  # sim.link lost it: nothing to wait for, run on
        elif self.lockstep and ls.engaged and not imu_due:
            # no HIGHRES_IMU this period (its rate below the physics rate, e.g. PX4's default 50 Hz):
            # nothing to answer, so run on to the next sample the client will answer (PX4's lockstep
            # likewise waits only on what the simulation is paced by); real-time pacing here made a
            # 50 Hz run 8x slower than lockstep at 250 Hz with the same ground truth
            ls.pace_wall0 = time.perf_counter() - t
        elif self.lockstep and tag is not None and (ls.engaged or ls.consecutive_timeouts < FREE_RUN_AFTER_TIMEOUTS):
            self._lockstep_wait(ls, tag, st, t, yaw, off_offboard)
            ls.pace_wall0 = time.perf_counter() - t  # real-time pacing, if it takes over, starts from here
        else:
            # real-time pacing (realtime mode, or a client that does not stream setpoints)
            self._pace(ls, tag, st, t, yaw)

    def _lockstep_wait(self, ls: _LoopState, tag: int, st: TrueState, t: float, yaw: float,
                       off_offboard: bool) -> None:
        """Wait for the setpoint tagged ``tag``; a timeout is counted and may end the engagement."""
        sim = self.scenario.sim
        self.stats.lockstep_waits += 1
        w0 = time.perf_counter()
        if ls.engaged:  # resend until answered; move on after LOCKSTEP_GIVE_UP_S
            ok = self._wait_engaged(tag, t, st.p_ned, yaw, max(sim.lockstep_timeout_s, LOCKSTEP_RESEND_S))
        else:
            ok = self._wait_for_tag(tag, t, st.p_ned, yaw, sim.lockstep_timeout_s)
        self.stats.lockstep_wait_s += time.perf_counter() - w0
        if ok:
            ls.consecutive_timeouts = 0
            ls.engaged = True
        elif not self._stop:
            ls.consecutive_timeouts += 1
            self.stats.lockstep_timeouts += 1
            if ls.engaged and off_offboard:
                ls.answers_paused = True
            if ls.engaged:
                self._event(t, "lockstep_timeout", tag_ms=tag, waited_s=round(time.perf_counter() - w0, 3))
                if time.perf_counter() - self._last_rx_wall > CLIENT_SILENT_S:
                    ls.engaged = False  # the client is gone: pace at real time from here
                    self._event(t, "lockstep_client_silent", silent_s=CLIENT_SILENT_S)

    def _pace(self, ls: _LoopState, tag: int | None, st: TrueState, t: float, yaw: float) -> None:
        """Real-time pacing: sleep (reading datagrams) until the wall clock reaches sim time ``t``."""
        if self._arrived_tag == tag:
            ls.consecutive_timeouts = 0
        delay = ls.pace_wall0 + t - time.perf_counter()
        if delay > 0:
            r, _, _ = select.select(self._rlist, [], [], delay)
            if r:
                self._drain(t, st.p_ned, yaw)
            rest = ls.pace_wall0 + t - time.perf_counter()
            if rest > 0:
                time.sleep(rest)
