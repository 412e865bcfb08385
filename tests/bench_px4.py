"""PX4 SITL (SIH) and the shim side by side: the same experiments, measured the same way.

Not a pytest test: a benchmark that starts PX4's own SITL (../shared/px4-sitl/px4-sih, instance 1)
and/or the shim (``python -m sitl_shim``, real time, PX4 SIH's quad ``config/px4_sih_quadx.yaml``,
no obstacles), drives each over pymavlink itself and writes a JSON summary.

Experiments (open loop in the outer loop: the bench streams fixed setpoints, nothing closes
position or altitude while a step runs):

* attitude steps in OFFBOARD: arm, NAV_TAKEOFF (param7 = HOME_POSITION altitude + height, which
  is AMSL on PX4 and also right on the shim, whose home altitude is 0), prestream
  SET_ATTITUDE_TARGET (type_mask 7: attitude + thrust) for 1.2 s, DO_SET_MODE OFFBOARD, hover
  level at the hover thrust m g / T_max of the vehicle file, then a doublet on one axis
  (+step for 1.5 s, -step for 1.5 s, level), back to AUTO.LOITER between axes. Roll, pitch and
  yaw each; figures on the first edge (0 -> +step): 10-90 % rise time, overshoot, 5 % (of the
  step, at least 0.5 deg) settling time, from ATTITUDE_QUATERNION;
* a collective-thrust step (+0.1 for 1 s, then -0.1 for 1 s): vertical acceleration from
  HIGHRES_IMU (z specific force + g, FRD, level) and from the slope of LOCAL_POSITION_NED vz;
* the take-off (NAV_TAKEOFF, 5 m) as an altitude step in AUTO on both, and on PX4 also DO_REPOSITION (param7 AMSL, lat/lon NaN = here) +2 m: rise, overshoot,
  settling of LOCAL_POSITION_NED z;
* ``--missions``: hover, the 3 m square and the aggressive free flight flown by the companion
  (``companion run`` on PX4, ``companion sim`` on the shim) with the SIH vehicle: tracking max / rms
  of the companion's position input (PX4's LOCAL_POSITION_NED on PX4, the shim's reported position
  on the shim) against the companion's reference, both from its ticks.csv (MISSION phase).

Every figure on both sides comes from what the autopilot reports over MAVLink (PX4's own EKF2
estimate on PX4; the shim's reported telemetry on the shim), so both are measured the same way.

    PYTHONPATH=. python tests/bench_px4.py                # both, at real time -> runs/bench_px4/summary.json
    python tests/bench_px4.py --only shim --shim-root /tmp/old_checkout    # the shim of another tree
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PX4_BIN = Path("/work/shared/px4-sitl/px4-sih")
PX4_INSTANCE = 1  # instance 0 is for the companion engineer: UDP 14541 from 14581, system id 2
PX4_PORT = 14540 + PX4_INSTANCE
SHIM_PORT = 14651  # where the bench listens for the shim (away from PX4's ports)
VEHICLE = ROOT / "config" / "px4_sih_quadx.yaml"
G = 9.80665
PX4_PARAMS = ["MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P", "MC_YAW_WEIGHT", "MC_ROLLRATE_P", "MC_ROLLRATE_I",
              "MC_ROLLRATE_D", "MC_ROLLRATE_K", "MC_YAWRATE_P", "MC_YAWRATE_I", "MC_YAWRATE_D", "MC_RR_INT_LIM",
              "MC_YR_INT_LIM", "MC_ROLLRATE_MAX", "MC_YAWRATE_MAX", "MC_YAW_TQ_CUTOFF", "MC_AIRMODE", "IMU_GYRO_CUTOFF",
              "IMU_DGYRO_CUTOFF", "IMU_GYRO_RATEMAX", "IMU_INTEG_RATE", "SIH_MASS", "SIH_IXX", "SIH_IZZ", "SIH_T_MAX",
              "SIH_Q_MAX", "SIH_L_ROLL", "SIH_T_TAU", "SIH_KDV", "SIH_KDW", "MPC_THR_HOVER", "MPC_USE_HTE",
              "MPC_Z_VEL_MAX_UP", "MPC_TKO_SPEED", "MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_P_ACC", "MPC_Z_VEL_P_ACC"]
STEP_DEG = 10.0
COMPANION_ARGS: list[str] = []  # --config FILE for both sides (main's --config)
TAKEOFF_H_M = 5.0

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from px4_impulses import judge  # noqa: E402


# --------------------------------------------------------------------------- small math (the bench's own)


def q_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def euler_of(q) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def step_metrics(t: list[float], y: list[float], t0: float, y0: float, y1: float, t_end: float,
                 band_min: float = 0.0) -> dict:
    """Rise (10-90 %), overshoot (% of the step), settling (last exit from a 5 % band) of y after t0."""
    d = y1 - y0
    pts = [(ti - t0, (yi - y0) / d) for ti, yi in zip(t, y) if t0 <= ti <= t_end]
    if len(pts) < 5 or d == 0:
        return {"samples": len(pts)}
    t10 = next((ti for ti, r in pts if r >= 0.1), None)
    t90 = next((ti for ti, r in pts if r >= 0.9), None)
    peak = max(r for _, r in pts)
    band = max(0.05, band_min / abs(d))
    last_out = 0.0
    for ti, r in pts:
        if abs(r - 1.0) > band:
            last_out = ti
    final = sum(r for ti, r in pts[-max(3, len(pts) // 10):]) / max(3, len(pts) // 10)
    return {
        "rise_10_90_s": None if t10 is None or t90 is None else round(t90 - t10, 4),
        "delay_10pct_s": None if t10 is None else round(t10, 4),
        "overshoot_pct": round(100.0 * (peak - 1.0), 2),
        "settling_s": round(last_out, 3) if last_out < pts[-1][0] else None,
        "final_fraction": round(final, 4),
        "samples": len(pts),
    }


# --------------------------------------------------------------------------- driving an autopilot


class Autopilot:
    """One MAVLink peer (PX4 or the shim), polled from this thread; records telemetry in its time."""

    def __init__(self, port: int, name: str):
        self.name = name
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245, source_component=191,
                                            dialect="common")
        self.sys = 1
        self.t_ms = 0  # latest time_boot_ms heard
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.att: list[tuple[float, tuple]] = []
        self.imu: list[tuple[float, float]] = []
        self.pos: list[tuple[float, float, float]] = []
        self.acks: dict[int, int] = {}
        self.custom_mode = 0
        self.armed = False
        self.home_alt_m: float | None = None
        self.statustext: list[str] = []
        self.z = math.nan
        self.vz = math.nan
        self.recording = False
        self._next_hb = 0.0
        self.heard_autopilot = False

    def poll(self, seconds: float, sp=None, sp_hz: float = 100.0) -> None:
        end = time.monotonic() + seconds
        next_sp = time.monotonic()
        while True:
            now = time.monotonic()
            if now >= self._next_hb:  # a client heartbeat at 1 Hz (the shim waits for a client to speak)
                self.m.mav.heartbeat_send(18, 8, 0, 0, 4)
                self._next_hb = now + 1.0
            if sp is not None and now >= next_sp:
                q, thrust = sp
                self.m.mav.set_attitude_target_send(self.t_ms, self.sys, 1, 7, list(q), 0.0, 0.0, 0.0, thrust)
                next_sp = now + 1.0 / sp_hz
            msg = self.m.recv_match(blocking=False)
            if msg is None:
                if now >= end:
                    return
                time.sleep(0.0005)
                continue
            self._on(msg)

    def _on(self, msg) -> None:
        t = msg.get_type()
        if t == "HEARTBEAT":
            if msg.get_srcComponent() == 1 and msg.autopilot != 8:
                self.sys = msg.get_srcSystem()
                self.heard_autopilot = True
                self.custom_mode = msg.custom_mode
                self.armed = bool(msg.base_mode & 128)
        elif t == "ATTITUDE_QUATERNION":
            self.t_ms = max(self.t_ms, msg.time_boot_ms)
            self.q = (msg.q1, msg.q2, msg.q3, msg.q4)
            if self.recording:
                self.att.append((msg.time_boot_ms * 1e-3, self.q))
        elif t == "HIGHRES_IMU":
            if self.recording:
                self.imu.append((msg.time_usec * 1e-6, msg.zacc))
        elif t == "LOCAL_POSITION_NED":
            self.t_ms = max(self.t_ms, msg.time_boot_ms)
            self.z, self.vz = msg.z, msg.vz
            if self.recording:
                self.pos.append((msg.time_boot_ms * 1e-3, msg.z, msg.vz))
        elif t == "COMMAND_ACK":
            self.acks[msg.command] = msg.result
        elif t == "HOME_POSITION":
            self.home_alt_m = msg.altitude * 1e-3
        elif t == "STATUSTEXT":
            self.statustext.append(msg.text)

    def params(self, names: list[str]) -> dict:
        """PARAM_REQUEST_READ each name (the gains the autopilot really flies with); None if unanswered."""
        out = {}
        for n in names:
            val = None
            for _ in range(3):
                self.m.mav.param_request_read_send(self.sys, 1, n.encode(), -1)
                end = time.monotonic() + 0.5
                while time.monotonic() < end and val is None:
                    msg = self.m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
                    if msg is not None and msg.param_id == n:
                        val = msg.param_value
                        if msg.param_type in (1, 2, 3, 4, 5, 6):  # integer params arrive bit-cast in a float
                            import struct
                            val = struct.unpack("<i", struct.pack("<f", val))[0]
                if val is not None:
                    break
            out[n] = val
        return out

    def command(self, cmd: int, *params: float, wait_s: float = 3.0, sp=None) -> int | None:
        p = list(params) + [0.0] * (7 - len(params))
        self.acks.pop(cmd, None)
        self.m.mav.command_long_send(self.sys, 1, cmd, 0, *p)
        end = time.monotonic() + wait_s
        while time.monotonic() < end:
            self.poll(0.02, sp)
            if cmd in self.acks:
                return self.acks[cmd]
        return None

    @property
    def main_mode(self) -> int:
        return (self.custom_mode >> 16) & 0xFF

    @property
    def sub_mode(self) -> int:
        return (self.custom_mode >> 24) & 0xFF

    def close(self) -> None:
        self.m.close()


def _vehicle_hover_thrust() -> float:
    import yaml
    v = yaml.safe_load(VEHICLE.read_text())
    t_max = sum(r["k_f"] for r in v["rotors"]) * v["motor"]["max_speed_rad_s"] ** 2
    return v["mass_kg"] * G / t_max


def fly_experiments(ap: Autopilot, log) -> dict:
    out: dict = {"name": ap.name}
    t_wait = time.monotonic() + 60
    while not (ap.t_ms and ap.heard_autopilot) and time.monotonic() < t_wait:
        ap.poll(0.2)
    if ap.name == "px4":
        out["params"] = ap.params(PX4_PARAMS)
    for mid, hz in ((31, 250), (105, 250), (32, 50)):
        ap.command(511, mid, 1e6 / hz)
    ap.command(512, 242)  # HOME_POSITION
    ap.poll(0.5)
    # arm (PX4: TEMPORARILY_REJECTED until EKF2 has converged) and take off at once
    t_wait = time.monotonic() + 90
    while time.monotonic() < t_wait:
        r = ap.command(400, 1.0)
        if r == 0:
            break
        ap.poll(1.0)
    else:
        raise RuntimeError(f"{ap.name}: arming refused: {ap.statustext[-5:]}")
    if ap.home_alt_m is None:
        ap.command(512, 242)
        ap.poll(0.5)
    home = ap.home_alt_m or 0.0
    z_ground = ap.z
    ap.pos.clear()
    ap.recording = True
    t_to = ap.t_ms * 1e-3
    r = ap.command(22, 0, 0, 0, math.nan, math.nan, math.nan, home + TAKEOFF_H_M)
    log(f"{ap.name}: armed, takeoff to {home + TAKEOFF_H_M:.2f} m AMSL: ack {r}")
    t_wait = time.monotonic() + 40
    while time.monotonic() < t_wait and not (ap.z < -(TAKEOFF_H_M - 0.4) and abs(ap.vz) < 0.2):
        ap.poll(0.2)
    ap.poll(3.0)
    ap.recording = False
    # the take-off as an altitude step in AUTO (the same command on both): height above the ground estimate
    ts = [p[0] for p in ap.pos]
    out["takeoff_auto"] = {"height_m": TAKEOFF_H_M, "z_ground_m": round(z_ground, 3),
                           **step_metrics(ts, [-(p[1] - z_ground) for p in ap.pos], t_to, 0.0, TAKEOFF_H_M,
                                          ts[-1] if ts else t_to, band_min=0.1),
                           "max_climb_rate_m_s": round(max((-p[2] for p in ap.pos), default=math.nan), 3)}
    log(f"{ap.name}: takeoff: {out['takeoff_auto']}")
    log(f"{ap.name}: airborne z {ap.z:.2f} m, mode {ap.main_mode}/{ap.sub_mode}")
    u_h = _vehicle_hover_thrust()
    out["hover_thrust_norm"] = round(u_h, 4)
    step = math.radians(STEP_DEG)
    for axis in ("roll", "pitch", "yaw", "thrust"):
        yaw0 = euler_of(ap.q)[2]
        level = (q_euler(0.0, 0.0, yaw0), u_h)
        ap.poll(1.2, level)  # prestream
        r = ap.command(176, 1, 6, 0, sp=level)
        if r != 0:
            out[axis] = {"error": f"OFFBOARD refused ({r})"}
            continue
        ap.att.clear(), ap.imu.clear(), ap.pos.clear()
        ap.recording = True
        ap.poll(1.5, level)
        t0 = ap.t_ms * 1e-3
        if axis == "thrust":
            ap.poll(1.0, (level[0], u_h + 0.1))
            t1 = ap.t_ms * 1e-3
            ap.poll(1.0, (level[0], u_h - 0.1))
            ap.poll(0.5, level)
        else:
            e = {"roll": (step, 0.0, 0.0), "pitch": (0.0, step, 0.0), "yaw": (0.0, 0.0, step)}[axis]
            ap.poll(1.5, (q_euler(e[0], e[1], yaw0 + e[2]), u_h))
            t1 = ap.t_ms * 1e-3
            ap.poll(1.5, (q_euler(-e[0], -e[1], yaw0 - e[2]), u_h))
            ap.poll(1.0, level)
        ap.recording = False
        ap.command(176, 1, 4, 3)  # AUTO.LOITER
        out[axis] = analyse(axis, ap, t0, t1, step, yaw0, u_h)
        log(f"{ap.name}: {axis}: {out[axis]}")
        ap.poll(4.0)
    # altitude step in AUTO: DO_REPOSITION 2 m up, here
    ap.att.clear(), ap.imu.clear(), ap.pos.clear()
    ap.recording = True
    ap.poll(1.0)
    z0 = sum(p[1] for p in ap.pos[-20:]) / max(1, len(ap.pos[-20:])) if ap.pos else ap.z
    t0 = ap.t_ms * 1e-3
    r = ap.command(192, -1, 1, 0, math.nan, math.nan, math.nan, home + TAKEOFF_H_M + 2.0)
    if r == 0:
        ap.poll(10.0)
        ts = [p[0] for p in ap.pos]
        out["altitude_step_auto"] = {"step_m": 2.0, **step_metrics(ts, [-p[1] for p in ap.pos], t0, -z0, -z0 + 2.0,
                                                                      t0 + 10.0, band_min=0.1)}
    else:
        out["altitude_step_auto"] = {"error": f"DO_REPOSITION not accepted ({r})"}
    ap.recording = False
    log(f"{ap.name}: altitude: {out['altitude_step_auto']}")
    ap.command(176, 1, 4, 6)  # AUTO.LAND
    ap.poll(2.0)
    out["statustext_tail"] = ap.statustext[-8:]
    return out


def analyse(axis: str, ap: Autopilot, t0: float, t1: float, step: float, yaw0: float, u_h: float) -> dict:
    if axis == "thrust":
        # vertical acceleration (up positive) while the +0.1 step lasts, after 0.2 s of motor lag
        acc = [(t, -(zacc + G)) for t, zacc in ap.imu if t0 + 0.3 <= t <= t1]
        base = [-(zacc + G) for t, zacc in ap.imu if t0 - 1.0 <= t < t0]
        vz = [(t, v) for t, _, v in ap.pos if t0 + 0.3 <= t <= t1]
        slope = None
        if len(vz) >= 5:
            n = len(vz)
            mt = sum(t for t, _ in vz) / n
            mv = sum(v for _, v in vz) / n
            slope = -sum((t - mt) * (v - mv) for t, v in vz) / sum((t - mt) ** 2 for t, _ in vz)
        imu_mean = sum(a for _, a in acc) / len(acc) if acc else None
        base_mean = sum(base) / len(base) if base else None
        return {"thrust_step_norm": 0.1,
                "expected_up_acc_m_s2_no_drag": round(0.1 * G / u_h, 3),
                "imu_up_acc_m_s2": None if imu_mean is None else round(imu_mean, 3),
                "imu_up_acc_before_m_s2": None if base_mean is None else round(base_mean, 3),
                "vz_slope_up_acc_m_s2": None if slope is None else round(slope, 3),
                "imu_samples": len(acc)}
    i = {"roll": 0, "pitch": 1, "yaw": 2}[axis]
    ts = [t for t, _ in ap.att]
    ys = []
    for _, q in ap.att:
        a = euler_of(q)[i]
        ys.append(_wrap(a - yaw0) if axis == "yaw" else a)
    ys_deg = [math.degrees(v) for v in ys]
    pre = [v for t, v in zip(ts, ys_deg) if t0 - 0.5 <= t < t0]
    y0 = sum(pre) / len(pre) if pre else 0.0
    m = step_metrics(ts, ys_deg, t0, y0, y0 + math.degrees(step), t1, band_min=0.5)
    m["step_deg"] = STEP_DEG
    m["level_before_deg"] = round(y0, 3)
    return m


# --------------------------------------------------------------------------- the two sides


def run_px4(log, speed: float) -> dict:
    env = dict(os.environ, PX4_SIM_SPEED_FACTOR=str(speed))
    work = Path(tempfile.mkdtemp(prefix="bench_px4_"))
    env["PX4_WORK"] = str(work)
    proc = subprocess.Popen([str(PX4_BIN), "-i", str(PX4_INSTANCE)], stdout=open(work / "px4.log", "w"),
                            stderr=subprocess.STDOUT, env=env, start_new_session=True)
    ap = Autopilot(PX4_PORT, "px4")
    try:
        res = fly_experiments(ap, log)
        res["speed_factor"] = speed
        res["telemetry_source"] = "PX4 EKF2 estimate (ATTITUDE_QUATERNION, LOCAL_POSITION_NED) and HIGHRES_IMU"
        return res
    finally:
        ap.close()
        _stop(proc)
        shutil.rmtree(work, ignore_errors=True)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def shim_scenario(path: Path, vehicle: Path) -> None:
    path.write_text(
        "name: bench_px4\n"
        "description: PX4 SIH's quad, no obstacles (tests/bench_px4.py).\n"
        f"vehicle: {vehicle}\n"
        "start: {position_m: [0.0, 0.0], yaw_deg: 0}\n"
        "mission:\n  takeoff_altitude_m: 5.0\n  waypoints:\n    - {position_m: [0.0, 0.0, -5.0]}\n"
        # PX4 SITL runs its rate loop on each 250 Hz gyro sample (IMU_INTEG_RATE 250, SIH in lockstep)
        "sim:\n  time_limit_s: 600\n  seed: 1\n  inner_loop_hz: 250\n")


def run_shim(log, shim_root: Path) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="bench_px4_shim_"))
    scen = tmp / "bench_px4.yaml"
    shim_scenario(scen, shim_root / "config" / VEHICLE.name)  # that tree's vehicle file (its schema)
    env = dict(os.environ, PYTHONPATH=str(shim_root))
    proc = subprocess.Popen([sys.executable, "-m", "sitl_shim", str(scen), "--target", f"127.0.0.1:{SHIM_PORT}",
                             "--bind", "127.0.0.1:0", "--realtime"], cwd=str(shim_root), env=env,
                            stdout=subprocess.PIPE, stderr=open(tmp / "shim.err", "w"), start_new_session=True)
    ap = Autopilot(SHIM_PORT, "shim")
    try:
        line = proc.stdout.readline()
        log(f"shim: {line.strip()}")
        res = fly_experiments(ap, log)
        res["shim_root"] = str(shim_root)
        res["telemetry_source"] = "the shim's reported telemetry (ATTITUDE_QUATERNION, LOCAL_POSITION_NED, HIGHRES_IMU)"
        return res
    finally:
        ap.close()
        _stop(proc)
        shutil.rmtree(tmp, ignore_errors=True)


# --------------------------------------------------------------------------- missions (companion)

MISSIONS = ("px4/hover.yaml", "px4/square.yaml", "px4/aggressive.yaml")


def _mission_with_sih(src: Path, dst: Path) -> None:
    import yaml
    d = yaml.safe_load(src.read_text())
    d["vehicle"] = str(VEHICLE)
    d.pop("world", None)  # PX4 SIH has no obstacles: fly both without
    dst.write_text(yaml.safe_dump(d, sort_keys=False))


def tracking_from_ticks(ticks: Path) -> dict:
    import csv
    errs = []
    with open(ticks) as f:
        for row in csv.DictReader(f):
            if row["phase"] != "MISSION":
                continue
            e = math.dist([float(row[c]) for c in ("ref_p_ned_n_m", "ref_p_ned_e_m", "ref_p_ned_d_m")],
                          [float(row[c]) for c in ("meas_p_ned_n_m", "meas_p_ned_e_m", "meas_p_ned_d_m")])
            errs.append(e)
    if not errs:
        return {"error": "no MISSION ticks"}
    return {"max_tracking_m": round(max(errs), 4), "rms_tracking_m": round(math.sqrt(sum(e * e for e in errs) / len(errs)), 4),
            "mission_ticks": len(errs)}


def _aggregate(runs: list[dict]) -> dict:
    ok = [r for r in runs if "rms_tracking_m" in r]
    out: dict = {"runs": runs, "n_ok": len(ok)}
    if ok:
        out["rms_tracking_m_mean"] = round(sum(r["rms_tracking_m"] for r in ok) / len(ok), 4)
        out["max_tracking_m_max"] = round(max(r["max_tracking_m"] for r in ok), 4)
    return out


def run_missions(log, out_dir: Path, px4: bool, shim: bool, speed: float, names=MISSIONS, n_runs: int = 1) -> dict:
    res: dict = {}
    for name in names:
        stem = Path(name).stem
        per: dict = {"shim": [], "px4": []}
        for k in range(n_runs):
            r = _mission_once(log, out_dir, name, stem, k, px4, shim, speed)
            for side in ("shim", "px4"):
                if side in r:
                    per[side].append(r[side])
        res[stem] = {side: _aggregate(v) for side, v in per.items() if v}
        if "shim" in res[stem] and "px4" in res[stem] and res[stem]["px4"].get("rms_tracking_m_mean"):
            res[stem]["shim_rms_over_px4"] = round(res[stem]["shim"].get("rms_tracking_m_mean", math.nan)
                                                   / res[stem]["px4"]["rms_tracking_m_mean"], 3)
        log(f"mission {stem}: " + json.dumps({s: {k: v for k, v in d.items() if k != "runs"} if isinstance(d, dict) else d
                                              for s, d in res[stem].items()}))
    return res


def _mission_once(log, out_dir: Path, name: str, stem: str, k: int, px4: bool, shim: bool, speed: float) -> dict:
    companion = [str(Path(sys.executable).parent / "companion")]  # the console script (honours PYTHONPATH)
    scen = out_dir / f"sih_{stem}.yaml"
    _mission_with_sih(ROOT / "missions" / name, scen)
    r: dict = {}
    if shim:
        run = out_dir / f"shim_{stem}_{k + 1}"
        p = subprocess.run([*companion, "sim", str(scen), "--out", str(run), "--quiet", "--seed", str(k + 1), *COMPANION_ARGS],
                           cwd=str(ROOT), capture_output=True, text=True, timeout=900)
        r["shim"] = tracking_from_ticks(run / "ticks.csv") if (run / "ticks.csv").exists() else {"error": p.stderr[-400:]}
        rep = run / "report.json"
        if rep.exists():
            j = json.loads(rep.read_text())
            r["shim"]["ground_truth_max_tracking_m"] = j.get("max_tracking_error_m")
            r["shim"]["success"] = j.get("success")
    if px4:
        work = Path(tempfile.mkdtemp(prefix="bench_px4_m_"))
        env = dict(os.environ, PX4_SIM_SPEED_FACTOR=str(speed), PX4_WORK=str(work))
        proc = subprocess.Popen([str(PX4_BIN), "-i", str(PX4_INSTANCE)], stdout=open(work / "px4.log", "w"),
                                stderr=subprocess.STDOUT, env=env, start_new_session=True)
        run = out_dir / f"px4_{stem}_{k + 1}"
        try:
            cmd = [*companion, "run", str(scen), "--listen", f"127.0.0.1:{PX4_PORT}", "--out", str(run), *COMPANION_ARGS]
            if "--time-limit" in subprocess.run([*companion, "run", "--help"], capture_output=True, text=True).stdout:
                cmd += ["--time-limit", "200"]  # newer companions: stop after 200 s of FC time
            p = subprocess.run(cmd, cwd=str(ROOT), capture_output=True, text=True, timeout=400)
            r["px4"] = tracking_from_ticks(run / "ticks.csv") if (run / "ticks.csv").exists() else {"error": p.stderr[-400:]}
            r["px4"]["exit_code"] = p.returncode
            res_path = run / "result.json"
            if res_path.exists():
                j = json.loads(res_path.read_text())
                r["px4"]["final_phase"] = j.get("final_phase")
                r["px4"]["mission_completed"] = j.get("mission_completed")
            if (run / "mavlink.tlog").exists():  # detections judged by the impulses PX4 itself reported
                j = judge(run)
                r["px4"].update({k: j[k] for k in ("contacts", "px4_impulses", "contacts_explained_by_px4",
                                                   "false_contacts")})
        except subprocess.TimeoutExpired:
            r["px4"] = {"error": "companion run timed out"}
        finally:
            _stop(proc)
            shutil.rmtree(work, ignore_errors=True)
    if shim and "shim" in r:
        ev = out_dir / f"shim_{stem}_{k + 1}" / "events.jsonl"
        if ev.exists():
            r["shim"]["contacts"] = sum(1 for line in ev.read_text().splitlines() if '"kind":"contact"' in line)
    return r


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "bench_px4")
    ap.add_argument("--only", choices=("px4", "shim"), default=None)
    ap.add_argument("--shim-root", type=Path, default=ROOT, help="source tree whose sitl_shim to run (default: this one)")
    ap.add_argument("--speed", type=float, default=1.0, help="PX4_SIM_SPEED_FACTOR (measure at 1)")
    ap.add_argument("--missions", action="store_true", help="also fly the companion missions on both")
    ap.add_argument("--no-steps", action="store_true", help="skip the step experiments")
    ap.add_argument("--mission-names", nargs="+", default=list(MISSIONS), help="missions/*.yaml for --missions")
    ap.add_argument("--runs", type=int, default=3, help="runs per mission and side (shim seeds 1..N)")
    ap.add_argument("--config", type=Path, default=None, help="companion settings for both sides' missions")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.config is not None:
        COMPANION_ARGS[:] = ["--config", str(args.config.resolve())]
    px4, shim = args.only in (None, "px4"), args.only in (None, "shim")

    def log(s: str) -> None:
        print(f"[bench_px4] {s}", flush=True)

    summary: dict = {"vehicle": str(VEHICLE), "step_deg": STEP_DEG, "command": " ".join(sys.argv)}
    if not args.no_steps:
        if px4:
            summary["px4"] = run_px4(log, args.speed)
        if shim:
            summary["shim"] = run_shim(log, args.shim_root.resolve())
    if args.missions:
        summary["missions"] = run_missions(log, args.out, px4, shim, args.speed, args.mission_names, args.runs)
    path = args.out / "summary.json"
    path.write_text(json.dumps(summary, indent=1))
    log(f"summary: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
