"""Session 17: held back in NOMINAL. A vehicle farther than ``pipeline.held_error_cage`` cage half-sizes from its
reference and slower than ``pipeline.held_speed_m_s`` while the reference moves on is held by something: the world disturbance is not learned
from the first such sample, and after ``pipeline.held_s`` it is a contact (channel "held"), also on a detour's
back-off leg. Pure-core tests on the pipeline (no simulator)."""

from __future__ import annotations

import math

import pytest

from companion.config import CompanionConfig, PipelineConfig
from companion.estimation.wrench import WrenchEstimate
from companion.maths.rotations import q_rotate_inv
from companion.mission.sequencer import Phase
from companion.modes.interface import ContactMode
from companion.modes.pipeline import HELD_FORCE_SIGMAS, ContactPipeline
from companion.types import AttitudeMsg, ImuMsg, PositionMsg
from companion.telemetry import TelemetryStore
from test_mode_manager import CFG, DT, GRAVITY_M_S2, LAST, P, Q0, V0, VEH, mission

HALF = 0.5 * min(VEH.cage.size_m[0], VEH.cage.size_m[1])  # the X8's cage half-size (the scale's cage_half_m)


def _pipeline(cfg: CompanionConfig = CFG) -> ContactPipeline:
    pl = ContactPipeline(VEH, mission(), cfg)
    pl.calibration.state = "done"  # the detector on its fixed thresholds: hovering reads far below them
    return pl


REF_R_M, REF_SPEED_M_S = 0.02, 0.3  # the reference moves on: a 2 cm circle around ref_p at 0.3 m/s


def _fly(pl: ContactPipeline, seconds: float, ref_p, v_xy=(0.0, 0.0), t0: float = 1.0, ref_speed: float = REF_SPEED_M_S):
    """Hover samples at P (moving at ``v_xy`` without going anywhere: the test is on the FC's velocity) with the
    tracking reference moving at ``ref_speed`` on a small circle around ``ref_p`` (standing at it with 0); the events
    and the time."""
    st, events, t = TelemetryStore(), [], t0
    v = (v_xy[0], v_xy[1], 0.0)
    w = ref_speed / REF_R_M
    for _ in range(int(round(seconds / DT))):
        t += DT
        st.imu, st.imu_fc_s = ImuMsg(t, (0.0, 0.0, -GRAVITY_M_S2), V0), t
        st.attitude, st.attitude_fc_s = AttitudeMsg(t, Q0, V0), t
        st.position, st.position_fc_s = PositionMsg(t, P, v), t
        r = REF_R_M if ref_speed > 0.0 else 0.0
        ref = (ref_p[0] + r * math.cos(w * t), ref_p[1] + r * math.sin(w * t), ref_p[2])
        events += pl.step(t, st, Phase.MISSION, LAST, None, ref).events
    return events, t


def _ahead(m: float):
    return (P[0] + m, P[1], P[2])


def test_held_limits_are_the_vehicles() -> None:
    pl = _pipeline()
    c = PipelineConfig()
    assert pl.scale.cage_half_m == pytest.approx(HALF)
    assert pl._held_e2 == pytest.approx((c.held_error_cage * HALF) ** 2) and pl._held_v2 == c.held_speed_m_s ** 2


def test_held_longer_than_held_s_is_a_contact_with_the_force_free_normal_straight_back() -> None:
    """At rest 2 cage half-sizes short of the reference: no contact before held_s, one (channel "held") after it,
    the manager in STABILIZE, the normal pointing back from the reference (no force stands out of the noise)."""
    pl = _pipeline()
    held_s = PipelineConfig().held_s
    ev, _ = _fly(pl, held_s - 0.05, _ahead(2.0 * HALF))
    assert [e for e in ev if e.kind == "contact"] == [] and pl.mode is ContactMode.NOMINAL
    ev, _ = _fly(pl, 0.1, _ahead(2.0 * HALF), t0=1.0 + held_s - 0.05)
    contacts = [e for e in ev if e.kind == "contact"]
    assert len(contacts) == 1 and contacts[0].data["channel"] == "held"
    assert contacts[0].data["normal_ned"] == pytest.approx([-1.0, 0.0, 0.0], abs=REF_R_M / (2.0 * HALF))
    assert pl.mode is ContactMode.STABILIZE


@pytest.mark.parametrize("ref_m, v_xy", [(0.9, (0.0, 0.0)), (2.0, (0.0, 0.2)), (2.0, (0.16, 0.0))])
def test_not_held_near_the_reference_or_moving(ref_m: float, v_xy) -> None:
    """Within held_error_cage of the reference, or moving faster than held_speed_m_s (either way): free flight."""
    pl = _pipeline()
    ev, _ = _fly(pl, 3.0, _ahead(ref_m * HALF), v_xy)
    assert [e for e in ev if e.kind == "contact"] == [] and pl.mode is ContactMode.NOMINAL


def test_only_in_nominal() -> None:
    pl = _pipeline()
    pl.manager.mode = ContactMode.HOLD  # the safe hover's reference is its own, not the tracking one
    assert not pl._held_test(1.0, PositionMsg(1.0, P, V0), _ahead(5.0))
    assert not pl._held_test(1.1, PositionMsg(1.1, P, V0), _ahead(5.1))
    pl.manager.mode = ContactMode.NOMINAL
    assert not pl._held_test(1.2, PositionMsg(1.2, P, V0), _ahead(5.0))  # the reference's first sample: speed unknown
    assert pl._held_test(1.3, PositionMsg(1.3, P, V0), _ahead(5.1))  # moving on at 1 m/s
    assert not pl._held_test(1.4, PositionMsg(1.4, P, V0), None)  # no reference given


def test_not_held_off_a_reference_that_stands_still_and_the_offset_is_learned() -> None:
    """Settled 2 cage half-sizes off a reference that stands still (seed 1's r300, seed 2's r011: a wind change the
    learning had not caught up with, frozen by the held test until it fired): no contact, and the disturbance goes
    on being learned; the same offset with the reference moving on is held (the disturbance frozen)."""
    for ref_speed, held in ((0.0, False), (REF_SPEED_M_S, True)):
        pl = _pipeline()
        ev, _ = _fly(pl, 0.5 * PipelineConfig().held_s, _ahead(2.0 * HALF), ref_speed=ref_speed)
        assert (pl._held_t0 is not None) is held
        ev, _ = _fly(pl, 3.0, _ahead(2.0 * HALF), ref_speed=ref_speed, t0=1.0 + 0.5 * PipelineConfig().held_s)
        contacts = [e for e in ev if e.kind == "contact"]
        assert (len(contacts) == 1) is held and (pl.mode is ContactMode.NOMINAL) is not held


class _Det:
    in_contact = False


def test_the_disturbance_is_not_learned_while_held() -> None:
    """A 3 N 'wind' while held leaves the disturbance where it was; the same while free is learned."""
    z = (0.0, 0.0, 0.0)
    for held, learned in ((True, 0.0), (False, 3.0)):
        pl = _pipeline()
        pl.disturbance.start(z)
        for k in range(1000):
            pl._raw_est = WrenchEstimate(1.0 + DT * k, (3.0, 0.0, 0.0), z, (3.0, 0.0, 0.0), z, z, 1.0, "esc", True, True)
            pl._learn_disturbance(DT, _Det(), Q0, held)
        assert pl.disturbance.d_ned[0] == pytest.approx(learned, abs=0.05)


def test_a_held_contacts_normal_is_its_force_when_it_stands_out_of_the_noise() -> None:
    pl = _pipeline()
    pl._f_noise_n = 0.5
    pl._held_push_xy = (1.0, 0.0)
    f_ned = (-0.6, -0.8, 0.0)  # N, the wall's reaction: 1 N, beyond 3 x 0.5 N? no: 1 < 1.5, so straight back
    est = WrenchEstimate(1.0, q_rotate_inv(Q0, f_ned), V0, V0, V0, V0, 1.0, "esc", True, True)
    assert pl._held_normal(est, Q0) == pytest.approx([-1.0, 0.0, 0.0])
    f_ned = (-1.2, -1.6, 0.0)  # 2 N > HELD_FORCE_SIGMAS x 0.5 N: its direction
    assert 2.0 > HELD_FORCE_SIGMAS * 0.5
    est = WrenchEstimate(1.0, q_rotate_inv(Q0, f_ned), V0, V0, V0, V0, 1.0, "esc", True, True)
    assert pl._held_normal(est, Q0) == pytest.approx([-0.6, -0.8, 0.0])
    pl._held_push_xy = (0.0, 0.0)
    assert pl._held_normal(WrenchEstimate(1.0, V0, V0, V0, V0, V0, 1.0, "esc", True, True), Q0) is None


def test_held_on_a_back_off_leg_is_a_fresh_contact_unlike_the_obstacle_left_behind() -> None:
    """A detour's back-off leg ignores contacts (the obstacle it backs off from), but not being held: that
    obstacle pushes the way the leg goes."""
    pl = _pipeline()
    mgr = pl.manager
    mgr._backoff = ((P[0] + 1.0, P[1]), (-1.0, 0.0), 2.0, math.inf)  # contact point 1 m ahead, 2 m to back off along -x
    assert mgr.backing_off(P, 1.0)
    assert not mgr.takes_fresh_contact("force", P, 1.0)
    assert mgr.takes_fresh_contact("held", P, 1.0)
    # a contact the leg ignored is still going on when the vehicle is found held: the onset is given all the same
    pl.detector._in_contact = True
    ev, _ = _fly(pl, PipelineConfig().held_s + 0.1, (P[0] - 2.0 * HALF, P[1], P[2]))
    contacts = [e for e in ev if e.kind == "contact"]
    assert len(contacts) == 1 and contacts[0].data["channel"] == "held" and pl.mode is ContactMode.STABILIZE
    assert contacts[0].data["normal_ned"] == pytest.approx([1.0, 0.0, 0.0], abs=REF_R_M / (2.0 * HALF))


def test_a_held_contacts_point_is_where_the_cage_meets_what_holds_it() -> None:
    """No point from the wrench: the contact point RETREAT backs off from is the cage's support point along the
    normal at the detection (the X8 at P, level, held from ahead: the front face's centre), not where the vehicle
    is when RETREAT starts."""
    pl = _pipeline()
    _fly(pl, PipelineConfig().held_s + 0.05, _ahead(2.0 * HALF))
    cp = pl.manager.contact_point
    assert cp is not None
    assert cp == pytest.approx((P[0] + 0.5 * VEH.cage.size_m[0] + VEH.cage.center_m[0], P[1], P[2] + VEH.cage.center_m[2]),
                               abs=1e-6)
