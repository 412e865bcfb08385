"""``companion plot`` on small synthetic run and sweep directories (no simulation: about 10 s).

The run directory is written in the real formats: ground truth with sitl_shim.physics.groundtruth.GroundTruthLog,
ticks.csv with runlog's columns, events.jsonl, report.json from companion.evaluation.report.build_report and
map.json from companion.evaluation.sim.write_map, so the plots read exactly what ``companion sim`` writes.
"""

from __future__ import annotations

import json
import math
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from companion.evaluation import plot
from companion.cli import main
from companion.config import EstimatorConfig, load_scenario
from companion.estimation.wrench import WrenchEstimator
from companion.evaluation.report import build_report
from companion.core import TickDiag
from companion.evaluation.report import read_ticks
from companion.io.runlog import TICK_COLUMNS, TICK_VECTORS, RunLog
from companion.evaluation.sim import write_map
from sitl_shim.physics.groundtruth import GroundTruthLog, state_columns

ROOT = Path(__file__).resolve().parents[1]
RUN_FIGURES = ("wrench_raw_vs_filtered.png", "force_components.png", "moment_components.png",
               "attitude_after_impact.png", "trajectory_top.png")
SWEEP_FIGURES = ("sweep_success.png", "sweep_detection_latency.png", "sweep_peak_tilt.png")

# the thesis full-mission wall: centre 4.1 m north, 0.5 m east, length along east (yaw 90), so its
# footprint spans east -1.0 .. 2.0 and north 4.0 .. 4.2
SCENARIO_YAML = """
name: synthetic_plot
vehicle: {vehicle}
world:
  walls:
    - {{name: wall, position_m: [4.1, 0.5], yaw_deg: 90, length_m: 3.0, height_m: 3.0, thickness_m: 0.2}}
  cylinders:
    - {{name: pole, position_m: [2.0, -1.0, -1.5], radius_m: 0.05, length_m: 3.0, axis: vertical}}
start: {{position_m: [0.0, 0.0]}}
mission:
  contact_policy: slide
  waypoints:
    - {{position_m: [8.0, 0.0, -1.5]}}
sim: {{time_limit_s: 8}}
"""
T_END = 6.0
T_CONTACT = 3.6  # the cage (0.8 m) touches the face at north 4.0 with its centre at 3.6


def write_run(run: Path, *, contact: bool = True, controller: str = "contact") -> Path:
    """A 6 s run: lift-off at 1 s, north at 2.25 m/s from 2.0 s, wall impact at 3.6 s (-200 N body
    x for 40 ms, pitch bump), hover; estimate = truth through a 50 1/s first-order filter + noise."""
    run.mkdir(parents=True)
    spath = run / "scenario.yaml"
    spath.write_text(SCENARIO_YAML.format(vehicle=ROOT / "config" / "x8_coaxial.yaml"))
    shutil.copyfile(ROOT / "config" / "x8_coaxial.yaml", run / "vehicle.yaml")
    scenario, vehicle = load_scenario(spath)
    obstacles = ["floor", "wall", "pole"]
    cols = state_columns(len(vehicle.rotors), obstacles)
    ix = {c: i for i, c in enumerate(cols)}
    t = np.round(np.arange(1, int(T_END * 1000) + 1) * 0.001, 6)
    d = np.zeros((len(t), len(cols)))
    d[:, ix["t_s"]] = t
    for ob in obstacles:
        for c in ("r_n", "r_e", "r_d"):
            d[:, ix[f"{ob}.{c}"]] = math.nan
    ground = t < 1.0
    d[:, ix["p_d"]] = np.where(ground, -0.2, -1.5)
    d[ground, ix["floor.in_contact"]] = 1.0
    d[ground, ix["floor.f_d"]] = -73.5
    d[ground, ix["f_ext_z"]] = -73.5
    stop = T_CONTACT if contact else 5.0
    d[:, ix["p_n"]] = np.clip((t - 2.0) * 2.25, 0.0, (stop - 2.0) * 2.25)
    d[:, ix["p_e"]] = 0.01 * np.sin(t)
    pitch = np.where((t >= T_CONTACT) & (t < T_CONTACT + 1.0), -math.radians(12.0) * np.sin(
        math.pi * (t - T_CONTACT)), 0.0) if contact else np.zeros(len(t))
    d[:, ix["q_w"]] = np.cos(pitch / 2)
    d[:, ix["q_y"]] = np.sin(pitch / 2)
    if contact:
        hit = (t >= T_CONTACT) & (t < T_CONTACT + 0.04)
        d[hit, ix["wall.in_contact"]] = 1.0
        d[hit, ix["wall.f_n"]] = -200.0
        d[hit, ix["wall.r_n"]], d[hit, ix["wall.r_d"]] = 4.0, -1.5
        for k in ("contact", "ext"):
            d[hit, ix[f"f_{k}_x"]] = -200.0
            d[hit, ix[f"m_{k}_y"]] = 3.0
    with GroundTruthLog(run, scenario, vehicle, obstacles, physics_hz=1000) as log:
        for row in d:
            log.append(row.tolist())

    rng = np.random.default_rng(1)
    tt = np.round(np.arange(1, int(T_END * 250) + 1) * 0.004, 6)
    k = np.searchsorted(t, tt)
    truth = d[np.clip(k, 0, len(t) - 1)][:, [ix[c] for c in ("f_ext_x", "f_ext_y", "f_ext_z", "m_ext_x", "m_ext_y",
                                                                 "m_ext_z")]]
    est = np.zeros_like(truth)
    a = 1.0 - math.exp(-50.0 * 0.004)
    for i in range(1, len(tt)):
        est[i] = est[i - 1] + a * (truth[i] + rng.normal(0.0, 0.05, 6) - est[i - 1])
    with open(run / "ticks.csv", "w") as f:
        f.write(",".join(TICK_COLUMNS) + "\n")
        for i, ts in enumerate(tt):
            row = {c: "" for c in TICK_COLUMNS}
            row.update(t_fc_s=f"{ts:.6f}", phase="MISSION" if ts >= 2.0 else "PRESTREAM", mode="NOMINAL",
                       est_source="esc", in_contact="0")
            for j, c in enumerate(TICK_VECTORS["f_ext"] + TICK_VECTORS["m_ext"]):
                row[c] = f"{est[i, j]:.6g}"
            f.write(",".join(row[c] for c in TICK_COLUMNS) + "\n")

    events = [{"t_fc_s": 1.8, "kind": "calibration", "force_offset_frd": [0.0, 0.0, 0.0]},
              {"t_fc_s": 2.0, "kind": "mission_start", "p0_ned": [0.0, 0.0, -1.5]}]
    if contact:
        events += [{"t_fc_s": T_CONTACT + 0.006, "kind": "contact", "channel": "force",
                    "point_ned": [4.0, 0.0, -1.5], "normal_ned": [-1.0, 0.0, 0.0]}]
        if controller == "contact":
            events += [{"t_fc_s": T_CONTACT + 0.006, "kind": "mode", "mode": "STABILIZE", "prev": "NOMINAL"},
                       {"t_fc_s": 4.5, "kind": "mode", "mode": "RETREAT", "prev": "STABILIZE"},
                       {"t_fc_s": 5.0, "kind": "mode", "mode": "APPROACH", "prev": "RETREAT"},
                       {"t_fc_s": 5.5, "kind": "mode", "mode": "SLIDE", "prev": "APPROACH"},
                       {"t_fc_s": 5.9, "kind": "wall_map", "valid": True, "reason": "passed",
                        "wall_yaw_deg": -90.5, "offset_m": -3.99, "normal_ned": [-1.0, 0.0087, 0.0],
                        "end_points_ned": [[3.99, 0.0, -1.5], [3.98, -0.9, -1.5]], "confidence": 0.9}]
    (run / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    write_map(run)
    report = build_report(run, scenario, vehicle, controller=controller, seed=1, wall_time_s=1.0,
                          companion={"mission_completed": False})
    (run / "report.json").write_text(json.dumps(report))
    return run


def assert_png(path: Path, size=(1200, 720)) -> None:
    """A PNG (signature, IHDR) of ``size`` pixels (10 x 6 in at 120 dpi) with real content."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    w, h = struct.unpack(">II", data[16:24])
    assert (w, h) == size, (path, w, h)
    assert len(data) > 20_000, (path, len(data))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("plot")
    return write_run(base / "contact"), write_run(base / "baseline", controller="baseline")


def test_run_figures_with_baseline(runs, tmp_path: Path, capsys) -> None:
    run, baseline = runs
    out = tmp_path / "figs"
    assert main(["plot", str(run), "--baseline", str(baseline), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for name in RUN_FIGURES:
        assert_png(out / name)
        assert str(out / name) in printed  # the list of written files
    assert "skipped" not in printed


def test_default_figure_dir_and_run_without_contact_or_map(tmp_path: Path, capsys) -> None:
    """A free flight: no contact (attitude figure skipped with a note), no map.json (the top view is
    drawn without a wall estimate); the rest is still written into RUN_DIR/figures."""
    run = write_run(tmp_path / "free", contact=False)
    assert not (run / "map.json").exists()
    assert main(["plot", str(run)]) == 0
    printed = capsys.readouterr().out
    assert "skipped attitude_after_impact.png: no true contact" in printed
    for name in RUN_FIGURES:
        if name != "attitude_after_impact.png":
            assert_png(run / "figures" / name)
    assert not (run / "figures" / "attitude_after_impact.png").exists()


def test_report_recomputed_when_missing(runs, tmp_path: Path) -> None:
    run = tmp_path / "noreport"
    shutil.copytree(runs[0], run)
    (run / "report.json").unlink()
    written = plot.plot_run(run, tmp_path / "figs", say=lambda s: None)
    assert [p.name for p in written] == list(RUN_FIGURES)
    loaded = plot.load_run(run)
    assert loaded.contacts[0]["obstacle"] == "wall"
    assert loaded.t_first_contact == pytest.approx(T_CONTACT)


@pytest.mark.parametrize("missing", ["ticks.csv", "events.jsonl", "groundtruth.json", "groundtruth.f64"])
def test_missing_input_file_is_a_one_line_error(runs, tmp_path: Path, capsys, missing: str) -> None:
    run = tmp_path / "broken"
    shutil.copytree(runs[0], run)
    (run / missing).unlink()
    assert main(["plot", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(run / missing) in err


def test_missing_run_dir_and_baseline(runs, tmp_path: Path, capsys) -> None:
    assert main(["plot", str(tmp_path / "nope")]) == 2
    assert str(tmp_path / "nope") in capsys.readouterr().err
    assert main(["plot", str(runs[0]), "--baseline", str(tmp_path / "nobase"), "--out", str(tmp_path / "f")]) == 2
    assert str(tmp_path / "nobase") in capsys.readouterr().err


def test_wall_footprint_is_drawn_east_right_north_up(runs) -> None:
    """x = east, y = north: the wall (centre 4.1 N 0.5 E, along east, 3 m x 0.2 m) spans x -1..2, y 4.0..4.2."""
    fps = {fp["name"]: fp for fp in plot.obstacle_footprints(plot.load_run(runs[0]))}
    xs, ys = zip(*fps["wall"]["corners"])
    assert (min(xs), max(xs)) == (pytest.approx(-1.0), pytest.approx(2.0))
    assert (min(ys), max(ys)) == (pytest.approx(4.0), pytest.approx(4.2))
    assert fps["pole"]["kind"] == "circle" and fps["pole"]["center"] == (pytest.approx(-1.0), pytest.approx(2.0))


def test_raw_wrench_is_the_logged_filter_input(tmp_path: Path) -> None:
    """plot.raw_wrench gives the estimator's unfiltered force and moment as ticks.csv logs them
    (6 significant digits), and the moment is its filter's input: filtering it again with the
    observer's discretization gives back the logged estimate (variable sample intervals)."""
    scenario, vehicle = load_scenario(ROOT / "missions" / "demo.yaml")
    cfg = EstimatorConfig()
    est = WrenchEstimator(vehicle, cfg)
    rng = np.random.default_rng(3)
    hover = math.sqrt(vehicle.mass_kg * 9.81 / sum(r.k_f for r in vehicle.rotors))
    ests = []
    t = 0.0
    with RunLog(tmp_path) as log:
        for i in range(400):
            t += rng.choice([0.004, 0.004, 0.003, 0.006])
            acc = (rng.normal(0, 2.0), rng.normal(0, 2.0), -9.81 + rng.normal(0, 2.0) + (30.0 if 200 <= i < 203 else 0))
            w = [hover + rng.normal(0, 30.0) for _ in vehicle.rotors]
            e = est.update(t, acc, tuple(rng.normal(0, 0.1, 3)), (1.0, 0.0, 0.0, 0.0), (1.0, 0.2, 0.0), w, None)
            ests.append(e)
            log.tick(TickDiag(t, "MISSION", f_ext_frd=e.f_ext_frd, m_ext_frd=e.m_ext_frd, f_raw_frd=e.f_raw_frd,
                              m_raw_frd=e.m_raw_frd, est_source=e.source), 1.0)
    ticks = read_ticks(tmp_path / "ticks.csv")
    run = plot.Run(tmp_path, ticks, [], None, {}, None, None, None)
    _, f_rec, m_rec = plot.raw_wrench(run)
    f_raw = np.array([e.f_raw_frd for e in ests])
    assert np.allclose(f_rec, f_raw, rtol=1e-5, atol=1e-9)
    assert np.all(np.isnan(m_rec[0])) and np.isfinite(m_rec[1:]).all()  # the observer starts on the first sample
    m = np.array([e.m_ext_frd for e in ests])
    dt = np.diff(np.array([e.t_s for e in ests]))
    a = 1.0 - np.exp(-np.array(cfg.k_moment_1_s)[None, :] * dt[:, None])
    refit = m[:-1] + a * (m_rec[1:] - m[:-1])
    assert np.allclose(refit, m[1:], rtol=1e-5, atol=1e-5)  # the log's rounding only
    exact = np.array([e.m_raw_frd for e in ests[1:]])  # unrounded: the filter's input to the last bit
    assert np.allclose(m[:-1] + a * (exact - m[:-1]), m[1:], rtol=0.0, atol=1e-12)


def sweep_summary(rows: list[dict]) -> dict:
    return {"suite": "synthetic", "machine": {"cpus": 2}, "rows": rows, "aggregates": {}}


def test_sweep_figures(tmp_path: Path, capsys) -> None:
    rows = []
    for speed in (0.5, 1.0, 1.5):
        for inc in (0, 30, 60):
            for seed in (1, 2):
                for ctrl in ("contact", "baseline"):
                    contact = ctrl == "contact"
                    rows.append({"scenario": f"impact_v{speed}_i{inc}", "seed": seed, "controller": ctrl,
                                 "params": {"speed_m_s": speed, "incidence_deg": inc, "obstacle": "wall"},
                                 "ok": True, "error": None, "run_dir": "/x",
                                 "success": contact or speed < 1.0,
                                 "detection_latency_ms": None if (inc == 60 and seed == 2) else 4.0 + speed + seed,
                                 "peak_tilt_deg_after_contact": 3.0 if contact else 10.0 * speed,
                                 "recovery_time_s": 0.3 if contact else None, "wall_yaw_error_deg": None})
    rows.append({"scenario": "crashed", "seed": 1, "controller": "contact", "params": {"speed_m_s": 2.0},
                 "ok": False, "error": "shim exited", "success": False})
    rows.append({"scenario": "no_params", "seed": 1, "controller": "contact", "ok": True, "success": True})
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "summary.json").write_text(json.dumps(sweep_summary(rows)))
    assert main(["plot", str(sweep)]) == 0
    printed = capsys.readouterr().out
    for name in SWEEP_FIGURES:
        assert_png(sweep / "figures" / name)
        assert name in printed


def test_sweep_without_params_or_metrics_skips_with_notes(tmp_path: Path, capsys) -> None:
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "summary.json").write_text(json.dumps(sweep_summary(
        [{"scenario": "a", "controller": "contact", "ok": True, "success": True, "params": {"wind": 3}}])))
    assert main(["plot", str(sweep), "--out", str(tmp_path / "f")]) == 1  # nothing could be drawn
    printed = capsys.readouterr().out
    assert printed.count("[plot] skipped") == 3
    (sweep / "summary.json").write_text("{not json")
    assert main(["plot", str(sweep)]) == 2
    assert str(sweep / "summary.json") in capsys.readouterr().err
