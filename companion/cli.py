"""Command line: ``companion run`` (real vehicle), ``companion sim`` (against the shim), ``companion check``,
``companion sweep`` (a suite of sims on a process pool, companion/evaluation/sweep.py), ``companion plot`` (figures,
companion/evaluation/plot.py)."""

from __future__ import annotations

import argparse
import asyncio
import errno
import json
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from companion.io.codec import SigningKeyError, load_signing_key
from companion.config import ConfigError, load_companion_config, load_scenario, load_vehicle, read_yaml
from companion.flight_plan import load_flight_plan

if TYPE_CHECKING:
    from companion.config import CompanionConfig, Scenario, Vehicle
    from companion.flight_plan import FlightPlan

EXIT_CONFIG = 2
ADDRESS_ERRNOS = (errno.EADDRINUSE, errno.EADDRNOTAVAIL, errno.EACCES)  # a UDP bind that failed


def _os_error_line(e: OSError, what: str) -> str:
    """One line for an OSError met while opening ``what`` (a port or a file)."""
    where = e.filename if e.filename is not None else what
    return f"companion: {where}: {e.strerror or e}"


def hostport(text: str) -> tuple[str, int]:
    """argparse type for HOST:PORT (an empty host means all interfaces)."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return (host or "0.0.0.0", int(port))


# the subcommands that need the `sim` extra, and which of its modules each imports
SIM_COMMANDS = {"sim": ("pybullet",), "sweep": ("pybullet", "tqdm"), "plot": ("matplotlib",)}


def _missing_sim_dependencies(modules: tuple[str, ...]) -> list[str]:
    """Which of ``modules`` cannot be imported (looked up, not imported: pybullet prints on import)."""
    import importlib.util

    missing = []
    for m in modules:
        try:
            found = importlib.util.find_spec(m) is not None
        except (ImportError, ValueError):  # ValueError: hidden (sys.modules[m] is None)
            found = False
        if not found:
            missing.append(m)
    return missing


def build_parser(sweep_arguments: bool = True) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="companion", description="IMU-only contact-resilient companion app (MAVLink)")
    sub = p.add_subparsers(dest="cmd", required=True)

    s = sub.add_parser("sim", help="fly a scenario against the pybullet SITL shim and write a report")
    s.add_argument("scenario", type=Path)
    s.add_argument("--out", type=Path, default=None, help="run directory (default runs/<scenario name>)")
    s.add_argument("--controller", choices=("contact", "baseline"), default="contact")
    s.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    s.add_argument("--realtime", action="store_true", help="pace by the wall clock instead of lockstep")
    s.add_argument("--gui", action="store_true", help="show the pybullet window")
    s.add_argument("--config", type=Path, default=None, help="companion settings (default: built-in defaults)")
    s.add_argument("--quiet", action="store_true")
    s.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing key (32 raw bytes or 64 hex characters) for the companion and the shim")
    s.add_argument("--until", choices=("complete", "landed"), default="complete",
                   help="stop at mission completion (default; the metrics end there) or after the "
                        "mission's end (mission.end: land -> landed and disarmed)")

    r = sub.add_parser("run", help="fly a mission on a real (or external) autopilot")
    r.add_argument("scenario", type=Path, metavar="MISSION",
                   help="flight plan (vehicle + mission, e.g. missions/flight/*.yaml) or a scenario file "
                        "(only its vehicle and mission are used)")
    r.add_argument("--vehicle", type=Path, default=None, metavar="FILE",
                   help="vehicle file (default: the one the mission file names)")
    r.add_argument("--listen", type=hostport, default=("0.0.0.0", 14540),
                   help="local UDP address the autopilot sends to (default 0.0.0.0:14540)")
    r.add_argument("--config", type=Path, default=None)
    r.add_argument("--out", type=Path, default=Path("runs/flight"), help="log directory")
    r.add_argument("--link-timeout", type=float, default=None, metavar="S",
                   help="wall-clock seconds of total link silence before the companion fails safe "
                        "(default: watchdog.link_timeout_s of the settings, 1 s)")
    r.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="stop after this much FC time from the first IMU sample heard (default: none; the run ends when landed)")
    r.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing key (32 raw bytes or 64 hex characters): sign everything sent, drop "
                        "unsigned or badly signed frames (set the same key on the autopilot: README)")
    r.add_argument("--busy-poll", action="store_true",
                   help="spin the event loop for the lowest telemetry-to-setpoint latency (costs a CPU core)")

    c = sub.add_parser("check", help="validate scenario, vehicle or companion files")
    c.add_argument("files", type=Path, nargs="+")

    pl = sub.add_parser("plot", help="write thesis figures (PNG) for a run directory or a sweep directory")
    pl.add_argument("path", type=Path, help="run directory, or sweep directory (with summary.json)")
    pl.add_argument("--baseline", type=Path, default=None, help="baseline run directory to compare against")
    pl.add_argument("--out", type=Path, default=None, help="figure directory (default PATH/figures)")

    sw = sub.add_parser("sweep", help="fly every scenario x seed x controller of a suite file on a "
                                      "process pool; write summary.json and summary.md")
    if sweep_arguments:  # its options come from the evaluation tools, imported only for `companion sweep`
        from companion.evaluation.sweep import add_arguments

        add_arguments(sw)
    return p


def _check(files: list[Path]) -> int:
    """Validate each file by what it looks like: rotors -> vehicle, mission -> scenario or flight plan,
    else companion settings."""
    for f in files:
        data = read_yaml(f)
        if isinstance(data, dict) and "rotors" in data:
            load_vehicle(f)
        elif isinstance(data, dict) and "mission" in data:
            load_flight_plan(f)
        else:
            load_companion_config(f)
        print(f"{f}: ok")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``companion``: parse ``argv`` and run the command; returns its exit code."""
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(sweep_arguments=bool(argv) and argv[0] == "sweep").parse_args(argv)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # a service stop is handled like Ctrl-C
    try:
        code = _tool_command(args)
        if code is not None:
            return code
        if args.cmd == "sim":
            scenario, vehicle = load_scenario(args.scenario)
        else:
            plan = load_flight_plan(args.scenario, args.vehicle)
        cfg = load_companion_config(args.config)
        signing_key = load_signing_key(args.signing_key) if args.signing_key is not None else None
    except (ConfigError, SigningKeyError) as e:
        print(f"companion: {e}", file=sys.stderr)
        return EXIT_CONFIG
    if args.cmd == "sim":
        return _sim_command(args, scenario, vehicle, cfg)
    return _run_command(args, plan, cfg, signing_key)


def _tool_command(args: argparse.Namespace) -> int | None:
    """``check``, ``plot`` and ``sweep`` (and a missing simulator dependency): their exit code; None for
    ``sim`` and ``run``. ConfigError propagates (exit 2)."""
    if args.cmd == "check":
        return _check(args.files)
    if args.cmd in SIM_COMMANDS:
        missing = _missing_sim_dependencies(SIM_COMMANDS[args.cmd])
        if missing:
            print(f"companion {args.cmd}: needs {', '.join(missing)} (the simulator and evaluation tools): "
                  "pip install 'bumpfly[sim]'", file=sys.stderr)
            return EXIT_CONFIG
    if args.cmd == "plot":
        from companion.evaluation.plot import plot_command

        return plot_command(args.path, baseline=args.baseline, out=args.out)
    if args.cmd == "sweep":
        from companion.evaluation.sweep import main_sweep

        return main_sweep(args)  # exit 0 all jobs ran, 1 some crashed, 2 bad suite, 130 interrupted
    return None


def _sim_command(args: argparse.Namespace, scenario: Scenario, vehicle: Vehicle, cfg: CompanionConfig) -> int:
    """``companion sim``: a lockstep run against the shim; 0 if the report says success, 1 if not."""
    from companion.evaluation.sim import SimOptions, run_sim, summary_lines

    out = args.out or Path("runs") / scenario.name
    opts = SimOptions(args.scenario, out, controller=args.controller, seed=args.seed, realtime=args.realtime,
                      gui=args.gui, quiet=args.quiet, until=args.until, signing_key=args.signing_key)
    try:
        report = asyncio.run(run_sim(opts, scenario, vehicle, cfg))
    except KeyboardInterrupt:
        print(f"companion: interrupted; logs kept in {out}", file=sys.stderr)
        return 130
    except OSError as e:  # no local UDP port, or the run directory cannot be written
        if e.errno not in ADDRESS_ERRNOS and e.filename is None:
            raise
        print(_os_error_line(e, "local UDP port 127.0.0.1:0"), file=sys.stderr)
        return EXIT_CONFIG
    if not args.quiet:
        for line in summary_lines(report):
            print(line)
        print(f"[sim] report: {out / 'report.json'}")
    return 0 if report["success"] else 1


def _run_command(args: argparse.Namespace, plan: FlightPlan, cfg: CompanionConfig, signing_key: bytes | None) -> int:
    """``companion run``: fly the flight plan with the FC on ``--listen``; 0 if completed or landed, 1 if not."""
    from companion.app import run_companion

    if args.link_timeout is not None and not 0.0 < args.link_timeout <= 60.0:
        print(f"companion: --link-timeout: expected 0 < S <= 60, got {args.link_timeout}", file=sys.stderr)
        return EXIT_CONFIG
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(f"companion: --out {args.out}: cannot create the log directory: {e.strerror or e}", file=sys.stderr)
        return EXIT_CONFIG
    try:
        result = asyncio.run(run_companion(plan.vehicle, plan.mission, cfg, bind=args.listen, out_dir=args.out,
                                           tlog=True, stop_when=None, time_limit_s=args.time_limit,
                                           busy_poll=args.busy_poll, silence_timeout_s=args.link_timeout,
                                           signing_key=signing_key))
    except KeyboardInterrupt:
        print(f"companion: interrupted; logs kept in {args.out}", file=sys.stderr)
        return 130
    except OSError as e:
        if e.errno not in ADDRESS_ERRNOS and e.filename is None:
            raise
        print(_os_error_line(e, f"--listen {args.listen[0]}:{args.listen[1]}"), file=sys.stderr)
        return EXIT_CONFIG
    print(json.dumps({"mission_completed": result.mission_completed, "reason": result.reason,
                      "final_phase": result.final_phase, "landed": result.final_phase == "LANDED",
                      "link_stats": result.link_stats}))
    return 0 if result.mission_completed or result.final_phase == "LANDED" else 1


if __name__ == "__main__":
    sys.exit(main())
