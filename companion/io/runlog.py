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

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable

from companion.io.flush_timer import FlushTimer
from companion.types import Event

if TYPE_CHECKING:
    from companion.core import TickDiag


def _axes(name: str, axes: str, unit: str) -> tuple[str, ...]:
    return tuple(f"{name}_{a}_{unit}" if unit else f"{name}_{a}" for a in axes)


# ticks.csv: one row per tick; every name says its frame and unit (README "ticks.csv" has the table)
TICK_VECTORS: dict[str, tuple[str, ...]] = {
    "ref_p": _axes("ref_p_ned", "ned", "m"),
    "ref_v": _axes("ref_v_ned", "ned", "m_s"),
    "meas_p": _axes("meas_p_ned", "ned", "m"),
    "meas_v": _axes("meas_v_ned", "ned", "m_s"),
    "cmd_q": _axes("cmd_q_ned_frd", "wxyz", ""),
    "f_ext": _axes("f_ext_frd", "xyz", "n"),
    "m_ext": _axes("m_ext_frd", "xyz", "nm"),
    "f_raw": _axes("f_raw_frd", "xyz", "n"),
    "m_raw": _axes("m_raw_frd", "xyz", "nm"),
    "dist": _axes("dist_ned", "ned", "n"),
}
_V = TICK_VECTORS
TICK_COLUMNS = [
    "t_fc_s", "phase", *_V["ref_p"], *_V["ref_v"], "ref_yaw_rad", "segment_index", *_V["meas_p"], *_V["meas_v"],
    *_V["cmd_q"], "thrust_norm", "thrust_n", "tick_wall_us", "watchdog", "mode",
    *_V["f_ext"], *_V["m_ext"], *_V["f_raw"], *_V["m_raw"], "det_stat_f", "det_stat_m", "in_contact", "est_source",
    *_V["dist"],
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
        self._flush_timer = FlushTimer(self.flush, flush_every_s)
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
        """One ticks.csv row (TICK_COLUMNS) from the tick's diagnostics; ``tick_us`` is the wall time
        core.step and the encoding took."""
        n3 = (None, None, None)
        rp, rv = d.ref_p_ned or n3, d.ref_v_ned or n3
        mp, mv = d.meas_p_ned or n3, d.meas_v_ned or n3
        q = d.cmd_q_ned_frd or (None, None, None, None)
        fe, me = d.f_ext_frd or n3, d.m_ext_frd or n3
        fr, mr = d.f_raw_frd or n3, d.m_raw_frd or n3
        di = d.dist_ned or n3
        row = [
            f"{d.t_fc_s:.6f}", d.phase,
            _f(rp[0]), _f(rp[1]), _f(rp[2]), _f(rv[0]), _f(rv[1]), _f(rv[2]), _f(d.ref_yaw_rad),
            "" if d.segment_index is None else str(d.segment_index),
            _f(mp[0]), _f(mp[1]), _f(mp[2]), _f(mv[0]), _f(mv[1]), _f(mv[2]),
            _f(q[0]), _f(q[1]), _f(q[2]), _f(q[3]), _f(d.thrust_norm), _f(d.thrust_n),
            "" if tick_us is None else f"{tick_us:.1f}", d.watchdog, d.mode,
            _f(fe[0]), _f(fe[1]), _f(fe[2]), _f(me[0]), _f(me[1]), _f(me[2]),
            _f(fr[0]), _f(fr[1]), _f(fr[2]), _f(mr[0]), _f(mr[1]), _f(mr[2]),
            _f(d.det_stat_f), _f(d.det_stat_m), "" if d.in_contact is None else str(int(d.in_contact)), d.est_source,
            _f(di[0]), _f(di[1]), _f(di[2]),
        ]
        self._ticks.write(",".join(row) + "\n")
        self.n_ticks += 1
        self._flush_timer.wrote()

    def flush(self) -> None:
        for f in (self._events, self._ticks):
            if not f.closed:
                f.flush()
        self._flush_timer.flushed()

    def close(self) -> None:
        self._flush_timer.cancel()
        for f in (self._events, self._ticks):
            if not f.closed:
                try:
                    f.flush()
                finally:
                    f.close()
