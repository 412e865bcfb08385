"""Typed, validated companion settings (``config/companion.yaml``): :class:`CompanionConfig` and its sections
(:mod:`.flight`, :mod:`.contact`, bounds in :mod:`.base`), and the vehicle and scenario
file formats re-exported from the neutral :mod:`scenario_schema` (which the simulator reads too).

Every model is frozen and rejects unknown keys. Angles are given in degrees in the files (keys
ending in ``_deg``) and stored in radians (attributes ending in ``_rad``). A bad file raises
:class:`ConfigError` whose message is one line: ``FILE: FIELD: what is wrong``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import AfterValidator, Field

from scenario_schema import (  # noqa: F401  (re-exported: the companion's modules import them from here)
    AngleRad,
    AttitudeGains,
    Cage,
    ConfigError,
    Cylinder,
    Drag,
    EstimatorModel,
    Finite,
    Floor,
    HoldGains,
    HomeLocation,
    ImuNoise,
    Mission,
    Motor,
    NonNeg,
    PositionError,
    Positive,
    Rotor,
    Scenario,
    SensorOptions,
    SimOptions,
    Start,
    ThrustModel,
    Vec2,
    Vec3,
    Vehicle,
    Wall,
    Waypoint,
    Wind,
    World,
    _Model,
    _deg_to_rad,
    _finite,
    _format_loc,
    deg_field,
    load_scenario,
    load_vehicle,
    parse_model,
    read_yaml,
    scenario_vehicle_path,
)

from companion.config.base import Accel, TiltRad, Timeout, _acute, _Settings  # noqa: F401  (re-exported)
from companion.config.flight import (  # noqa: F401  (re-exported)
    StreamRates,
    TrackingGains,
    Watchdog,
    EstimatorConfig,
    DetectorConfig,
    StabilizeConfig,
)
from companion.config.contact import (  # noqa: F401  (re-exported)
    OutputStageConfig,
    RetreatConfig,
    ApproachConfig,
    SlideConfig,
    ResumeConfig,
    WallMapConfig,
    ImpactNormalConfig,
    PipelineConfig,
    PosAngleRad,
    ThrustFrac,
    Fraction,
)


class CompanionConfig(_Model):
    # None: the system id of the autopilot heard first (an onboard computer shares its vehicle's
    # system id; PX4 SITL instance N is system N + 1)
    system_id: Annotated[int, Field(ge=1, le=255)] | None = None
    component_id: Annotated[int, Field(ge=1, le=255)] = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: Annotated[int, Field(ge=1, le=255)] | None = None  # None: the autopilot heard first
    target_component: Annotated[int, Field(ge=0, le=255)] = 1
    streams: StreamRates = StreamRates()
    tracking: TrackingGains = TrackingGains()
    watchdog: Watchdog = Watchdog()
    estimator: EstimatorConfig = EstimatorConfig()
    detector: DetectorConfig = DetectorConfig()
    stabilize: StabilizeConfig = StabilizeConfig()
    retreat: RetreatConfig = RetreatConfig()
    approach: ApproachConfig = ApproachConfig()
    slide: SlideConfig = SlideConfig()
    resume: ResumeConfig = ResumeConfig()
    wall_map: WallMapConfig = WallMapConfig()
    impact: ImpactNormalConfig = ImpactNormalConfig()
    pipeline: PipelineConfig = PipelineConfig()
    # planar: obstacles are taken as vertical (walls, poles; the thesis's planar contact model) and
    # the contact normal is the horizontal direction of the estimated force; 3d: the full direction
    contact_normal: Literal["planar", "3d"] = "planar"
    wrench_report_hz: NonNeg = 10.0  # NAMED_VALUE_FLOAT / DEBUG_VECT of the estimate to the GCS; 0 = off
    command_retry_s: Timeout = 1.0
    offboard_prestream_s: Timeout = 1.2
    mission_settle_s: Annotated[float, Field(ge=0.0, le=3600.0), AfterValidator(_finite)] = 2.0
    # the PX4 flow's bounds (companion.mission.sequencer)
    arm_retry_max_s: Timeout = 4.0  # ARM re-sent with a doubling back-off up to this (TEMPORARILY_REJECTED)
    arm_timeout_s: Timeout = 90.0  # not armed after this: give up (PX4's EKF2 takes 5-15 s after boot)
    estimator_wait_s: Timeout = 3.0  # no ESTIMATOR_STATUS within this: arm on the FC's own checks
    home_wait_s: Timeout = 3.0  # no HOME_POSITION this long after arming: NAV_TAKEOFF altitude NaN (MIS_TAKEOFF_ALT)
    takeoff_timeout_s: Timeout = 40.0  # NAV_TAKEOFF sent -> AUTO.LOITER in the air, else hand back
    offboard_timeout_s: Timeout = 10.0  # OFFBOARD requested and not granted (or the climb not settled): hand on
    climb_settle_s: Annotated[float, Field(ge=0.0, le=3600.0), AfterValidator(_finite)] = 1.0  # after a short PX4 takeoff: steady at the takeoff height this long before MISSION
    land_timeout_s: Timeout = 60.0  # AUTO.LAND requested -> landed and disarmed, else a warning
    max_arm_attempts: Annotated[int, Field(ge=1, le=20)] = 3  # disarmed by the FC before take-off this often: give up



# --------------------------------------------------------------------------- loading

def load_companion_config(path: str | Path | None) -> CompanionConfig:
    if path is None:
        return CompanionConfig()
    path = Path(path)
    return parse_model(CompanionConfig, read_yaml(path), str(path))
