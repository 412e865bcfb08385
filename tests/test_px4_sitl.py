"""Interop against the real PX4: PX4's own SITL with its SIH quad (../shared/px4-sitl/), flown by
``companion run`` unchanged, as a user would fly a real vehicle.

Each mission must: arm (PX4 rejects the arming until EKF2 has converged), take off with NAV_TAKEOFF
(AMSL altitude, NaN position), enter OFFBOARD, complete the mission, land with AUTO.LAND and end
when PX4 has disarmed, with no contact detected (there is nothing to touch). Tracking is reported
from PX4's own estimate (LOCAL_POSITION_NED in the companion's ticks.csv against its reference):
the accuracy targets are benchmarks (tests/bench_px4.py); here only a gross bound catches a
fly-away.

A contact detection is judged by what PX4 itself reports (tests/px4_impulses.py): PX4 SITL sometimes
injects an impulse its own IMU and estimate show (a lateral 2-15 g for a sample or two, EKF2's velocity
stepping), which the companion is right to detect. Such a flight is flown again (at most twice more,
said in the output); a detection PX4 does not explain fails the test.

Skipped, with the reason, when the PX4 build is absent. Environment: BUMPFLY_PX4_SITL (the
``px4-sih`` script), BUMPFLY_PX4_INSTANCE (default 4: UDP 14544, system id 5, apart from the
instances people use by hand), BUMPFLY_PX4_SPEED (PX4_SIM_SPEED_FACTOR, default 4; PX4 runs in
lockstep with SIH, so a busy machine slows it down rather than changing the flight).
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from px4_impulses import judge

ROOT = Path(__file__).resolve().parents[1]
PX4_SIH = Path(os.environ.get("BUMPFLY_PX4_SITL", ROOT.parent / "shared" / "px4-sitl" / "px4-sih"))
INSTANCE = int(os.environ.get("BUMPFLY_PX4_INSTANCE", "4"))
SPEED = os.environ.get("BUMPFLY_PX4_SPEED", "4")
MISSION_WALL_TIMEOUT_S = 300.0
FC_TIME_LIMIT_S = 400.0  # generous: takeoff and the mission take under 150 s of FC time
ATTEMPTS = 3  # a flight disturbed by an impulse PX4 reported is flown again

pytestmark = [pytest.mark.px4, pytest.mark.slow]


@pytest.fixture(scope="module")
def px4(tmp_path_factory):
    if not PX4_SIH.exists():
        pytest.skip(f"PX4 SITL not found at {PX4_SIH} (set BUMPFLY_PX4_SITL to its px4-sih script)")
    work = tmp_path_factory.mktemp("px4")
    log = open(work / "px4.log", "w")
    env = dict(os.environ, PX4_SIM_SPEED_FACTOR=SPEED, PX4_WORK=str(work / "work"))
    proc = subprocess.Popen([str(PX4_SIH), "-i", str(INSTANCE)], stdout=log, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True)
    time.sleep(1.0)
    if proc.poll() is not None:
        pytest.fail(f"PX4 SITL exited at once (code {proc.returncode}); see {work / 'px4.log'}")
    yield {"port": 14540 + INSTANCE, "system_id": INSTANCE + 1, "log": work / "px4.log"}
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=15)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    log.close()


def _fly(px4, mission: str, out: Path) -> tuple[int, dict, list[dict]]:
    cmd = [sys.executable, "-m", "companion.cli", "run", str(ROOT / "missions" / "px4" / mission),
           "--listen", f"127.0.0.1:{px4['port']}", "--out", str(out), "--time-limit", str(FC_TIME_LIMIT_S),
           "--config", str(ROOT / "config" / "companion_px4.yaml")]  # the README's settings for PX4 (EKF2)
    try:
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=MISSION_WALL_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{mission}: companion run did not end in {MISSION_WALL_TIMEOUT_S:.0f} s; logs in {out}")
    result = json.loads((out / "result.json").read_text())
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    return proc.returncode, result, events


def _tracking(out: Path) -> dict[str, float]:
    """Distance between PX4's estimate and the companion's reference over MISSION (m)."""
    d = []
    with open(out / "ticks.csv") as f:
        for row in csv.DictReader(f):
            if row["phase"] != "MISSION" or not row["meas_p_ned_n_m"] or not row["ref_p_ned_n_m"]:
                continue
            d.append(math.dist([float(row[k]) for k in ("meas_p_ned_n_m", "meas_p_ned_e_m", "meas_p_ned_d_m")],
                               [float(row[k]) for k in ("ref_p_ned_n_m", "ref_p_ned_e_m", "ref_p_ned_d_m")]))
    assert d, "no MISSION ticks"
    return {"max_m": max(d), "rms_m": math.sqrt(sum(x * x for x in d) / len(d)), "n": len(d)}


@pytest.mark.parametrize("mission", ["hover.yaml", "square.yaml"])
def test_companion_flies_px4_sitl(px4, mission, tmp_path):
    for attempt in range(1, ATTEMPTS + 1):
        run = tmp_path / f"run{attempt}"
        code, result, events = _fly(px4, mission, run)
        j = judge(run)
        where = f"{mission}: logs in {run}, PX4 log {px4['log']}"
        assert j["false_contacts"] == 0, (f"contact detections PX4 does not explain at {j['false_contact_t_s']} s: "
                                          f"{[e for e in events if e['kind'] == 'contact']}; {where}")
        print(f"{mission} attempt {attempt}: {j['px4_impulses']} impulses reported by PX4, "
              f"{j['contacts_explained_by_px4']} contacts (all explained by them)")
        if j["contacts"] == 0:
            break
    else:
        pytest.fail(f"{mission}: every one of {ATTEMPTS} flights was disturbed by an impulse PX4 reported; {where}")
    _check_flight(mission, code, result, events, run, where)


def _check_flight(mission: str, code: int, result: dict, events: list[dict], run: Path, where: str) -> None:
    kinds = [e["kind"] for e in events]
    phases = [e["phase"] for e in events if e["kind"] == "phase"]
    assert code == 0, f"exit code {code}; {where}"
    assert result["mission_completed"] and result["final_phase"] == "LANDED", f"{result}; {where}"
    for a, b in [("ARM", "TAKEOFF"), ("TAKEOFF", "PRESTREAM"), ("OFFBOARD", "MISSION"), ("MISSION", "DONE"),
                 ("DONE", "LAND"), ("LAND", "LANDED")]:
        assert a in phases and b in phases and phases.index(a) < phases.index(b), f"{phases}; {where}"
    takeoff = next(e for e in events if e["kind"] == "command" and e["command"] == 22)
    p = takeoff["params"]
    assert p[3] is None and p[4] is None and p[5] is None, "NAV_TAKEOFF must keep the current position and heading"
    assert p[6] > 100.0, "NAV_TAKEOFF's altitude is AMSL on PX4 (SIH's home is at 489.4 m)"
    assert "contact" not in kinds, f"false contact detections: {[e for e in events if e['kind'] == 'contact']}"
    assert "failsafe" not in kinds and "handback" not in kinds
    tr = _tracking(run)
    print(f"{mission}: tracking on PX4's estimate: max {tr['max_m']:.3f} m, rms {tr['rms_m']:.3f} m "
          f"({tr['n']} ticks)")
    assert tr["max_m"] < 1.5, f"tracking error {tr}: a fly-away; {where}"
