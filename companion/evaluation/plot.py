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

Modules: :mod:`~companion.evaluation.plot_base` (loading, derived signals, panel helpers),
:mod:`~companion.evaluation.plot_trajectory` (the top view), :mod:`~companion.evaluation.plot_sweep`
(the sweep figures); this one has the other run figures and the entry points, and re-exports the rest.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
from matplotlib.lines import Line2D

from companion.config import ConfigError
from companion.evaluation.report import read_events, read_ticks  # noqa: F401 (re-exported, as before the split)
from companion.evaluation.plot_base import (  # noqa: F401 (re-exported: plot's names as before the split)
    ATT_AFTER_S,
    ATT_BEFORE_S,
    AXES,
    DEFAULT_FIGDIR,
    DET_COLOR,
    DPI,
    EST_COLOR,
    FIGSIZE,
    FRD_NAMES,
    IMPACT_SKIP_S,
    MODE_COLORS,
    OBSTACLE_COLORS,
    RAW_AFTER_S,
    RAW_BEFORE_S,
    RAW_COLOR,
    REQUIRED,
    Run,
    SHADE_CYCLE,
    TRUE_COLOR,
    ZOOM_AFTER_S,
    ZOOM_BEFORE_S,
    _contact_legend,
    _figure,
    _fit_ylim,
    _impact_mask,
    _latency_text,
    _load_report,
    _mark_detections,
    _need,
    _num,
    _read_json,
    _save,
    _shade_colors,
    _shade_contacts,
    _zoom_window,
    euler_deg,
    load_run,
    mode_intervals,
    raw_wrench,
    run_estimator_config,
    tick_vectors,
    true_wrench_at_ticks,
)
from companion.evaluation.plot_sweep import (  # noqa: F401 (re-exported: plot's names as before the split)
    CONTROLLER_STYLE,
    SWEEP_PARAMS,
    _ctrl_order,
    _ctrl_style,
    _fig_sweep_metric,
    _groups,
    _legend_entries,
    _panel_groups,
    _sweep_title,
    fig_sweep_latency,
    fig_sweep_peak_tilt,
    fig_sweep_success,
    load_summary,
)
from companion.evaluation.plot_trajectory import (  # noqa: F401 (re-exported: plot's names as before the split)
    _cage_corners,
    _draw_baseline,
    _draw_detections,
    _draw_mission,
    _draw_modes,
    _draw_obstacles,
    _draw_wall_map,
    _ne,
    _wall_line,
    fig_trajectory_top,
    obstacle_footprints,
)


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
