"""Impulses PX4 itself reports: the judge of a contact detection against PX4 SITL (test and benchmark helper).

PX4 SITL (SIH, lockstep) sometimes injects an impulse no obstacle explains: for one or two samples
its HIGHRES_IMU reads a lateral specific force of 2-15 g (PX4 may flag accelerometer clipping), the
gyro sometimes jumps to zero, and EKF2's velocity (LOCAL_POSITION_NED) steps by 0.2-1.2 m/s. Seen
in most PX4 SITL flights of this project (benchmarks, tests), about one per 90 s of flight, most
below the companion's threshold. A companion that reports a contact there is right to: the
autopilot's own sensors and estimate show the hit. Against PX4 there is no simulator ground truth,
so a detection is judged by what PX4 reports (README, "Honest metrics"), never by the companion's
beliefs:

* *PX4 reported an impulse* at time t when both of PX4's sources agree: a HIGHRES_IMU sample whose
  body-horizontal specific force exceeds what the rotors can make (a flat multirotor's thrust has no
  body-horizontal part: only drag, ``drag_1_s`` x the speed, plus ``noise_sigmas`` x the
  accelerometer noise ``acc_sigma_m_s2``), and a step of EKF2's velocity across it of at least
  ``dv_min_m_s`` (its sample-to-sample noise is ~0.02 m/s).
* A contact detection within ``window_s`` of such an impulse is *explained by PX4*; any other
  detection in a flight without obstacles is a false contact.
"""

from __future__ import annotations

import bisect
import math
import os
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

# PX4 SIH quadx defaults (../shared/px4-sitl/README.md): SIH_KDV 1.0 N/(m/s) on SIH_MASS 1.0 kg; SIH's
# accelerometer noise is 0.5 / 1.7 / 1.4 m/s^2 (x / y / z) per sample
SIH_DRAG_1_S = 1.0
SIH_ACC_SIGMA_M_S2 = 1.7


def px4_impulses(tlog: Path, drag_1_s: float = SIH_DRAG_1_S, acc_sigma_m_s2: float = SIH_ACC_SIGMA_M_S2,
                 noise_sigmas: float = 6.0, dv_min_m_s: float = 0.15) -> list[dict]:
    """Impulses PX4 reported in a flight's mavlink.tlog: [{t_s, lateral_m_s2, limit_m_s2, dv_m_s}]."""
    m = mavutil.mavlink_connection(str(tlog))
    imu: list[tuple[float, float]] = []  # (t, body-horizontal specific force)
    t_v: list[float] = []
    vel: list[tuple[float, float, float]] = []
    while True:
        msg = m.recv_match(type=["HIGHRES_IMU", "LOCAL_POSITION_NED"])
        if msg is None:
            break
        if msg.get_type() == "HIGHRES_IMU":
            imu.append((msg.time_usec * 1e-6, math.hypot(msg.xacc, msg.yacc)))
        else:
            t = msg.time_boot_ms * 1e-3
            if not t_v or t > t_v[-1]:
                t_v.append(t)
                vel.append((msg.vx, msg.vy, msg.vz))
    out: list[dict] = []
    for t, lat in imu:
        if out and t - out[-1]["t_s"] < 0.05:  # one impulse, several samples
            continue
        i = bisect.bisect_left(t_v, t - 0.004) - 1  # last estimate before the sample
        j = bisect.bisect_left(t_v, t + 0.008)  # first estimate after it
        if i < 0 or j >= len(t_v) or t_v[j] - t_v[i] > 0.1:
            continue
        speed = math.sqrt(sum(x * x for x in vel[i]))
        limit = drag_1_s * speed + noise_sigmas * acc_sigma_m_s2
        if lat <= limit:
            continue
        dv = math.dist(vel[i], vel[j])
        if dv >= dv_min_m_s:
            out.append({"t_s": round(t, 3), "lateral_m_s2": round(lat, 1), "limit_m_s2": round(limit, 1),
                        "dv_m_s": round(dv, 3)})
    return out


def explained(contact_t_s: float, impulses: list[dict], window_s: float = 0.03) -> bool:
    return any(abs(contact_t_s - i["t_s"]) <= window_s for i in impulses)


def judge(run_dir: Path) -> dict:
    """A flight's contact detections against PX4's impulses: counts, and the times of the unexplained ones."""
    import json

    imp = px4_impulses(run_dir / "mavlink.tlog")
    ev = run_dir / "events.jsonl"
    contacts = [json.loads(x)["t_fc_s"] for x in ev.read_text().splitlines() if '"kind":"contact"' in x] \
        if ev.exists() else []
    unexplained = [round(t, 3) for t in contacts if not explained(t, imp)]
    return {"px4_impulses": len(imp), "contacts": len(contacts), "contacts_explained_by_px4": len(contacts) - len(unexplained),
            "false_contacts": len(unexplained), "false_contact_t_s": unexplained, "impulses": imp}


if __name__ == "__main__":  # python tests/px4_impulses.py RUN_DIR...
    import sys

    for d in sys.argv[1:]:
        j = judge(Path(d))
        print(f"{d}: {j['px4_impulses']} impulses reported by PX4, {j['contacts']} contacts, "
              f"{j['false_contacts']} unexplained {j['false_contact_t_s'] or ''}")
