"""Contact metrics of report.json on synthetic run directories with exactly known answers.

Each test writes a small ground-truth log with sitl_shim.physics.groundtruth.GroundTruthLog (1 kHz rows)
plus a hand-made ticks.csv and events.jsonl in the companion's logging format, and checks the
metrics computed by companion.evaluation.report.build_report against values worked out by hand.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.config import load_scenario
from companion.evaluation.report import build_report
from companion.io.runlog import TICK_VECTORS
from sitl_shim.physics.groundtruth import GroundTruthLog, state_columns

ROOT = Path(__file__).resolve().parents[1]
OBSTACLES = ["floor", "wall", "pole"]
TICK_HEADER = ["t_fc_s", "phase", "mode", *TICK_VECTORS["f_ext"], *TICK_VECTORS["m_ext"],
               "det_stat_f", "det_stat_m", "in_contact", "est_source"]

SCENARIO_YAML = """
name: synthetic
vehicle: {vehicle}
world:
  walls:
    - {{name: wall, position_m: [2.5, 0.0], yaw_deg: 90, length_m: 4.0, height_m: 3.0, thickness_m: 0.2}}
  cylinders:
    - {{name: pole, position_m: [3.0, 1.0, -1.5], radius_m: 0.05, length_m: 3.0, axis: vertical}}
start: {{position_m: [0.0, 0.0]}}
mission:
  waypoints:
    - {{position_m: [5.0, 0.0, -1.5]}}
sim: {{time_limit_s: 12}}
"""


def scenario_files(tmp: Path):
    path = tmp / "synthetic.yaml"
    path.write_text(SCENARIO_YAML.format(vehicle=ROOT / "config" / "x8_coaxial.yaml"))
    return load_scenario(path)


class Truth:
    """Ground-truth columns as arrays over t = 0.001 .. T s (1 kHz), edited in place, then written."""

    def __init__(self, t_end_s: float, n_rotors: int = 8) -> None:
        self.cols = state_columns(n_rotors, OBSTACLES)
        self.idx = {c: i for i, c in enumerate(self.cols)}
        n = int(round(t_end_s * 1000))
        self.t = np.round(np.arange(1, n + 1) * 0.001, 6)
        self.data = np.zeros((n, len(self.cols)))
        self.data[:, self.idx["t_s"]] = self.t
        self.data[:, self.idx["q_w"]] = 1.0
        for ob in OBSTACLES:
            for c in ("r_n", "r_e", "r_d"):
                self.data[:, self.idx[f"{ob}.{c}"]] = math.nan

    def mask(self, t0: float, t1: float) -> np.ndarray:
        """Rows with t0 <= t < t1 (times on the 1 ms grid)."""
        return (self.t >= t0 - 1e-9) & (self.t < t1 - 1e-9)

    def set(self, m: np.ndarray, **values) -> None:
        for name, v in values.items():
            self.data[m, self.idx[name.replace("__", ".")]] = v

    def contact(self, ob: str, m: np.ndarray, f_ned, r_ned, f_frd, m_frd) -> None:
        self.data[m, self.idx[f"{ob}.in_contact"]] = 1.0
        for i, c in enumerate(("f_n", "f_e", "f_d")):
            self.data[m, self.idx[f"{ob}.{c}"]] = f_ned[i]
        for i, c in enumerate(("r_n", "r_e", "r_d")):
            self.data[m, self.idx[f"{ob}.{c}"]] = r_ned[i]
        for kind in ("contact", "ext"):  # contact reports and the applied external wrench agree here
            for i, c in enumerate((f"f_{kind}_x", f"f_{kind}_y", f"f_{kind}_z")):
                self.data[m, self.idx[c]] = f_frd[i]
            for i, c in enumerate((f"m_{kind}_x", f"m_{kind}_y", f"m_{kind}_z")):
                self.data[m, self.idx[c]] = m_frd[i]

    def tilt_x(self, m: np.ndarray, deg: float) -> None:
        a = math.radians(deg)
        self.set(m, q_w=math.cos(a / 2), q_x=math.sin(a / 2))

    def write(self, run: Path, scenario, vehicle) -> None:
        with GroundTruthLog(run, scenario, vehicle, OBSTACLES, physics_hz=1000) as log:
            for row in self.data:
                log.append(row.tolist())

    def at(self, col: str, ts: float) -> float:
        return float(self.data[int(round(ts * 1000)) - 1, self.idx[col]])


def write_ticks(run: Path, rows: list[dict]) -> None:
    with open(run / "ticks.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TICK_HEADER)
        for r in rows:
            w.writerow([r.get(c, "") for c in TICK_HEADER])


def write_events(run: Path, events: list[dict]) -> None:
    (run / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))


def contact_event(t: float, channel: str = "force", point=None, normal=None) -> dict:
    return {"t_fc_s": t, "kind": "contact", "channel": channel, "f_ext_frd": [0.0, 0.0, 0.0],
            "m_ext_frd": [0.0, 0.0, 0.0], "point_ned": point, "normal_ned": normal, "face": "front",
            "method": "chi2"}


def report(run: Path, scenario, vehicle) -> dict:
    return build_report(run, scenario, vehicle, controller="contact", seed=0, wall_time_s=1.0,
                        companion={"mission_completed": False})


# ---------------------------------------------------------------------------------------------- the story
# 0 - 1 s     on the floor (floor contact, cage bottom on the ground), lifts off at 1.000 s
# 1 - 12 s    hovering at 1.5 m; tilt 30 deg for 4.0-4.1 s (before any contact: not "after contact")
# 5.000-6.000 wall contact, vehicle at (2, 0, -1.5), force on the vehicle (-F, 0, 0) NED = FRD:
#             F = 30 N at y = 0.0 for 5.000-5.024 (25 rows), 10 N at y = 0.4 for 5.025-5.049, then 20 N
#             moment (0, 0, 2) N m; tilt 20 deg for 5.0-5.3 s, |omega| 0.5 rad/s for 5.3-5.5 s
# 8.000-8.500 pole contact, vehicle at (3, 0.5, -1.5): 0.5 N for 8.000-8.009 (below 1 N), then 20 N
#             along -e; true point (3, 0.95, -1.4); moment (0, 0, -2)
# 10.5-10.6   tilt 25 deg: more than 5 s after the first contact, so not in the peak
# estimates:  1.1 x the true wrench in contact; (0.3, 0.4, 0) N and (0, 0, 0.05) N m when free,
#             5 N before the calibration event (t = 2.0), empty before lift-off
WALL_Y = {"a": (0.0, 30.0), "b": (0.4, 10.0)}


def build_story(run: Path, scenario, vehicle) -> Truth:
    g = Truth(12.0)
    ground = g.mask(0.0, 1.0)
    g.set(ground, p_d=-0.2)
    g.contact("floor", ground, (0.0, 0.0, -73.5), (0.0, 0.0, 0.0), (0.0, 0.0, -73.5), (0.0, 0.0, 0.0))
    g.set(g.mask(1.0, 7.0), p_n=2.0, p_d=-1.5)
    g.set(g.mask(7.0, 12.1), p_n=3.0, p_e=0.5, p_d=-1.5)
    g.tilt_x(g.mask(4.0, 4.1), 30.0)
    g.contact("wall", g.mask(5.0, 5.025), (-30.0, 0.0, 0.0), (2.4, 0.0, -1.5), (-30.0, 0.0, 0.0), (0.0, 0.0, 2.0))
    g.contact("wall", g.mask(5.025, 5.05), (-10.0, 0.0, 0.0), (2.4, 0.4, -1.5), (-10.0, 0.0, 0.0), (0.0, 0.0, 2.0))
    g.contact("wall", g.mask(5.05, 6.001), (-20.0, 0.0, 0.0), (2.4, 0.1, -1.5), (-20.0, 0.0, 0.0), (0.0, 0.0, 2.0))
    g.tilt_x(g.mask(5.0, 5.3), 20.0)
    g.set(g.mask(5.3, 5.5), omega_z=0.5)
    g.contact("pole", g.mask(8.0, 8.01), (0.0, -0.5, 0.0), (3.0, 0.95, -1.4), (0.0, -0.5, 0.0), (0.0, 0.0, -2.0))
    g.contact("pole", g.mask(8.01, 8.501), (0.0, -20.0, 0.0), (3.0, 0.95, -1.4), (0.0, -20.0, 0.0), (0.0, 0.0, -2.0))
    g.tilt_x(g.mask(10.5, 10.6), 25.0)
    g.write(run, scenario, vehicle)

    rows = []
    for k in range(1, 3000):
        ts = round(k * 0.004, 6)
        row = {"t_fc_s": f"{ts:.6f}", "phase": "HOVER", "mode": "NOMINAL", "est_source": "esc"}
        if ts >= 1.0:
            fc = [g.at(c, ts) for c in ("f_contact_x", "f_contact_y", "f_contact_z")]
            mc = [g.at(c, ts) for c in ("m_contact_x", "m_contact_y", "m_contact_z")]
            if any(fc) or any(mc):
                f, m = [1.1 * x for x in fc], [1.1 * x for x in mc]
            elif ts < 2.0:
                f, m = [5.0, 0.0, 0.0], [0.0, 0.0, 0.5]
            else:
                f, m = [0.3, 0.4, 0.0], [0.0, 0.0, 0.05]
            if 5.0 <= ts < 5.2 or 8.0 <= ts < 8.2:  # first 0.2 s of contact: not scored, make it obviously wrong
                f, m = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
            row.update({c: f"{v:.6g}" for c, v in zip(TICK_HEADER[3:9], f + m)})
            row.update(det_stat_f="3.0", det_stat_m="40.0" if 8.0 <= ts < 8.1 else "1.0", in_contact="0")
        rows.append(row)
    write_ticks(run, rows)
    return g


def story_events(extra: list[dict] | None = None) -> list[dict]:
    ev = [{"t_fc_s": 0.004, "kind": "phase", "phase": "REQUEST_STREAMS", "prev": "WAIT_LINK"},
          {"t_fc_s": 2.0, "kind": "calibration", "thresholds": {"force": 9.0, "moment": 9.0}},
          contact_event(3.0),  # free flight: a false positive
          contact_event(5.007, "force", point=[2.4, 0.1, -1.5], normal=[-1.0, 0.0, 0.0]),
          {"t_fc_s": 5.007, "kind": "mode", "mode": "STABILIZE", "prev": "NOMINAL"},
          {"t_fc_s": 5.95, "kind": "contact_end"},
          contact_event(6.03),  # 30 ms after the wall contact ended: not a false positive
          {"t_fc_s": 6.5, "kind": "mode", "mode": "HOLD", "prev": "STABILIZE"},
          contact_event(8.022, "moment", point=[3.0, 0.95, -1.2], normal=[0.0, -1.0, 0.2])]
    return sorted(ev + (extra or []), key=lambda e: e["t_fc_s"])


@pytest.fixture()
def story(tmp_path: Path):
    scenario, vehicle = scenario_files(tmp_path)
    run = tmp_path / "run"
    g = build_story(run, scenario, vehicle)
    write_events(run, story_events())
    return run, scenario, vehicle, g


def test_detection_time_latency_and_episodes(story) -> None:
    run, scenario, vehicle, _ = story
    r = report(run, scenario, vehicle)
    assert r["detection_time_s"] == 3.0  # the first confirmed detection, false or not
    assert r["detection_latency_ms"] == pytest.approx(7.0)  # wall touched at 5.000, detected at 5.007
    assert [d["obstacle"] for d in r["detections"]] == ["wall", "pole"]
    wall, pole = r["detections"]
    assert (wall["t_true_s"], wall["t_detect_s"], wall["channel"]) == (5.0, 5.007, "force")
    # the pole touches at 8.000 but only exceeds 1 N at 8.010: latency counts from there
    assert pole["t_true_s"] == pytest.approx(8.010)
    assert pole["latency_ms"] == pytest.approx(12.0)
    assert pole["channel"] == "moment"
    assert pole["stat_m"] == 40.0 and pole["stat_f"] == 3.0
    assert r["missed_detections"] == 0
    assert [m["mode"] for m in r["mode_changes"]] == ["STABILIZE", "HOLD"]


def test_false_positives(story) -> None:
    run, scenario, vehicle, _ = story
    r = report(run, scenario, vehicle)
    # 3.0 s (free flight) is one; 6.03 s, 30 ms after the wall contact ended, is not
    assert r["false_positives"] == 1
    assert [o["false_positive"] for o in r["detection_onsets"]] == [True, False, False, False]


@pytest.mark.parametrize("after_ms, expected", [(30, 1), (49, 1), (60, 2), (400, 2)])
def test_false_positive_grace_after_contact_end(story, after_ms: int, expected: int) -> None:
    run, scenario, vehicle, _ = story
    ev = [e for e in story_events() if e["t_fc_s"] != 6.03] + [contact_event(8.5 + after_ms / 1000.0)]
    write_events(run, sorted(ev, key=lambda e: e["t_fc_s"]))
    assert report(run, scenario, vehicle)["false_positives"] == expected


def test_detection_on_the_ground_is_not_false(story) -> None:
    run, scenario, vehicle, _ = story
    write_events(run, story_events([contact_event(0.5)]))  # resting on the floor is a true contact
    r = report(run, scenario, vehicle)
    assert r["false_positives"] == 1
    assert r["detection_time_s"] == 0.5
    assert r["detection_latency_ms"] == pytest.approx(7.0)  # floor before lift-off is not an episode


def test_wrench_rmse(story) -> None:
    run, scenario, vehicle, _ = story
    r = report(run, scenario, vehicle)
    # sustained contact (windows minus their first 0.2 s): |F| = 20 N, |M| = 2 N m, estimates 10 % high
    assert r["force_rmse_n"] == pytest.approx(2.0, abs=1e-6)
    assert r["torque_rmse_nm"] == pytest.approx(0.2, abs=1e-6)
    assert r["force_rmse_rel"] == pytest.approx(0.1, abs=1e-6)
    # free flight after the calibration, 0.2 s away from any contact: |(0.3, 0.4, 0)| = 0.5 N
    assert r["force_rmse_free_n"] == pytest.approx(0.5, abs=1e-6)
    assert r["torque_rmse_free_nm"] == pytest.approx(0.05, abs=1e-6)
    # at most the windows minus their first 0.2 s; fewer where the true force was still ramping
    assert 0.9 * (0.8 + 0.3) / 0.004 <= r["wrench_samples"]["sustained"] <= (0.8 + 0.3) / 0.004 + 2


def test_quasi_static_excludes_impacts_and_their_ringing() -> None:
    from companion.evaluation.report import _quasi_static

    tt = np.arange(0, 1.0, 0.004)
    f = np.full(len(tt), 20.0)
    f[100] = 700.0  # a secondary impact at 0.4 s
    q = _quasi_static(tt, f, 0.2)
    assert q[99] and not q[100]  # steady before, the spike itself is not sustained
    assert not q[100:151].any()  # nor the next 0.2 s
    assert q[151:].all()


def test_contact_point_and_normal(story) -> None:
    run, scenario, vehicle, _ = story
    r = report(run, scenario, vehicle)
    wall, pole = r["detections"]
    # true point: force-weighted over 5.000-5.050: 25 rows at 30 N (y 0), 25 at 10 N (y 0.4), 1 at 20 N (y 0.1)
    y_true = (25 * 10 * 0.4 + 20 * 0.1) / (25 * 30 + 25 * 10 + 20)
    assert wall["true_point_ned"][1] == pytest.approx(y_true, abs=1e-4)
    assert wall["contact_point_error_m"] == pytest.approx(abs(0.1 - y_true), abs=1e-4)
    assert r["contact_point_error_m"] == wall["contact_point_error_m"]  # headline: the first detection
    # the wall's normal on the vehicle's side is -north; the estimate is exact
    assert wall["true_normal_ned"] == [-1.0, 0.0, 0.0]
    assert wall["contact_normal_error_deg"] == pytest.approx(0.0, abs=1e-3)
    assert r["contact_normal_error_deg"] == pytest.approx(0.0, abs=1e-3)
    # pole: radial through the true point (3, 0.95) from the axis (3, 1) is -east; estimate tilted 11.31 deg up
    assert pole["true_normal_ned"] == [0.0, -1.0, 0.0]
    assert pole["contact_normal_error_deg"] == pytest.approx(math.degrees(math.atan(0.2)), abs=0.01)
    assert pole["contact_normal_error_xy_deg"] == pytest.approx(0.0, abs=1e-3)
    assert pole["contact_point_error_m"] == pytest.approx(0.2, abs=1e-6)


def test_wall_normal_on_the_far_side(tmp_path: Path) -> None:
    scenario, vehicle = scenario_files(tmp_path)
    run = tmp_path / "run"
    g = Truth(8.0)
    g.set(g.mask(0.0, 1.0), p_d=-0.2)
    g.set(g.mask(1.0, 8.1), p_n=3.0, p_d=-1.5)  # north of the wall at 2.5: its outward normal is +north
    g.contact("wall", g.mask(5.0, 5.5), (20.0, 0.0, 0.0), (2.6, 0.0, -1.5), (20.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    g.write(run, scenario, vehicle)
    # estimated normal 30 deg off in the horizontal plane and 0 vertical
    n = [math.cos(math.radians(30)), math.sin(math.radians(30)), 0.0]
    write_events(run, [contact_event(5.01, point=[2.6, 0.0, -1.5], normal=n)])
    r = report(run, scenario, vehicle)
    assert r["contact_normal_error_deg"] == pytest.approx(30.0, abs=1e-3)
    assert r["contact_normal_error_xy_deg"] == pytest.approx(30.0, abs=1e-3)
    assert r["detection_latency_ms"] == pytest.approx(10.0)
    assert r["force_rmse_n"] is None  # no ticks.csv: no wrench metrics, no crash


@pytest.mark.parametrize("pole_too", [False, True])
def test_true_impulse_angle_is_friction_share(tmp_path: Path, pole_too: bool) -> None:
    """A wall push (20 N normal, 5 N friction east, 3 N down) with the vehicle yawed 90 deg: the
    applied force in FRD is (5, 20, 3); rotated per row it is 14.04 deg from the normal in the
    horizontal plane. Another obstacle touching in the window makes the figure undefined."""
    scenario, vehicle = scenario_files(tmp_path)
    run = tmp_path / "run"
    g = Truth(8.0)
    g.set(g.mask(0.0, 1.0), p_d=-0.2)
    g.set(g.mask(1.0, 8.1), p_n=2.0, p_d=-1.5, q_w=math.cos(math.pi / 4), q_z=math.sin(math.pi / 4))
    g.contact("wall", g.mask(5.0, 5.5), (-20.0, 5.0, 3.0), (2.4, 0.0, -1.5), (5.0, 20.0, 3.0), (0.0, 0.0, 0.0))
    if pole_too:
        g.contact("pole", g.mask(5.02, 5.03), (0.0, -1.0, 0.0), (3.0, 0.95, -1.5), (-1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    g.write(run, scenario, vehicle)
    write_events(run, [contact_event(5.01, point=[2.4, 0.0, -1.5], normal=[-1.0, 0.0, 0.0])])
    r = report(run, scenario, vehicle)
    expected = None if pole_too else pytest.approx(math.degrees(math.atan(5.0 / 20.0)), abs=0.01)
    assert r["true_impulse_normal_angle_xy_deg"] == expected
    assert r["detections"][0]["true_impulse_normal_angle_xy_deg"] == expected
    assert r["contact_normal_error_deg"] == pytest.approx(0.0, abs=1e-3)  # the estimate itself is exact


def test_peak_tilt_and_recovery(story) -> None:
    run, scenario, vehicle, _ = story
    r = report(run, scenario, vehicle)
    assert r["max_tilt_deg"] == pytest.approx(30.0, abs=1e-3)  # before the contact
    assert r["peak_tilt_deg_after_contact"] == pytest.approx(20.0, abs=1e-3)  # 25 deg at 10.5 s is > 5 s later
    # tilt back under 5 deg at 5.3 s, rates under 10 deg/s from 5.5 s, held for more than 0.5 s
    assert r["recovery_time_s"] == pytest.approx(0.5, abs=1e-6)
    assert r["airborne_at_end"] is True
    assert r["floor_contact_after_takeoff"] is False


@pytest.mark.parametrize("t_end_s, recovery", [(7.0, None), (7.1, 1.55)])
def test_recovery_needs_half_a_second_held(tmp_path: Path, t_end_s: float, recovery) -> None:
    scenario, vehicle = scenario_files(tmp_path)
    run = tmp_path / "run"
    g = Truth(t_end_s)
    g.set(g.mask(0.0, 1.0), p_d=-0.2)
    g.set(g.mask(1.0, 7.2), p_n=2.0, p_d=-1.5)
    g.contact("wall", g.mask(5.0, 7.2), (-20.0, 0.0, 0.0), (2.4, 0.0, -1.5), (-20.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    g.tilt_x(g.mask(5.0, 6.0), 25.0)
    g.tilt_x(g.mask(6.0, 6.45), 3.0)  # level, but for only 0.45 s
    g.tilt_x(g.mask(6.45, 6.55), 10.0)
    g.tilt_x(g.mask(6.55, 7.2), 2.0)  # level from 6.55 s: 0.449 s to a 7.0 s end, 0.549 s to a 7.1 s end
    g.write(run, scenario, vehicle)
    write_events(run, [])
    r = report(run, scenario, vehicle)
    assert r["peak_tilt_deg_after_contact"] == pytest.approx(25.0, abs=1e-3)
    assert r["recovery_time_s"] == (pytest.approx(recovery, abs=1e-6) if recovery is not None else None)
    # never detected: a miss, no latency, no false positive
    assert r["detection_latency_ms"] is None and r["missed_detections"] == 1
    assert r["false_positives"] == 0 and r["detection_time_s"] is None
    assert r["detections"][0]["t_detect_s"] is None


def test_contact_during_an_earlier_detection_is_covered(story) -> None:
    run, scenario, vehicle, _ = story
    ev = [e for e in story_events() if e["kind"] != "contact_end" and e["t_fc_s"] not in (6.03, 8.022)]
    write_events(run, ev)  # the companion never left the wall contact: the pole episode needs no new onset
    r = report(run, scenario, vehicle)
    assert r["detections"][1]["covered"] is True and r["detections"][1]["latency_ms"] is None
    assert r["missed_detections"] == 0


def test_no_contact_and_old_run_format(tmp_path: Path) -> None:
    scenario, vehicle = scenario_files(tmp_path)
    run = tmp_path / "run"
    g = Truth(4.0)
    g.set(g.mask(0.0, 1.0), p_d=-0.2)
    g.contact("floor", g.mask(0.0, 1.0), (0.0, 0.0, -73.5), (0.0, 0.0, 0.0), (0.0, 0.0, -73.5), (0.0, 0.0, 0.0))
    g.set(g.mask(1.0, 4.1), p_d=-1.5)
    g.write(run, scenario, vehicle)
    # a ticks.csv from before the contact work: no estimate columns
    with open(run / "ticks.csv", "w") as f:
        f.write("t_fc_s,phase,ref_n,ref_e,ref_d,meas_n,meas_e,meas_d,tick_us\n")
        for k in range(1, 900):
            f.write(f"{k * 0.004:.6f},HOVER,0,0,-1.5,0,0,-1.5,20\n")
        f.write("3.6,HOV")  # a truncated last line
    (run / "events.jsonl").write_text('{"t_fc_s": 0.004, "kind": "phase"}\n{"t_fc_s": 3.5, "kin')
    r = report(run, scenario, vehicle)
    for key in ("detection_time_s", "detection_latency_ms", "force_rmse_n", "torque_rmse_nm", "force_rmse_rel",
                "force_rmse_free_n", "torque_rmse_free_nm", "contact_point_error_m", "contact_normal_error_deg",
                "peak_tilt_deg_after_contact", "recovery_time_s", "missed_detections"):
        assert r[key] is None, key
    assert r["false_positives"] == 0
    assert r["detections"] == [] and r["contacts"] == []
    json.dumps(r)  # serializable


def test_empty_estimates_are_ignored(story) -> None:
    run, scenario, vehicle, _ = story
    # blank out every estimate: rows exist but nothing was computed
    with open(run / "ticks.csv") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for c in TICK_HEADER[3:11]:
            row[c] = ""
    write_ticks(run, rows)
    r = report(run, scenario, vehicle)
    assert r["force_rmse_n"] is None and r["force_rmse_free_n"] is None
    assert r["detection_latency_ms"] == pytest.approx(7.0)
    assert r["detections"][0]["stat_f"] is None


# ---------------------------------------------------------------------------------------------- full mission
def test_full_mission_metrics_phases_resume_wall_estimate_cross_track(tmp_path: Path) -> None:
    """phases from the mode events, resumed, the wall estimate against the true face on the vehicle's
    side (wall centre x 2.5, thickness 0.2: face at x 2.4, n = (-1, 0)), cross-track after RESUME."""
    scenario, vehicle = scenario_files(tmp_path)
    run = tmp_path / "run"
    run.mkdir()
    g = Truth(12.0)
    g.set(g.mask(0.0, 10.0), p_n=2.0, p_d=-1.5)
    g.set(g.mask(10.0, 12.1), p_n=4.0, p_e=0.3, p_d=-1.4)  # 0.3 east and 0.1 up of the path after RESUME
    g.write(run, scenario, vehicle)
    write_ticks(run, [])
    a = math.radians(2.0)
    modes = [(5.0, "STABILIZE", "NOMINAL"), (5.5, "RETREAT", "STABILIZE"), (6.0, "APPROACH", "RETREAT"),
             (7.0, "SLIDE", "APPROACH"), (9.0, "RESUME", "SLIDE"), (10.0, "NOMINAL", "RESUME")]
    write_events(run, [{"t_fc_s": 1.0, "kind": "mission_start", "p0_ned": [0.0, 0.0, -1.5]}]
                 + [{"t_fc_s": t, "kind": "mode", "mode": m, "prev": p} for t, m, p in modes]
                 + [{"t_fc_s": 9.0, "kind": "wall_map", "valid": True, "reason": "passed", "wall_yaw_deg": -92.0,
                     "offset_m": -2.45, "normal_ned": [-math.cos(a), -math.sin(a), 0.0], "confidence": 0.9,
                     "length_m": 1.0, "points_used": 40,
                     "end_points_ned": [[2.45, 0.0, -1.5], [2.45, -1.0, -1.5]]}])
    r = report(run, scenario, vehicle)
    assert [p["name"] for p in r["phases"]] == ["NOMINAL", "STABILIZE", "RETREAT", "APPROACH", "SLIDE", "RESUME",
                                                "NOMINAL"]
    assert r["phases"][0]["t_start_s"] == 1.0 and r["phases"][0]["t_end_s"] == 5.0
    assert r["phases"][-1]["t_start_s"] == 10.0 and r["phases"][-1]["t_end_s"] == pytest.approx(12.0)
    assert r["resumed"] is True
    (w,) = r["wall_estimates"]
    assert w["true_wall"] == "wall" and w["true_offset_m"] == pytest.approx(-2.4)
    assert w["yaw_error_deg"] == pytest.approx(2.0, abs=1e-3)
    assert w["true_yaw_deg"] == pytest.approx(-90.0)
    assert w["offset_error_m"] == pytest.approx(-0.05, abs=1e-4)  # 5 cm beyond the true face
    assert r["max_cross_track_after_resume_m"] == pytest.approx(math.hypot(0.3, 0.1), abs=1e-4)


def _same_mission_different_shutdown(tmp_path: Path, name: str, t_after_end_s: float):
    """A hover with a wall contact, the mission complete at 8.000 s; the run (ground truth, ticks,
    events) goes on ``t_after_end_s`` past it, as a wall-clock-dependent shutdown would leave it: a
    tilt and a floor hit after the end, a late detection, the hand-over and the run_end event."""
    scenario, vehicle = scenario_files(tmp_path)
    run = tmp_path / name
    run.mkdir()
    t_end = 8.0
    g = Truth(t_end + t_after_end_s)
    g.set(g.mask(0.0, 1.0), p_d=-0.2)
    g.contact("floor", g.mask(0.0, 1.0), (0.0, 0.0, -73.5), (0.0, 0.0, 0.0), (0.0, 0.0, -73.5), (0.0, 0.0, 0.0))
    g.set(g.mask(1.0, 20.0), p_n=2.0, p_d=-1.5)
    g.contact("wall", g.mask(5.0, 5.5), (-20.0, 0.0, 0.0), (2.4, 0.0, -1.5), (-20.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    if t_after_end_s > 0.5:  # after the end: a big tilt and a floor contact, which must not count
        g.tilt_x(g.mask(t_end + 0.1, t_end + 0.3), 40.0)
        g.contact("floor", g.mask(t_end + 0.2, t_end + 0.4), (0.0, 0.0, -50.0), (2.0, 0.0, 0.0), (0.0, 0.0, -50.0),
                  (0.0, 0.0, 0.0))
    g.write(run, scenario, vehicle)
    rows = []
    for k in range(1, int(round((t_end + t_after_end_s) / 0.004)) + 1):
        ts = k * 0.004
        f = [-20.0, 0.0, 0.0] if 5.0 <= ts < 5.5 else [0.0, 0.0, 0.0]
        row = {"t_fc_s": f"{ts:.6f}", "phase": "OFFBOARD", "mode": "NOMINAL",  # no reference columns here
               "est_source": "esc", "in_contact": "0", "det_stat_f": "1.0", "det_stat_m": "1.0"}
        row.update({c: f"{v:.6g}" for c, v in zip(TICK_HEADER[3:9], f + [0.0, 0.0, 0.0])})
        rows.append(row)
    write_ticks(run, rows)
    events = [{"t_fc_s": 1.8, "kind": "calibration", "force_offset_frd": [0.0, 0.0, 0.0]},
              {"t_fc_s": 2.0, "kind": "mission_start", "p0_ned": [0.0, 0.0, -1.5]},
              contact_event(5.012, point=[2.4, 0.0, -1.5], normal=[-1.0, 0.0, 0.0]),
              {"t_fc_s": t_end, "kind": "mission_complete", "text": "mission complete"}]
    if t_after_end_s > 0.5:
        events.append(contact_event(t_end + 0.25, point=[2.0, 0.0, 0.0], normal=[0.0, 0.0, -1.0]))
    t_stop = round(t_end + t_after_end_s, 3)
    events += [{"t_fc_s": t_stop, "kind": "handover", "text": "companion stopping: requested AUTO.LOITER"},
               {"t_fc_s": t_stop, "kind": "run_end", "text": "mission_complete", "final_phase": "MISSION"}]
    write_events(run, events)
    return run, scenario, vehicle, t_stop


def test_the_report_ends_at_the_missions_end_whatever_the_shutdown(tmp_path: Path) -> None:
    """Same mission, two shutdowns (0.004 s and 1.5 s of FC time after mission_complete, the second
    with a tilt, a floor hit and a detection after the end): the same report.json, byte for byte."""
    texts = []
    for name, after in (("quick", 0.004), ("slow", 1.5)):
        run, scenario, vehicle, t_stop = _same_mission_different_shutdown(tmp_path, name, after)
        r = build_report(run, scenario, vehicle, controller="contact", seed=0, wall_time_s=1.0,
                         companion={"mission_completed": True, "fc_time_s": t_stop})
        texts.append(json.dumps(r, indent=2, sort_keys=True))
    assert texts[0] == texts[1]
    r = json.loads(texts[0])
    assert r["sim_time_s"] == pytest.approx(8.0) and r["false_positives"] == 0
    assert [c["obstacle"] for c in r["contacts"]] == ["wall"]
