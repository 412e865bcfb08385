"""Loading and shared helpers of the figures (:mod:`companion.evaluation.plot`): the run directory
as a :class:`Run`, the signals derived from it, the figure and panel helpers."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from companion.config import ConfigError, EstimatorConfig, Scenario, Vehicle, load_vehicle, parse_model, read_yaml
from companion.evaluation.report import read_events, read_ticks
from companion.io.runlog import TICK_VECTORS

FIGSIZE = (10.0, 6.0)
DPI = 120
DEFAULT_FIGDIR = "figures"
ZOOM_BEFORE_S = 0.1  # impact zoom: this long before the first true contact ...
ZOOM_AFTER_S = 0.5  # ... to this long after it (the filter settles in about 0.1 s)
RAW_BEFORE_S, RAW_AFTER_S = 0.1, 0.3  # raw-vs-filtered window around the first contact
IMPACT_SKIP_S = 0.2  # whole-run panels: y range without the first 0.2 s of each contact (impacts: the zoom)
ATT_BEFORE_S = 1.0
ATT_AFTER_S = 6.0
REQUIRED = ("ticks.csv", "events.jsonl", "groundtruth.json", "groundtruth.f64")

MODE_COLORS = {"pre-mission": "0.6", "NOMINAL": "tab:blue", "STABILIZE": "tab:red", "HOLD": "tab:gray",
               "RETREAT": "tab:orange", "APPROACH": "tab:purple", "SLIDE": "tab:green", "RESUME": "tab:brown"}
OBSTACLE_COLORS = {"floor": "tan"}  # contact shading; walls and others use the next colours
SHADE_CYCLE = ("gold", "lightskyblue", "palegreen", "plum")
EST_COLOR, TRUE_COLOR, RAW_COLOR, DET_COLOR = "tab:blue", "black", "tab:orange", "tab:red"
AXES = ("x", "y", "z")
FRD_NAMES = {"x": "(forward)", "y": "(right)", "z": "(down)"}


# --------------------------------------------------------------------------- loading


@dataclass
class Run:
    """One run directory, loaded once."""

    path: Path
    ticks: dict[str, np.ndarray]
    events: list[dict[str, Any]]
    gt: Any  # sitl_shim.physics.groundtruth.GroundTruth
    report: dict[str, Any]
    scenario: Scenario | None
    vehicle: Vehicle | None
    wall_map: dict[str, Any] | None
    notes: list[str] = field(default_factory=list)

    @property
    def label(self) -> str:
        return str(self.report.get("controller") or self.path.name)

    @property
    def contacts(self) -> list[dict[str, Any]]:
        """True contact episodes (report.json ``contacts``: obstacle, t_start_s, t_end_s, peak_force_n)."""
        return list(self.report.get("contacts") or [])

    @property
    def t_first_contact(self) -> float | None:
        """First true contact onset: the first scored episode's ``t_true_s`` (force above 1 N)."""
        for det in self.report.get("detections") or []:
            if det.get("t_true_s") is not None:
                return float(det["t_true_s"])
        c = self.contacts
        return float(c[0]["t_start_s"]) if c else None

    @property
    def detections(self) -> list[float]:
        """FC times of the companion's confirmed ``contact`` events."""
        return [float(ev["t_fc_s"]) for ev in self.events if ev.get("kind") == "contact"]


def _read_json(path: Path) -> Any:
    """A JSON file; invalid JSON or a binary file is a one-line ConfigError naming it."""
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: (top level): not a UTF-8 text file (byte offset {e.start}): a binary file?") from None
    except json.JSONDecodeError as e:
        raise ConfigError(f"{path}: invalid JSON: {e.msg}") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror}") from None


def _need(path: Path) -> Path:
    if not path.exists():
        raise ConfigError(f"{path}: file not found")
    return path


def load_run(path: Path) -> Run:
    """Load a run directory; a missing required file is a ConfigError naming it."""
    if not path.is_dir():
        raise ConfigError(f"{path}: run directory not found")
    for name in REQUIRED:
        _need(path / name)
    from sitl_shim.physics.groundtruth import read_groundtruth  # harness-only dependency, as in report.py

    notes: list[str] = []
    try:
        gt = read_groundtruth(path)
    except UnicodeDecodeError:
        raise ConfigError(f"{path / 'groundtruth.json'}: (top level): not a UTF-8 text file: a binary file?") from None
    except (json.JSONDecodeError, KeyError, ValueError) as e:
        raise ConfigError(f"{path / 'groundtruth.json'}: unreadable ground truth: {e}") from None
    if len(gt) == 0:
        raise ConfigError(f"{path / 'groundtruth.f64'}: no ground-truth rows")
    try:
        ticks = read_ticks(path / "ticks.csv")
    except (UnicodeDecodeError, csv.Error) as e:
        raise ConfigError(f"{path / 'ticks.csv'}: (top level): not a CSV text file ({type(e).__name__})") from None
    if not ticks or "t_fc_s" not in ticks or ticks["t_fc_s"].dtype == object or len(ticks["t_fc_s"]) == 0:
        raise ConfigError(f"{path / 'ticks.csv'}: no tick rows")
    events = read_events(path / "events.jsonl")
    scenario = None
    if (path / "scenario.yaml").exists():
        scenario = parse_model(Scenario, read_yaml(path / "scenario.yaml"), str(path / "scenario.yaml"))
    else:
        notes.append(f"{path / 'scenario.yaml'} missing: no mission waypoints; obstacles from groundtruth.json")
    vehicle = load_vehicle(path / "vehicle.yaml") if (path / "vehicle.yaml").exists() else None
    report = _load_report(path, scenario, vehicle)
    wall_map = None
    if (path / "map.json").exists():
        wall_map = _read_json(path / "map.json")
    return Run(path, ticks, events, gt, report, scenario, vehicle, wall_map, notes)


def _load_report(path: Path, scenario: Scenario | None, vehicle: Vehicle | None) -> dict[str, Any]:
    """report.json, or the same metrics recomputed from the run (report.build_report) when it is
    missing or predates the contact metrics."""
    rp = path / "report.json"
    if rp.exists():
        report = _read_json(rp)
        if isinstance(report, dict) and "contacts" in report and "detections" in report:
            return report
    if scenario is None or vehicle is None:
        missing = "scenario.yaml" if scenario is None else "vehicle.yaml"
        raise ConfigError(f"{rp}: file not found or incomplete, and {path / missing} is missing to recompute it")
    from companion.evaluation.report import build_report

    return build_report(path, scenario, vehicle, controller=path.name, seed=scenario.sim.seed, wall_time_s=0.0,
                        companion={"mission_completed": False})


# --------------------------------------------------------------------------- derived signals


def tick_vectors(run: Run, prefix: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, rows) of a ticks.csv vector (``f_ext``, ``m_ext``, ``f_raw``, ``m_raw``: runlog.TICK_VECTORS)
    (NaN where not computed)."""
    t = run.ticks["t_fc_s"]
    cols = TICK_VECTORS[prefix]
    if not all(c in run.ticks and run.ticks[c].dtype != object for c in cols):
        return t, np.full((len(t), 3), np.nan)
    return t, np.stack([run.ticks[c] for c in cols], axis=1)


def run_estimator_config(run: Run) -> EstimatorConfig:
    """The default estimator settings with the run's own filter gains when its ``calibration``
    event carries them."""
    cfg = EstimatorConfig()
    cal_ev = next((ev for ev in run.events if ev.get("kind") == "calibration"), None)
    if cal_ev is not None and cal_ev.get("k_force_1_s") and cal_ev.get("k_moment_1_s"):
        cfg = cfg.model_copy(update={"k_force_1_s": tuple(cal_ev["k_force_1_s"]),
                                     "k_moment_1_s": tuple(cal_ev["k_moment_1_s"])})
    return cfg


def raw_wrench(run: Run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, f_raw, m_raw): the estimator's unfiltered force and moment, the inputs of its
    first-order filters, as logged in ticks.csv (``f_raw_frd_*``, ``m_raw_frd_*``; NaN where the
    filter did not step or a run predates the columns)."""
    t, f_raw = tick_vectors(run, "f_raw")
    _, m_raw = tick_vectors(run, "m_raw")
    return t, f_raw, m_raw


def true_wrench_at_ticks(run: Run, prefix: str) -> np.ndarray:
    """Ground-truth external force/moment (body FRD) at the tick times, averaged over each IMU
    sample's window as the accelerometer integrates it (the same truth the report's RMSE uses)."""
    from companion.evaluation.report import _window_mean

    gt = run.gt
    t = run.ticks["t_fc_s"]
    kind = "ext" if f"{prefix[0]}_ext_x" in gt.index else "contact"  # older runs: contact reports
    cols = [f"{prefix[0]}_{kind}_{a}" for a in AXES]
    window = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return _window_mean(gt["t_s"], gt.cols(*cols), t, window)


def euler_deg(q: np.ndarray) -> np.ndarray:
    """ZYX roll, pitch, yaw (deg, yaw unwrapped) for rows of (w, x, y, z), as rotations.q_to_euler."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.unwrap(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
    return np.degrees(np.stack([roll, pitch, yaw], axis=1))


def mode_intervals(run: Run) -> list[tuple[str, float, float]]:
    """(mode, t_start, t_end) over the whole run: 'pre-mission' before the report's first phase."""
    t = run.gt["t_s"]
    t0, t1 = float(t[0]), float(t[-1])
    phases = run.report.get("phases") or []
    out: list[tuple[str, float, float]] = []
    if not phases:
        start = [float(ev["t_fc_s"]) for ev in run.events if ev.get("kind") == "mission_start"]
        if start:
            return [("pre-mission", t0, start[0]), ("NOMINAL", start[0], t1)]
        return [("pre-mission", t0, t1)]
    first = float(phases[0]["t_start_s"])
    if first > t0:
        out.append(("pre-mission", t0, first))
    for ph in phases:
        out.append((str(ph["name"]), float(ph["t_start_s"]), float(ph["t_end_s"])))
    return out


# --------------------------------------------------------------------------- figure helpers


def _figure(**kw: Any) -> Figure:
    return Figure(figsize=kw.pop("figsize", FIGSIZE), dpi=DPI, layout="constrained", **kw)


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    return path


def _shade_colors(run: Run) -> dict[str, str]:
    colors = dict(OBSTACLE_COLORS)
    k = 0
    for c in run.contacts:
        name = c["obstacle"]
        if name not in colors:
            colors[name] = SHADE_CYCLE[k % len(SHADE_CYCLE)]
            k += 1
    return colors


def _shade_contacts(ax: Any, run: Run, t_lo: float, t_hi: float, colors: dict[str, str]) -> None:
    for c in run.contacts:
        a, b = float(c["t_start_s"]), float(c["t_end_s"])
        if b < t_lo or a > t_hi:
            continue
        ax.axvspan(a, max(b, a + 1e-4), color=colors[c["obstacle"]], alpha=0.45, lw=0.8, zorder=0)


def _mark_detections(ax: Any, run: Run, t_lo: float, t_hi: float) -> None:
    for td in run.detections:
        if t_lo <= td <= t_hi:
            ax.axvline(td, color=DET_COLOR, ls="--", lw=1.2, zorder=3)


def _contact_legend(run: Run, colors: dict[str, str]) -> list[Any]:
    handles = []
    for name in dict.fromkeys(c["obstacle"] for c in run.contacts):
        handles.append(Patch(color=colors[name], alpha=0.45, label=f"true contact: {name}"))
    if run.detections:
        handles.append(Line2D([], [], color=DET_COLOR, ls="--", lw=1.2, label="confirmed detection"))
    return handles


def _latency_text(run: Run) -> str:
    lat = run.report.get("detection_latency_ms")
    return f", detection latency {lat:.0f} ms" if isinstance(lat, (int, float)) else ""


def _zoom_window(run: Run) -> tuple[float, float] | None:
    t1 = run.t_first_contact
    if t1 is None:
        return None
    t_end = float(run.ticks["t_fc_s"][-1])
    return t1 - ZOOM_BEFORE_S, min(t1 + ZOOM_AFTER_S, t_end)


def _num(v: float, scale: float) -> str:
    if abs(v) < 1e-6 * max(scale, 1e-12):
        return "0"
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.3g}"


def _impact_mask(run: Run, t: np.ndarray) -> np.ndarray:
    """True outside the first IMPACT_SKIP_S of every true contact episode."""
    keep = np.ones(len(t), dtype=bool)
    for c in run.contacts:
        a = float(c["t_start_s"])
        keep &= ~((t >= a - 0.01) & (t <= a + IMPACT_SKIP_S))
    return keep


def _fit_ylim(ax: Any, keep: list[np.ndarray], named: list[tuple[str, np.ndarray]], unit: str) -> None:
    """y range covering ``keep`` plus a margin; every series in ``named`` that leaves that range is
    reported in the panel ("off scale", above the data)."""
    vals = np.concatenate([k[np.isfinite(k)] for k in keep]) if keep else np.zeros(0)
    if vals.size == 0:
        return
    lo, hi = float(vals.min()), float(vals.max())
    span = max(hi - lo, 1e-3)
    lo, hi = lo - 0.1 * span, hi + 0.1 * span
    off = []
    for label, x in named:
        x = x[np.isfinite(x)]
        if x.size and (x.min() < lo or x.max() > hi):
            scale = float(np.abs(x).max())
            off.append(f"{label} {_num(float(x.min()), scale)} to {_num(float(x.max()), scale)} {unit}")
    ax.set_ylim(lo, hi + (0.3 * span if off else 0.0))  # head room for the note
    if off:
        ax.text(0.01, 0.96, "off scale: " + "; ".join(off), transform=ax.transAxes, va="top", ha="left",
                fontsize=7.5, bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.7", "alpha": 0.9},
                zorder=10)
