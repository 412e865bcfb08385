"""companion.types: the pure core's MAVLink numbers equal pymavlink's, and the core stays free of
pymavlink and the codec (a subprocess, so no other test's imports count)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from companion import types as T
from companion.io import codec as C  # noqa: F401  (sets MAVLINK20, registers ESC_STATUS)
from companion.io.mavlink_ext import MAVLink_esc_status_message
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

ROOT = Path(__file__).resolve().parents[1]
NUMBER_PREFIXES = ("MSG_ID_", "MAV_", "ESTIMATOR_", "PX4_MAIN_", "PX4_AUTO_")


def pymavlink_value(name: str) -> int:
    if name == "MSG_ID_ESC_STATUS":
        return MAVLink_esc_status_message.id
    if name.startswith("MSG_ID_"):
        return getattr(mavlink, "MAVLINK_" + name)
    if name.startswith("PX4_MAIN_"):
        return getattr(mavutil, "PX4_CUSTOM_MAIN_MODE_" + name[len("PX4_MAIN_"):])
    if name.startswith("PX4_AUTO_"):
        return getattr(mavutil, "PX4_CUSTOM_SUB_MODE_AUTO_" + name[len("PX4_AUTO_"):])
    return getattr(mavlink, name)


def test_every_mavlink_number_equals_pymavlinks():
    names = [n for n in dir(T) if n.startswith(NUMBER_PREFIXES) and isinstance(getattr(T, n), int)]
    assert len(names) > 50
    derived = {"ESTIMATOR_FLIGHT_FLAGS"}  # an OR of flags checked here
    for n in names:
        if n in derived:
            continue
        assert getattr(T, n) == pymavlink_value(n), n
    assert T.ESTIMATOR_FLIGHT_FLAGS == (mavlink.ESTIMATOR_ATTITUDE | mavlink.ESTIMATOR_VELOCITY_HORIZ
                                        | mavlink.ESTIMATOR_VELOCITY_VERT | mavlink.ESTIMATOR_POS_HORIZ_REL
                                        | mavlink.ESTIMATOR_POS_VERT_ABS)
    assert T.STATUSTEXT_MAX_CHARS == mavlink.MAVLink_statustext_message.array_lengths[1]


def test_flight_core_imports_neither_pymavlink_nor_the_codec():
    probe = ("import os, sys\n"
             "import companion.core, companion.telemetry, companion.types\n"
             "import companion.modes.manager, companion.modes.slide, companion.modes.stabilize\n"
             "import companion.contact.detector, companion.contact.impact, companion.contact.wallmap\n"
             "import companion.estimation.wrench, companion.estimation.kinematic_observer\n"
             "import companion.mission.sequencer, companion.mission.reference, companion.mission.watchdog\n"
             "bad = sorted(m for m in sys.modules if m.startswith(('pymavlink', 'companion.io', 'companion.evaluation',"
             " 'sitl_shim')))\n"
             "print(bad, os.environ.get('MAVLINK20'))\n")
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    env["PYTHONPATH"] = str(ROOT)
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[] None"
