"""The end of a ``companion run``, whatever ended it: the vehicle handed back to the FC's hold mode
if the companion was flying it, the link closed, the closing events and ``result.json``.

``runner`` is the app's link runner (:class:`companion.app._Runner`): its core, store, codec, tick
times and link statistics are read here.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from companion.io.link import UdpLink
from companion.io.runlog import RunLog
from companion.mission.sequencer import Phase
from companion.types import PX4_AUTO_LOITER, PX4_MAIN_AUTO, Event, cmd_set_mode

# phases in which the companion commands the vehicle: a stop then hands it back (AUTO.LOITER)
COMMANDING_PHASES = frozenset({Phase.OFFBOARD, Phase.MISSION, Phase.DONE})


def tick_stats(samples: list[float]) -> dict[str, float]:
    """{"n", "median", "p99", "max"} of per-tick times in microseconds (zeros when empty)."""
    if not samples:
        return {"n": 0, "median": 0.0, "p99": 0.0, "max": 0.0}
    s = sorted(samples)
    return {"n": len(s), "median": float(statistics.median(s)), "p99": float(s[min(len(s) - 1, int(0.99 * len(s)))]),
            "max": float(s[-1])}


@dataclass(frozen=True)
class RunResult:
    mission_completed: bool
    reason: str  # "mission_complete", "stop_when", "time_limit", "cancelled", "error: ..."
    tick_us: dict[str, float]  # {"n", "median", "p99", "max"} of core.step + encoding per IMU tick, us
    final_phase: str
    fc_time_s: float | None  # FC (sim) time at the end
    imu_ticks: int
    setpoints_sent: int
    out_dir: str | None
    link_stats: dict[str, Any] | None = None  # what the link dropped and why (Codec.link_stats + time sanity)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def shutdown(runner: Any, link: UdpLink, runlog: RunLog | None, reason: str,
              out_path: Path | None) -> RunResult:
    """End of a run, whatever ended it: hand the vehicle back, close the link, the closing events, result.json."""
    if runner is not None and runner.core.phase in COMMANDING_PHASES:
        hand_back(runner, link, runlog)
    link.close()
    result = result_of(runner, reason, out_path)
    if runlog is not None and link.tlog is not None:  # malformed bytes kept out of mavlink.tlog
        runlog.event(Event(result.fc_time_s or 0.0, "tlog", f"{link.tlog.frames} frames written, "
                           f"{link.tlog.dropped_bytes} bytes dropped (not whole CRC-valid frames)",
                           {"frames": link.tlog.frames, "dropped_bytes": link.tlog.dropped_bytes}))
    if runlog is not None:
        if result.link_stats is not None:
            runlog.event(Event(result.fc_time_s or 0.0, "link_stats", "link drops", result.link_stats))
        runlog.event(Event(result.fc_time_s or 0.0, "run_end", reason, {"final_phase": result.final_phase}))
        runlog.close()
    if out_path is not None:
        (out_path / "result.json").write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    return result


def hand_back(runner: Any, link: UdpLink, runlog: RunLog | None) -> None:
    """We were flying the vehicle: hand it back to the FC's hold mode (AUTO.LOITER) before going away."""
    try:
        link.send(runner.codec.encode_command_long(cmd_set_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER)))
        if runlog is not None:
            runlog.event(Event(runner.store.fc_time_s or 0.0, "handover",
                               "companion stopping: requested AUTO.LOITER"))
    except Exception:  # the link may already be gone; the FC's setpoint-loss failsafe remains
        pass


def result_of(runner: Any | None, reason: str, out_path: Path | None) -> RunResult:
    if runner is None:
        return RunResult(False, reason, tick_stats([]), Phase.WAIT_LINK.value, None, 0, 0,
                         str(out_path) if out_path else None)
    return RunResult(
        mission_completed=runner.core.mission_completed,
        reason=reason,
        tick_us=tick_stats(runner.tick_us),
        final_phase=runner.core.phase.value,
        fc_time_s=runner.store.fc_time_s,
        imu_ticks=len(runner.tick_us),
        setpoints_sent=runner.setpoints_sent,
        out_dir=str(out_path) if out_path else None,
        link_stats=runner.link_stats(),
    )
