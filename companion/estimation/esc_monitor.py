"""Whether ESC telemetry is usable, judged from what arrives (:class:`EscMonitor`). Pure."""

from __future__ import annotations

import math

from companion.telemetry import TelemetryStore



class EscMonitor:
    """Whether ESC telemetry is usable, judged from what arrives (never from the stream request:
    PX4 ACKs an ESC_STATUS interval request as ACCEPTED and, without ESC telemetry, sends nothing).

    Pure: fed with the TelemetryStore's ESC batches and the IMU sample's FC time. A sample of all
    rotors (every batch of 4 present) is *fresh* while its oldest batch is at most
    ``esc_timeout_s`` old. ``state``:

    * ``"full"``: fresh at every IMU sample for ``esc_recover_s`` (hysteresis: it is left at the
      first stale sample and entered again only after that long). Rotor speeds are used.
    * ``"slow"``: ESC data arrive but not fresh at every sample (e.g. UART telemetry at 10 Hz,
      fresh only part of the time, or dropouts).
    * ``"absent"``: nothing for ``esc_absent_s`` (or never).

    Only ``"full"`` data reach the estimator. At 10 Hz a sample is fresh for a fraction of each
    period; switching the moment observer on and off at that rate would restart it every time
    (it needs ~3/K_m to converge) and inject the ESC-vs-command thrust difference as a 10 Hz
    square wave into the force, so a slow stream is treated as absent: the command model, whose
    thrust scale is refined from the accelerometer (which sees the true thrust, so a 10 Hz rpm
    sample adds nothing the free-flight refinement does not already give). ``rate_hz`` is the
    measured arrival rate (EWMA of the intervals, for the log).
    """

    def __init__(self, n_rotors: int, timeout_s: float, recover_s: float, absent_s: float):
        self.n = int(n_rotors)
        self.timeout_s = float(timeout_s)
        self.recover_s = float(recover_s)
        self.absent_s = float(absent_s)
        self.state = "absent"
        # (first ESC index, rotors in that batch of 4); per batch the last message and its
        # rotor speeds, converted once per message (the per-sample path only looks them up)
        self._batches = tuple((i0, min(4, self.n - i0)) for i0 in range(0, self.n, 4))
        self._converted: dict[int, tuple[object, tuple[float, ...]]] = {}
        self._fresh_since: float | None = None
        self._t_last_msg: float | None = None  # newest batch-0 stamp seen
        self._interval_s: float | None = None

    @property
    def rate_hz(self) -> float:
        return 1.0 / self._interval_s if self._interval_s else 0.0

    def update(self, now: float, store: TelemetryStore) -> tuple[float, ...] | None:
        """Rotor speeds (rad/s) when the state is "full", else None."""
        t0 = store.esc_fc_s.get(0)
        if t0 is not None and (self._t_last_msg is None or t0 > self._t_last_msg):
            if self._t_last_msg is not None:
                d = t0 - self._t_last_msg
                self._interval_s = d if self._interval_s is None else self._interval_s + 0.1 * (d - self._interval_s)
            self._t_last_msg = t0
        esc, esc_fc = store.esc, store.esc_fc_s
        out: tuple[float, ...] | None = ()
        oldest = math.inf
        conv = self._converted
        for i0, k in self._batches:
            msg = esc.get(i0)
            t_msg = esc_fc.get(i0)
            if msg is None or t_msg is None:
                out = None
                break
            if t_msg < oldest:
                oldest = t_msg
            c = conv.get(i0)
            if c is None or c[0] is not msg:
                c = conv[i0] = (msg, msg.rotor_speed_rad_s[:k])
            out += c[1]
        fresh = out is not None and now - oldest <= self.timeout_s
        if fresh:
            if self._fresh_since is None:
                self._fresh_since = now
            if self.state == "full" or now - self._fresh_since >= self.recover_s:
                self.state = "full"
                return out
        else:
            self._fresh_since = None
        self.state = ("absent" if self._t_last_msg is None or now - self._t_last_msg > self.absent_s
                      else "slow")
        return None
