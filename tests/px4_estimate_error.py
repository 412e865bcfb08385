"""How far PX4's own estimate (EKF2) is from the truth on PX4 SITL: the basis of the shim's estimate
error model for the PX4 missions (``sim.sensors.position_error`` in missions/px4/*.yaml).

Reads ULogs of PX4 SITL flights (``PX4_WORK=DIR ../shared/px4-sitl/px4-sih`` keeps them; SIH logs its
ground truth as vehicle_local_position_groundtruth) and reports, over the time in the air (from 5 s
after lift-off to 3 s before touchdown), the error of vehicle_local_position against the ground truth
per axis: rms (bias included: over one flight EKF2's error is a slow wander), std and the lag where its
autocorrelation falls to 1/e, for position and velocity; then pooled over all flights.

    pip install -e '.[px4]'      # pyulog
    python tests/px4_estimate_error.py [--detrend] LOG.ulg...

``--detrend`` removes a linear trend per flight and axis first (the stationary part, which the shim's
``position_error`` models; EKF2's z drifts at 0.01-0.03 m/s besides).
"""

from __future__ import annotations

import sys

import numpy as np
from pyulog import ULog


def _topic(u: ULog, name: str):
    for d in u.data_list:
        if d.name == name:
            return d.data
    raise KeyError(f"{name} not in the log")


def estimate_error(path: str) -> dict[str, np.ndarray]:
    u = ULog(path)
    e, g, land = (_topic(u, n) for n in ("vehicle_local_position", "vehicle_local_position_groundtruth",
                                         "vehicle_land_detected"))
    te, tg, tl = e["timestamp"] * 1e-6, g["timestamp"] * 1e-6, land["timestamp"] * 1e-6
    air = tl[land["landed"] == 0]
    if not len(air):
        raise ValueError(f"{path}: never in the air")
    t0 = air[0]
    down = tl[(land["landed"] == 1) & (tl > t0)]
    t1 = down[0] if len(down) else te[-1]
    m = (te > t0 + 5.0) & (te < t1 - 3.0)
    return {k: e[k][m] - np.interp(te[m], tg, g[k]) for k in ("x", "y", "z", "vx", "vy", "vz")} | {"t": te[m]}


def tau_1_e(x: np.ndarray, dt: float) -> float:
    x = x - x.mean()
    ac = np.correlate(x, x, "full")[len(x) - 1:]
    below = np.nonzero(ac < ac[0] * np.exp(-1.0))[0]
    return float(below[0] * dt) if len(below) else float("nan")


def main(argv: list[str]) -> int:
    detrend = "--detrend" in argv
    paths = [a for a in argv if a != "--detrend"]
    pooled: dict[str, list[float]] = {}
    for p in paths:
        r = estimate_error(p)
        dt = float(np.median(np.diff(r["t"])))
        if detrend:
            t = r["t"] - r["t"][0]
            for k in ("x", "y", "z", "vx", "vy", "vz"):
                r[k] = r[k] - np.polyval(np.polyfit(t, r[k], 1), t)
        line = []
        for k in ("x", "y", "z", "vx", "vy", "vz"):
            v = r[k]
            pooled.setdefault(k, []).append(float(np.mean(v * v)))
            pooled.setdefault(k + "_tau", []).append(tau_1_e(v, dt))
            line.append(f"{k} rms {np.sqrt(np.mean(v * v)):.3f} tau {tau_1_e(v, dt):.1f} s")
        print(f"{p}: {len(r['t'])} samples over {r['t'][-1] - r['t'][0]:.0f} s; " + ", ".join(line))
    rms = {k: float(np.sqrt(np.mean(v))) for k, v in pooled.items() if not k.endswith("_tau")}
    tau = {k: float(np.nanmedian(v)) for k, v in pooled.items() if k.endswith("_tau")}
    print(f"pooled over {len(paths)} flights{' (detrended)' if detrend else ''}: horizontal position rms {np.sqrt((rms['x'] ** 2 + rms['y'] ** 2) / 2):.3f} m "
          f"per axis, vertical {rms['z']:.3f} m; horizontal velocity rms {np.sqrt((rms['vx'] ** 2 + rms['vy'] ** 2) / 2):.3f} m/s "
          f"per axis, vertical {rms['vz']:.3f} m/s; median 1/e lags: position {np.median([tau['x_tau'], tau['y_tau']]):.1f} / "
          f"{tau['z_tau']:.1f} s, velocity {np.median([tau['vx_tau'], tau['vy_tau']]):.1f} / {tau['vz_tau']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
