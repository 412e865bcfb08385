"""Benchmark: the hold request's delay after the FC's last IMU sample over 20 injected outages
(issue 12 target: <= 100 ms), against the wall-paced fake PX4 of tests/test_app_fake_fc.py.

    python tests/bench_watchdog.py [--outages 20]
"""
import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_app_fake_fc import outage_experiment  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--outages", type=int, default=20)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        delays, events, _, _ = outage_experiment(Path(d), a.outages)
    rec = sum(e["kind"] == "recovered" for e in events)
    print(f"{a.outages} outages: hold request after the last IMU sample min {min(delays):.1f} / median "
          f"{statistics.median(delays):.1f} / max {max(delays):.1f} ms; {rec} recoveries")
    return 0 if max(delays) <= 100.0 and rec == a.outages else 1


if __name__ == "__main__":
    sys.exit(main())
