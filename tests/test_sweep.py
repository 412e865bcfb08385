"""``companion sweep``: suite validation, the smoke suite through the CLI, failure rows, resume, Ctrl-C.

The job runners below stand in for ``companion sim`` where a test is about the pool, not the
flight (a crash, a dead worker, an interrupt); they run in the spawned workers, which import this
module by name. About 40 s of wall time on 2 cores, most of it the smoke suite.
"""

from __future__ import annotations

import hashlib

import json
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from companion.cli import main
from companion.config import ConfigError
from companion.evaluation.sweep import JobStopped, load_suite, parse_seeds, run_sweep

ROOT = Path(__file__).resolve().parents[1]
SUITES = ROOT / "missions" / "suites"
HOVER = ROOT / "missions" / "hover.yaml"
PERP = ROOT / "missions" / "contact" / "thesis_perpendicular.yaml"


@pytest.fixture(autouse=True)
def default_sigint_handler():
    """The Ctrl-C tests need Python's own SIGINT handler (KeyboardInterrupt): an earlier test in the
    same process may have left another installed (a fresh clone's full run hung here once)."""
    prev = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, prev)


def write_suite(tmp_path: Path, body: str, name: str = "suite.yaml") -> Path:
    p = tmp_path / name
    p.write_text(body)
    return p


def two_scenarios(tmp_path: Path, extra: str = "", seeds: str = "[1]") -> Path:
    return write_suite(tmp_path, f"""name: t
seeds: {seeds}
controller: contact
scenarios:
  - {{path: {HOVER}, params: {{speed_m_s: 0.5}}}}
  - {{path: {PERP}, name: perp, params: {{speed_m_s: 1.5, incidence_deg: 0, obstacle: wall}}}}
{extra}""")


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize("body, field, problem", [
    ("name: t\nseeds: [1]\ncolour: red\nscenarios:\n  - {path: X}\n", "colour", "unknown key"),
    ("name: t\nseeds: [1]\nscenarios:\n  - {path: X, speed: 1}\n", "scenarios[0].speed", "unknown key"),
    ("name: t\nseeds: [1, -1]\nscenarios:\n  - {path: X}\n", "seeds[1]", "greater than or equal to 0"),
    ("name: t\nseeds: [1, two]\nscenarios:\n  - {path: X}\n", "seeds[1]", "integer"),
    ("name: t\nseeds: [true]\nscenarios:\n  - {path: X}\n", "seeds[0]", "integer"),
    ("name: t\nseeds: [1.5]\nscenarios:\n  - {path: X}\n", "seeds[0]", "integer"),
    ("name: t\nseeds: [1, 1]\nscenarios:\n  - {path: X}\n", "seeds", "unique"),
    ("name: t\nseeds: []\nscenarios:\n  - {path: X}\n", "seeds", "at least 1"),
    ("name: t\nscenarios:\n  - {path: X}\n", "seeds", "required field is missing"),
    ("name: t\nseeds: [1]\nscenarios:\n  - {path: X, seeds: [4294967296]}\n", "scenarios[0].seeds[0]", "less than"),
    ("name: t\nseeds: [1]\ncontroller: fancy\nscenarios:\n  - {path: X}\n", "controller", "contact"),
    ("name: t\nseeds: [1]\nscenarios:\n  - {path: X, params: {speed: [1, 2]}}\n", "scenarios[0].params.speed",
     "number or a string"),
    ("name: t\nseeds: [1]\nscenarios:\n  - {path: X, params: {flag: true}}\n", "scenarios[0].params.flag",
     "number or a string"),
    ("name: t\nseeds: [1]\nscenarios:\n  - {path: X, success: maybe}\n", "scenarios[0].success", "report"),
    ("name: 'a b'\nseeds: [1]\nscenarios:\n  - {path: X}\n", "name", "pattern"),
    ("name: t\nseeds: [1]\nscenarios: []\n", "scenarios", "at least 1"),
])
def test_bad_suite_fields_name_file_and_field(tmp_path: Path, body: str, field: str, problem: str) -> None:
    p = write_suite(tmp_path, body)
    with pytest.raises(ConfigError) as e:
        load_suite(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: {field}: "), msg
    assert problem in msg, msg
    assert "\n" not in msg


def test_missing_scenario_file_is_named_relative_to_the_suite(tmp_path: Path) -> None:
    sub = tmp_path / "suites"
    sub.mkdir()
    p = write_suite(sub, f"name: t\nseeds: [1]\nscenarios:\n  - {{path: {HOVER}}}\n  - {{path: ../nope.yaml}}\n")
    with pytest.raises(ConfigError) as e:
        load_suite(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: scenarios[1].path: file not found: ../nope.yaml"), msg
    assert str(tmp_path / "nope.yaml") in msg


def test_paths_resolve_relative_to_the_suite_and_seeds_override(tmp_path: Path) -> None:
    sub = tmp_path / "suites"
    sub.mkdir()
    rel = os.path.relpath(HOVER, sub)
    p = write_suite(sub, f"name: t\nseeds: [1, 2]\nscenarios:\n  - {{path: {rel}}}\n"
                         f"  - {{path: {rel}, name: hover_b, seeds: [7], params: {{a: x, b: 2.5}}}}\n")
    ls = load_suite(p)
    assert [s.path for s in ls.scenarios] == [HOVER.resolve()] * 2
    assert [s.name for s in ls.scenarios] == ["hover", "hover_b"]
    assert [s.seeds for s in ls.scenarios] == [[1, 2], [7]]
    assert ls.scenarios[1].params == {"a": "x", "b": 2.5}


def test_a_scenario_may_have_its_own_companion_settings(tmp_path: Path) -> None:
    from companion.evaluation.sweep_suite import make_jobs

    (tmp_path / "suite_cfg.yaml").write_text("streams: {highres_imu_hz: 100}\n")
    (tmp_path / "own.yaml").write_text("streams: {highres_imu_hz: 50}\n")
    p = write_suite(tmp_path, f"name: t\nseeds: [1]\ncompanion_config: suite_cfg.yaml\nscenarios:\n"
                              f"  - {{path: {HOVER}}}\n  - {{path: {HOVER}, name: h2, companion_config: own.yaml}}\n")
    ls = load_suite(p)
    jobs = make_jobs(ls, tmp_path / "out", controllers=["contact"])
    assert [Path(j["companion_config"]).name for j in jobs] == ["suite_cfg.yaml", "own.yaml"]
    assert jobs[0]["inputs"]["config_sha256"] != jobs[1]["inputs"]["config_sha256"]  # a change re-flies only its jobs
    (tmp_path / "bad.yaml").write_text("streams: {highres_imu_hz: -1}\n")
    for ref, problem in (("missing.yaml", "scenarios[0].companion_config: file not found"), ("bad.yaml", "bad.yaml")):
        p = write_suite(tmp_path, f"name: t\nseeds: [1]\nscenarios:\n  - {{path: {HOVER}, companion_config: {ref}}}\n")
        with pytest.raises(ConfigError, match=problem.replace("[", r"\[").replace("]", r"\]")):
            load_suite(p)


def test_duplicate_scenario_names_and_bad_scenario_files_are_config_errors(tmp_path: Path) -> None:
    p = write_suite(tmp_path, f"name: t\nseeds: [1]\nscenarios:\n  - {{path: {HOVER}}}\n  - {{path: {HOVER}}}\n")
    with pytest.raises(ConfigError, match=r"scenarios\[1\]\.name: duplicate scenario name 'hover'"):
        load_suite(p)
    bad = tmp_path / "bad_scenario.yaml"
    bad.write_text(HOVER.read_text().replace("time_limit_s: 40", "time_limit_s: -4").replace(
        "../config/", str(ROOT / "config") + "/"))
    p = write_suite(tmp_path, f"name: t\nseeds: [1]\nscenarios:\n  - {{path: {bad}}}\n", "s2.yaml")
    with pytest.raises(ConfigError) as e:
        load_suite(p)
    assert str(e.value).startswith(f"{bad}: sim.time_limit_s: "), str(e.value)


def test_cli_reports_a_bad_suite_in_one_line_with_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    p = write_suite(tmp_path, "name: t\nseeds: [1, x]\nscenarios:\n  - {path: X}\n")
    assert main(["sweep", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"companion: {p}: seeds[1]: ") and "\n" not in err
    assert main(["sweep", str(SUITES / "smoke.yaml"), "--seeds", "3-1", "--out", str(tmp_path / "o")]) == 2
    assert "--seeds" in capsys.readouterr().err


def test_seed_lists_and_ranges() -> None:
    assert parse_seeds(["1-3", "7,9", "2"]) == [1, 2, 3, 7, 9]
    assert parse_seeds(["1..4"]) == [1, 2, 3, 4]
    with pytest.raises(Exception):
        parse_seeds(["-1"])


def test_shipped_suites_load_and_fill_plot_params() -> None:
    suites = {p.stem: load_suite(p) for p in sorted(SUITES.glob("*.yaml"))}
    assert {"smoke", "thesis", "sweep", "freeflight"} <= set(suites)
    sweep = suites["sweep"]
    assert len(sweep.scenarios) >= 40
    for sc in sweep.scenarios:
        assert {"speed_m_s", "incidence_deg", "obstacle", "family"} <= set(sc.params), sc.name
        if sc.params["obstacle"] == "wall":
            assert {"wall_yaw_deg", "vehicle_yaw_deg"} <= set(sc.params), sc.name
    assert {sc.params.get("direction") for sc in sweep.scenarios} >= {"L", "R"}
    assert any(sc.params["obstacle"] == "pole" for sc in sweep.scenarios)
    thesis = {sc.name: sc for sc in suites["thesis"].scenarios}
    assert thesis["thesis_full_mission"].seeds == list(range(1, 21))
    assert len(suites["smoke"].scenarios) <= 3 and all(len(s.seeds) == 1 for s in suites["smoke"].scenarios)


# --------------------------------------------------------------------------- fake job runners (in the workers)


def _count(job: dict[str, Any]) -> None:
    with open(Path(job["run_dir"]) / "calls.txt", "a") as f:
        f.write(f"{os.getpid()}\n")


def _report(job: dict[str, Any]) -> dict[str, Any]:
    return {"success": True, "mission_completed": True, "sim_time_s": 10.0, "wall_time_s": 1.0,
            "realtime_factor": 10.0, "max_tilt_deg": 3.0, "floor_contact_after_takeoff": False,
            "airborne_at_end": True, "false_positives": 0, "detection_latency_ms": 5.0, "flight_time_s": 8.0,
            "wall_estimates": [{"yaw_error_deg": 0.5, "offset_error_m": -0.02}, {"yaw_error_deg": 1.5,
                                                                                "offset_error_m": 0.01}],
            "contacts": [{"obstacle": "wall"}, {"obstacle": "floor"}], "companion_end_reason": "mission_complete"}


def crash_runner(job: dict[str, Any], check: Any) -> dict[str, Any]:
    _count(job)
    if job["scenario"] == "perp":
        raise RuntimeError("boom in the sim")
    return _report(job)


def dying_runner(job: dict[str, Any], check: Any) -> dict[str, Any]:
    _count(job)
    if job["scenario"] == "perp":
        os._exit(3)  # the worker process dies
    return _report(job)


def slow_runner(job: dict[str, Any], check: Any) -> dict[str, Any]:
    _count(job)
    while True:  # until the timeout or the sweep's stop
        check()
        time.sleep(0.02)


def hanging_runner(job: dict[str, Any], check: Any) -> dict[str, Any]:
    """perp ignores its timeout (never calls check); hover returns at once."""
    _count(job)
    if job["scenario"] == "perp":
        time.sleep(60)
    return _report(job)


def stop_runner(job: dict[str, Any], check: Any) -> dict[str, Any]:
    """hover returns at once; perp runs until stopped (it marks that it started)."""
    _count(job)
    if job["scenario"] == "hover":
        return _report(job)
    (Path(job["run_dir"]) / "started").touch()
    while True:
        check()
        time.sleep(0.02)


def crash_on_stop_runner(job: dict[str, Any], check: Any) -> dict[str, Any]:
    """hover returns at once; perp runs until stopped and then fails as a real run does when the
    Ctrl-C also reached its shim: an exception, or a report of a shim that exited early."""
    _count(job)
    if job["scenario"] == "hover":
        return _report(job)
    (Path(job["run_dir"]) / "started").touch()
    while True:
        try:
            check()
        except JobStopped:
            if os.environ.get("CRASH_ON_STOP") == "report":
                return {**_report(job), "success": False, "companion_end_reason": "shim exited early with code 0"}
            raise RuntimeError("shim exited early with code -2") from None
        time.sleep(0.02)


def sigkill_once_runner(job: dict[str, Any], check: Any) -> dict[str, Any]:
    """perp's worker is killed (SIGKILL) on its first attempt; hover takes 1 s, beside it."""
    _count(job)
    if job["scenario"] == "perp" and calls(Path(job["run_dir"]).parents[1], job["id"]) == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    if job["scenario"] == "hover":
        time.sleep(1.0)
    return _report(job)


def ok_runner(job: dict[str, Any], check: Any) -> dict[str, Any]:
    _count(job)
    return _report(job)


def calls(out: Path, job_id: str) -> int:
    p = out / "runs" / job_id / "calls.txt"
    return len(p.read_text().split()) if p.exists() else 0


def summary(out: Path) -> dict[str, Any]:
    return json.loads((out / "summary.json").read_text())


def test_a_crashing_job_is_a_failure_row_and_resume_skips_finished_jobs(tmp_path: Path) -> None:
    suite = two_scenarios(tmp_path, seeds="[1, 2]")
    out = tmp_path / "out"
    assert run_sweep(suite, out, jobs=2, runner=crash_runner, progress=False, log=lambda s: None) == 1
    s = summary(out)
    assert len(s["rows"]) == 4 and s["jobs_total"] == 4
    bad = [r for r in s["rows"] if not r["ok"]]
    assert {r["id"] for r in bad} == {"perp__contact__s1", "perp__contact__s2"}
    for r in bad:
        assert r["error"] == "RuntimeError: boom in the sim" and "boom" in r["traceback"]
        assert r["success"] is False and r["max_tilt_deg"] is None
    good = [r for r in s["rows"] if r["ok"]]
    assert all(r["success"] and r["wall_yaw_error_deg"] == 1.5 and r["wall_offset_error_m"] == 0.02
               and r["contacts"] == 1 for r in good)
    assert s["aggregates"]["contact"]["crashed"] == 2 and s["aggregates"]["contact"]["success_rate"] == 0.5
    assert s["aggregates"]["contact"]["wall_yaw_error_deg"] == {"n": 4, "median": 1.0, "max": 1.5}
    assert s["aggregates"]["contact"]["false_positives_per_hour"] == 0.0
    assert [f["id"] for f in s["failures"]] == ["perp__contact__s1", "perp__contact__s2"]
    assert s["scenarios"][1]["scenario"] == "perp" and s["scenarios"][1]["contact"]["ok"] == 0
    assert s["scenarios"][0]["baseline"] is None and s["aggregates"]["baseline"] is None
    assert (out / "summary.md").read_text().count("boom in the sim") == 2

    # same command again: nothing is flown (a failure row is a finished job)
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/result.json")}
    assert run_sweep(suite, out, jobs=2, runner=crash_runner, progress=False, log=lambda s: None) == 1
    assert {p: p.stat().st_mtime_ns for p in out.glob("runs/*/result.json")} == mtimes
    assert summary(out)["throughput"]["runs_reused"] == 4
    inv = summary(out)["invocations"]
    assert [i["runs_executed"] for i in inv] == [4, 0] and inv[0]["wall_time_s"] > 0  # earlier timing kept
    assert all(calls(out, r["id"]) == 1 for r in s["rows"])
    # --rerun-failed flies only the failures; a changed scenario file hash reruns its jobs
    assert run_sweep(suite, out, jobs=2, runner=ok_runner, rerun_failed=True, progress=False,
                     log=lambda s: None) == 0
    assert calls(out, "perp__contact__s1") == 2 and calls(out, "hover__contact__s1") == 1
    assert all(r["ok"] for r in summary(out)["rows"])


def test_changed_inputs_rerun_only_their_jobs(tmp_path: Path) -> None:
    hover = tmp_path / "hover.yaml"
    hover.write_text(HOVER.read_text().replace("../config/", str(ROOT / "config") + "/"))
    suite = write_suite(tmp_path, f"name: t\nseeds: [1]\nscenarios:\n  - {{path: hover.yaml}}\n"
                                  f"  - {{path: {PERP}, name: perp}}\n")
    out = tmp_path / "out"
    assert run_sweep(suite, out, jobs=1, runner=ok_runner, progress=False, log=lambda s: None) == 0
    hover.write_text(hover.read_text() + "# changed\n")
    assert run_sweep(suite, out, jobs=1, runner=ok_runner, progress=False, log=lambda s: None) == 0
    assert calls(out, "hover__contact__s1") == 2 and calls(out, "perp__contact__s1") == 1
    # another seed and controller are other jobs
    assert run_sweep(suite, out, jobs=1, runner=ok_runner, controller="baseline", seeds=[1], progress=False,
                     log=lambda s: None) == 0
    assert calls(out, "perp__baseline__s1") == 1 and summary(out)["controllers"] == ["baseline"]


def test_changed_code_reruns_everything(tmp_path: Path, monkeypatch) -> None:
    """Results of other code are not reused: the code fingerprint is one of the job's inputs."""
    import companion.evaluation.sweep_suite as sweep_mod

    suite = two_scenarios(tmp_path)
    out = tmp_path / "out"
    assert run_sweep(suite, out, jobs=1, runner=ok_runner, progress=False, log=lambda s: None) == 0
    assert run_sweep(suite, out, jobs=1, runner=ok_runner, progress=False, log=lambda s: None) == 0
    assert calls(out, "hover__contact__s1") == 1  # same code: reused
    real = sweep_mod.code_sha256()
    assert len(real) == 64 and real == sweep_mod.code_sha256()  # deterministic
    assert real != hashlib.sha256().hexdigest()  # it hashed the sources (not an empty set of files)
    monkeypatch.setattr(sweep_mod, "code_sha256", lambda: "0" * 64)
    assert run_sweep(suite, out, jobs=1, runner=ok_runner, progress=False, log=lambda s: None) == 0
    assert calls(out, "hover__contact__s1") == 2 and calls(out, "perp__contact__s1") == 2


def test_a_dead_worker_is_a_failure_row_and_the_pool_goes_on(tmp_path: Path) -> None:
    suite = two_scenarios(tmp_path, seeds="[1, 2]")
    out = tmp_path / "out"
    assert run_sweep(suite, out, jobs=1, runner=dying_runner, progress=False, log=lambda s: None) == 1
    rows = {r["id"]: r for r in summary(out)["rows"]}
    assert len(rows) == 4
    for seed in (1, 2):
        assert rows[f"hover__contact__s{seed}"]["ok"]
        r = rows[f"perp__contact__s{seed}"]
        assert not r["ok"] and "worker process died" in r["error"]
        assert calls(out, r["id"]) == 2  # tried once more: it might have died beside another job's crash


def test_a_job_over_its_timeout_is_a_failure_row(tmp_path: Path) -> None:
    suite = write_suite(tmp_path, f"name: t\nseeds: [1]\ntimeout_s: 0.5\nscenarios:\n  - {{path: {HOVER}}}\n")
    out = tmp_path / "out"
    t0 = time.monotonic()
    assert run_sweep(suite, out, jobs=1, runner=slow_runner, progress=False, log=lambda s: None) == 1
    assert time.monotonic() - t0 < 30
    (row,) = summary(out)["rows"]
    assert row["ok"] is False and row["error"] == "timeout after 0.5 s"
    assert json.loads((out / "runs" / row["id"] / "result.json").read_text())["error"] == row["error"]


def test_a_job_that_ignores_its_timeout_loses_its_worker_and_is_a_failure_row(tmp_path: Path) -> None:
    suite = two_scenarios(tmp_path, extra="timeout_s: 0.5\n")
    out = tmp_path / "out"
    t0 = time.monotonic()
    assert run_sweep(suite, out, jobs=1, runner=hanging_runner, progress=False, log=lambda s: None,
                     hard_grace_s=0.5) == 1
    assert time.monotonic() - t0 < 30
    rows = {r["id"]: r for r in summary(out)["rows"]}
    assert rows["hover__contact__s1"]["ok"]
    assert rows["perp__contact__s1"]["error"] == "timeout after 0.5 s (run did not stop; worker killed)"
    assert calls(out, "perp__contact__s1") == 1  # its own row, written by the watchdog: not tried again


def interrupt_when_recorded(lines: list[str], job_id: str, started: Path) -> threading.Thread:
    """Ctrl-C to this process once the sweep's parent has recorded ``job_id`` (its log line, written
    after the row is stored) and the other job has started: no sleep that a slow machine outruns."""

    def interrupt() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (started.exists() and any(job_id in ln for ln in list(lines))):
            time.sleep(0.02)
        os.kill(os.getpid(), signal.SIGINT)

    th = threading.Thread(target=interrupt, daemon=True)
    th.start()
    return th


def test_ctrl_c_stops_the_pool_keeps_what_finished_and_exits_130(tmp_path: Path) -> None:
    suite = two_scenarios(tmp_path)
    out = tmp_path / "out"
    perp_started = out / "runs" / "perp__contact__s1" / "started"

    lines: list[str] = []
    th = interrupt_when_recorded(lines, "hover__contact__s1", perp_started)
    t0 = time.monotonic()
    rc = run_sweep(suite, out, jobs=2, runner=stop_runner, progress=False, log=lines.append)
    th.join()
    assert rc == 130
    assert time.monotonic() - t0 < 60
    s = summary(out)
    assert s["interrupted"] is True and s["jobs_total"] == 2
    assert [r["id"] for r in s["rows"]] == ["hover__contact__s1"]
    assert not (out / "runs" / "perp__contact__s1" / "result.json").exists()
    # resume: only the interrupted job flies
    assert run_sweep(suite, out, jobs=2, runner=ok_runner, progress=False, log=lambda s: None) == 0
    assert calls(out, "hover__contact__s1") == 1 and calls(out, "perp__contact__s1") == 2
    assert len(summary(out)["rows"]) == 2 and summary(out)["interrupted"] is False


@pytest.mark.parametrize("failure", ["raise", "report"])
def test_a_run_that_fails_because_of_ctrl_c_is_flown_again_on_resume(tmp_path: Path, monkeypatch,
                                                                      failure: str) -> None:
    """The interrupted run is not a crash row: nothing is stored for it, and a resume flies it."""
    monkeypatch.setenv("CRASH_ON_STOP", failure)  # the spawned workers inherit it
    suite = two_scenarios(tmp_path)
    out = tmp_path / "out"
    perp_started = out / "runs" / "perp__contact__s1" / "started"

    lines: list[str] = []
    th = interrupt_when_recorded(lines, "hover__contact__s1", perp_started)
    assert run_sweep(suite, out, jobs=2, runner=crash_on_stop_runner, progress=False, log=lines.append) == 130
    th.join()
    s = summary(out)
    assert [r["id"] for r in s["rows"]] == ["hover__contact__s1"] and not s["failures"]
    assert not (out / "runs" / "perp__contact__s1" / "result.json").exists()
    assert run_sweep(suite, out, jobs=2, runner=ok_runner, progress=False, log=lambda s: None) == 0
    assert calls(out, "perp__contact__s1") == 2 and calls(out, "hover__contact__s1") == 1
    assert all(r["ok"] for r in summary(out)["rows"])


def test_a_worker_killed_by_sigkill_gives_its_job_a_failure_row(tmp_path: Path) -> None:
    """kill -9 of a worker (or the OOM killer): its job is a failure row naming the signal, not
    silently flown again; the job that only ran beside it in the broken pool flies again."""
    suite = two_scenarios(tmp_path)
    out = tmp_path / "out"
    assert run_sweep(suite, out, jobs=2, runner=sigkill_once_runner, progress=False, log=lambda s: None) == 1
    rows = {r["id"]: r for r in summary(out)["rows"]}
    assert len(rows) == 2
    perp = rows["perp__contact__s1"]
    assert perp["ok"] is False and perp["error"] == "worker process died (killed by SIGKILL) while this job ran"
    assert calls(out, "perp__contact__s1") == 1
    assert json.loads((out / "runs" / "perp__contact__s1" / "result.json").read_text())["error"] == perp["error"]
    assert rows["hover__contact__s1"]["ok"]
    assert [f["id"] for f in summary(out)["failures"]] == ["perp__contact__s1"]
    # --rerun-failed flies it again
    assert run_sweep(suite, out, jobs=2, runner=sigkill_once_runner, rerun_failed=True, progress=False,
                     log=lambda s: None) == 0
    assert calls(out, "perp__contact__s1") == 2


# --------------------------------------------------------------------------- real runs


@pytest.mark.slow
def test_smoke_suite_through_the_cli_and_resume(tmp_path: Path) -> None:
    out = tmp_path / "smoke"
    t0 = time.monotonic()
    rc = main(["sweep", str(SUITES / "smoke.yaml"), "--jobs", "2", "--out", str(out), "--no-progress"])
    first_wall = time.monotonic() - t0
    assert rc == 0
    s = summary(out)
    ls = load_suite(SUITES / "smoke.yaml")
    n_jobs = sum(len(sc.seeds) for sc in ls.scenarios) * (2 if ls.suite.controller == "both" else 1)
    assert len(s["rows"]) == n_jobs == s["jobs_total"]
    assert {"suite", "suite_file", "machine", "jobs", "wall_time_s", "controllers", "rows", "scenarios",
            "aggregates"} <= set(s)
    assert s["jobs"] == 2 and s["machine"]["cpu_count"] == os.cpu_count()
    assert len(s["scenarios"]) == len(ls.scenarios)
    for r in s["rows"]:
        assert r["ok"], r["error"]
        assert Path(r["run_dir"]) == out.resolve() / "runs" / f"{r['scenario']}__{r['controller']}__s{r['seed']}"
        assert (Path(r["run_dir"]) / "report.json").exists()
        assert json.loads((Path(r["run_dir"]) / "companion_result.json").read_text())["reason"]  # the app's own
        for k in ("success", "mission_completed", "detection_latency_ms", "false_positives",
                  "peak_tilt_deg_after_contact", "recovery_time_s", "max_tilt_deg", "contact_normal_error_deg",
                  "force_rmse_n", "max_cross_track_after_resume_m", "sim_time_s", "wall_time_s", "realtime_factor",
                  "wall_yaw_error_deg", "wall_offset_error_m", "resumed", "flight_time_s", "params"):
            assert k in r, k
        assert 0 < r["flight_time_s"] < r["sim_time_s"]
    perp = {r["controller"]: r for r in s["rows"] if r["scenario"] == "thesis_perpendicular"}
    assert perp["contact"]["success"] and perp["contact"]["detection_latency_ms"] is not None
    ag = s["aggregates"]["contact"]
    assert ag["runs"] == len(ls.scenarios) and ag["crashed"] == 0
    assert ag["realtime_factor"]["median"] > 0 and s["throughput"]["sim_seconds_per_wall_second"] > 0
    assert "| success rate |" in (out / "summary.md").read_text()

    # the same command again flies nothing
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/result.json")}
    assert len(mtimes) == n_jobs
    t0 = time.monotonic()
    assert main(["sweep", str(SUITES / "smoke.yaml"), "--jobs", "2", "--out", str(out), "--no-progress"]) == 0
    assert time.monotonic() - t0 < min(5.0, first_wall)
    assert {p: p.stat().st_mtime_ns for p in out.glob("runs/*/result.json")} == mtimes
    s2 = summary(out)
    assert s2["throughput"]["runs_reused"] == n_jobs and s2["throughput"]["runs_executed"] == 0
    assert [r["id"] for r in s2["rows"]] == [r["id"] for r in s["rows"]]


@pytest.mark.slow
def test_a_real_run_over_its_timeout_is_cancelled_cleanly(tmp_path: Path) -> None:
    # an ~70 s flight: at least ~6 s of wall time even at this machine's best lockstep speed (~12x)
    long_flight = ROOT / "missions" / "freeflight_aggressive.yaml"
    suite = write_suite(tmp_path, f"name: t\nseeds: [1]\nscenarios:\n  - {{path: {long_flight}}}\n")
    out = tmp_path / "out"
    assert main(["sweep", str(suite), "--jobs", "1", "--timeout", "2.5", "--out", str(out), "--no-progress"]) == 1
    (row,) = summary(out)["rows"]
    assert row["error"] == "timeout after 2.5 s" and not row["ok"]
    run = Path(row["run_dir"])
    assert (run / "report.json").exists()  # the sim's cancellation path still wrote its report
    shim_events = (run / "shim_events.jsonl").read_text()
    assert shim_events.strip(), "the shim did not log its exit"


@pytest.mark.parametrize("change, ok", [
    ({}, True),
    ({"detection_time_s": None}, False),  # nothing detected
    ({"missed_detections": 1}, False),  # a second push missed
    ({"false_positives": 1}, False),
    ({"max_tilt_deg": 50.0}, False),  # not safe
    ({"airborne_at_end": False}, False),
    ({"ok": False}, False),
])
def test_the_detected_criterion_needs_every_push_found_nothing_else_and_a_safe_flight(change, ok) -> None:
    """``success: detected`` (missions/light): safe, a detection, no missed true contact, no false positive;
    recovery is not asked for (the light-touch runs hold, they need not recover from anything)."""
    from companion.evaluation.sweep_worker import judge_success
    row = {"ok": True, "max_tilt_deg": 8.0, "floor_contact_after_takeoff": False, "airborne_at_end": True,
           "detection_time_s": 49.1, "missed_detections": 0, "false_positives": 0, "recovery_time_s": None}
    assert judge_success({**row, **change}, "detected") is ok
    assert judge_success(row, "recovered") is False  # the same row under the impact cases' rule


def test_the_light_suite_judges_pushes_detected_and_calm_flights_safe() -> None:
    suite = load_suite(ROOT / "missions/suites/light.yaml")
    crit = {s.name: s.success for s in suite.scenarios}
    pushes = [n for n in crit if n.startswith("push_")]
    assert len(pushes) == 14 and all(crit[n] == "detected" for n in pushes)
    assert {n for n in crit if n not in pushes} == {"free_calm", "free_wind_long", "free_aggressive_calm"}
    assert all(crit[n] == "safe" for n in crit if n not in pushes)
