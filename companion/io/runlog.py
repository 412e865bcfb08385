"""Run log: ``events.jsonl`` (one JSON object per event, flushed per line) and
``ticks.csv`` (one row per tick, buffered, flushed at most ``FLUSH_S`` = 50 ms of wall time
after the first unflushed row, and on close). Use as a context manager so nothing is lost on an
exception or Ctrl-C; a hard kill (SIGKILL) loses at most the last 50 ms of rows.

The flush is a timer on the running event loop, armed by the first row after a flush: the
per-tick cost is one attribute test, and rows are flushed even when ticks stop (a silent link).
Without a running loop the wall clock is read on every row instead. Flushing hands the rows to
the operating system (a write, no fsync): they survive the process, not a power cut.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from pathlib import Path
from typing import Any, Iterable

from companion.core import TickDiag
from companion.types import Event

TICK_COLUMNS = [
    "t_fc_s", "phase",
    "ref_n", "ref_e", "ref_d", "ref_vn", "ref_ve", "ref_vd", "ref_yaw_rad",
    "meas_n", "meas_e", "meas_d",
    "q_w", "q_x", "q_y", "q_z", "thrust_norm", "tick_us",
    "mode", "f_ext_x", "f_ext_y", "f_ext_z", "m_ext_x", "m_ext_y", "m_ext_z",
    "det_stat_f", "det_stat_m", "in_contact", "est_source", "f_raw_x", "f_raw_y", "f_raw_z",
]


def _jsonable(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if hasattr(x, "value") and isinstance(getattr(x, "value"), str):  # enums
        return x.value
    return x


FLUSH_S = 0.05  # wall seconds: rows reach the file at most this long after they were written


def _f(v: float | None) -> str:
    return "" if v is None else f"{v:.6g}"


class RunLog:
    def __init__(self, out_dir: str | Path, flush_every_s: float = FLUSH_S):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.events_path = self.out_dir / "events.jsonl"
        self.ticks_path = self.out_dir / "ticks.csv"
        self._events = open(self.events_path, "w", encoding="utf-8")
        self._ticks = open(self.ticks_path, "w", encoding="utf-8", buffering=1 << 16)
        self._ticks.write(",".join(TICK_COLUMNS) + "\n")
        self._flush_every = flush_every_s
        self._last_flush = time.monotonic()
        self._timer: asyncio.TimerHandle | None = None
        self.n_events = 0
        self.n_ticks = 0

    def __enter__(self) -> "RunLog":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def event(self, ev: Event) -> None:
        self._events.write(json.dumps(_jsonable(ev.as_dict()), separators=(",", ":")) + "\n")
        self._events.flush()
        self.n_events += 1

    def events(self, evs: Iterable[Event]) -> None:
        for ev in evs:
            self.event(ev)

    def tick(self, d: TickDiag, tick_us: float | None) -> None:
        rp = d.ref_p_ned or (None, None, None)
        rv = d.ref_v_ned or (None, None, None)
        mp = d.meas_p_ned or (None, None, None)
        q = d.cmd_q_ned_frd or (None, None, None, None)
        fe = d.f_ext_frd or (None, None, None)
        me = d.m_ext_frd or (None, None, None)
        fr = d.f_raw_frd or (None, None, None)
        row = [
            f"{d.t_fc_s:.6f}", d.phase,
            _f(rp[0]), _f(rp[1]), _f(rp[2]), _f(rv[0]), _f(rv[1]), _f(rv[2]), _f(d.ref_yaw_rad),
            _f(mp[0]), _f(mp[1]), _f(mp[2]),
            _f(q[0]), _f(q[1]), _f(q[2]), _f(q[3]), _f(d.thrust_norm),
            "" if tick_us is None else f"{tick_us:.1f}",
            d.mode, _f(fe[0]), _f(fe[1]), _f(fe[2]), _f(me[0]), _f(me[1]), _f(me[2]),
            _f(d.det_stat_f), _f(d.det_stat_m), "" if d.in_contact is None else str(int(d.in_contact)), d.est_source,
            _f(fr[0]), _f(fr[1]), _f(fr[2]),
        ]
        self._ticks.write(",".join(row) + "\n")
        self.n_ticks += 1
        if self._timer is None:
            self._schedule_flush()

    def _schedule_flush(self) -> None:
        try:
            self._timer = asyncio.get_running_loop().call_later(self._flush_every, self._timed_flush)
        except RuntimeError:  # no event loop: judged on every row
            if time.monotonic() - self._last_flush >= self._flush_every:
                self.flush()

    def _timed_flush(self) -> None:
        self._timer = None
        self.flush()

    def flush(self) -> None:
        for f in (self._events, self._ticks):
            if not f.closed:
                f.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        for f in (self._events, self._ticks):
            if not f.closed:
                try:
                    f.flush()
                finally:
                    f.close()
