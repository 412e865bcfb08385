"""STABILIZE command law and exit test: signs, bounds, bumpless start, NaN handling."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from companion.config import StabilizeConfig, load_vehicle
from companion.modes.interface import ModeInputs
from companion.modes.shaper import KinState
from companion.control.force import attitude_from_force
from companion.modes.stabilize import Stabilizer
from companion.maths.rotations import q_from_euler, q_to_euler, tilt_rad
from companion.types import AttitudeCommand
from companion.maths.vehicle import GRAVITY_M_S2, thrust_curve

ROOT = Path(__file__).resolve().parents[1]
VEH = load_vehicle(ROOT / "config/x8_coaxial.yaml")
W = VEH.mass_kg * GRAVITY_M_S2


V0 = (0.0, 0.0, 0.0)


def law(s: Stabilizer, t: float, dt: float, p, v, q):
    """STABILIZE's command through the mode interface."""
    return s.update(t, ModeInputs(dt, p, v, q, V0)).command


def make(prev_thrust: float = W, cfg: StabilizeConfig | None = None, yaw: float = 0.3) -> Stabilizer:
    s = Stabilizer(VEH, cfg or StabilizeConfig(), thrust_curve(VEH))
    prev = AttitudeCommand((1.0, 0.0, 0.0, 0.0), thrust_curve(VEH).normalized(prev_thrust), prev_thrust, 0.0)
    s.activate(0.0, KinState((0.0, 0.0, -1.5), V0, q_from_euler(0.0, 0.0, yaw)), prev)
    return s


def test_attitude_from_force_level_and_tilted() -> None:
    q = attitude_from_force((0.0, 0.0, -W), 0.7)
    r, p, y = q_to_euler(q)
    assert abs(r) < 1e-9 and abs(p) < 1e-9 and y == pytest.approx(0.7)
    # force toward north (accelerate north): nose down = negative pitch in NED/FRD
    r, p, y = q_to_euler(attitude_from_force((0.3 * W, 0.0, -W), 0.0))
    assert p < 0.0 and abs(r) < 1e-9


def test_levels_a_tilted_vehicle_and_holds_altitude() -> None:
    s = make()
    q_tilted = q_from_euler(math.radians(25), math.radians(-10), 0.3)
    cmd = law(s, 0.004, 0.004, (0.0, 0.0, -1.5), (0.0, 0.0, 0.0), q_tilted)
    assert tilt_rad(cmd.q_ned_frd) < 1e-6  # commands level at once
    # below the hold altitude -> more thrust than weight (after the blend), above -> less
    low = make()
    high = make()
    for k in range(100):
        c_low = law(low, 0.004 * k, 0.004, (0.0, 0.0, -1.2), (0.0, 0.0, 0.0), q_from_euler(0, 0, 0.3))
        c_high = law(high, 0.004 * k, 0.004, (0.0, 0.0, -1.8), (0.0, 0.0, 0.0), q_from_euler(0, 0, 0.3))
    assert c_low.thrust_n > W > c_high.thrust_n


def test_velocity_damping_is_tilt_bounded() -> None:
    cfg = StabilizeConfig()
    s = make(cfg=cfg)
    cmd = law(s, 0.004, 0.004, (0.0, 0.0, -1.5), (-20.0, 0.0, 0.0), q_from_euler(0, 0, 0.3))  # flying south fast
    assert tilt_rad(cmd.q_ned_frd) <= cfg.max_tilt_rad + 1e-9
    assert q_to_euler(cmd.q_ned_frd)[1] < 0.0  # brake a southward velocity: accelerate north, nose down


def test_bumpless_thrust_and_bounded_yaw_rate() -> None:
    cfg = StabilizeConfig()
    s = make(prev_thrust=0.6 * W, cfg=cfg, yaw=0.0)
    cmd = law(s, 0.004, 0.004, (0.0, 0.0, -1.5), (0.0, 0.0, 0.0), q_from_euler(0.0, 0.0, 0.0))
    assert abs(cmd.thrust_n - 0.6 * W) < 0.15 * W  # starts near the previous command
    # the vehicle is spun to 90 deg yaw by the impact: the yaw demand follows at max_yaw_rate
    yaws = []
    for k in range(1, 51):
        c = law(s, 0.004 * k, 0.004, (0.0, 0.0, -1.5), (0.0, 0.0, 0.0), q_from_euler(0.0, 0.0, math.pi / 2))
        yaws.append(q_to_euler(c.q_ned_frd)[2])
    rates = [(b - a) / 0.004 for a, b in zip(yaws, yaws[1:])]
    assert max(abs(r) for r in rates) <= cfg.max_yaw_rate_rad_s + 1e-6
    assert yaws[-1] > 0.0


def test_exit_needs_tilt_and_rate_held_for_t_min() -> None:
    cfg = StabilizeConfig()
    s = make(cfg=cfg)
    level = q_from_euler(0, 0, 0.3)
    assert not s.stable(0.0, q_from_euler(math.radians(8), 0, 0.3), (0, 0, 0))
    assert not s.stable(0.1, level, (math.radians(15), 0.0, 0.0))  # roll rate over eps_rate
    assert not s.stable(0.1, level, (0.0, -math.radians(12), 0.0))  # pitch rate
    assert not s.stable(0.1, level, (0.0, 0.0, -1.2 * cfg.max_yaw_rate_rad_s))  # faster than the yaw demand moves
    t = 0.2
    while t < 0.2 + cfg.t_min_s - 0.01:
        assert not s.stable(t, level, (0.0, 0.0, 0.0))
        t += 0.004
    assert s.stable(0.2 + cfg.t_min_s + 0.004, level, (0.0, 0.0, 0.0))
    # a disturbance restarts the clock
    assert not s.stable(1.0, q_from_euler(math.radians(6), 0, 0.3), (0, 0, 0))


def test_a_level_vehicle_still_turning_slower_than_the_yaw_demand_moves_is_stable() -> None:
    """A cage hit off its centre spins a vehicle of little yaw authority: level, with roll and pitch rates
    within eps_rate, a yaw rate up to max_yaw_rate (what the yaw demand follows) does not hold STABILIZE;
    the same rate about a horizontal axis does."""
    cfg = StabilizeConfig()
    assert cfg.max_yaw_rate_rad_s > cfg.eps_rate_rad_s
    s = make(cfg=cfg)
    level = q_from_euler(0, 0, 0.3)
    turning = (0.0, 0.0, 0.9 * cfg.max_yaw_rate_rad_s)
    t = 0.0
    while t < cfg.t_min_s + 0.01:
        done = s.stable(t, level, turning)
        t += 0.004
    assert done
    s = make(cfg=cfg)
    t = 0.0
    while t < cfg.t_min_s + 0.01:
        assert not s.stable(t, level, (0.0, 0.9 * cfg.max_yaw_rate_rad_s, 0.0))
        t += 0.004


def test_nan_gives_no_command() -> None:
    s = make()
    assert law(s, 0.004, 0.004, (math.nan, 0.0, -1.5), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)) is None


def test_wind_is_counteracted_and_stable_is_judged_from_the_wind_equilibrium() -> None:
    """A 0.15 m g wind force toward east (d_ned, the external force): STABILIZE leans west into it (roll
    negative, the thrust's horizontal part -d) and judges 'stable' on the tilt from that equilibrium."""
    cfg = StabilizeConfig()
    s = make(cfg=cfg, yaw=0.0)
    d = (0.0, 0.15 * W, 0.0)
    lean = math.atan(0.15)
    level = q_from_euler(0.0, 0.0, 0.0)
    cmd = s.update(0.004, ModeInputs(0.004, (0.0, 0.0, -1.5), V0, level, V0, dist_ned=d)).command
    roll = q_to_euler(cmd.q_ned_frd)[0]
    assert roll == pytest.approx(-lean, abs=0.01)  # right side up: force toward west
    leaning = q_from_euler(-lean, 0.0, 0.0)
    assert s.tilt_from_equilibrium(leaning) == pytest.approx(0.0, abs=1e-9)
    assert s.tilt_from_equilibrium(level) == pytest.approx(lean, abs=1e-9)
    t = 0.008
    while t < 0.008 + cfg.t_min_s + 0.01:
        s.update(t, ModeInputs(0.004, (0.0, 0.0, -1.5), V0, leaning, V0, dist_ned=d))
        t += 0.004
    assert s.stable(t, leaning, V0) and not s.stable(t + 0.004, level, V0)


def test_a_huge_or_nan_wind_is_capped_or_ignored() -> None:
    s = make(yaw=0.0)
    cmd = s.update(0.004, ModeInputs(0.004, (0.0, 0.0, -1.5), V0, (1.0, 0.0, 0.0, 0.0), V0,
                                     dist_ned=(5.0 * W, 0.0, 0.0))).command
    assert tilt_rad(cmd.q_ned_frd) <= math.radians(25.0) + math.radians(2.0)
    cmd = s.update(0.008, ModeInputs(0.004, (0.0, 0.0, -1.5), V0, (1.0, 0.0, 0.0, 0.0), V0,
                                     dist_ned=(math.nan, 0.0, 0.0))).command
    assert cmd is not None and all(math.isfinite(x) for x in cmd.q_ned_frd)


def test_tipped_far_off_its_attitude_the_vehicle_keeps_hover_thrust_and_inverted_none() -> None:
    """An obstacle below tips the vehicle and lifts it: far (> 20 deg) off the commanded attitude the thrust
    does not drop under the hover value (PX4's allocator without airmode takes roll and pitch authority
    from the collective), while the same bounce up, level, is answered by less thrust than the weight. Upside
    down nothing is pushed (the projection on body z is negative)."""
    above, rising = (0.0, 0.0, -1.8), (0.0, 0.0, -0.5)
    tipped, level = make(), make()
    for k in range(1, 100):
        c_tip = law(tipped, 0.004 * k, 0.004, above, rising, q_from_euler(math.radians(35), 0.0, 0.3))
        c_lvl = law(level, 0.004 * k, 0.004, above, rising, q_from_euler(0.0, 0.0, 0.3))
    assert c_lvl.thrust_n < 0.7 * W  # the altitude PD pulls a level vehicle back down
    assert c_tip.thrust_n >= W * (1.0 - 1e-6)  # not under hover while 35 deg off
    assert c_tip.thrust_norm <= 1.0
    upside = make()
    for k in range(1, 100):
        c_up = law(upside, 0.004 * k, 0.004, above, rising, q_from_euler(math.radians(120), 0.0, 0.3))
    assert c_up.thrust_n < 0.01 * W


def test_drifting_in_a_gust_the_vehicle_that_follows_its_command_is_stable() -> None:
    """A gust the learned wind does not hold drifts the vehicle at 0.8 m/s: STABILIZE's velocity damping tilts the
    command, and a vehicle at that attitude (rates small) is stable, while one level (off its command by the damping
    tilt) is not; the judgement does not wait for the drift to end (seed 1's r210 ran into the timeout so)."""
    cfg = StabilizeConfig()
    s = make(cfg=cfg, yaw=0.0)
    v = (0.8, 0.0, 0.0)
    level = q_from_euler(0.0, 0.0, 0.0)
    cmd = s.update(0.004, ModeInputs(0.004, (0.0, 0.0, -1.5), v, level, V0)).command
    lean = tilt_rad(cmd.q_ned_frd)
    assert lean > cfg.eps_tilt_rad  # the damping's tilt: more than eps_tilt off level
    t, done_follow = 0.008, False
    while t < 0.008 + cfg.t_min_s + 0.02:
        s.update(t, ModeInputs(0.004, (0.0, 0.0, -1.5), v, cmd.q_ned_frd, V0))
        done_follow = s.stable(t, cmd.q_ned_frd, V0)
        t += 0.004
    assert done_follow
    s = make(cfg=cfg, yaw=0.0)
    t = 0.004
    while t < 0.004 + cfg.t_min_s + 0.02:
        s.update(t, ModeInputs(0.004, (0.0, 0.0, -1.5), v, level, V0))
        assert not s.stable(t, level, V0)
        t += 0.004


def test_the_thesis_bounds_first_then_the_relaxed_ones() -> None:
    """For ``relax_after_s`` after the activation the exit test is the thesis's (level within eps_tilt of the wind's
    equilibrium, |omega| < eps_rate): a level vehicle yawing at 0.9 max_yaw_rate is not stable then, and is once the
    test has relaxed; one yawing within eps_rate is stable from the start. The manager relaxes it at half its timeout."""
    from companion.config import CompanionConfig
    from companion.config import Mission, Waypoint
    from companion.modes.manager import ModeManager, STABILIZE_STRICT_FRAC
    cfg = StabilizeConfig()
    relax = 2.0

    def first_stable(yaw_rate: float) -> float | None:
        s = Stabilizer(VEH, cfg, thrust_curve(VEH), relax_after_s=relax)
        s.activate(0.0, KinState((0.0, 0.0, -1.5), V0, q_from_euler(0.0, 0.0, 0.3)), None)
        t = 0.0
        while t < 2 * relax:
            if s.stable(t, q_from_euler(0.0, 0.0, 0.3), (0.0, 0.0, yaw_rate)):
                return t
            t += 0.004
        return None

    t_fast = first_stable(0.9 * cfg.max_yaw_rate_rad_s)
    assert t_fast is not None and relax + cfg.t_min_s - 0.01 <= t_fast <= relax + cfg.t_min_s + 0.01
    t_slow = first_stable(0.5 * cfg.eps_rate_rad_s)
    assert t_slow is not None and t_slow <= cfg.t_min_s + 0.01
    cc = CompanionConfig()
    mission = Mission(contact_policy="slide", waypoints=[Waypoint(position_m=(0.0, 0.0, -1.5), speed_m_s=1.0),
                                                         Waypoint(position_m=(6.0, 0.0, -1.5), speed_m_s=1.0)])
    mgr = ModeManager(VEH, mission, cc)
    assert mgr.stabilizer.relax_after_s == pytest.approx(STABILIZE_STRICT_FRAC * cc.pipeline.stabilize_timeout_s)
    assert 0.0 < mgr.stabilizer.relax_after_s + cfg.t_min_s < cc.pipeline.stabilize_timeout_s
