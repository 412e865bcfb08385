"""PX4 SITL's own position hold, the reference for the companion's tracking on PX4 (benchmark,
not a test): arm, NAV_TAKEOFF to 1.5 m, then 30 s in AUTO.LOITER; PX4's estimate
(LOCAL_POSITION_NED) against its own setpoint (POSITION_TARGET_LOCAL_NED).

    python tests/bench_px4_hold.py          # ../shared/px4-sitl/px4-sih instance 5, speed factor 4
"""
import math
import os
import signal
import subprocess
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil
PX4_SIH = Path(__file__).resolve().parents[2] / "shared" / "px4-sitl" / "px4-sih"
inst = int(os.environ.get("BUMPFLY_PX4_INSTANCE", "5"))
env = dict(os.environ, PX4_SIM_SPEED_FACTOR="4")
proc = subprocess.Popen([str(PX4_SIH), "-i", str(inst)], stdout=subprocess.DEVNULL,
                        stderr=subprocess.STDOUT, env=env, start_new_session=True)
try:
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14540 + inst}", source_system=inst + 1, source_component=191)
    m.wait_heartbeat(timeout=30)
    home = None
    armed = False
    while not armed:
        m.mav.command_long_send(inst + 1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        t0 = time.time()
        while time.time() - t0 < 0.5:
            msg = m.recv_match(blocking=True, timeout=0.1)
            if msg is None:
                continue
            if msg.get_type() == "HOME_POSITION":
                home = msg
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.base_mode & 128:
                armed = True
    while home is None:
        m.mav.command_long_send(inst + 1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0)
        home = m.recv_match(type="HOME_POSITION", blocking=True, timeout=1)
    nan = float("nan")
    m.mav.command_long_send(inst + 1, 1, 22, 0, 0, 0, 0, nan, nan, nan, home.altitude / 1000 + 1.5)
    tgt = None
    loiter_t0 = None
    errs = []
    t_fc = 0
    while True:
        msg = m.recv_match(blocking=True, timeout=1)
        if msg is None:
            continue
        t = msg.get_type()
        if t == "HEARTBEAT" and msg.get_srcComponent() == 1:
            main, sub = msg.custom_mode >> 16 & 0xff, msg.custom_mode >> 24
            if (main, sub) == (4, 3) and loiter_t0 is None and t_fc > 0:
                loiter_t0 = t_fc
        elif t == "POSITION_TARGET_LOCAL_NED":
            tgt = msg
        elif t == "LOCAL_POSITION_NED":
            t_fc = msg.time_boot_ms / 1000
            if loiter_t0 is not None and t_fc > loiter_t0 + 5 and tgt is not None and math.isfinite(tgt.x):
                errs.append((math.hypot(msg.x - tgt.x, msg.y - tgt.y), abs(msg.z - tgt.z)))
            if loiter_t0 is not None and t_fc > loiter_t0 + 35:
                break
    h = [e[0] for e in errs]
    v = [e[1] for e in errs]

    def rms(a):
        return math.sqrt(sum(x * x for x in a) / len(a))

    print(f"PX4 AUTO.LOITER 30 s after a 1.5 m takeoff: estimate vs its setpoint, horizontal rms {rms(h):.3f} max {max(h):.3f} m, "
          f"vertical rms {rms(v):.3f} max {max(v):.3f} m, 3-D rms {math.sqrt(rms(h)**2 + rms(v)**2):.3f} m ({len(errs)} samples)")
finally:
    os.killpg(proc.pid, signal.SIGTERM)
    proc.wait(10)
