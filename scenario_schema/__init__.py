"""The file formats both sides read: vehicle files and scenario (mission) files.

A neutral package: the companion (``companion.config`` re-exports these) and the simulated flight
controller (``sitl_shim``) both load scenarios and vehicles through it, and the shim imports
nothing else of the companion's (no codec, rotation or thrust mapping: a convention error there
would cancel out; ``tests/test_shim_independence.py``).

Every model is frozen and rejects unknown keys. Angles are given in degrees in the files (keys
ending in ``_deg``) and stored in radians (attributes ending in ``_rad``). Vectors are NED / FRD as
their names say. A bad file raises :class:`ConfigError` whose message is one line:
``FILE: FIELD: what is wrong`` (a file that is not UTF-8 text, invalid YAML, a key given twice,
an unknown key, a value out of its physical range, a start or waypoint inside an obstacle or below
the floor).

Physical bounds (beyond the types: every number finite, sizes and gains positive):

- positions (start, waypoints, obstacles): within 10 km of the origin (``POSITION_MAX_M``);
  altitudes (take-off altitude, a waypoint's height above home): at most 1 km (``ALTITUDE_MAX_M``);
  obstacle sizes at most 10 km; the vehicle's cage at most 50 m a side, rotors within 50 m of
  the centre of mass, propeller radius at most 5 m.
- mass: at most 1000 kg (``MASS_MAX_KG``); inertia at most 10^4 kg m^2.
- speeds (waypoint speed, the FC's hold speeds): at most 100 m/s (``SPEED_MAX_M_S``);
  accelerations at most 100 m/s^2; wind: each mean component at most 50 m/s (hurricane force is
  33 m/s), gust std at most 20 m/s.
- tilt limits: in (0, 90] deg; angular rate limits at most 3600 deg/s.
- durations in seconds: a waypoint's hold at most 1 h, the simulator's time limit at most 24 h, its
  lockstep timeout at most 10 s and its setpoint-loss timeout at most 60 s.
- friction coefficients in [0, 10], restitution in [0, 1].
- geometry (:func:`check_geometry`, needs the vehicle): the cage at the start must not overlap an
  obstacle; no waypoint may put the cage's bottom below the floor, nor (contact policy ``slide``)
  lie inside an obstacle.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)


class ConfigError(ValueError):
    """A configuration file is unreadable or invalid. ``str(err)`` is one line."""


def _deg_to_rad(v: Any) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return v  # let pydantic report the type error
    return math.radians(float(v))


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError("must be a finite number")
    return v


POSITION_MAX_M = 1.0e4  # positions within 10 km of the origin
ALTITUDE_MAX_M = 1.0e3  # take-off altitude and waypoint height above home
SIZE_MAX_M = 1.0e4  # obstacle dimensions
VEHICLE_SIZE_MAX_M = 50.0  # cage sides, rotor positions
MASS_MAX_KG = 1.0e3
INERTIA_MAX_KGM2 = 1.0e4
SPEED_MAX_M_S = 100.0
ACCEL_MAX_M_S2 = 100.0
WIND_MAX_M_S = 50.0
GUST_STD_MAX_M_S = 20.0
TILT_MAX_DEG = 90.0
RATE_MAX_DEG_S = 3600.0
HOLD_MAX_S = 3600.0
TIME_LIMIT_MAX_S = 86400.0


def _in(lo: float | None, hi: float, *, lo_open: bool = True) -> Any:
    """A finite float in (lo, hi] (or [lo, hi] with ``lo_open=False``; no lower bound with lo None)."""
    lower = {} if lo is None else ({"gt": lo} if lo_open else {"ge": lo})
    return Annotated[float, Field(le=hi, **lower), AfterValidator(_finite)]


def _abs_at_most(limit: float, unit: str) -> Any:
    def check(v: float) -> float:
        if abs(v) > limit:
            raise ValueError(f"must be within +-{limit:g} {unit}")
        return v
    return Annotated[float, AfterValidator(_finite), AfterValidator(check)]


def _deg_at_most(limit_deg: float, *, positive: bool = True) -> Any:
    """An angle (degrees in the file, radians stored) in (0, limit] deg (or [0, limit])."""
    def check(v: float) -> float:
        if (v <= 0.0 if positive else v < 0.0) or v > math.radians(limit_deg) * (1 + 1e-12):
            raise ValueError(f"must be in {'(' if positive else '['}0, {limit_deg:g}] deg")
        return v
    return Annotated[float, BeforeValidator(_deg_to_rad), AfterValidator(_finite), AfterValidator(check)]


Finite = Annotated[float, AfterValidator(_finite)]
Positive = Annotated[float, Field(gt=0.0), AfterValidator(_finite)]
NonNeg = Annotated[float, Field(ge=0.0), AfterValidator(_finite)]
Vec3 = tuple[Finite, Finite, Finite]
Vec2 = tuple[Finite, Finite]


def deg_field(alias: str, **kw: Any) -> Any:
    """A field read from ``alias`` (degrees in the file) and stored in radians."""
    return Field(validation_alias=alias, **kw)


AngleRad = Annotated[float, BeforeValidator(_deg_to_rad), AfterValidator(_finite)]
Coord = _abs_at_most(POSITION_MAX_M, "m")  # a world position component
PosVec2 = tuple[Coord, Coord]
PosVec3 = tuple[Coord, Coord, Coord]
VehicleCoord = _abs_at_most(VEHICLE_SIZE_MAX_M, "m")
Size = _in(0.0, SIZE_MAX_M)
Speed = _in(0.0, SPEED_MAX_M_S)
Accel = _in(0.0, ACCEL_MAX_M_S2)
TiltLimitRad = _deg_at_most(TILT_MAX_DEG)  # (0, 90] deg
RateLimitRad = _deg_at_most(RATE_MAX_DEG_S)  # (0, 3600] deg/s
Friction = _in(0.0, 10.0, lo_open=False)
Restitution = _in(0.0, 1.0, lo_open=False)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=False)


# --------------------------------------------------------------------------- vehicle


class Rotor(_Model):
    """One rotor, like PX4's CA_ROTORn_* parameters. Thrust acts along -z_b (FRD)."""

    position_m: tuple[VehicleCoord, VehicleCoord, VehicleCoord]  # FRD, from the centre of mass
    spin: Literal["ccw", "cw"]  # seen from above; ccw rotors give +yaw reaction torque in FRD
    k_f: Positive  # thrust coefficient, N / (rad/s)^2
    k_m: NonNeg  # reaction torque per thrust, m  (torque = k_m * thrust)

    @property
    def spin_sign(self) -> float:
        return 1.0 if self.spin == "ccw" else -1.0


class Motor(_Model):
    time_constant_s: _in(0.0, 10.0)
    min_speed_rad_s: NonNeg  # armed idle
    max_speed_rad_s: Positive

    @model_validator(mode="after")
    def _check(self) -> "Motor":
        if self.min_speed_rad_s >= self.max_speed_rad_s:
            raise ValueError("min_speed_rad_s must be below max_speed_rad_s")
        return self


class Cage(_Model):
    """Axis-aligned box in FRD enclosing the rotors: the collision shape."""

    size_m: tuple[_in(0.0, VEHICLE_SIZE_MAX_M), _in(0.0, VEHICLE_SIZE_MAX_M), _in(0.0, VEHICLE_SIZE_MAX_M)]
    center_m: tuple[VehicleCoord, VehicleCoord, VehicleCoord] = (0.0, 0.0, 0.0)
    # simulator only: a compliant cage (Bullet's soft contact, spring and damper along the normal).
    # None: Bullet's rigid contact, an impact over in ~1 ms. A contact lasts about
    # pi sqrt(m / k): 740 kN/m gives ~10 ms for 7.5 kg. The companion does not use these.
    contact_stiffness_n_m: Positive | None = None
    contact_damping_n_s_m: NonNeg | None = None

    @model_validator(mode="after")
    def _soft_pair(self) -> "Cage":
        if (self.contact_stiffness_n_m is None) != (self.contact_damping_n_s_m is None):
            raise ValueError("contact_stiffness_n_m and contact_damping_n_s_m must be given together")
        return self


class Drag(_Model):
    body_quadratic_n_per_m2s2: tuple[NonNeg, NonNeg, NonNeg] = (0.0, 0.0, 0.0)  # F = -c |v| v per FRD axis
    rotor_drag_n_per_m_s_per_rad_s: NonNeg = 0.0  # F_xy = -k * sum(w_i) * v_rel_xy (blade flapping/induced)
    body_linear_n_per_m_s: tuple[NonNeg, NonNeg, NonNeg] = (0.0, 0.0, 0.0)  # F = -k v per FRD axis (PX4 SIH_KDV)
    angular_nm_per_rad_s: tuple[NonNeg, NonNeg, NonNeg] = (0.0, 0.0, 0.0)  # M = -k omega per FRD axis (SIH_KDW)


class ThrustModel(_Model):
    """How the autopilot maps normalized collective thrust u in [0, 1] to newtons.

    linear: T = u * max_thrust_n.  quadratic: T = u^2 * max_thrust_n (u proportional
    to rotor speed). max_thrust_n defaults to the sum of k_f * max_speed^2.
    """

    kind: Literal["linear", "quadratic"] = "linear"
    max_thrust_n: Positive | None = None


class AttitudeGains(_Model):
    """Simulated FC inner loop, in PX4's own parameters and units (defaults: PX4's, as flown by
    PX4 SITL's SIH quad). The rate loop outputs PX4's *normalized* torque (1 = the allocator's
    full-scale command), so rate gains are per vehicle: a heavier frame needs larger ones.

    att_p: MC_ROLL_P, MC_PITCH_P, MC_YAW_P (1/s); yaw_weight: MC_YAW_WEIGHT;
    rate_p / rate_i / rate_d / rate_ff / rate_k: MC_{ROLL,PITCH,YAW}RATE_{P,I,D,FF,K}
    (normalized torque per rad/s, per rad, per rad/s^2); rate_i_limit: MC_{R,P,Y}R_INT_LIM
    (normalized torque); max_rate: MC_{ROLL,PITCH,YAW}RATE_MAX; gyro_cutoff_hz /
    dgyro_cutoff_hz: IMU_GYRO_CUTOFF / IMU_DGYRO_CUTOFF (0 = off); max_tilt: MPC_TILTMAX_AIR
    (AUTO modes only: PX4 flies an OFFBOARD attitude setpoint at any tilt).
    """

    att_p: tuple[Positive, Positive, Positive] = (6.5, 6.5, 2.8)
    yaw_weight: Annotated[float, Field(gt=0.0, le=1.0)] = 0.4
    rate_p: tuple[NonNeg, NonNeg, NonNeg] = (0.15, 0.15, 0.2)
    rate_i: tuple[NonNeg, NonNeg, NonNeg] = (0.2, 0.2, 0.1)
    rate_d: tuple[NonNeg, NonNeg, NonNeg] = (0.003, 0.003, 0.0)
    rate_ff: tuple[NonNeg, NonNeg, NonNeg] = (0.0, 0.0, 0.0)
    rate_k: tuple[Positive, Positive, Positive] = (1.0, 1.0, 1.0)
    rate_i_limit: tuple[NonNeg, NonNeg, NonNeg] = (0.3, 0.3, 0.3)
    max_rate_rad_s: tuple[RateLimitRad, RateLimitRad, RateLimitRad] = deg_field(
        "max_rate_deg_s", default=(math.radians(220), math.radians(220), math.radians(200))
    )
    gyro_cutoff_hz: Annotated[float, Field(ge=0.0, le=1000.0)] = 40.0
    dgyro_cutoff_hz: Annotated[float, Field(ge=0.0, le=1000.0)] = 30.0
    max_tilt_rad: TiltLimitRad = deg_field("max_tilt_deg", default=math.radians(45.0))


class HoldGains(_Model):
    """FC's own position control for AUTO.TAKEOFF / LOITER / LAND, in PX4's MPC_* terms; defaults
    are PX4's (mc_pos_control_params.c, as PX4 SITL's SIH quad flies). PX4's jerk-limited AUTO
    trajectory generator is not modelled: the setpoint steps, the speed limits shape the motion.

    pos_p / pos_p_z: MPC_XY_P / MPC_Z_P (1/s); vel_p / vel_p_z: MPC_XY_VEL_P_ACC / MPC_Z_VEL_P_ACC
    (m/s^2 per m/s); vel_i / vel_i_z: MPC_XY_VEL_I_ACC / MPC_Z_VEL_I_ACC (m/s^2 per m);
    vel_d: MPC_XY_VEL_D_ACC (on the velocity derivative, low-passed at MPC_VELD_LP 5 Hz);
    max_speed_m_s: MPC_XY_CRUISE; takeoff_speed_m_s: vertical speed limit (MPC_TKO_SPEED).
    """

    pos_p: Positive = 0.95
    pos_p_z: Positive = 1.0
    vel_p: Positive = 1.8
    vel_p_z: Positive = 4.0
    vel_i: NonNeg = 0.4
    vel_i_z: NonNeg = 2.0
    vel_d: NonNeg = 0.2
    max_speed_m_s: Speed = 5.0
    takeoff_speed_m_s: Speed = 1.5


class Vehicle(_Model):
    name: str
    mass_kg: _in(0.0, MASS_MAX_KG)
    inertia_kgm2: tuple[_in(0.0, INERTIA_MAX_KGM2), _in(0.0, INERTIA_MAX_KGM2), _in(0.0, INERTIA_MAX_KGM2)]  # FRD
    propeller_radius_m: _in(0.0, 5.0)
    rotors: list[Rotor] = Field(min_length=4)
    motor: Motor
    cage: Cage
    drag: Drag = Drag()
    thrust_model: ThrustModel = ThrustModel()
    autopilot: AttitudeGains = AttitudeGains()
    hold: HoldGains = HoldGains()
    mav_type: int = Field(default=14, ge=0, le=50)  # HEARTBEAT type: 14 octorotor, 2 quadrotor


# --------------------------------------------------------------------------- scenario


class Floor(_Model):
    friction: Friction = 0.8
    restitution: Restitution = 0.0


class Wall(_Model):
    """A finite vertical box. position_m is the NED centre of its footprint (z ignored: it stands on the floor)."""

    name: str
    position_m: PosVec2
    yaw_rad: AngleRad = deg_field("yaw_deg")  # direction of its length axis from north, clockwise
    length_m: Size
    height_m: Size
    thickness_m: Size
    friction: Friction = 0.5
    restitution: Restitution = 0.1


class Cylinder(_Model):
    """A pole (vertical) or a branch (horizontal, axis along yaw)."""

    name: str
    position_m: PosVec3  # NED centre of the cylinder
    radius_m: Size
    length_m: Size
    axis: Literal["vertical", "horizontal"] = "vertical"
    yaw_rad: AngleRad = deg_field("yaw_deg", default=0.0)
    friction: Friction = 0.5
    restitution: Restitution = 0.1


PUSH_FORCE_MAX_N = 200.0


class Push(_Model):
    """A scripted external force on the vehicle (simulator only): something leaning on or pushing the cage, the
    light sustained touch an obstacle gives when the vehicle drifts onto it, without the impact a flight into a
    rigid obstacle always has. Applied at ``point_frd_m`` (body FRD, from the CoM; default the CoM), fixed in
    NED, ramped linearly from 0 over ``rise_s``, held, ramped back over ``rise_s``: ``duration_s`` from the start
    of the rise to the end of the fall. ``start_s`` is simulation time since boot (the mission starts about 14 s
    in). Ground truth logs it as an obstacle of kind ``push`` (in contact while its force is not zero)."""

    name: str
    start_s: NonNeg
    duration_s: Positive
    rise_s: NonNeg = 0.2
    force_ned_n: tuple[Finite, Finite, Finite]
    point_frd_m: tuple[VehicleCoord, VehicleCoord, VehicleCoord] = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _check(self) -> "Push":
        if 2.0 * self.rise_s > self.duration_s:
            raise ValueError(f"rise_s ({self.rise_s}) must be at most half of duration_s ({self.duration_s})")
        mag = math.sqrt(sum(f * f for f in self.force_ned_n))
        if not 0.0 < mag <= PUSH_FORCE_MAX_N:
            raise ValueError(f"force_ned_n: magnitude {mag:.3g} N must be in (0, {PUSH_FORCE_MAX_N:g}]")
        return self

    def scale_at(self, t_s: float) -> float:
        """The share (0..1) of ``force_ned_n`` applied at simulation time ``t_s``."""
        u = t_s - self.start_s
        if u <= 0.0 or u >= self.duration_s:
            return 0.0
        r = self.rise_s
        if r <= 0.0:
            return 1.0
        return min(1.0, u / r, (self.duration_s - u) / r)


class World(_Model):
    floor: Floor = Floor()
    walls: list[Wall] = []
    cylinders: list[Cylinder] = []
    pushes: list[Push] = []

    @model_validator(mode="after")
    def _unique(self) -> "World":
        names = [w.name for w in self.walls] + [c.name for c in self.cylinders] + [q.name for q in self.pushes]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"obstacle names must be unique, repeated: {sorted(dup)}")
        return self


class Start(_Model):
    position_m: PosVec2  # NED north, east; the vehicle starts landed on the floor
    yaw_rad: AngleRad = deg_field("yaw_deg", default=0.0)


class Waypoint(_Model):
    position_m: tuple[Coord, Coord, _in(-ALTITUDE_MAX_M, POSITION_MAX_M)]  # NED (z negative above the floor)
    speed_m_s: Speed = 1.0
    yaw_rad: AngleRad | None = deg_field("yaw_deg", default=None)  # None: keep the current yaw
    hold_s: _in(0.0, HOLD_MAX_S, lo_open=False) = 0.0


class Mission(_Model):
    takeoff_altitude_m: _in(0.0, ALTITUDE_MAX_M) = 1.5
    acceptance_radius_m: _in(0.0, 100.0) = 0.3
    max_accel_m_s2: Accel = 2.0
    max_yaw_rate_rad_s: RateLimitRad = deg_field("max_yaw_rate_deg_s", default=math.radians(45.0))
    contact_policy: Literal["slide", "hold", "abort"] = "slide"
    # after the last waypoint: land (AUTO.LAND, wait for landed and disarmed) or hold it in OFFBOARD
    end: Literal["land", "hold"] = "land"
    # waypoint z is relative to the home's local z (HOME_POSITION): PX4's local z on the ground is
    # rarely 0 (EKF2 drifts by decimetres before take-off)
    waypoints: list[Waypoint] = Field(min_length=1)


class Wind(_Model):
    mean_ned_m_s: tuple[_abs_at_most(WIND_MAX_M_S, "m/s"), _abs_at_most(WIND_MAX_M_S, "m/s"),
                        _abs_at_most(WIND_MAX_M_S, "m/s")] = (0.0, 0.0, 0.0)
    gust_std_m_s: _in(0.0, GUST_STD_MAX_M_S, lo_open=False) = 0.0  # per axis, Ornstein-Uhlenbeck
    gust_tau_s: _in(0.0, HOLD_MAX_S) = 2.0


class ImuNoise(_Model):
    """Defaults: TDK InvenSense ICM-42688-P datasheet (as on Pixhawk 6C/6X)."""

    model: str = "ICM-42688-P"
    accel_noise_density_ug_rthz: NonNeg = 70.0
    gyro_noise_density_mdps_rthz: NonNeg = 2.8
    accel_bias_sigma_m_s2: NonNeg = 0.05  # turn-on bias, drawn per run from the seed
    gyro_bias_sigma_rad_s: NonNeg = 0.002
    accel_bias_walk_m_s3_rthz: NonNeg = 0.0004
    gyro_bias_walk_rad_s2_rthz: NonNeg = 0.00004
    scale: NonNeg = 1.0  # multiplies every noise term; 0 gives perfect sensors
    # accelerometer full-scale range per axis, applied to every physics-rate sample before the
    # IMU's averaging (the ICM-42688-P at PX4's setting: +-16 g = 156.9 m/s^2). None: unclipped.
    accel_range_m_s2: Positive | None = None


class PositionError(_Model):
    """A slowly wandering error of the FC's position estimate, as a GNSS-aided EKF has; off by default
    (the shim's position source is mocap-grade).

    Velocity stds 0: first-order Gauss-Markov per axis on the position (std ``*_std_m``, correlation
    time ``tau_s``), the velocity exact. Velocity stds > 0 (an EKF's velocity wanders too: EKF2 on PX4
    SIH, ``tests/px4_estimate_error.py``): second order, the velocity error a Gauss-Markov process
    (std ``*_velocity_std_m_s``, correlation time ``tau_s``) and the position error its integral with
    a leak chosen so that its std is ``*_std_m``."""

    horizontal_std_m: Annotated[float, Field(ge=0.0, le=10.0)] = 0.0
    vertical_std_m: Annotated[float, Field(ge=0.0, le=10.0)] = 0.0
    tau_s: Annotated[float, Field(gt=0.0, le=600.0)] = 3.0
    horizontal_velocity_std_m_s: Annotated[float, Field(ge=0.0, le=10.0)] = 0.0
    vertical_velocity_std_m_s: Annotated[float, Field(ge=0.0, le=10.0)] = 0.0

    @model_validator(mode="after")
    def _both_or_neither(self):
        for axis, sp, sv in (("horizontal", self.horizontal_std_m, self.horizontal_velocity_std_m_s),
                             ("vertical", self.vertical_std_m, self.vertical_velocity_std_m_s)):
            if sv > 0.0 and not sp > 0.0:
                raise ValueError(f"{axis}_velocity_std_m_s > 0 needs {axis}_std_m > 0 (the position error is "
                                 "the velocity error's leaky integral)")
        return self


class SensorOptions(_Model):
    imu: ImuNoise = ImuNoise()
    position_error: PositionError = PositionError()
    position_noise_m: NonNeg = 0.005
    velocity_noise_m_s: NonNeg = 0.01
    attitude_noise_rad: AngleRad = deg_field("attitude_noise_deg", default=math.radians(0.1))
    esc_rpm_noise: NonNeg = 20.0


class HomeLocation(_Model):
    """Geodetic position of the world origin on the ground (the simulated EKF's origin), as PX4 SIH's
    PX4_HOME_LAT / PX4_HOME_LON / PX4_HOME_ALT (defaults: SIH's, ../shared/px4-sitl/README.md)."""

    latitude_deg: Annotated[float, Field(ge=-89.0, le=89.0), AfterValidator(_finite)] = 47.397742
    longitude_deg: Annotated[float, Field(ge=-180.0, le=180.0), AfterValidator(_finite)] = 8.545594
    altitude_amsl_m: Annotated[float, Field(ge=-500.0, le=9000.0), AfterValidator(_finite)] = 489.4


class EstimatorModel(_Model):
    """What the simulated FC's estimator (PX4's EKF2) reports, apart from the ground truth.

    ``ready_after_s``: sim time after boot at which the estimator has converged (arming allowed,
    ESTIMATOR_STATUS flags set, home set), drawn uniformly from this range with the seed (equal
    bounds: fixed). PX4 SITL: 5-15 s. ``z_offset_m``: local z of the reported position minus the
    true one, drawn uniformly from this range; ``z_drift_max_m_s``: it then drifts linearly at a
    rate drawn from [-max, max] (PX4 SITL: decimetres on the ground and after take-off).
    """

    ready_after_s: tuple[NonNeg, NonNeg] = (5.0, 8.0)
    z_offset_m: tuple[Finite, Finite] = (-0.4, 0.4)
    z_drift_max_m_s: NonNeg = 0.003

    @model_validator(mode="after")
    def _ranges(self) -> "EstimatorModel":
        for name in ("ready_after_s", "z_offset_m"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}: the lower bound ({lo}) is above the upper one ({hi})")
        if max(abs(v) for v in self.z_offset_m) > 5.0:
            raise ValueError("z_offset_m: at most 5 m")
        return self


class LinkImpairment(_Model):
    """Impairment the shim applies to its UDP link, both directions (``sitl_shim/fc/impair.py``):
    each datagram is lost with probability ``loss``, delayed by up to ``jitter_ms`` (uniform,
    order kept), held back behind the next one with probability ``reorder`` and delivered twice
    with probability ``duplicate``. ``seed``: None uses the run's seed. Default: a perfect link."""

    loss: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    jitter_ms: Annotated[float, Field(ge=0.0, le=10000.0)] = 0.0
    reorder: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    duplicate: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    seed: int | None = None


class SimOptions(_Model):
    physics_hz: Annotated[int, Field(ge=100, le=10000)] = 1000
    inner_loop_hz: Annotated[int, Field(ge=50, le=10000)] = 500
    imu_hz: Annotated[int, Field(ge=10, le=10000)] = 250  # sensor sample rate (max HIGHRES_IMU rate)
    time_limit_s: _in(0.0, TIME_LIMIT_MAX_S) = 60.0
    seed: int = 0
    lockstep_timeout_s: _in(0.0, 10.0) = 0.05
    setpoint_loss_timeout_s: _in(0.0, 60.0) = 1.0  # PX4 COM_OF_LOSS_T
    wind: Wind = Wind()
    sensors: SensorOptions = SensorOptions()
    home: HomeLocation = HomeLocation()
    estimator: EstimatorModel = EstimatorModel()
    link: LinkImpairment = LinkImpairment()
    # ESC telemetry the simulated FC sends: "full" (ESC_STATUS / ESC_INFO at any requested rate up to
    # imu_hz, like DShot telemetry), "10hz" (at most 10 Hz whatever is requested, like UART ESC
    # telemetry), "off" (never sent, requests still ACCEPTED, like PX4 SIH or PWM ESCs)
    esc_telemetry: Literal["full", "10hz", "off"] = "full"
    # the companion's SET_MESSAGE_INTERVAL requests: "honour" (PX4 itself, up to its limits), "ignore" (ACKed
    # ACCEPTED, the FC's onboard default rates kept: HIGHRES_IMU and ATTITUDE_QUATERNION 50 Hz,
    # LOCAL_POSITION_NED 30 Hz, ESC 10 Hz, as behind a router or a link that rate-limits), "deny" (ACKed DENIED,
    # defaults kept)
    stream_requests: Literal["honour", "ignore", "deny"] = "honour"

    @model_validator(mode="after")
    def _ratios(self) -> "SimOptions":
        for name in ("inner_loop_hz", "imu_hz"):
            rate = getattr(self, name)
            if rate > self.physics_hz or self.physics_hz % rate:
                raise ValueError(f"{name} ({rate}) must divide physics_hz ({self.physics_hz})")
        return self


class Scenario(_Model):
    name: str
    description: str = ""
    vehicle: str  # path to a vehicle file, relative to the scenario file
    world: World = World()
    start: Start
    mission: Mission
    sim: SimOptions = SimOptions()


# --------------------------------------------------------------------------- loading


def _format_loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


MAX_FILE_BYTES = 16 * 1024 * 1024  # a settings file is a few kB


class _DuplicateKey(yaml.YAMLError):
    def __init__(self, key: Any, first: Any, mark: Any) -> None:
        super().__init__(f"duplicate key {key!r}")
        self.key, self.first, self.mark = key, first, mark


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects a key given twice in one mapping (PyYAML keeps the last silently)."""

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable key: SafeLoader reports it
                    continue
                if first is not None:
                    raise _DuplicateKey(key, first, key_node.start_mark)
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


def read_yaml(path: Path) -> Any:
    """Parse a YAML file; every problem is a one-line ConfigError naming the file (and where)."""
    path = Path(path)
    try:
        if path.is_dir():
            raise ConfigError(f"{path}: (top level): is a directory, not a file")
        raw = path.read_bytes() if path.stat().st_size <= MAX_FILE_BYTES else None
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror}") from None
    if raw is None:
        raise ConfigError(f"{path}: (top level): file too large for a YAML settings file "
                          f"(over {MAX_FILE_BYTES // (1024 * 1024)} MiB)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: (top level): not a UTF-8 text file (byte 0x{raw[e.start]:02x} at offset "
                          f"{e.start}): a binary file?") from None
    if "\x00" in text:
        raise ConfigError(f"{path}: (top level): not a text file (NUL byte at offset {text.index(chr(0))})")
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except _DuplicateKey as e:
        raise ConfigError(f"{path}: {e.key}: key given twice (line {e.first.line + 1} and line "
                          f"{e.mark.line + 1}); remove one") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ConfigError(f"{path}: {where}invalid YAML: {problem}") from None
    except RecursionError:
        raise ConfigError(f"{path}: (top level): invalid YAML: nested too deeply") from None


def parse_model(model: type[_Model], data: Any, source: str) -> Any:
    """Validate ``data`` against ``model``; errors become one-line ConfigErrors. An unknown key is
    reported before anything else (a misspelt key also leaves its field missing)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: (top level): expected a mapping, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except ValidationError as e:
        errs = e.errors()
        unknown = [err for err in errs if err["type"] == "extra_forbidden"]
        first = unknown[0] if unknown else errs[0]
        msg = first["msg"]
        if first["type"] == "extra_forbidden":
            msg = "unknown key"
            siblings = [str(err["loc"][-1]) for err in errs if err["type"] == "missing"
                        and tuple(err["loc"][:-1]) == tuple(first["loc"][:-1])]
            close = difflib.get_close_matches(str(first["loc"][-1]), siblings, n=1)
            if close:
                msg += f" (did you mean {close[0]!r}?)"
        elif first["type"] == "missing":
            msg = "required field is missing"
        elif msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        more = f" (and {len(errs) - 1} more problem{'s' if len(errs) > 2 else ''})" if len(errs) > 1 else ""
        raise ConfigError(f"{source}: {_format_loc(tuple(first['loc']))}: {msg}{more}") from None


def load_vehicle(path: str | Path) -> Vehicle:
    path = Path(path)
    return parse_model(Vehicle, read_yaml(path), str(path))



def load_scenario(path: str | Path) -> tuple[Scenario, Vehicle]:
    """Load a scenario file and the vehicle file it names (relative to the scenario), and check the
    start and the waypoints against the world (:func:`check_geometry`)."""
    path = Path(path)
    scenario = parse_model(Scenario, read_yaml(path), str(path))
    vpath = scenario_vehicle_path(path, scenario)
    if not vpath.exists():
        raise ConfigError(f"{path}: vehicle: file not found: {scenario.vehicle} (looked for {vpath})")
    if not vpath.is_file():
        raise ConfigError(f"{path}: vehicle: not a file: {scenario.vehicle} (looked for {vpath})")
    vehicle = load_vehicle(vpath)
    check_geometry(scenario, vehicle, str(path))
    return scenario, vehicle


GEOMETRY_TOL_M = 1e-3  # touching is allowed, overlapping by more than this is not


def _rect(center: tuple[float, float], yaw: float, half_len: float, half_wid: float) -> tuple[Any, ...]:
    """A rectangle in the (north, east) plane: centre, unit length axis, unit width axis, half sizes."""
    u = (math.cos(yaw), math.sin(yaw))
    return center, u, (-u[1], u[0]), half_len, half_wid


def _rects_overlap(a: tuple[Any, ...], b: tuple[Any, ...], tol: float) -> bool:
    """Separating-axis test of two rectangles; True when they overlap by more than ``tol``."""
    d = (b[0][0] - a[0][0], b[0][1] - a[0][1])
    for axis in (a[1], a[2], b[1], b[2]):
        def extent(r: tuple[Any, ...]) -> float:
            return (r[3] * abs(r[1][0] * axis[0] + r[1][1] * axis[1])
                    + r[4] * abs(r[2][0] * axis[0] + r[2][1] * axis[1]))
        if abs(d[0] * axis[0] + d[1] * axis[1]) >= extent(a) + extent(b) - tol:
            return False
    return True


def _rect_circle_overlap(r: tuple[Any, ...], c: tuple[float, float], radius: float, tol: float) -> bool:
    d = (c[0] - r[0][0], c[1] - r[0][1])
    along = d[0] * r[1][0] + d[1] * r[1][1]
    across = d[0] * r[2][0] + d[1] * r[2][1]
    dx = max(abs(along) - r[3], 0.0)
    dy = max(abs(across) - r[4], 0.0)
    return math.hypot(dx, dy) < radius - tol


def _in_rect(r: tuple[Any, ...], pt: tuple[float, float], tol: float) -> bool:
    d = (pt[0] - r[0][0], pt[1] - r[0][1])
    return (abs(d[0] * r[1][0] + d[1] * r[1][1]) < r[3] - tol
            and abs(d[0] * r[2][0] + d[1] * r[2][1]) < r[4] - tol)


def _obstacles(world: World) -> list[tuple[str, str, Any]]:
    """(kind, name, obstacle) for every obstacle."""
    return [("wall", w.name, w) for w in world.walls] + [("cylinder", c.name, c) for c in world.cylinders]


def check_geometry(scenario: Scenario, vehicle: Vehicle, source: str) -> None:
    """The vehicle's cage at the start must not overlap an obstacle (it stands on the floor there);
    no waypoint may be low enough to put the cage's bottom below the floor; with contact policy
    ``slide`` (every waypoint is to be reached) no waypoint may lie inside an obstacle (with ``hold``
    or ``abort`` the mission ends at the first contact, and the impact scenarios aim through the
    wall). Raises a one-line ConfigError naming the field and the obstacle."""
    tol = GEOMETRY_TOL_M
    cage = vehicle.cage
    cx, cy, cz = cage.center_m
    sx, sy, sz = cage.size_m
    st = scenario.start
    yaw = st.yaw_rad
    n0 = st.position_m[0] + cx * math.cos(yaw) - cy * math.sin(yaw)
    e0 = st.position_m[1] + cx * math.sin(yaw) + cy * math.cos(yaw)
    foot = _rect((n0, e0), yaw, sx / 2.0, sy / 2.0)  # the cage on the floor: heights 0 .. sz
    for kind, name, ob in _obstacles(scenario.world):
        if kind == "wall":
            hit = _rects_overlap(foot, _rect(ob.position_m, ob.yaw_rad, ob.length_m / 2.0, ob.thickness_m / 2.0), tol)
        elif ob.axis == "vertical":
            z_lo, z_hi = ob.position_m[2] - ob.length_m / 2.0, ob.position_m[2] + ob.length_m / 2.0
            hit = (z_lo < -tol and z_hi > -sz + tol
                   and _rect_circle_overlap(foot, (ob.position_m[0], ob.position_m[1]), ob.radius_m, tol))
        else:
            z_lo, z_hi = ob.position_m[2] - ob.radius_m, ob.position_m[2] + ob.radius_m
            hit = (z_lo < -tol and z_hi > -sz + tol and _rects_overlap(
                foot, _rect((ob.position_m[0], ob.position_m[1]), ob.yaw_rad, ob.length_m / 2.0, ob.radius_m), tol))
        if hit:
            raise ConfigError(f"{source}: start.position_m: the vehicle's cage at the start "
                              f"({st.position_m[0]:g}, {st.position_m[1]:g}) overlaps {kind} {name!r}")
    bottom = cz + sz / 2.0  # the cage's bottom below the centre of mass (FRD z, level)
    for i, wp in enumerate(scenario.mission.waypoints):
        n, e, z = wp.position_m
        field = f"mission.waypoints[{i}].position_m"
        if z + bottom > tol:
            raise ConfigError(f"{source}: {field}: below the floor (z {z:g} m puts the cage's bottom "
                              f"{z + bottom:.3g} m under it; z is down, the floor is z = 0)")
        if scenario.mission.contact_policy != "slide":
            continue  # hold / abort end the mission at the first contact: a waypoint may be an aim point
        for kind, name, ob in _obstacles(scenario.world):  # through an obstacle (the impact scenarios)
            if kind == "wall":
                inside = -ob.height_m + tol < z < -tol and _in_rect(
                    _rect(ob.position_m, ob.yaw_rad, ob.length_m / 2.0, ob.thickness_m / 2.0), (n, e), tol)
            elif ob.axis == "vertical":
                inside = (abs(z - ob.position_m[2]) < ob.length_m / 2.0 - tol
                          and math.hypot(n - ob.position_m[0], e - ob.position_m[1]) < ob.radius_m - tol)
            else:
                u = (math.cos(ob.yaw_rad), math.sin(ob.yaw_rad))
                dn, de, dz = n - ob.position_m[0], e - ob.position_m[1], z - ob.position_m[2]
                along = dn * u[0] + de * u[1]
                across = -dn * u[1] + de * u[0]
                inside = abs(along) < ob.length_m / 2.0 - tol and math.hypot(across, dz) < ob.radius_m - tol
            if inside:
                raise ConfigError(f"{source}: {field}: ({n:g}, {e:g}, {z:g}) is inside {kind} {name!r}")


def scenario_vehicle_path(scenario_path: str | Path, scenario: Scenario) -> Path:
    vpath = Path(scenario.vehicle)
    return vpath if vpath.is_absolute() else (Path(scenario_path).parent / vpath).resolve()
