"""``sitl-shim SCENARIO``: run the pybullet flight-controller stand-in on UDP."""

from __future__ import annotations

import argparse
import errno
import json
import socket
import sys
from pathlib import Path

from scenario_schema import ConfigError, load_scenario


def hostport(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (an empty host means all interfaces) as an argparse type."""
    host, sep, port = text.rpartition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    try:
        port_n = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port is not a number: {text!r}") from None
    if not 0 <= port_n <= 65535:
        raise argparse.ArgumentTypeError(f"port out of range: {text!r}")
    return (host or "0.0.0.0", port_n)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sitl-shim", description=__doc__)
    p.add_argument("scenario", type=Path, help="scenario file (missions/*.yaml)")
    p.add_argument("--target", type=hostport, default=("127.0.0.1", 14540),
                   help="where to send MAVLink until a client speaks (default 127.0.0.1:14540, PX4's offboard port)")
    p.add_argument("--bind", type=hostport, default=("127.0.0.1", 14580),
                   help="local UDP address (default 127.0.0.1:14580; port 0 picks a free one)")
    p.add_argument("--out", type=Path, default=None, help="directory for the ground-truth log")
    p.add_argument("--realtime", action="store_true", help="pace physics by the wall clock instead of lockstep")
    p.add_argument("--gui", action="store_true", help="open the pybullet window")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--time-limit", type=float, default=None, help="stop after this much sim time (s)")
    p.add_argument("--allow-sender", type=sender, action="append", default=None, metavar="SYSID:COMPID",
                   help="take messages only from this (system, component), repeatable; COMPID 0: any component "
                        "(default: the first sender of a command or of a GCS/onboard HEARTBEAT, then fixed)")
    p.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing key (32 raw bytes or 64 hex characters): sign everything sent, drop "
                        "unsigned or badly signed frames")
    p.add_argument("--parent-pid", type=int, default=None,
                   help="exit (cleanly, as on SIGTERM) when this process, our parent, dies")
    p.add_argument("--spin-wait-us", type=float, default=None,
                   help="lockstep: poll the socket this long (sched_yield) before sleeping (default 0: block)")
    return p


def sender(text: str) -> tuple[int, int]:
    """``SYSID:COMPID`` as an argparse type (system 1-255, component 0-255)."""
    sysid, sep, compid = text.partition(":")
    try:
        s, c = int(sysid), int(compid)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected SYSID:COMPID, got {text!r}") from None
    if not sep or not 1 <= s <= 255 or not 0 <= c <= 255:
        raise argparse.ArgumentTypeError(f"expected SYSID:COMPID (1-255:0-255), got {text!r}")
    return s, c


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scenario, vehicle = load_scenario(args.scenario)
    except ConfigError as e:
        print(f"sitl-shim: {e}", file=sys.stderr)
        return 2
    from sitl_shim.fc.wire import KeyFileError, read_key_file

    try:
        key = read_key_file(args.signing_key) if args.signing_key is not None else None
    except KeyFileError as e:
        print(f"sitl-shim: {e}", file=sys.stderr)
        return 2
    if args.bind[1] != 0:  # a taken port is one line, before pybullet prints its banner
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            probe.bind(args.bind)
        except OSError as e:
            print(f"sitl-shim: --bind {args.bind[0]}:{args.bind[1]}: {e.strerror or e}", file=sys.stderr)
            return 2
        finally:
            probe.close()
    from sitl_shim.runner import ShimRunner, install_signal_handlers  # pybullet import only when needed

    try:
        runner = ShimRunner(scenario, vehicle, target=args.target, bind=args.bind, out_dir=args.out,
                            lockstep=not args.realtime, gui=args.gui, seed=args.seed, time_limit_s=args.time_limit,
                            allowed_senders=frozenset(args.allow_sender) if args.allow_sender else None,
                            signing_key=key, parent_pid=args.parent_pid,
                            **({} if args.spin_wait_us is None else {"spin_wait_s": args.spin_wait_us * 1e-6}))
    except OSError as e:  # the port is taken (or not ours), or the output directory cannot be written
        if e.errno not in (errno.EADDRINUSE, errno.EADDRNOTAVAIL, errno.EACCES) and e.filename is None:
            raise
        where = e.filename if e.filename is not None else f"--bind {args.bind[0]}:{args.bind[1]}"
        print(f"sitl-shim: {where}: {e.strerror or e}", file=sys.stderr)
        return 2
    install_signal_handlers(runner)
    print(json.dumps({"event": "ready", "port": runner.port, "lockstep": not args.realtime}), flush=True)
    stats = runner.run()
    print(json.dumps({"event": "exit", "reason": stats.reason, "sim_time_s": round(stats.sim_time_s, 4),
                      "wall_time_s": round(stats.wall_time_s, 4), "lockstep_timeouts": stats.lockstep_timeouts,
                      "lockstep_resends": stats.lockstep_resends,
                      "link_stats": runner.link_stats()}),
          flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
