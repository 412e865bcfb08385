"""Why an APPROACH took as long as it did: fly one scenario (as ``companion sim``) with APPROACH traced.

    python tests/approach_trace.py SCENARIO [--config FILE] [--seed N] [--out DIR] [--json]

For every APPROACH activation it prints the start, the first touch, how it ended (ready, passed,
no_contact, or left by the mode manager), when each readiness condition last became true (touching,
the kinematic wall line when there is no moment estimate, ``sum w dt > W_min``, the yaw within
``yaw_align`` of the wall yaw, the yaw rate, the tangential speed), and, from the simulator's ground
truth, how long APPROACH held itself touching while no obstacle touched the cage ("phantom": a gust
taken for the wall; it feeds the wall yaw and the kinematic wall line). A scenario the suites fly with a
companion file (``companion_config:`` in the suite, e.g. the PX4-rate ones) needs it given with ``--config``.

Evaluation only: it wraps two of the flight code's methods for the run; the flight code does not know it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.cli import main as companion_main  # noqa: E402
from companion.maths.rotations import wrap_pi  # noqa: E402
from companion.modes import approach as approach_mod  # noqa: E402

CONDITIONS = ("touching", "kin_line", "weight", "yaw", "yaw_rate", "v_t")
CONTACT_WINDOW_S = 0.05  # a touching sample counts as true when an obstacle touched the cage within this


def readiness(a, yaw: float, wy: float | None, omega_z: float, v_t: float) -> dict[str, bool]:
    """The conditions of ``Approach._update_status``'s ``ready``, one by one."""
    c = a.cfg
    kin_wait = not a.moment_ok and c.kinematic_normal and a.kin_normal is None
    return {"touching": a.touching, "kin_line": not kin_wait, "weight": a.mean.total_weight > a.w_min,
            "yaw": wy is not None and abs(wrap_pi(yaw - wy)) < c.yaw_align_rad,
            "yaw_rate": abs(omega_z) < c.yaw_rate_align_rad_s, "v_t": a.s * v_t > c.alpha_v * c.v_tan_m_s}


class Tracer:
    def __init__(self) -> None:
        self.records: list[dict] = []
        self._cur: dict | None = None

    def install(self) -> None:
        orig_activate, orig_status = approach_mod.Approach.activate, approach_mod.Approach._update_status
        tracer = self

        def activate(a, t, *args, **kwargs):
            ok = orig_activate(a, t, *args, **kwargs)
            tracer._cur = {"t_start": t, "face": a.face, "t_touch": None, "t_end": None, "end": None,
                           "moment": None, "last_true": {}, "prev": {}, "touch_samples": []}
            tracer.records.append(tracer._cur)
            return ok

        def update_status(a, t, p_ned, n_xy, yaw, wy, omega_frd, v_t, f=None):
            orig_status(a, t, p_ned, n_xy, yaw, wy, omega_frd, v_t, f)
            r = tracer._cur
            if r is None or r["end"] is not None:
                return
            r["moment"] = a.moment_ok if r["moment"] is None else (r["moment"] and a.moment_ok)
            if a.touching:
                r["touch_samples"].append(t)
                if r["t_touch"] is None:
                    r["t_touch"] = t
            for k, v in readiness(a, yaw, wy, omega_frd[2], v_t).items():
                if v and not r["prev"].get(k, False):
                    r["last_true"][k] = t
                r["prev"][k] = v
            r["t_last"] = t
            if a.status in ("ready", "passed", "no_contact"):
                r["end"], r["t_end"] = a.status, t

        approach_mod.Approach.activate = activate
        approach_mod.Approach._update_status = update_status


def true_contact_times(out: Path) -> np.ndarray | None:
    """Times (s) of the ground-truth samples with any obstacle but the floor touching the cage."""
    meta, data = out / "groundtruth.json", out / "groundtruth.f64"
    if not (meta.is_file() and data.is_file()):
        return None
    cols = json.loads(meta.read_text())["columns"]
    a = np.fromfile(data).reshape(-1, len(cols))
    idx = [i for i, k in enumerate(cols) if k.endswith(".in_contact") and not k.startswith("floor")]
    if not idx:
        return np.empty(0)
    return a[a[:, idx].max(axis=1) > 0.0, 0]


def summarize(records: list[dict], contact_t: np.ndarray | None) -> list[dict]:
    rows = []
    for r in records:
        t0 = r["t_start"]
        end = r["end"] or "left"
        t_end = r["t_end"] if r["t_end"] is not None else r.get("t_last", t0)
        ts = np.asarray(r["touch_samples"])
        dt = float(np.median(np.diff(ts))) if len(ts) > 1 else 0.0
        phantom = None
        if contact_t is not None and len(ts):
            if len(contact_t):
                j = np.clip(np.searchsorted(contact_t, ts), 1, len(contact_t) - 1)
                near = np.minimum(np.abs(contact_t[j] - ts), np.abs(contact_t[j - 1] - ts)) <= CONTACT_WINDOW_S
            else:
                near = np.zeros(len(ts), dtype=bool)
            phantom = round(float((~near).sum()) * dt, 2)
        t_touch = r["t_touch"]
        base = t_touch if t_touch is not None else t0
        rows.append({"t_start_s": round(t0, 2), "face": r["face"], "moment": bool(r["moment"]), "end": end,
                     "duration_s": round(t_end - t0, 2),
                     "to_touch_s": None if t_touch is None else round(t_touch - t0, 2),
                     "touching_s": round(len(ts) * dt, 2), "phantom_touching_s": phantom,
                     "last_true_after_touch_s": {k: round(r["last_true"][k] - base, 2)
                                                 for k in CONDITIONS if k in r["last_true"]}})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--out", help="run directory (default runs/approach_trace/<scenario name>)")
    ap.add_argument("--config", help="companion settings, as companion sim's --config")
    ap.add_argument("--seed", type=int)
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else ROOT / "runs" / "approach_trace" / Path(args.scenario).stem
    sim = ["sim", args.scenario, "--out", str(out), "--quiet"]
    if args.config:
        sim += ["--config", args.config]
    if args.seed is not None:
        sim += ["--seed", str(args.seed)]
    tracer = Tracer()
    tracer.install()
    rc = companion_main(sim)
    rows = summarize(tracer.records, true_contact_times(out))
    (out / "approach_trace.json").write_text(json.dumps(rows, indent=1))
    report = json.loads((out / "report.json").read_text()) if (out / "report.json").is_file() else {}
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print(f"{Path(args.scenario).stem}: success {report.get('success')}, {len(rows)} APPROACH activation(s); "
              f"rows in {out / 'approach_trace.json'}")
        for r in rows:
            lt = " ".join(f"{k} +{v:.2f}" for k, v in sorted(r["last_true_after_touch_s"].items(), key=lambda kv: kv[1]))
            touch = "never touched" if r["to_touch_s"] is None else f"touch +{r['to_touch_s']:.2f} s"
            ph = "" if r["phantom_touching_s"] is None else f", {r['phantom_touching_s']:.2f} s of it phantom"
            print(f"  t {r['t_start_s']:7.2f}  {r['end']:10s} after {r['duration_s']:5.2f} s, {touch}, "
                  f"touching {r['touching_s']:.2f} s{ph}; moment {'yes' if r['moment'] else 'no'}, face {r['face']}")
            print(f"      last became true after the first touch: {lt}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
