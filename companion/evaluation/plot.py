"""``companion plot``: thesis figures (PNG) from a run directory or a sweep directory.

``companion plot RUN_DIR [--baseline BASELINE_RUN_DIR] [--out FIGDIR]`` writes, into FIGDIR
(default ``RUN_DIR/figures``):

- ``wrench_raw_vs_filtered.png`` (thesis Fig. 3.2): the unfiltered force and moment (see
  :func:`raw_wrench`) against the logged estimate, around the first impact;
- ``force_components.png``, ``moment_components.png`` (Figs. 3.3, 3.4): the estimate against the
  ground-truth external wrench, body FRD, true contact intervals shaded, confirmed detections
  marked; a zoom on the first impact and the whole run;
- ``attitude_after_impact.png`` (Figs. 3.5, 3.6): roll, pitch, yaw from the ground truth against
  the time from the first true contact, the contact-aware run against ``--baseline``;
- ``trajectory_top.png`` (Fig. 3.8): top view (x = east, y = north) of the true trajectory coloured
  by the companion's mode, the true obstacles, the mapped wall line (map.json), the mission.

``companion plot SWEEP_DIR`` (a directory with ``summary.json``) writes ``sweep_success.png``,
``sweep_detection_latency.png`` and ``sweep_peak_tilt.png``: each metric against the approach
speed and against the incidence, contact and baseline side by side.

Everything is read with the loaders the report uses (:func:`companion.evaluation.report.read_ticks`,
:func:`~companion.evaluation.report.read_events`, :func:`sitl_shim.physics.groundtruth.read_groundtruth`), and the
true contact episodes, onsets and mode phases are those of ``report.json`` (recomputed with
:func:`companion.evaluation.report.build_report` when the file is missing), so the figures and the report
cannot disagree. A run directory without ``ticks.csv``, ``events.jsonl`` or the ground truth is a
bad input (:class:`ConfigError`, exit 2); a figure whose optional input is missing is skipped
with a note and the others are still written.

Dependency: matplotlib (added to pyproject.toml for this module only). It is the standard Python
plotting library, writes PNG without a display through its Agg renderer, installs from PyPI as
a wheel with no system libraries, and nothing else in the project imports it: the flight code
and the simulator never load it. The object-oriented API (``matplotlib.figure.Figure``) is used,
not pyplot, so no backend or global state is involved.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon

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


# --------------------------------------------------------------------------- run figures


def fig_wrench_raw_vs_filtered(run: Run, out: Path) -> Path | str:
    """Thesis Fig. 3.2: raw (unfiltered) vs filtered force and moment, around the first impact."""
    t, f = tick_vectors(run, "f_ext")
    _, m = tick_vectors(run, "m_ext")
    if not np.isfinite(f).any():
        return "ticks.csv has no f_ext_* estimate"
    _, f_raw, m_raw = raw_wrench(run)
    t1 = run.t_first_contact
    if t1 is not None:
        lo, hi = t1 - RAW_BEFORE_S, min(t1 + RAW_AFTER_S, float(t[-1]))
        where = "first impact"
    else:  # no contact: the first seconds of the mission
        start = [float(ev["t_fc_s"]) for ev in run.events if ev.get("kind") == "mission_start"]
        lo = start[0] if start else float(t[0])
        hi = min(lo + 3.0, float(t[-1]))
        where = "mission start (no true contact in this run)"
    sel = (t >= lo) & (t <= hi)
    colors = _shade_colors(run)
    cfg = run_estimator_config(run)
    fig = _figure()
    axs = fig.subplots(2, 3, sharex=True)
    for row, (est, raw, unit, sym) in enumerate(((f, f_raw, "N", "F"), (m, m_raw, "N m", "M"))):
        for j, a in enumerate(AXES):
            ax = axs[row, j]
            _shade_contacts(ax, run, lo, hi, colors)
            ax.plot(t[sel], raw[sel, j], color=RAW_COLOR, lw=0.9, marker=".", ms=3, alpha=0.85,
                    label="raw (unfiltered), one dot per IMU sample")
            ax.plot(t[sel], est[sel, j], color=EST_COLOR, lw=1.8,
                    label=f"filtered estimate (ticks.csv; K_f = {cfg.k_force_1_s[0]:g} 1/s, "
                          f"K_m = {cfg.k_moment_1_s[0]:g} 1/s)")
            _mark_detections(ax, run, lo, hi)
            ax.set_title(f"{sym}_{a} {FRD_NAMES[a]}", fontsize=10)
            ax.set_ylabel(f"{sym}_{a} [{unit}]")
            ax.grid(alpha=0.3)
        for ax in axs[1]:
            ax.set_xlabel("FC time [s]")
    handles, _ = axs[0, 0].get_legend_handles_labels()
    handles += _contact_legend(run, colors)
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=9)
    fig.suptitle(f"{run.report.get('scenario', run.path.name)} ({run.label}): external wrench, body FRD, raw vs "
                 f"filtered around the {where}\nraw = the filters' input, as logged (f_raw, m_raw)", fontsize=11)
    return _save(fig, out / "wrench_raw_vs_filtered.png")


def _fig_components(run: Run, out: Path, prefix: str) -> Path | str:
    """Thesis Figs. 3.3/3.4: estimated vs true force or moment components (body FRD)."""
    t, est = tick_vectors(run, prefix)
    if not np.isfinite(est).any():
        return f"ticks.csv has no {prefix}_* estimate"
    true = true_wrench_at_ticks(run, prefix)
    force = prefix == "f_ext"
    sym, unit, what = ("F", "N", "force") if force else ("M", "N m", "moment")
    name = "force_components.png" if force else "moment_components.png"
    zoom = _zoom_window(run)
    colors = _shade_colors(run)
    cal = [float(ev["t_fc_s"]) for ev in run.events if ev.get("kind") == "calibration"]
    fig = _figure()
    ncol = 2 if zoom else 1
    axs = fig.subplots(3, ncol, squeeze=False, sharex="col", gridspec_kw={"width_ratios": [1, 1.6][:ncol]})
    panels = ([("zoom", *zoom)] if zoom else []) + [("full", float(t[0]), float(t[-1]))]
    for col, (kind, lo, hi) in enumerate(panels):
        sel = (t >= lo) & (t <= hi)
        for j, a in enumerate(AXES):
            ax = axs[j, col]
            _shade_contacts(ax, run, lo, hi, colors)
            ax.plot(t[sel], est[sel, j], color=EST_COLOR, lw=1.8, alpha=0.85, label=f"estimate {prefix} (ticks.csv)")
            ax.plot(t[sel], true[sel, j], color=TRUE_COLOR, lw=0.8, label=f"ground truth {prefix} (groundtruth.f64)")
            for tc in cal:
                if lo <= tc <= hi:
                    ax.axvline(tc, color="0.4", ls=":", lw=1.2, zorder=3)
            _mark_detections(ax, run, lo, hi)
            ax.set_xlim(lo, hi)
            ax.grid(alpha=0.3)
            ax.set_ylabel(f"{sym}_{a} {FRD_NAMES[a]} [{unit}]", fontsize=9)
            if kind == "zoom":  # the estimate's range: a short impact's true peak is reported, not drawn
                _fit_ylim(ax, [est[sel, j]], [("truth", true[sel, j])], unit)
            else:
                rng = sel & _impact_mask(run, t)
                rng = rng if rng.any() else sel
                _fit_ylim(ax, [est[rng, j], true[rng, j]], [("truth", true[sel, j]), ("estimate", est[sel, j])],
                          unit)
        axs[0, col].set_title("first impact (zoom; y range of the estimate)" if kind == "zoom" else
                              f"whole run (y range without the first {IMPACT_SKIP_S:g} s of each contact)",
                              fontsize=10)
        axs[2, col].set_xlabel("FC time [s]")
    handles, _ = axs[0, 0].get_legend_handles_labels()
    handles += _contact_legend(run, colors)
    if cal:
        handles.append(Line2D([], [], color="0.4", ls=":", lw=1.2, label="hover calibration (offsets applied)"))
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=9)
    note = "" if zoom else " (no true contact in this run)"
    fig.suptitle(f"{run.report.get('scenario', run.path.name)} ({run.label}): external {what}, body FRD, estimate vs "
                 f"ground truth{note}{_latency_text(run)}\n(truth averaged over each IMU sample, as the "
                 f"accelerometer integrates it)", fontsize=11)
    return _save(fig, out / name)


def fig_force_components(run: Run, out: Path) -> Path | str:
    return _fig_components(run, out, "f_ext")


def fig_moment_components(run: Run, out: Path) -> Path | str:
    return _fig_components(run, out, "m_ext")


def fig_attitude_after_impact(run: Run, out: Path, baseline: Run | None = None) -> Path | str:
    """Thesis Figs. 3.5/3.6: roll, pitch, yaw from the ground truth vs time from the first true contact."""
    runs = [(run, "tab:blue", "-")] + ([(baseline, "tab:red", "--")] if baseline is not None else [])
    usable = [(r, c, ls) for r, c, ls in runs if r.t_first_contact is not None]
    if not usable:
        return "no true contact in the run"
    skipped = [r for r, _, _ in runs if r.t_first_contact is None]
    fig = _figure()
    axs = fig.subplots(3, 1, sharex=True)
    names = ("roll", "pitch", "yaw")
    for r, color, ls in usable:
        t0 = r.t_first_contact
        t = r.gt["t_s"]
        sel = (t >= t0 - ATT_BEFORE_S) & (t <= t0 + ATT_AFTER_S)
        eul = euler_deg(r.gt.cols("q_w", "q_x", "q_y", "q_z"))[sel]
        tilt = r.report.get("peak_tilt_deg_after_contact")
        rec = r.report.get("recovery_time_s")
        lab = f"{r.label} ({r.path.name})"
        if isinstance(tilt, (int, float)):
            lab += f": peak tilt {tilt:.1f} deg, recovery " + (f"{rec:.2f} s" if isinstance(rec, (int, float))
                                                                else "never")
        for j, ax in enumerate(axs):
            ax.plot(t[sel] - t0, eul[:, j], color=color, ls=ls, lw=1.5, label=lab if j == 0 else None)
            for td in r.detections:
                if -ATT_BEFORE_S <= td - t0 <= ATT_AFTER_S:
                    ax.axvline(td - t0, color=color, ls=":", lw=1.0)
    for j, ax in enumerate(axs):
        ax.axvline(0.0, color="black", lw=1.0)
        ax.set_ylabel(f"{names[j]} [deg]")
        ax.grid(alpha=0.3)
    axs[-1].set_xlabel("time from the first true contact (force > 1 N) [s]")
    axs[-1].set_xlim(-ATT_BEFORE_S, ATT_AFTER_S)
    handles, _ = axs[0].get_legend_handles_labels()
    handles += [Line2D([], [], color="black", lw=1.0, label="first true contact"),
                Line2D([], [], color="0.3", ls=":", lw=1.0, label="confirmed detections (run's colour)")]
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=9)
    sub = "contact-aware vs baseline" if len(usable) > 1 else f"{run.label} only"
    if skipped:
        sub += f" ({', '.join(str(r.path) for r in skipped)}: no true contact, not drawn)"
    fig.suptitle(f"{run.report.get('scenario', run.path.name)}: attitude after the impact (ground truth, ZYX Euler), "
                 f"{sub}", fontsize=11)
    return _save(fig, out / "attitude_after_impact.png")


def _ne(p_ned: Any) -> tuple[float, float]:
    """Plot coordinates (x = east, y = north) of a NED point."""
    return float(p_ned[1]), float(p_ned[0])


def obstacle_footprints(run: Run) -> list[dict[str, Any]]:
    """Top-view footprints of the true obstacles, in plot coordinates (x = east, y = north):
    ``{"name", "kind": "box"|"circle", "corners"|("center", "radius")}``. From scenario.yaml's
    world (walls: centre, yaw, length, thickness; cylinders: vertical poles as circles,
    horizontal branches as boxes along their yaw), else from groundtruth.json's obstacle geometry."""
    # name, kind, centre (north, east), yaw, length, width, axis
    items: list[tuple[str, str, tuple[float, float], float, float, float, str]] = []
    if run.scenario is not None:
        for w in run.scenario.world.walls:
            items.append((w.name, "wall", (w.position_m[0], w.position_m[1]), w.yaw_rad, w.length_m, w.thickness_m, ""))
        for c in run.scenario.world.cylinders:
            items.append((c.name, "cylinder", (c.position_m[0], c.position_m[1]), c.yaw_rad, c.length_m,
                          2.0 * c.radius_m, c.axis))
    else:
        for ob in run.gt.obstacles:
            if ob.get("kind") == "wall":
                items.append((ob["name"], "wall", tuple(ob["center_ned_m"][:2]), math.radians(ob["yaw_deg"]),
                              ob["length_m"], ob["thickness_m"], ""))
            elif ob.get("kind") == "cylinder":
                items.append((ob["name"], "cylinder", tuple(ob["center_ned_m"][:2]),
                              math.radians(ob.get("yaw_deg", 0.0)), ob["length_m"], 2.0 * ob["radius_m"],
                              ob.get("axis", "vertical")))
    out = []
    for name, kind, c, yaw, length, width, axis in items:
        if kind == "cylinder" and axis != "horizontal":
            out.append({"name": name, "kind": "circle", "center": _ne(c), "radius": width / 2.0})
            continue
        a = np.array([math.cos(yaw), math.sin(yaw)])  # length axis (north, east)
        n = np.array([-a[1], a[0]])
        cn = np.array(c, dtype=float)
        corners = [cn + sa * a * length / 2 + sn * n * width / 2 for sa, sn in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
        out.append({"name": name, "kind": "box", "corners": [_ne(p) for p in corners]})
    return out


def fig_trajectory_top(run: Run, out: Path, baseline: Run | None = None) -> Path | str:
    """Thesis Fig. 3.8: top view of the true trajectory by mode, obstacles, wall map, mission."""
    gt = run.gt
    t = gt["t_s"]
    pn, pe = gt["p_n"], gt["p_e"]
    fig = _figure()
    gs = fig.add_gridspec(2, 2, width_ratios=[1.3, 1.0])
    ax = fig.add_subplot(gs[:, 0])
    # north and east against time: where RETREAT/APPROACH fly back over the path, the top view
    # cannot show it, these can
    axn = fig.add_subplot(gs[0, 1])
    axe = fig.add_subplot(gs[1, 1], sharex=axn)
    colors = _shade_colors(run)
    for a_t in (axn, axe):
        _shade_contacts(a_t, run, float(t[0]), float(t[-1]), colors)
    notes: list[str] = []
    _draw_obstacles(ax, run)
    if baseline is not None:
        _draw_baseline(ax, axn, axe, baseline)
    _draw_modes(ax, axn, axe, run)
    _draw_mission(ax, run, notes)
    if not _draw_wall_map(ax, run):
        notes.append("no map.json: no wall estimate" if run.wall_map is None else "map.json has no valid wall line")
    _draw_detections(ax, run)
    ax.plot(pe[0], pn[0], marker="o", ms=10, color="tab:green", mec="black", ls="none", zorder=8, label="start")
    ax.plot(pe[-1], pn[-1], marker="s", ms=7, color="tab:red", mec="black", ls="none", zorder=8, label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x = east [m]")
    ax.set_ylabel("y = north [m]")
    ax.grid(alpha=0.3)
    ax.set_title("top view (ground truth, CoM)", fontsize=10)
    for a_t, lab in ((axn, "north [m]"), (axe, "east [m]")):
        a_t.set_ylabel(lab)
        a_t.grid(alpha=0.3)
    axn.set_title("position vs time (same colours)", fontsize=10)
    axn.tick_params(labelbottom=False)
    axe.set_xlabel("FC time [s]")
    handles, labels = ax.get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    for h in _contact_legend(run, colors):
        if "detection" not in h.get_label():
            uniq[h.get_label()] = h
    fig.legend(uniq.values(), uniq.keys(), loc="outside lower center", ncol=4, fontsize=8.5)
    title = f"{run.report.get('scenario', run.path.name)} ({run.label}): true trajectory by companion mode"
    if notes:
        title += " (" + "; ".join(notes) + ")"
    fig.suptitle(title, fontsize=11)
    return _save(fig, out / "trajectory_top.png")


def _draw_obstacles(ax: Any, run: Run) -> None:
    """Top view: the true obstacles' footprints, named."""
    for fp in obstacle_footprints(run):
        if fp["kind"] == "box":
            ax.add_patch(Polygon(fp["corners"], closed=True, facecolor="0.55", edgecolor="black", lw=1.0,
                                 zorder=2, label="true obstacle"))
            cx, cy = np.mean(fp["corners"], axis=0)
        else:
            ax.add_patch(Circle(fp["center"], fp["radius"], facecolor="0.55", edgecolor="black", lw=1.0, zorder=2,
                                label="true obstacle"))
            ax.plot(*fp["center"], marker="o", ms=6, mfc="0.55", mec="black", zorder=2)
            cx, cy = fp["center"]
        ax.annotate(fp["name"], (cx, cy), xytext=(6, 6), textcoords="offset points", fontsize=9)


def _draw_baseline(ax: Any, axn: Any, axe: Any, baseline: Run) -> None:
    """The baseline run's true trajectory (dashed), in the top view and against time."""
    ax.plot(baseline.gt["p_e"], baseline.gt["p_n"], color="black", ls="--", lw=1.0, zorder=6,
            label=f"baseline ({baseline.path.name})")
    ax.plot(baseline.gt["p_e"][-1], baseline.gt["p_n"][-1], marker="s", ms=7, mfc="white", mec="black",
            ls="none", zorder=8, label="baseline end")
    axn.plot(baseline.gt["t_s"], baseline.gt["p_n"], color="black", ls="--", lw=1.0, zorder=6)
    axe.plot(baseline.gt["t_s"], baseline.gt["p_e"], color="black", ls="--", lw=1.0, zorder=6)


def _draw_modes(ax: Any, axn: Any, axe: Any, run: Run) -> None:
    """The true trajectory coloured by the companion's mode, in the top view and against time."""
    gt = run.gt
    t = gt["t_s"]
    pn, pe = gt["p_n"], gt["p_e"]
    seen: set[str] = set()
    for k, (mode, a, b) in enumerate(mode_intervals(run)):
        sel = (t >= a - 1e-9) & (t <= b + 1e-9)
        if not sel.any():
            continue
        color = MODE_COLORS.get(mode, f"C{k % 10}")
        # later intervals narrower, so a path flown again (RETREAT/APPROACH on the NOMINAL line) shows
        ax.plot(pe[sel], pn[sel], color=color, lw=max(1.2, 6.0 - 0.9 * k), zorder=4, solid_capstyle="butt",
                label=None if mode in seen else f"mode {mode}")
        axn.plot(t[sel], pn[sel], color=color, lw=2.0, zorder=4)
        axe.plot(t[sel], pe[sel], color=color, lw=2.0, zorder=4)
        seen.add(mode)


def _draw_mission(ax: Any, run: Run, notes: list[str]) -> None:
    """The mission: start of the reference and the waypoints, the path through them."""
    path = [_ne(ev["p0_ned"]) for ev in run.events if ev.get("kind") == "mission_start" and ev.get("p0_ned")][:1]
    if run.scenario is not None:
        wps = [_ne(wp.position_m) for wp in run.scenario.mission.waypoints]
        path += wps
        ax.plot(*zip(*wps), ls="none", marker="D", ms=13, mfc="white", mec="black", zorder=7, label="mission waypoint")
        for i, w in enumerate(wps):
            ax.annotate(f"WP{i + 1}", w, xytext=(8, -4), textcoords="offset points", fontsize=9)
    else:
        notes.append("no scenario.yaml: waypoints not drawn")
    if len(path) >= 2:
        ax.plot(*zip(*path), color="0.3", ls=":", lw=1.2, zorder=3, label="mission path")


def _draw_wall_map(ax: Any, run: Run) -> bool:
    """The mapped wall lines (map.json) and their extents; False when there was none to draw."""
    maps = (run.wall_map or {}).get("walls") or ([run.wall_map["wall"]] if run.wall_map and "wall" in run.wall_map
                                                  else [])
    drew_map = False
    for i, wm in enumerate(maps):
        geom = _wall_line(wm)
        if geom is None:
            continue
        e0, e1, line = geom
        lab = "" if len(maps) == 1 else f" #{i + 1}"
        yaw = wm.get("wall_yaw_deg")
        ax.plot(*zip(*[_ne(p) for p in line]), color="tab:red", ls="--", lw=1.2, zorder=5,
                label=f"mapped wall line{lab}" + (f" (yaw {yaw:.1f} deg)" if isinstance(yaw, (int, float)) else ""))
        ax.plot(*zip(_ne(e0), _ne(e1)), color="tab:red", lw=4.0, alpha=0.8, solid_capstyle="butt", zorder=5,
                label=f"mapped wall extent{lab}")
        drew_map = True
    return drew_map


def _wall_line(wm: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]] | None:
    """(end point, end point, the line's two drawn ends) of a valid map.json wall (north, east); None if invalid."""
    ends = wm.get("end_points_ned")
    n = wm.get("normal_ned")
    if not wm.get("valid") or not isinstance(ends, list) or len(ends) != 2 or n is None:
        return None
    e0, e1 = np.array(ends[0][:2], float), np.array(ends[1][:2], float)
    tan = np.array([-n[1], n[0]], float)
    tan /= max(float(np.linalg.norm(tan)), 1e-12)
    d = wm.get("offset_m")
    mid = 0.5 * (e0 + e1)
    if isinstance(d, (int, float)):  # the line n . p = d through the projection of the mid point
        nn = np.array(n[:2], float) / max(float(np.linalg.norm(n[:2])), 1e-12)
        mid = mid + (d - float(mid @ nn)) * nn
    ext = 0.5 * float(np.linalg.norm(e1 - e0)) + 1.5
    return e0, e1, [mid - ext * tan, mid + ext * tan]


def _draw_detections(ax: Any, run: Run) -> None:
    """The estimated contact points and the cage at the first detection."""
    pts = [_ne(ev["point_ned"]) for ev in run.events if ev.get("kind") == "contact" and ev.get("point_ned")]
    if pts:
        ax.plot(*zip(*pts), ls="none", marker="x", ms=9, mew=2, color="black", zorder=7,
                label="estimated contact point")
    if run.detections and run.vehicle is not None:
        ax.add_patch(Polygon(_cage_corners(run, run.detections[0]), closed=True, fill=False, edgecolor="black",
                             lw=1.0, ls=":", zorder=6, label="cage at 1st detection"))


def _cage_corners(run: Run, t_s: float) -> list[tuple[float, float]]:
    """The cage's top-view corners (x = east, y = north) at the ground-truth sample nearest after ``t_s``."""
    gt = run.gt
    t = gt["t_s"]
    pn, pe = gt["p_n"], gt["p_e"]
    k = int(np.clip(np.searchsorted(t, t_s), 0, len(t) - 1))
    yaw = float(euler_deg(gt.cols("q_w", "q_x", "q_y", "q_z")[k:k + 1])[0, 2]) * math.pi / 180.0
    sx, sy = run.vehicle.cage.size_m[0] / 2, run.vehicle.cage.size_m[1] / 2
    cxo, cyo = run.vehicle.cage.center_m[0], run.vehicle.cage.center_m[1]
    cy_, sy_ = math.cos(yaw), math.sin(yaw)
    corners = []
    for bx, by in ((sx, sy), (sx, -sy), (-sx, -sy), (-sx, sy)):
        fx, fy = bx + cxo, by + cyo  # body forward, right -> north, east
        corners.append((pe[k] + sy_ * fx + cy_ * fy, pn[k] + cy_ * fx - sy_ * fy))
    return corners


# --------------------------------------------------------------------------- sweep figures

SWEEP_PARAMS = (("speed_m_s", "approach speed [m/s]"), ("incidence_deg", "incidence [deg]"))
CONTROLLER_STYLE = {"contact": ("tab:blue",), "baseline": ("tab:red",)}  # contact first, then baseline


def load_summary(path: Path) -> dict[str, Any]:
    sp = path / "summary.json"
    data = _read_json(sp)
    if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
        raise ConfigError(f"{sp}: rows: expected a list of run rows")
    return data


def _groups(rows: list[dict[str, Any]], param: str) -> tuple[list[float], dict[str, list[dict[str, Any]]]]:
    """Distinct values of ``params[param]`` and the rows by controller that carry it."""
    by_ctrl: dict[str, list[dict[str, Any]]] = {}
    values: set[float] = set()
    for r in rows:
        v = (r.get("params") or {}).get(param)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            continue
        values.add(float(v))
        by_ctrl.setdefault(str(r.get("controller", "?")), []).append(r)
    return sorted(values), by_ctrl


def _ctrl_order(by_ctrl: dict[str, Any]) -> list[str]:
    return sorted(by_ctrl, key=lambda c: (list(CONTROLLER_STYLE).index(c) if c in CONTROLLER_STYLE else 9, c))


def _ctrl_style(ctrl: str, k: int, n: int) -> tuple[str, float]:
    """(colour, x offset) of controller ``k`` of ``n`` drawn side by side around each category."""
    color = CONTROLLER_STYLE[ctrl][0] if ctrl in CONTROLLER_STYLE else f"C{k % 10}"
    return color, (k - (n - 1) / 2) * (0.36 if n <= 2 else 0.72 / n)


def _sweep_title(summary: dict[str, Any], what: str, rows: list[dict[str, Any]], n_err: int, err_means: str) -> str:
    s = f"suite {summary.get('suite', '?')!r}: {what}\n({len(rows)} runs"
    if n_err:
        s += f"; {n_err} crashed: {err_means}"
    return s + "; other parameters pooled)"


def _panel_groups(ax: Any, rows: list[dict[str, Any]], param: str, xlabel: str) -> tuple[list[float], dict]:
    """The rows of one sweep panel grouped by ``params.param``; an empty panel says why."""
    values, by_ctrl = _groups(rows, param)
    if not values:
        ax.text(0.5, 0.5, f"no rows with params.{param}", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(xlabel)
    return values, by_ctrl


def _legend_entries(axs: Any) -> tuple[list[Any], list[str]]:
    """Legend handles and labels of all panels, each label once."""
    handles, labels = [], []
    for ax in axs:
        for hh, ll in zip(*ax.get_legend_handles_labels()):
            if ll not in labels:
                handles.append(hh)
                labels.append(ll)
    return handles, labels


def fig_sweep_success(summary: dict[str, Any], out: Path) -> Path | str:
    # as the sweep's own aggregates: a crashed run (ok false) is not a success
    rows = [r for r in summary["rows"] if isinstance(r, dict) and
            (not r.get("ok", True) or isinstance(r.get("success"), bool))]
    n_err = sum(1 for r in rows if not r.get("ok", True))
    fig = _figure()
    axs = fig.subplots(1, 2, sharey=True)
    drawn = 0
    for ax, (param, xlabel) in zip(axs, SWEEP_PARAMS):
        values, by_ctrl = _panel_groups(ax, rows, param, xlabel)
        if not values:
            continue
        drawn += 1
        ctrls = _ctrl_order(by_ctrl)
        pos = np.arange(len(values))
        for k, ctrl in enumerate(ctrls):
            color, off = _ctrl_style(ctrl, k, len(ctrls))
            rates, labels = [], []
            for v in values:
                grp = [r for r in by_ctrl[ctrl] if float(r["params"][param]) == v]
                ok = sum(1 for r in grp if r.get("ok", True) and r.get("success") is True)
                rates.append(100.0 * ok / len(grp) if grp else np.nan)
                labels.append(f"{ok}/{len(grp)}" if grp else "")
            width = 0.6 if len(ctrls) == 1 else 0.36 if len(ctrls) == 2 else 0.72 / len(ctrls)
            bars = ax.bar(pos + off, np.nan_to_num(rates), width=width, color=color, alpha=0.85, label=ctrl)
            for b, text in zip(bars, labels):
                ax.annotate(text, (b.get_x() + b.get_width() / 2, b.get_height()), xytext=(0, 2),
                            textcoords="offset points", ha="center", fontsize=8)
        ax.set_xticks(pos, [f"{v:g}" for v in values])
        ax.set_xlabel(xlabel)
        ax.grid(axis="y", alpha=0.3)
    if not drawn:
        return "no row carries params.speed_m_s or params.incidence_deg with a success value"
    axs[0].set_ylabel("success rate [%]")
    axs[0].set_ylim(0, 112)
    handles, labels = _legend_entries(axs)
    fig.legend(handles, labels, loc="outside lower center", ncol=max(len(labels), 1), title="controller")
    fig.suptitle(_sweep_title(summary, "success rate (labels: successes / runs)", rows, n_err,
                              "counted as failures"), fontsize=11)
    return _save(fig, out / "sweep_success.png")


def _fig_sweep_metric(summary: dict[str, Any], out: Path, metric: str, ylabel: str, what: str,
                      name: str, none_means: str) -> Path | str:
    rows_all = [r for r in summary["rows"] if isinstance(r, dict)]
    rows = [r for r in rows_all if r.get("ok", True)]
    n_err = len(rows_all) - len(rows)
    if not any(isinstance(r.get(metric), (int, float)) and not isinstance(r.get(metric), bool) for r in rows):
        return f"no row has a {metric} value"
    fig = _figure()
    axs = fig.subplots(1, 2, sharey=True)
    drawn = 0
    rng = np.random.default_rng(0)  # fixed jitter: the same summary gives the same figure
    for ax, (param, xlabel) in zip(axs, SWEEP_PARAMS):
        values, by_ctrl = _panel_groups(ax, rows, param, xlabel)
        if not values:
            continue
        drawn += 1
        ctrls = _ctrl_order(by_ctrl)
        pos = np.arange(len(values))
        for k, ctrl in enumerate(ctrls):
            color, off = _ctrl_style(ctrl, k, len(ctrls))
            med = []
            n_none = 0
            for i, v in enumerate(values):
                grp = [r for r in by_ctrl[ctrl] if float(r["params"][param]) == v]
                ys = np.array([float(r[metric]) for r in grp
                               if isinstance(r.get(metric), (int, float)) and not isinstance(r.get(metric), bool)])
                n_none += len(grp) - len(ys)
                if ys.size:
                    ax.scatter(i + off + rng.uniform(-0.06, 0.06, ys.size), ys, s=14, color=color, alpha=0.45,
                               lw=0)
                med.append(float(np.median(ys)) if ys.size else np.nan)
            lab = f"{ctrl} median" + (f" ({n_none} runs: {none_means})" if n_none else "")
            ax.plot(pos + off, med, color=color, marker="o", ms=7, lw=1.5, label=lab)
        ax.set_xticks(pos, [f"{v:g}" for v in values])
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    if not drawn:
        return "no row carries params.speed_m_s or params.incidence_deg"
    axs[0].set_ylabel(ylabel)
    handles, labels = _legend_entries(axs)
    handles.append(Line2D([], [], ls="none", marker="o", ms=4, color="0.5", alpha=0.6, label="single run"))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 3), fontsize=9)
    fig.suptitle(_sweep_title(summary, what, rows, n_err, "excluded"), fontsize=11)
    return _save(fig, out / name)


def fig_sweep_latency(summary: dict[str, Any], out: Path) -> Path | str:
    return _fig_sweep_metric(summary, out, "detection_latency_ms", "detection latency [ms]",
                             "detection latency of the first contact", "sweep_detection_latency.png",
                             "missed or no contact")


def fig_sweep_peak_tilt(summary: dict[str, Any], out: Path) -> Path | str:
    return _fig_sweep_metric(summary, out, "peak_tilt_deg_after_contact", "peak tilt after contact [deg]",
                             "peak tilt within 5 s of the first contact", "sweep_peak_tilt.png",
                             "no contact")


# --------------------------------------------------------------------------- entry point


def _run_all(jobs: list[tuple[str, Callable[[], Path | str]]], say: Callable[[str], None]) -> list[Path]:
    written = []
    for name, job in jobs:
        res = job()
        if isinstance(res, Path):
            written.append(res)
        else:
            say(f"[plot] skipped {name}: {res}")
    return written


def plot_run(run_dir: Path, out: Path | None = None, baseline_dir: Path | None = None,
             say: Callable[[str], None] = print) -> list[Path]:
    """Write the run figures; returns the written files. Raises ConfigError on a bad input."""
    run = load_run(run_dir)
    base = load_run(baseline_dir) if baseline_dir is not None else None
    out = out or run_dir / DEFAULT_FIGDIR
    out.mkdir(parents=True, exist_ok=True)
    for note in run.notes + (base.notes if base else []):
        say(f"[plot] note: {note}")
    jobs: list[tuple[str, Callable[[], Path | str]]] = [
        ("wrench_raw_vs_filtered.png", lambda: fig_wrench_raw_vs_filtered(run, out)),
        ("force_components.png", lambda: fig_force_components(run, out)),
        ("moment_components.png", lambda: fig_moment_components(run, out)),
        ("attitude_after_impact.png", lambda: fig_attitude_after_impact(run, out, base)),
        ("trajectory_top.png", lambda: fig_trajectory_top(run, out, base)),
    ]
    return _run_all(jobs, say)


def plot_sweep(sweep_dir: Path, out: Path | None = None, say: Callable[[str], None] = print) -> list[Path]:
    summary = load_summary(sweep_dir)
    out = out or sweep_dir / DEFAULT_FIGDIR
    out.mkdir(parents=True, exist_ok=True)
    jobs: list[tuple[str, Callable[[], Path | str]]] = [
        ("sweep_success.png", lambda: fig_sweep_success(summary, out)),
        ("sweep_detection_latency.png", lambda: fig_sweep_latency(summary, out)),
        ("sweep_peak_tilt.png", lambda: fig_sweep_peak_tilt(summary, out)),
    ]
    return _run_all(jobs, say)


def plot_command(path: Path, baseline: Path | None = None, out: Path | None = None) -> int:
    """``companion plot``: a sweep directory (summary.json) or a run directory. Prints the written
    files; 0 when at least one figure was written, 1 when none could be. Bad inputs raise
    ConfigError (the CLI prints it on one line and exits 2)."""
    if (path / "summary.json").exists():
        if baseline is not None:
            raise ConfigError(f"{path}: --baseline applies to a run directory, not a sweep (summary.json)")
        written = plot_sweep(path, out)
    else:
        written = plot_run(path, out, baseline)
    for p in written:
        print(f"[plot] wrote {p}")
    return 0 if written else 1
