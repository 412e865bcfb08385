"""The sweep figures (:mod:`companion.evaluation.plot`): success rate, detection latency and peak
tilt against the approach speed and the incidence, per controller."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.lines import Line2D

from companion.config import ConfigError
from companion.evaluation.plot_base import _figure, _read_json, _save

SWEEP_PARAMS = (("speed_m_s", "approach speed [m/s]"), ("incidence_deg", "incidence [deg]"))
MAX_CATEGORIES = 12  # more distinct values than this (a randomized campaign): binned
BINS = 8
CONTROLLER_STYLE = {"contact": ("tab:blue",), "baseline": ("tab:red",)}  # contact first, then baseline


def load_summary(path: Path) -> dict[str, Any]:
    sp = path / "summary.json"
    data = _read_json(sp)
    if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
        raise ConfigError(f"{sp}: rows: expected a list of run rows")
    return data


def _groups(rows: list[dict[str, Any]], param: str) -> tuple[list[float], dict[str, list[dict[str, Any]]], Any]:
    """The categories of ``params[param]`` (its distinct values; more than ``MAX_CATEGORIES`` of them, a
    randomized campaign's, are binned into ``BINS`` equal bins named by their centres), the rows by
    controller that carry it, and the function giving a row's category."""
    by_ctrl: dict[str, list[dict[str, Any]]] = {}
    values: set[float] = set()
    for r in rows:
        v = (r.get("params") or {}).get(param)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            continue
        values.add(float(v))
        by_ctrl.setdefault(str(r.get("controller", "?")), []).append(r)

    def raw(r: dict[str, Any]) -> float:
        return float(r["params"][param])

    if len(values) <= MAX_CATEGORIES:
        return sorted(values), by_ctrl, raw
    lo, hi = min(values), max(values)
    width = (hi - lo) / BINS

    def binned(r: dict[str, Any]) -> float:
        k = min(int((raw(r) - lo) / width), BINS - 1)
        return float(f"{lo + (k + 0.5) * width:.3g}")

    return sorted({binned(r) for rs in by_ctrl.values() for r in rs}), by_ctrl, binned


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


def _panel_groups(ax: Any, rows: list[dict[str, Any]], param: str, xlabel: str) -> tuple[list[float], dict, Any]:
    """The rows of one sweep panel grouped by ``params.param``; an empty panel says why."""
    values, by_ctrl, cat = _groups(rows, param)
    if not values:
        ax.text(0.5, 0.5, f"no rows with params.{param}", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(xlabel)
    return values, by_ctrl, cat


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
        values, by_ctrl, cat = _panel_groups(ax, rows, param, xlabel)
        if not values:
            continue
        drawn += 1
        ctrls = _ctrl_order(by_ctrl)
        pos = np.arange(len(values))
        for k, ctrl in enumerate(ctrls):
            color, off = _ctrl_style(ctrl, k, len(ctrls))
            rates, labels = [], []
            for v in values:
                grp = [r for r in by_ctrl[ctrl] if cat(r) == v]
                ok = sum(1 for r in grp if r.get("ok", True) and r.get("success") is True)
                rates.append(100.0 * ok / len(grp) if grp else np.nan)
                labels.append(f"{ok}/{len(grp)}" if grp else "")
            width = 0.6 if len(ctrls) == 1 else 0.36 if len(ctrls) == 2 else 0.72 / len(ctrls)
            bars = ax.bar(pos + off, np.nan_to_num(rates), width=width, color=color, alpha=0.85, label=ctrl)
            for b, text in zip(bars, labels):
                ax.annotate(text, (b.get_x() + b.get_width() / 2, b.get_height()), xytext=(0, 2),
                            textcoords="offset points", ha="center", fontsize=8)
        ax.set_xticks(pos, [f"{v:g}" for v in values])
        ax.set_xlabel(xlabel + (" (bins, centres)" if cat.__name__ == "binned" else ""))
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
        values, by_ctrl, cat = _panel_groups(ax, rows, param, xlabel)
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
                grp = [r for r in by_ctrl[ctrl] if cat(r) == v]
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
        ax.set_xlabel(xlabel + (" (bins, centres)" if cat.__name__ == "binned" else ""))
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
