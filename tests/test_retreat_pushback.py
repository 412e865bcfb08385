"""Session 23: RETREAT backing into an obstacle behind it (seed 2's r032: the X8 backed into a branch under its cage's
edge, the push integral and the disturbance learned as wind pushed it on harder and harder, and it rolled over). The
integral is held while a contact force pushes the vehicle back beyond the free-air noise, and what the pipeline learns
as wind in RETREAT against the retreat direction is bounded by the gusts and the drag model's error. Pure-core unit
tests (no simulator)."""

from __future__ import annotations

import pytest

from companion.config import CompanionConfig, Mission, RetreatConfig, Waypoint
from companion.estimation.wrench import WrenchEstimate
from companion.maths.rotations import q_rotate_inv
from companion.modes.interface import ContactMode, ModeInputs
from companion.modes.pipeline import RETREAT_LEARN_SIGMAS, ContactPipeline
from companion.modes.retreat import PUSH_BACK_SIGMAS, Retreat
from companion.modes.shaper import KinState
from companion.types import AttitudeCommand
from test_contact_noise import CURVE, DT, Q0, V0, VEH, W, Z  # the X8

N = (-1.0, 0.0)  # the first obstacle is north (+x) of the vehicle: the retreat goes south, -x
F_NOISE = 0.5  # N: the contact modes' free-air force std


def _est(f_ned, t: float = 0.0) -> WrenchEstimate:
    f = q_rotate_inv(Q0, f_ned)
    return WrenchEstimate(t, f, V0, f, V0, V0, W, "esc", True, True, True)


def _push_after(f_back_n: float, seconds: float = 3.0) -> float:
    """RETREAT held still 0.15 m short of its point (inside the integral's reach), a contact force ``f_back_n``
    pushing it back toward the first obstacle (+x); the commanded force along the retreat direction (N) at the end."""
    r = Retreat(VEH)
    c = RetreatConfig()
    # the retreat point is d_s from the contact point along n: start the vehicle 0.15 m short of it
    x = 0.4 - (r.d_s_m - 0.15)
    assert r.activate(0.0, KinState((x, 0.0, Z), V0, Q0), AttitudeCommand(Q0, CURVE.normalized(W), W, 0.0),
                      (0.4, 0.0), (N[0], N[1], 0.0))
    assert c.kp_pos_1_s * 0.15 < c.v_max_m_s  # near the point: the integral is on
    out = None
    t = 0.0
    while t < seconds:
        t += DT
        out = r.update(t, ModeInputs(DT, (x, 0.0, Z), V0, Q0, V0, _est((f_back_n, 0.0, 0.0), t), f_noise_n=F_NOISE))
    return -out.diag.F_ned[0]


def test_the_integral_pushes_on_against_what_holds_the_vehicle_short_unless_a_contact_pushes_it_back() -> None:
    """Held short with nothing read (a wind the feed-forward missed), the integral grows the push beyond the P
    term's; with a contact force pushing the vehicle back beyond PUSH_BACK_SIGMAS free-air stds it does not."""
    c = RetreatConfig()
    p_term = VEH.mass_kg * c.kv_1_s * c.kp_pos_1_s * 0.15
    free = _push_after(0.0)
    assert free > p_term + 0.5 * VEH.mass_kg * min(c.a_max_m_s2, c.kv_1_s * c.kp_pos_1_s * 0.15)
    within_noise = _push_after(0.8 * PUSH_BACK_SIGMAS * F_NOISE)
    assert within_noise == pytest.approx(free, rel=1e-6)
    blocked = _push_after(1.5 * PUSH_BACK_SIGMAS * F_NOISE)
    assert blocked == pytest.approx(p_term, rel=0.05)
    # a force along the retreat direction (the first obstacle still touching) does not hold it
    assert _push_after(-1.5 * PUSH_BACK_SIGMAS * F_NOISE) == pytest.approx(free, rel=1e-6)


class _Det:
    in_contact = False


def _learned_in_retreat(fx: float, n_samples: int = 1500) -> tuple[float, float]:
    """The disturbance (north) a pipeline in RETREAT (retreating south, -x) learns from a steady force ``fx`` (N,
    north), and the bound against the retreat direction."""
    mission = Mission(contact_policy="slide", waypoints=[Waypoint(position_m=(0.0, 0.0, Z), speed_m_s=1.0),
                                                         Waypoint(position_m=(6.0, 0.0, Z), speed_m_s=1.0)])
    cfg = CompanionConfig()
    pl = ContactPipeline(VEH, mission, cfg)
    pl.disturbance.start((0.0, 0.0, 0.0))
    pl._f_noise_n = F_NOISE
    pl.manager.mode = ContactMode.RETREAT
    pl.manager.retreat.n = N
    z = (0.0, 0.0, 0.0)
    for k in range(n_samples):
        pl._raw_est = WrenchEstimate(1.0 + DT * k, (fx, 0.0, 0.0), z, (fx, 0.0, 0.0), z, z, W, "esc", True, True)
        pl._learn_disturbance(DT, _Det(), Q0)
    bound = RETREAT_LEARN_SIGMAS * F_NOISE + cfg.estimator.disturbance_margin_mg * W
    return pl.disturbance.d_ned[0], bound


def test_retreat_learns_a_wind_along_its_way_but_not_an_obstacle_pushing_it_back() -> None:
    """A force along the retreat direction (-x) is learned in full; one against it (+x, what an obstacle behind the
    vehicle exerts) only up to RETREAT_LEARN_SIGMAS free-air stds plus the drag model's error: the rest stays in the
    residual the detector sees, and RETREAT's feed-forward does not push into the obstacle with it."""
    along, _ = _learned_in_retreat(-6.0)
    assert along == pytest.approx(-6.0, abs=0.05)
    small, bound = _learned_in_retreat(0.5 * 0.9 * (RETREAT_LEARN_SIGMAS * F_NOISE))
    assert small == pytest.approx(0.45 * RETREAT_LEARN_SIGMAS * F_NOISE, abs=0.05)  # within the bound: learned
    big, bound = _learned_in_retreat(20.0)
    assert big == pytest.approx(bound, abs=1e-9)
    assert bound < 0.5 * 20.0
