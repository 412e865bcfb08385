"""Settings of the contact modes (RETREAT, APPROACH, SLIDE, RESUME), the wall map, the impact normal
and the mode manager's limits."""

from __future__ import annotations

import math
from typing import Annotated, ClassVar

from pydantic import AfterValidator, Field, model_validator

from scenario_schema import AngleRad, NonNeg, Positive, _Model, deg_field
from companion.config.base import _Settings, TiltRad, Timeout

# --------------------------------------------------------------------------- contact modes
# RETREAT / APPROACH / SLIDE / RESUME (companion.modes.slide), the wall map (companion.contact.wallmap), the
# impact normal (companion.contact.impact) and the mode manager's limits (companion.modes.manager).
# Gains "per radian" (k_*_1_rad, yaw_k_1_rad, k_r_s_rad) are plain numbers, not angles: they keep
# their names and are not converted.
#
# Relative to the vehicle (issue 14; companion.maths.vehicle.VehicleScale, from the vehicle file), so
# one settings file flies every airframe: keys ending in ``_mg`` are forces in units of the weight
# m g; ``_mg_cage`` moments in units of m g times the cage half-size (half the larger horizontal cage
# size, 0.4 m on the X8); ``_cage`` distances in cage half-sizes; ``_1_s2`` / ``_1_s`` gains per unit
# mass (force = m k e). The X8's figures in the comments are what the defaults give on the thesis vehicle.


def _at_most_half_turn(v: float) -> float:
    if v > math.pi:
        raise ValueError("must be at most 180 deg")
    return v


PosAngleRad = Annotated[AngleRad, Field(gt=0.0)]  # > 0, degrees in the file
ThrustFrac = Annotated[float, Field(gt=0.0, le=1.0)]  # of the thrust curve's maximum
Fraction = Annotated[float, Field(ge=0.0, le=1.0)]


class OutputStageConfig(_Settings):
    """The altitude PD and the output stage (companion.modes.shaper.ForceShaper) that RETREAT, APPROACH
    and SLIDE share, with their keys in each mode's section (``retreat.max_tilt_deg``, ...). These are
    APPROACH's defaults; RETREAT overrides the yaw rate and lead, SLIDE the tilt limit."""

    kp_z_1_s2: Positive = 6.0  # altitude error -> vertical acceleration
    kd_z_1_s: Positive = 4.5  # vertical speed error -> vertical acceleration
    a_z_max_m_s2: Positive = 4.9  # bound of the altitude PD's acceleration
    max_tilt_rad: TiltRad = deg_field("max_tilt_deg", default=math.radians(15.0))
    thrust_max_frac: ThrustFrac = 0.9  # |F| at most this fraction of the thrust curve's maximum
    yaw_rate_max_rad_s: PosAngleRad = deg_field("yaw_rate_max_deg_s", default=math.radians(20.0))
    yaw_k_1_rad: Positive = 3.0  # yaw-rate law's slope: rate = max (1 - exp(-k |e|))
    max_yaw_lead_rad: PosAngleRad = deg_field("max_yaw_lead_deg", default=math.radians(15.0))
    tau_blend_s: Positive = 0.1  # bumpless blend from the previous command's force


class RetreatConfig(OutputStageConfig):
    """RETREAT (thesis 2.3.1): back off along the contact normal, square the face up."""

    RENAMED: ClassVar[dict[str, str]] = {"n_hold": "hold_s", "d_s_m": "d_s_cage"}

    d_s_cage: Positive = 2.5  # retreat point: this far from the contact point along the normal (1.0 m on the X8)
    kp_pos_1_s: Positive = 1.2  # position error -> velocity reference
    v_max_m_s: Positive = 0.5
    kv_1_s: Positive = 2.5  # velocity error -> acceleration
    a_max_m_s2: Positive = 2.0
    # near the retreat point (velocity reference under v_max) the velocity error is integrated with this time
    # constant (x kv_1_s), within a_max_m_s2: whatever holds the vehicle short there pulls it toward the obstacle,
    # so it is a wind the feed-forward missed, not the obstacle (0: off)
    integral_tau_s: NonNeg = 1.0
    # output stage (OutputStageConfig), RETREAT's own defaults: a faster, longer-leading yaw turn
    yaw_rate_max_rad_s: PosAngleRad = deg_field("yaw_rate_max_deg_s", default=math.radians(30.0))
    max_yaw_lead_rad: PosAngleRad = deg_field("max_yaw_lead_deg", default=math.radians(20.0))
    pos_tol_m: Positive = 0.10
    yaw_tol_rad: PosAngleRad = deg_field("yaw_tol_deg", default=math.radians(5.0))
    yaw_rate_tol_rad_s: PosAngleRad = deg_field("yaw_rate_tol_deg_s", default=math.radians(10.0))
    speed_tol_m_s: Positive = 0.10
    # done once progress, yaw, yaw rate and speed are all within tolerance for this long (time summed over the
    # samples, so the same at any IMU rate the FC sends; 50 samples at 250 Hz)
    hold_s: Positive = 0.2
    stuck_time_s: Positive = 2.0
    stuck_progress_m: Positive = 0.03
    # stuck short of the retreat point, but the face this far (cage half sizes) clear of the contact point and
    # square: done (APPROACH starts from there) rather than the safe hover
    min_clear_cage: NonNeg = 0.5
    timeout_s: Timeout = 20.0


class ApproachConfig(OutputStageConfig):
    """APPROACH (thesis 2.3.2): toward the wall until touching, then square up and start moving along it."""

    RENAMED: ClassVar[dict[str, str]] = {
        "w_min": "w_min_s", "f_push_max_n": "f_push_max_mg", "f_touch_n": "f_touch_mg", "m_flush_nm": "m_flush_mg_cage",
        "k_yaw_adm_rad_nm": "k_yaw_adm_rad", "f_fric_max_n": "f_fric_max_mg", "max_travel_m": "max_travel_cage"}

    v_app_m_s: Positive = 0.15  # speed toward the wall
    v_tan_m_s: Positive = 0.10  # tangential speed once touching (sliding direction)
    kv_1_s: Positive = 2.5
    a_max_m_s2: Positive = 1.5
    kp_t_1_s: NonNeg = 1.0  # tangential position hold before touching
    tau_tan_s: Positive = 0.5  # ramp of the tangential speed once touching
    f_push_max_mg: Positive = 0.0816  # bound of the normal push toward the wall (6.0 N on the X8)
    # before touching, the normal speed error is integrated with this time constant (x kv_1_s) into the push,
    # within f_push_max_mg: held short of the wall, the vehicle pushes on until it touches; once touching, the
    # tangential speed error is integrated the same way (static friction under the push); 0 turns both off
    push_integral_tau_s: NonNeg = 1.0
    f_touch_mg: Positive = 0.0272  # estimated force along n that means touching, released below half (2.0 N)
    # ... and at least this many times the horizontal force std a contact mode sees in free air (the gusts
    # a held wind estimate no longer follows, on a light high-drag vehicle several times f_touch_mg), and the
    # push bound at least push_noise_sigma times it: a touch is then a force the wind cannot fake
    touch_noise_sigma: NonNeg = 2.5
    push_noise_sigma: NonNeg = 5.0
    k_r_s_rad: NonNeg = 2.0  # w_r = 1 / (1 + k_r |omega_z|)
    k_n_s_m: Positive = 40.0  # w_n = 1 / (1 + exp(k_n (|v_n| - v0)))
    v0_m_s: NonNeg = 0.05
    # good contact before SLIDE: the sum of the per-sample weights w (each at most 1) times the sample interval
    # must exceed w_min_s, i.e. at least w_min_s seconds of full-weight contact (60 samples at 250 Hz)
    w_min_s: Positive = 0.24
    yaw_align_rad: PosAngleRad = deg_field("yaw_align_deg", default=math.radians(4.0))
    # force-based wall normal: the horizontal estimated contact force with the component along the
    # horizontal velocity (Coulomb friction opposes the slip) removed, circular-mean weighted by w;
    # it is usable once its weight exceeds n_force_frac * W_min (the activation normal comes from
    # the impact force, skewed by friction)
    n_force_frac: NonNeg = 0.2
    # fallback only: the yaw-mean normal is kept unless the contact has gathered this many W_min
    # (x W_min) without getting ready (a friction-skewed activation normal: creeping, never square)
    n_force_after_w: NonNeg = 10.0
    force_normal_fallback: bool = False  # off: the yaw admittance squares the face up instead
    v_slip_min_m_s: NonNeg = 0.03  # below this speed the slip direction is not trusted (sample skipped)
    yaw_rate_align_rad_s: PosAngleRad = deg_field("yaw_rate_align_deg_s", default=math.radians(2.0))
    # yaw admittance while touching ("let the contact square the face up", DESIGN.md 7): the yaw
    # setpoint leads the measured yaw by k_yaw_adm * m_z (estimated external yaw moment, low-passed
    # with tau_mz_s), so the autopilot's yaw loop helps the wall turn a skewed face flush instead of
    # holding it skewed. A face touching under one corner feels m_z ~ f_n * half face (~2 N m at 6 N);
    # a flush face settles where the centre of pressure balances the moment (m_z -> 0). Friction at
    # the touching corner opposes the turn and leaves a smaller net moment on a grippy wall (mu 0.8):
    # 0.5 rad/N m on the X8 turns it there within the APPROACH timeout (0.25 took 19.5 s of the 20 s).
    # Per unit of m_z / (m g cage half-size): 14.7 is 0.5 rad/N m on the X8
    k_yaw_adm_rad: NonNeg = 14.7
    yaw_adm_max_rad: TiltRad = deg_field("yaw_adm_max_deg", default=math.radians(10.0))
    tau_mz_s: NonNeg = 0.1
    # wall-yaw samples weigh w_r w_n w_m with w_m = 1 / (1 + (|m_z| / m_flush)^4): a face still
    # turning under a corner contact (|m_z| >> m_flush) does not vote for its own yaw
    m_flush_mg_cage: NonNeg = 0.0051  # 0.15 N m on the X8
    # while touching, Coulomb friction holds the face: this fraction of the estimated tangential
    # external force is compensated (bounded), as in SLIDE's F_d
    k_fric: NonNeg = 0.5
    f_fric_max_mg: NonNeg = 0.068  # 5.0 N on the X8
    alpha_v: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.5  # tangential motion valid if s v_t > alpha_v v_tan
    # touching without getting ready and less than stall_progress_cage cage half sizes along the sliding direction
    # in stall_s (a second wall ahead in a concave corner, the tangential integral at its bound): the sliding
    # direction is reversed (SLIDE then chooses its own, and reverses when blocked); 0: off
    stall_s: NonNeg = 4.0
    stall_progress_cage: NonNeg = 0.2
    max_travel_cage: Positive = 6.25  # toward the wall without touching -> no_contact (2.5 m on the X8)
    # the way back to the wall before the first touch: v_app_m_s within slow_gap_cage cage half sizes of the
    # contact point's plane (the face's distance to it along the normal), faster farther out, up to v_far_m_s
    # (1 m/s per m of gap beyond the slow zone); v_far_m_s = v_app_m_s turns it off
    v_far_m_s: Positive = 0.4
    slow_gap_cage: NonNeg = 1.0
    # before the activation's first touch, the world disturbance (wind) is learned while the face is farther
    # than this (cage half sizes) from the contact point's plane, as in free flight: a gust the held wind no
    # longer follows otherwise reads as a touch a metre short of the wall and holds the vehicle there. A touch
    # ends it (the plane of a normal 30 deg off is wrong by more than this a cage length along the wall); what
    # it learns along the normal away from the wall (as a wall's reaction would be) is capped at the push bound
    # (0: off; held as in the other contact modes)
    learn_gap_cage: NonNeg = 1.0
    # not touching, this far (cage half sizes) beyond the last touch along the normal and, when the contact point
    # is known, beyond its plane too (before any touch, the plane alone; a touch short of the plane can be a gust):
    # nothing to slide along there (a pole or a wall end slipped past the face, the vehicle is beyond its plane):
    # passed, and the mode manager goes around it (0: off; the travel and time limits remain)
    pass_gap_cage: NonNeg = 1.0
    # without a moment estimate (no ESC torques: the yaw admittance and the yaw mean's flush weighting are
    # blind, the yaw mean is the vehicle's own held yaw) the wall's line comes from the motion instead: pressed
    # on the wall and moving along it, the vehicle can only move along the wall, so the chord of its touching
    # path, once kin_travel_cage cage half sizes long, is the wall's tangent (kin_max_dev_deg at most from the
    # normal it started with); ready then waits for it
    # the wall-yaw mean forgets its earlier samples with this time constant (0: never): the face turns square
    # while touching, and the yaw it settles at is the wall's, not the average of the turn
    yaw_mean_tau_s: NonNeg = 1.0
    kinematic_normal: bool = True
    kin_travel_cage: Positive = 0.5
    kin_max_dev_rad: PosAngleRad = deg_field("kin_max_dev_deg", default=math.radians(35.0))
    timeout_s: Timeout = 15.0


class SlideConfig(OutputStageConfig):
    """SLIDE (thesis 2.4-2.6): normal admittance against the wall, tangential motion along it."""

    RENAMED: ClassVar[dict[str, str]] = {
        "n_pass": "pass_s", "k_n_n_m": "k_n_1_s2", "d_n_n_s_m": "d_n_1_s", "f_contact_n": "f_contact_mg",
        "f_n_max_n": "f_n_max_mg", "k_t_n_m": "k_t_1_s2", "d_t_n_s_m": "d_t_1_s", "c_damp_n_s_m": "c_damp_1_s",
        "f_dist_max_n": "f_dist_max_mg"}

    # normal channel (admittance)
    v_adm_m_s: Positive = 0.10  # normal velocity reference scale, toward the wall
    k_adm_1_rad: Positive = 5.0  # logistic slope of v_n,ref in |e_psi| (thesis: 5)
    psi_0_rad: PosAngleRad = deg_field("psi_0_deg", default=math.radians(10.0))
    k_n_1_s2: NonNeg = 4.0  # normal stiffness per unit mass (30 N/m on the X8)
    d_n_1_s: NonNeg = 2.0  # normal damping per unit mass (15 N s/m)
    e_pn_max_m: Positive = 0.10  # reference distance kept within this of the measured one
    f_contact_mg: NonNeg = 0.0544  # desired contact force pressing into the wall (4.0 N on the X8)
    # ... and at least this many times the contact modes' free-air force std (ModeInputs.f_noise_n; as
    # approach.push_noise_sigma), f_n_max_mg growing with it in proportion
    contact_noise_sigma: NonNeg = 5.0
    f_n_max_mg: Positive = 0.163  # bound of |f_n| (12.0 N)
    # tangential channel
    # 0.4: the thesis's 0.3 made SLIDE the longest mode (median 12.4 s of a ~35 s sequence on the campaign)
    v_slide_m_s: Positive = 0.40
    v_t_max_m_s: Positive = 0.50
    # alpha_psi = 1 / (1 + exp(k (|e_psi| - psi_alpha))). 16 deg: above the yaw error that a contact
    # under one side of the face (at a wall end) holds against the X8's yaw authority, ~10 deg on a
    # mu 0.4 wall and ~14 deg on a mu 0.8 one (the friction at the corner resists the turn), so the vehicle
    # keeps sliding off the end instead of stalling with the wall under a corner (sweep missions)
    psi_alpha_rad: PosAngleRad = deg_field("psi_alpha_deg", default=math.radians(16.0))
    k_alpha_psi_1_rad: Positive = 40.0
    v_n_alpha_m_s: Positive = 0.10  # alpha_n = 1 / (1 + exp(k (|v_n| - v_n_alpha)))
    k_alpha_n_s_m: Positive = 60.0
    alpha_floor: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.2
    min_confidence: Fraction = 0.3  # wall confidence needed for tangential motion (2.5.2)
    tau_acc_s: Positive = 0.8  # smoothing when speeding up
    tau_dec_s: Positive = 0.15  # ... and (faster) when slowing down
    k_t_1_s2: NonNeg = 2.667  # tangential stiffness per unit mass (20 N/m on the X8)
    d_t_1_s: NonNeg = 1.6  # tangential damping per unit mass (12 N s/m)
    e_pt_max_m: Positive = 0.20
    # the tangential speed error's integral while sliding (time constant; 0 turns it off), at most
    # f_t_int_max_mg: friction, a gust or a crosswind the other terms leave does not stall the slide
    t_integral_tau_s: NonNeg = 1.0
    f_t_int_max_mg: NonNeg = 0.1
    # damping / disturbance term F_d
    c_damp_1_s: NonNeg = 0.0  # extra horizontal velocity damping per unit mass
    k_dist: NonNeg = 0.5  # fraction of the estimated tangential external force (friction) compensated
    f_dist_max_mg: NonNeg = 0.068  # 5.0 N on the X8
    # output stage (OutputStageConfig), SLIDE's own default: more tilt for the normal and tangential forces
    max_tilt_rad: TiltRad = deg_field("max_tilt_deg", default=math.radians(20.0))
    # safety and wall end
    psi_reset_rad: PosAngleRad = deg_field("psi_reset_deg", default=math.radians(25.0))
    # a line the contact points fit with at least this confidence is trusted: a yaw error is then the vehicle's
    # (a wall end under one side of the face turns a vehicle of little yaw authority past psi_reset), not the
    # line's, so the tangential motion is kept (alpha_psi floored by the trust, 0 at trust_confidence, 1 at 1) and
    # the reset waits for psi_reset_trusted_deg; past the end the torque is gone and the yaw comes back
    trust_confidence: Fraction = 0.8
    psi_reset_trusted_rad: PosAngleRad = deg_field("psi_reset_trusted_deg", default=math.radians(45.0))
    # centre to the contact face along n; None: half the vehicle file's cage.size_m[0] (as the mode
    # manager's face half size; 0.4 m on the X8's 0.8 m cage)
    face_offset_m: NonNeg | None = None
    pass_margin_m: Positive = 0.15  # Delta
    v_pass_min_m_s: NonNeg = 0.05  # low-passed tangential speed in the sliding direction
    tau_v_pass_s: Positive = 0.5
    # beyond the wall end this long before "passed" (time summed over the samples; 5 at 250 Hz)
    pass_s: Positive = 0.02
    # ... and only while the wall no longer pushes: the estimated force along the line's normal, low-passed with
    # pass_force_tau_s, below pass_force_frac of the contact force (a refit line that drifted past the vehicle
    # while it still presses on the wall is not a wall end)
    pass_force_frac: NonNeg = 0.5
    pass_force_tau_s: Positive = 0.1
    # blocked: less than stall_progress_m along the sliding direction in stall_s (a corner ahead, a wall end
    # reached the wrong way, a crosswind it cannot slide against); the mode manager reverses, then goes around
    stall_s: Timeout = 4.0
    stall_progress_m: NonNeg = 0.05

    @model_validator(mode="after")
    def _check(self) -> "SlideConfig":
        if self.tau_dec_s > self.tau_acc_s:
            raise ValueError("tau_dec_s must be <= tau_acc_s (decelerate faster)")
        if self.f_contact_mg > self.f_n_max_mg:
            raise ValueError("f_contact_mg must be <= f_n_max_mg")
        return self


class ResumeConfig(_Model):
    """RESUME: hand back from the last SLIDE command to the tracking controller on a rejoin reference."""

    t_blend_s: Positive = 1.0  # slide command -> tracking command
    v_max_m_s: Positive = 0.5  # speed of the rejoin reference near the wall (past its end, across its line)
    # ... and from clear of the wall to the path (free space; after a long slide the path can be metres away)
    v_rejoin_m_s: Positive = 1.0
    a_max_m_s2: Positive = 1.0  # the rejoin reference's acceleration (0.5 before issue 14: 2 s to v_rejoin_m_s)
    max_lag_m: Positive = 0.5  # the reference never runs further than this ahead of the vehicle
    yaw_rate_max_rad_s: PosAngleRad = deg_field("yaw_rate_max_deg_s", default=math.radians(30.0))
    rejoin_tol_m: Positive = 0.15


class WallMapConfig(_Model):
    """Online wall estimate. Distances m, angles rad (deg in the file), times s; weights in units of one
    full-confidence point."""

    capacity: Annotated[int, Field(ge=3)] = 256  # ring buffer of stored points
    min_weight: Positive = 0.05  # points with less confidence are ignored
    min_spacing_m: NonNeg = 0.02  # closer to the last stored point: merged into it
    max_point_weight: Positive = 5.0  # cap of a merged point's weight
    n_establish: Annotated[int, Field(ge=2)] = 8  # stored points before the line gates new ones
    gate_m: Positive = 0.12  # distance gate once established ...
    gate_sigma: NonNeg = 4.0  # ... widened to gate_sigma * rms of the fit
    gate_prior_m: Positive = 0.35  # distance gate against a prior-only line
    normal_gate_rad: Annotated[PosAngleRad, AfterValidator(_at_most_half_turn)] = deg_field(
        "normal_gate_deg", default=math.radians(40.0))  # hint normal vs line normal
    backtrack_m: NonNeg = 0.05  # tolerated backwards motion along the travel direction
    direction_span_m: NonNeg = 0.10  # traced span before the travel direction is inferred
    refit_period_s: NonNeg = 0.1  # rate limit of refits once established
    min_span_m: NonNeg = 0.03  # along-wall std needed for a data direction (else hint / prior)
    min_aspect: Positive = 4.0  # lambda_max / lambda_min needed for a data direction
    prior_weight: NonNeg = 5.0  # prior pseudo-observation weight (times init_prior's weight)
    prior_length_m: Positive = 0.3  # virtual spread of the prior along its tangent
    prior_confidence: Fraction = 0.5  # confidence floor with a prior (APPROACH's Σw > W_min vouches for it)
    w_conf: Positive = 10.0  # weight scale of the confidence
    # angle std scale of the confidence
    theta_ref_rad: PosAngleRad = deg_field("theta_ref_deg", default=math.radians(2.0))
    rms_ref_m: Positive = 0.03  # residual scale of the confidence

    @model_validator(mode="after")
    def _check(self) -> "WallMapConfig":
        if self.n_establish > self.capacity:
            raise ValueError(f"n_establish ({self.n_establish}) must be <= capacity ({self.capacity})")
        return self


class ImpactNormalConfig(_Settings):
    """Impact normal from the impulse's kinematics (companion.contact.impact)."""

    RENAMED: ClassVar[dict[str, str]] = {"pre_samples": "pre_s", "corner_snap_m": "corner_snap_cage"}

    # the impulse starts this long before the confirmation (a ring of round(pre_s * IMU rate) samples, 8 at 250 Hz)
    pre_s: Positive = 0.032
    window_s: Positive = 0.15  # impulse window after the confirmation (the filtered estimate decays)
    # ... or until |f| has fallen below this fraction of its peak
    decay_ratio: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.03
    mu_max: Positive = 0.6  # friction cone bound used for the consistency check
    v_min_m_s: Positive = 0.08  # slip / post-impact contact speed below which the kinematics say nothing
    # uncertainty of the post-impact contact velocity v' + w' x r: sigma_v + |w'| sigma_r (velocity
    # and impulse errors; contact-point error, 2-3 cm at a corner). The velocity bound is used only
    # when it lies farther from f̂ than its own angular uncertainty atan(sigma / |v_c'|)
    sigma_v_m_s: NonNeg = 0.03
    sigma_r_m: NonNeg = 0.03
    # corner contacts (the impulse's line of action meets a vertical cage face this close to its
    # edge: the contact is the edge) and their 3-D post-impact kinematics
    corner_snap_cage: NonNeg = 0.1  # 0.04 m on the X8
    # the raw impulse: the burst of samples with at least this share of the peak raw force
    raw_share: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.2
    # pre-impact velocity: accelerometer-propagated, pulled toward each LOCAL_POSITION_NED sample
    velocity_filter_gain: Annotated[float, Field(gt=0.0, le=1.0)] = 0.1
    # uncertainty of that post-impact contact velocity: the filtered velocity and the raw impulse,
    # and the snapped contact point's error times the post-impact rate
    stick_sigma_v_m_s: NonNeg = 0.01
    stick_sigma_r_m: NonNeg = 0.005


class PipelineConfig(_Settings):
    """Mode manager limits of the slide pipeline (companion.modes.manager)."""

    RENAMED: ClassVar[dict[str, str]] = {"face_normal_margin_m": "face_normal_margin_cage"}

    # wall-map points only with the face this square to the line
    map_face_align_rad: PosAngleRad = deg_field("map_face_align_deg", default=math.radians(4.0))
    resume_ahead_m: NonNeg = 1.0  # rejoin point: this far along the path beyond the closest point
    resume_wall_thickness_m: NonNeg = 0.3  # assumed maximum wall thickness (the map sees only the face)
    stabilize_timeout_s: Timeout = 5.0  # not stable this long after the contact (pressed on an obstacle): safe hover
    slide_timeout_s: Timeout = 60.0  # sliding this long without passing the wall end: safe hover
    approach_timeout_s: Timeout = 20.0  # approaching/touching this long without being ready to slide: safe hover
    resume_timeout_s: Timeout = 15.0  # rejoining the path this long (e.g. pushed against the wall): safe hover
    # safe hover (HOLD) this long: the companion cannot finish the mission, so it stops commanding and hands
    # the vehicle to the FC's hold mode (AUTO.LOITER), for the pilot or the FC's own failsafes
    hold_timeout_s: Timeout = 30.0
    # contact point this far inside a face's vertical edges: the face normal (0.1 m on the X8)
    face_normal_margin_cage: NonNeg = 0.25
    # around the obstacle (companion.modes.detour) when the slide sequence cannot follow it: the cage's
    # half-diagonal plus detour_margin_m from the contact point's plane, the sidestep at least detour_radius_m
    # beside the contact point (an obstacle's size, not the vehicle's), at detour_speed_m_s; at most max_detours
    # in a mission (then the safe hover)
    detour_margin_m: NonNeg = 0.4
    detour_radius_m: NonNeg = 2.0
    detour_speed_m_s: Annotated[float, Field(gt=0.0, le=3.0)] = 0.5
    max_detours: Annotated[int, Field(ge=0, le=20)] = 3
    # held in NOMINAL (companion.modes.pipeline): farther than held_error_cage cage half-sizes from the reference
    # horizontally and slower than held_speed_m_s. Something holds the vehicle back (a press below the detector's
    # threshold, e.g. pinned in a corner): from the first such sample the world disturbance is not learned (it
    # took a 3-5 N wall reaction for wind within 1.5 s, and the feed-forward then pressed harder); held this long, a
    # contact (channel "held"). In free flight, gusts up to 3 m/s with the wind learned, the vehicle was never so for
    # more than 0.4 s (campaign seeds 1 and 2, the wind suite)
    held_error_cage: Annotated[float, Field(gt=0.0, le=20.0)] = 1.0
    held_speed_m_s: Annotated[float, Field(gt=0.0, le=2.0)] = 0.15
    held_s: Annotated[float, Field(gt=0.0, le=30.0)] = 1.0
