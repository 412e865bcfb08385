"""``trajectory_top.png`` (thesis Fig. 3.8): the top view of the true trajectory by mode, the true
obstacles, the mapped wall lines and the mission (:mod:`companion.evaluation.plot`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.patches import Circle, Polygon

from companion.evaluation.plot_base import (
    MODE_COLORS,
    Run,
    _contact_legend,
    _figure,
    _save,
    _shade_colors,
    _shade_contacts,
    euler_deg,
    mode_intervals,
)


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
