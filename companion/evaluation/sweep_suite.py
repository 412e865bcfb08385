"""The sweep's suite file and its jobs: loading and validating a suite, the code and input hashes
that make a job resumable, the (scenario, seed, controller) jobs. Format in :mod:`companion.evaluation.sweep`."""

from __future__ import annotations

import argparse
import hashlib
import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from companion.config import ConfigError, load_companion_config, load_scenario, parse_model, read_yaml, scenario_vehicle_path

CONTROLLERS = ("contact", "baseline")
TILT_LIMIT_DEG = 45.0  # report.TILT_LIMIT_DEG (not imported: the report pulls in numpy at parse time)
LIFTOFF_HEIGHT_M = 0.05  # report.LIFTOFF_HEIGHT_M
DEFAULT_TIMEOUT_BASE_S = 120.0
DEFAULT_TIMEOUT_PER_LIMIT = 2.0  # wall seconds per second of the scenario's time limit (0.5x real time)
HARD_TIMEOUT_GRACE_S = 60.0  # after the timeout, a worker whose run did not stop exits
POLL_S = 0.2
STOP_GRACE_S = 30.0  # Ctrl-C: how long to wait for the running jobs to stop
EXIT_OK, EXIT_FAILED_JOBS, EXIT_CONFIG, EXIT_INTERRUPTED = 0, 1, 2, 130
NAME_RE = r"^[A-Za-z0-9_.-]+$"
COMPANION_RESULT = "companion_result.json"  # where the app's result.json goes: result.json is the sweep's row
WORKER_PID = "sweep_worker.pid"  # the pid of the worker flying the job (which job a dead worker took with it)
MAX_BYSTANDER_REQUEUES = 3  # a job torn down with a broken pool (another worker died) is flown again this often

# report.json scalars copied into every row (null in a failure row)
REPORT_KEYS = ("mission_completed", "detection_time_s", "detection_latency_ms", "missed_detections",
               "false_positives", "peak_tilt_deg_after_contact", "recovery_time_s", "max_tilt_deg",
               "contact_normal_error_deg", "contact_point_error_m", "force_rmse_n", "force_rmse_rel",
               "torque_rmse_nm", "force_rmse_free_n", "max_cross_track_after_resume_m", "sim_time_s", "wall_time_s",
               "realtime_factor", "resumed", "final_position_error_m", "max_tracking_error_m",
               "rms_tracking_error_m", "floor_contact_after_takeoff", "airborne_at_end", "companion_end_reason",
               "companion_final_phase")
ROW_KEYS = ("id", "scenario", "seed", "controller", "params", "ok", "error", "run_dir", "scenario_file",
            "success_criterion", "success", "report_success", *REPORT_KEYS, "wall_yaw_error_deg",
            "wall_offset_error_m", "wall_yaw_errors_deg", "wall_offset_errors_m", "contacts", "flight_time_s",
            "phases", "inputs", "job_wall_s", "traceback")


# --------------------------------------------------------------------------- suite file


def _param_value(v: Any) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ValueError(f"must be a number or a string, got {type(v).__name__}")
    if isinstance(v, float) and not math.isfinite(v):
        raise ValueError("must be a finite number")
    return v


def _unique_seeds(v: list[int] | None) -> list[int] | None:
    if v is not None and len(set(v)) != len(v):
        raise ValueError(f"seeds must be unique, repeated: {sorted({s for s in v if v.count(s) > 1})}")
    return v


Seed = Annotated[int, Field(strict=True, ge=0, lt=2 ** 32)]
Seeds = Annotated[list[Seed], Field(min_length=1), AfterValidator(_unique_seeds)]
ParamValue = Annotated[Any, AfterValidator(_param_value)]


class _SuiteModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SuiteScenario(_SuiteModel):
    path: str
    name: Annotated[str, Field(pattern=NAME_RE)] | None = None
    params: dict[str, ParamValue] = {}
    seeds: Seeds | None = None
    success: Literal["report", "safe", "recovered", "detected"] = "report"
    companion_config: str | None = None  # this scenario's companion settings (else the suite's)


class Suite(_SuiteModel):
    name: Annotated[str, Field(pattern=NAME_RE)]
    description: str = ""
    seeds: Seeds
    controller: Literal["contact", "baseline", "both"] = "contact"
    companion_config: str | None = None
    timeout_s: Annotated[float, Field(gt=0.0)] | None = None
    scenarios: Annotated[list[SuiteScenario], Field(min_length=1)]


class LoadedScenario(BaseModel):
    """A suite scenario with its path resolved and its file validated."""

    model_config = ConfigDict(frozen=True)
    name: str
    path: Path
    params: dict[str, Any]
    seeds: list[int]
    success: str
    time_limit_s: float
    inputs: dict[str, str | None]
    companion_config: Path | None = None  # the scenario's own settings (overrides the suite's)


class LoadedSuite(BaseModel):
    model_config = ConfigDict(frozen=True)
    file: Path
    suite: Suite
    scenarios: list[LoadedScenario]
    companion_config: Path | None


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def code_sha256() -> str:
    """Fingerprint of the flight and simulator code (every .py of ``companion``, ``sitl_shim`` and
    ``scenario_schema``):
    part of a job's inputs, so a sweep re-run after a code change flies again instead of reusing
    results of the old code."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parents[2]  # the tree holding the companion package
    for pkg in ("companion", "sitl_shim", "scenario_schema"):
        for p in sorted((root / pkg).rglob("*.py")):
            h.update(p.relative_to(root).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def _resolve(base: Path, rel: str) -> Path:
    p = Path(rel)
    return p if p.is_absolute() else (base.parent / p).resolve()


def load_suite(path: str | Path) -> LoadedSuite:
    """Read and validate a suite file; every scenario file (and its vehicle) is loaded too, so a bad
    input stops the sweep before anything flies. Raises ConfigError ``FILE: FIELD: problem``."""
    path = Path(path)
    suite: Suite = parse_model(Suite, read_yaml(path), str(path))
    cfg_path = None
    cfg_hash = None
    if suite.companion_config is not None:
        cfg_path = _companion_config(path, suite.companion_config, "companion_config")
        cfg_hash = _sha256(cfg_path)
    loaded: list[LoadedScenario] = []
    seen: dict[str, int] = {}
    code = code_sha256()
    for i, sc in enumerate(suite.scenarios):
        spath = _resolve(path, sc.path)
        if not spath.is_file():
            raise ConfigError(f"{path}: scenarios[{i}].path: file not found: {sc.path} (looked for {spath})")
        name = sc.name or spath.stem
        if not re.match(NAME_RE, name):
            raise ConfigError(f"{path}: scenarios[{i}].name: {name!r} is not a valid run name; set name: "
                              f"(letters, digits, _ . -)")
        if name in seen:
            raise ConfigError(f"{path}: scenarios[{i}].name: duplicate scenario name {name!r} (also "
                              f"scenarios[{seen[name]}]); set a distinct name:")
        seen[name] = i
        scenario, _vehicle = load_scenario(spath)  # ConfigError names the scenario (or vehicle) file
        own = _companion_config(path, sc.companion_config, f"scenarios[{i}].companion_config") \
            if sc.companion_config is not None else None
        loaded.append(LoadedScenario(
            name=name, path=spath, params=dict(sc.params), seeds=list(sc.seeds or suite.seeds), success=sc.success,
            time_limit_s=scenario.sim.time_limit_s,
            inputs={"scenario_sha256": _sha256(spath),
                    "vehicle_sha256": _sha256(scenario_vehicle_path(spath, scenario)),
                    "config_sha256": _sha256(own) if own is not None else cfg_hash, "code_sha256": code},
            companion_config=own))
    return LoadedSuite(file=path.resolve(), suite=suite, scenarios=loaded, companion_config=cfg_path)


def _companion_config(suite_path: Path, rel: str, field: str) -> Path:
    """A companion settings file named by the suite (relative to it), checked now: ConfigError if bad."""
    p = _resolve(suite_path, rel)
    if not p.is_file():
        raise ConfigError(f"{suite_path}: {field}: file not found: {rel} (looked for {p})")
    load_companion_config(p)
    return p


def parse_seeds(items: list[str]) -> list[int]:
    """``--seeds`` values: ints, comma lists and inclusive ranges (``1-20``, ``1..20``)."""
    out: list[int] = []
    for item in items:
        for part in item.split(","):
            part = part.strip()
            if not part:
                continue
            m = re.fullmatch(r"(\d+)(?:-|\.\.)(\d+)", part)
            if m:
                a, b = int(m.group(1)), int(m.group(2))
                if b < a:
                    raise argparse.ArgumentTypeError(f"empty seed range {part!r}")
                out.extend(range(a, b + 1))
            elif part.isdigit():
                out.append(int(part))
            else:
                raise argparse.ArgumentTypeError(f"expected seeds like 1 2 3, 1,2,3 or 1-20, got {part!r}")
    if not out:
        raise argparse.ArgumentTypeError("no seeds given")
    if any(s >= 2 ** 32 for s in out):
        raise argparse.ArgumentTypeError("seeds must be below 2**32")
    return list(dict.fromkeys(out))


def _job_config(ls: LoadedSuite, sc: LoadedScenario) -> str | None:
    cfg = sc.companion_config or ls.companion_config
    return str(cfg) if cfg is not None else None


def make_jobs(ls: LoadedSuite, out: Path, *, controllers: list[str], seeds: list[int] | None = None,
              timeout_s: float | None = None, hard_grace_s: float = HARD_TIMEOUT_GRACE_S) -> list[dict[str, Any]]:
    """Every (scenario, seed, controller) in suite order: per scenario, per controller, per seed."""
    jobs = []
    runs = (out / "runs").resolve()
    for sc in ls.scenarios:
        limit = timeout_s or ls.suite.timeout_s or DEFAULT_TIMEOUT_BASE_S + DEFAULT_TIMEOUT_PER_LIMIT * sc.time_limit_s
        for ctl in controllers:
            for seed in (seeds or sc.seeds):
                jid = f"{sc.name}__{ctl}__s{seed}"
                jobs.append({"id": jid, "scenario": sc.name, "path": str(sc.path), "seed": seed, "controller": ctl,
                             "params": sc.params, "success_criterion": sc.success, "run_dir": str(runs / jid),
                             "timeout_s": float(limit), "hard_grace_s": float(hard_grace_s), "inputs": sc.inputs,
                             "companion_config": _job_config(ls, sc)})
    return jobs


