"""Settings of free flight: stream rates, tracking, the watchdog, the estimator, the detector and
the post-impact stabilizer."""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

from pydantic import AfterValidator, Field, model_validator

from scenario_schema import AngleRad, NonNeg, Positive, _Model, _finite, deg_field
from companion.config.base import _Settings, TiltRad, Accel


class StreamRates(_Model):
    highres_imu_hz: Positive = 250.0
    attitude_quaternion_hz: Positive = 250.0
    local_position_ned_hz: Positive = 50.0
    # rotor speeds at the IMU rate: the moment observer needs current torques; 0 asks the FC to
    # stop the stream (interval -1): flight on the command model (what a PX4 without ESC telemetry gives)
    esc_status_hz: NonNeg = 250.0
    extended_sys_state_hz: Positive = 5.0
    # VIBRATION's accelerometer clipping count (PX4 onboard default 0.5 Hz): impacts that clipped
    # the accelerometer are flagged (their impulse direction is distorted)
    vibration_hz: Positive = 20.0
    estimator_status_hz: Positive = 5.0  # ESTIMATOR_STATUS flags: position/attitude used only while valid
    attitude_hz: NonNeg = 0.0  # Euler ATTITUDE is not used; 0 turns PX4's default 100 Hz stream off on this link


class TrackingGains(_Settings):
    """Lee-Leok-McClamroch position loop; gains per unit mass (acceleration per error), NED axes."""

    RENAMED: ClassVar[dict[str, str]] = {"kp": "kp_1_s2", "kv": "kv_1_s", "ki": "ki_1_s3"}

    kp_1_s2: tuple[Positive, Positive, Positive] = (4.0, 4.0, 6.0)  # m/s^2 per m of position error
    kv_1_s: tuple[Positive, Positive, Positive] = (3.5, 3.5, 4.5)  # m/s^2 per m/s of velocity error
    ki_1_s3: tuple[NonNeg, NonNeg, NonNeg] = (0.0, 0.0, 0.8)  # m/s^2 per m s of integrated position error
    integral_limit_m_s2: NonNeg = 2.0
    max_tilt_rad: TiltRad = deg_field("max_tilt_deg", default=math.radians(30.0))
    max_accel_m_s2: Accel = 6.0
    # the mission reference asks at most this fraction of max_tilt for its own acceleration plus the vehicle
    # file's drag at the segment's speed (companion.mission.reference.AccelBudget); the rest is the feedback's
    reference_tilt_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 0.8
    max_position_error_m: Positive = 2.0
    max_velocity_error_m_s: Positive = 3.0
    # the vehicle file's drag at the reference velocity as feed-forward (companion.control.se3); off by default:
    # on the X8 thesis mission in the shim it made tracking rms 0.041 m instead of 0.036 m
    drag_feedforward: bool = False
    # the wind the contact pipeline learned (estimator.world_disturbance) as feed-forward, so the vehicle holds its
    # path in a crosswind instead of leaning on the position error (the position loop has no horizontal integrator);
    # with contact handling only (the baseline tracks without it); the same horizontal, deadbanded part as the contact
    # modes' (estimator.disturbance_ff_deadband_mg): undeadbanded, the sweep fell from 85/85 to 77/85 (the bias
    # counteracted before the impact left APPROACH short of its push)
    wind_feedforward: bool = True
    # the velocity the position loop feeds back: the FC's ("fc"), or the rate of the FC's position from a
    # complementary filter with the IMU ("position", companion.estimation.kinematic_observer: for an EKF whose
    # velocity wanders apart from its position, as EKF2's does on PX4 SIH)
    velocity_source: Literal["fc", "position"] = "fc"
    velocity_observer_omega_rad_s: Annotated[float, Field(gt=0.0, le=20.0)] = 2.0


class Watchdog(_Model):
    # judged on the FC's clock: a message whose FC time shows the IMU (position) older than this
    imu_timeout_s: Annotated[float, Field(gt=0.0, le=0.5), AfterValidator(_finite)] = 0.1
    position_timeout_s: Annotated[float, Field(gt=0.0, le=2.0), AfterValidator(_finite)] = 0.3
    # An FC whose clock follows the wall clock (every real one: companion.mission.watchdog.FcPacing) is judged
    # on the wall clock too: the hold request leaves within imu_timeout_s of its last IMU sample,
    # whatever else still arrives. For one whose clock does not (a lockstep simulator, slowed or sped
    # up), silence is judged here: no datagram at all for this long (wall clock, the only clock left
    # when the link is silent). PX4's own offboard-loss failsafe acts after COM_OF_LOSS_T (1 s); until
    # then the companion sends nothing anyway (it commands only on a fresh IMU sample). A lockstep
    # simulator starved by a busy machine is silent for up to ~0.8 s (measured on PX4 SITL) while its clock stands
    link_timeout_s: Annotated[float, Field(gt=0.0, le=60.0)] = 1.0
    # after a failsafe for lost or invalid telemetry, once the FC's IMU, attitude, position and estimate are
    # fresh and valid again for recover_s with the vehicle armed, in the air and still in the hold mode the
    # companion asked for (nobody else took over), the companion takes it back (PRESTREAM -> OFFBOARD ->
    # the rest of the mission), at most max_recoveries times in a flight (0: the failsafe latches)
    recover_s: Annotated[float, Field(gt=0.0, le=60.0)] = 1.0
    max_recoveries: Annotated[int, Field(ge=0, le=100)] = 3


class EstimatorConfig(_Model):
    """Hybrid external-wrench estimator (DESIGN.md 4): acceleration-based force, momentum-based moment."""

    k_force_1_s: tuple[Positive, Positive, Positive] = (50.0, 50.0, 50.0)  # first-order force filter gains
    k_moment_1_s: tuple[Positive, Positive, Positive] = (30.0, 30.0, 30.0)  # momentum-observer gains
    esc_timeout_s: Positive = 0.05  # older ESC rpm: fall back to the command-implied thrust
    max_gap_s: Positive = 0.05  # an IMU gap longer than this restarts the moment observer
    drag_compensation: bool = True
    calibration_s: Positive = 1.0  # hover calibration window before the mission (bias, noise, k_f check)
    calibration_settle_s: NonNeg = 0.2  # first part of the window not used for the covariance (filter transient)
    min_calibration_samples: Annotated[int, Field(ge=10)] = 100  # fewer valid ESC samples: calibration fails
    # a window that has not got min_calibration_samples when its length has passed runs on, at most this long in all
    # (a slow IMU stream: 25 samples in the 0.5 s command window at PX4's default 50 Hz)
    calibration_extend_max_s: Annotated[float, Field(gt=0.0, le=10.0)] = 3.0
    highpass_tau_s: Positive = 0.5  # high-pass copy used for the contact point (DESIGN.md 4, 6)
    # the slowly varying world-frame disturbance (wind; companion.estimation.disturbance), learned in free flight
    # with this time constant and removed from the force that detection and the contact modes use
    world_disturbance: bool = True
    disturbance_tau_s: Positive = 0.5
    # a free-flight sample is learned only this long after it arrived, unless a contact is confirmed first (then
    # dropped): longer than a confirmation takes (detector.n_consecutive samples, 40 ms at 50 Hz)
    disturbance_delay_s: NonNeg = 0.1
    # the horizontal disturbance learned is at most what the vehicle file's drag gives at this wind speed (at the
    # vehicle's ground speed), plus disturbance_margin_mg of the weight for what the drag model gets wrong: a press
    # on a wall that builds more slowly than disturbance_tau_s is learned as wind only up to there, and the rest is
    # left for the detector (without the bound the tracking controller's wind feed-forward pushed the X8 on into a
    # wall it was sliding along, 33 N learned as wind in a 0.6 m/s breeze, 15 s unseen: seed 1's r283). Raise it for
    # a vehicle flown in stronger winds, or one whose drag in the vehicle file is a guess on the low side
    wind_max_m_s: Annotated[float, Field(gt=0.0, le=40.0)] = 8.0
    disturbance_margin_mg: Annotated[float, Field(ge=0.0, le=1.0)] = 0.05
    # the contact modes (STABILIZE, RETREAT, APPROACH, SLIDE) command their force minus the disturbance held since
    # the contact, so they push and slide against a crosswind; only its horizontal part, and only beyond
    # disturbance_ff_deadband_mg (soft threshold: |d| - deadband along d). The disturbance also holds the
    # accelerometer's bias (a body-frame sensor error the hover cannot tell from the wind, ~0.5 N on the X8): without
    # the deadband, counteracting it took that off APPROACH's push and the sweep fell to 78/85
    disturbance_feedforward: bool = True
    disturbance_ff_deadband_mg: Annotated[float, Field(ge=0.0, le=0.5)] = 0.02
    # Without (usable) ESC telemetry (companion.estimation.wrench, "Without ESC telemetry"):
    hover_thrust_tau_s: Positive = 5.0  # free-flight refinement of the command model's thrust scale (slow integrator)
    gyro_torque_tau_s: Positive = 0.2  # gyro moment channel: the unknown control torque's low-pass (slowly varying part)
    # the command model's calibration window, in the mission (the FC flies the companion's commands
    # only from then on; the detector is armed when it ends): >= min_calibration_samples at the IMU rate
    command_calibration_s: Positive = 0.5
    esc_recover_s: Positive = 1.0  # ESC data are used again only after arriving fresh (<= esc_timeout_s apart) this long
    esc_absent_s: Positive = 1.0  # no ESC_STATUS for this long: "absent" (else "slow" when not fresh enough)


class DetectorConfig(_Settings):
    """Contact detection on the estimated wrench (DESIGN.md 5). Forces in units of the weight m g (``_mg``),
    moments of m g times the cage half-size (``_mg_cage``): companion.maths.vehicle.VehicleScale."""

    RENAMED: ClassVar[dict[str, str]] = {
        "force_threshold_n": "force_threshold_mg", "moment_threshold_nm": "moment_threshold_mg_cage",
        "noise_floor_n": "noise_floor_mg", "noise_floor_nm": "noise_floor_mg_cage"}

    method: Literal["chi2", "cusum", "threshold"] = "chi2"
    false_alarms_per_hour: Positive = 0.01  # design rate for chi2/cusum thresholds (from hover noise), both channels together
    # thesis-style fixed thresholds ("threshold" method, and before calibration): 10 N and 1.5 N m on the X8
    force_threshold_mg: Positive = 0.136
    moment_threshold_mg_cage: Positive = 0.051
    n_consecutive: Annotated[int, Field(ge=1, le=50)] = 2
    release_ratio: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.5  # hysteresis: leave below ratio * threshold
    min_contact_s: NonNeg = 0.1  # dwell before a contact may end
    min_free_s: NonNeg = 0.2  # quiet time from a contact's release to its end: a bounce within it is the same contact
    # Lower bounds on the per-axis std used in the normalization. The hover calibration sees
    # only sensor noise (~0.02 N, ~0.004 N m); in flight the estimate also carries external forces
    # that are not contact (wind gusts: ~1-1.5 N rms at 1 m/s gusts on this airframe) and
    # manoeuvre model error (~0.02 N m rms with ESC rpm at the IMU rate). The floors stand for
    # that free-flight disturbance level; they set the chi2/cusum thresholds (d ~ 6 at 0.01/h:
    # ~9 N and ~0.3 N m) well below an impact's first-sample force (> 50 N at 0.5 m/s).
    # 1.5 N and 0.05 N m on the X8. The force floor holds for the flight's first flight_noise_hold_s (below) and
    # until the flight has shown less; noise_floor_min_mg is as low as the learned floor may take the horizontal
    # axes (0.37 N on the X8); the vertical one keeps noise_floor_mg (the thrust model's error, gusts' lift)
    noise_floor_mg: Positive = 0.0204
    noise_floor_min_mg: Positive = 0.005
    noise_floor_mg_cage: Positive = 0.0017
    cusum_shift_sigma: Positive = 3.0  # CUSUM designed for a shift of this many (Mahalanobis) sigmas: k = 3 + shift^2 / 2
    # velocity channel (companion.contact.velocity_jump): the FC's velocity change between two position samples
    # this far from the IMU-integrated one (m/s) is an impact the accelerometer did not see (sparse HIGHRES_IMU);
    # 0: off. The FC velocity estimate's noise is about 1-2 cm/s; an impact at 0.5 m/s gives ~0.55 m/s
    velocity_jump_m_s: NonNeg = 0.15
    # noise floor learned in flight (companion.estimation.disturbance): the force residual's std in free flight
    # (an EWMA of its square with this time constant, learned with the wind's delay line, starting from the
    # hover's), times the margin, floors the force covariance besides noise_floor_min_mg; updated every period.
    # The floors use the largest std of the last flight_noise_hold_s, the fixed floor counting as one for the
    # first flight_noise_hold_s of the flight (so they start at noise_floor_mg).
    # The margin: the std of the last seconds understates the next manoeuvre's peak. 0 margin: off
    flight_noise_tau_s: Positive = 10.0
    flight_noise_margin: NonNeg = 1.5
    flight_noise_period_s: Positive = 1.0
    # the floors follow the largest std learned over this long (a lull in gusts is not calm air: a 10 s std of a
    # gusty wind's residual halves in lulls, and the next gust came as 4 false contacts per hour); a rise at once
    flight_noise_hold_s: NonNeg = 60.0

    @model_validator(mode="after")
    def _check(self) -> "DetectorConfig":
        if self.noise_floor_min_mg > self.noise_floor_mg:
            raise ValueError(f"noise_floor_min_mg ({self.noise_floor_min_mg}) must not exceed noise_floor_mg "
                             f"({self.noise_floor_mg}): the learned floor starts at noise_floor_mg and falls no lower than "
                             "noise_floor_min_mg")
        return self


class StabilizeConfig(_Model):
    """Post-impact STABILIZE (thesis 2.2.2): level, hold altitude, damp rates, bound yaw."""

    kp_z_1_s2: Positive = 6.0
    kd_z_1_s: Positive = 4.5
    kd_xy_1_s: NonNeg = 1.5  # horizontal velocity damping while levelling
    max_tilt_rad: TiltRad = deg_field("max_tilt_deg", default=math.radians(15.0))
    max_yaw_rate_rad_s: AngleRad = deg_field("max_yaw_rate_deg_s", default=math.radians(30.0))
    eps_tilt_rad: AngleRad = deg_field("eps_tilt_deg", default=math.radians(5.0))
    eps_rate_rad_s: AngleRad = deg_field("eps_rate_deg_s", default=math.radians(10.0))
    t_min_s: NonNeg = 0.5
