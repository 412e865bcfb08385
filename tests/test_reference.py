"""The mission reference's acceleration budget (companion.mission.reference.AccelBudget)."""

import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# AccelBudget: the reference never asks for more tilt than the budget (drag + own acceleration)


def _budget_vehicle(drag_lin: float):
    from companion.config import load_vehicle
    v = load_vehicle(ROOT / "config" / "px4_sih_quadx.yaml")
    return v.model_copy(update={"drag": v.drag.model_copy(update={"body_linear_n_per_m_s": (drag_lin, drag_lin, drag_lin)})})


def test_budget_caps_acceleration_to_the_tilt_left_after_drag():
    from companion.config import TrackingGains
    from companion.mission.reference import AccelBudget
    g = TrackingGains(max_tilt_deg=30.0, reference_tilt_fraction=0.8)
    b = AccelBudget.for_vehicle(_budget_vehicle(1.0), g)  # 1 kg: 1 m/s^2 per m/s
    a = b.accel_m_s2((1.0, 0.0, 0.0), 3.0, 4.0)
    assert a == pytest.approx(9.80665 * math.tan(math.radians(24.0)) - 3.0, rel=1e-9)
    # the cap holds whatever the direction in the horizontal plane, and is looser on a climbing segment
    s = math.sqrt(0.5)
    assert b.accel_m_s2((s, -s, 0.0), 3.0, 4.0) == pytest.approx(a, rel=1e-9)
    assert b.accel_m_s2((0.6, 0.0, -0.8), 3.0, 4.0) > a
    # purely vertical: the tilt budget does not apply; a mission within the budget is left exactly as it is
    assert b.accel_m_s2((0.0, 0.0, -1.0), 3.0, 4.0) == 4.0
    assert b.accel_m_s2((1.0, 0.0, 0.0), 0.5, 2.0) == 2.0
    # drag alone over the budget: the floor (a quarter of the mission's), never zero or negative
    assert b.accel_m_s2((1.0, 0.0, 0.0), 10.0, 4.0) == pytest.approx(1.0)


def test_budgeted_reference_stays_within_the_tilt_budget():
    from companion.config import Mission, TrackingGains
    from companion.mission.reference import AccelBudget, MissionReference
    g = TrackingGains(max_tilt_deg=30.0, reference_tilt_fraction=0.8)
    b = AccelBudget.for_vehicle(_budget_vehicle(1.0), g)
    m = Mission.model_validate({"takeoff_altitude_m": 1.5, "max_accel_m_s2": 4.0, "waypoints": [
        {"position_m": [8.0, 0.0, -1.5], "speed_m_s": 3.0}, {"position_m": [8.0, 6.0, -2.0], "speed_m_s": 3.0}]})
    free = MissionReference(m, (0.0, 0.0, -1.5), 0.0, 0.0)
    ref = MissionReference(m, (0.0, 0.0, -1.5), 0.0, 0.0, b)
    assert free.capped_segments == 0 and ref.capped_segments == 2
    assert ref.duration_s > free.duration_s
    worst = 0.0
    t = 0.0
    while t < ref.duration_s:
        s = ref.sample(t)
        ah = math.hypot(s.a_ned[0], s.a_ned[1])
        dh = math.hypot(s.v_ned[0], s.v_ned[1]) * 1.0
        worst = max(worst, math.degrees(math.atan2(ah + dh, 9.80665)))
        t += 0.01
    assert worst <= 24.0 + 1e-6
