"""What every settings section shares: the model base that refuses renamed keys, and the physical
bounds of the settings (tilt, timeouts, accelerations)."""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar

from pydantic import AfterValidator, Field, model_validator

from scenario_schema import AngleRad, _Model, _finite

# --------------------------------------------------------------------------- companion
# Physical bounds of the settings (besides the types), see README "Configuration": tilt limits in
# (0, 90) deg; the watchdog's IMU timeout at most 0.5 s and its position timeout at most 2 s (the
# vehicle must not fly on telemetry older than that); every other timeout (the flow's, the contact
# modes') at most 1 h; accelerations at most 100 m/s^2.


def _acute(v: float) -> float:
    if not 0.0 < v < 0.5 * math.pi:
        raise ValueError("must be in (0, 90) deg")
    return v


TiltRad = Annotated[AngleRad, AfterValidator(_acute)]  # in (0, 90) deg
Timeout = Annotated[float, Field(gt=0.0, le=3600.0), AfterValidator(_finite)]  # s, at most 1 h
Accel = Annotated[float, Field(gt=0.0, le=100.0), AfterValidator(_finite)]  # m/s^2


class _Settings(_Model):
    """A settings section whose keys were renamed (issue 13: the unit in every name) refuses an old
    key with one line naming the new one (no silent aliases: a file means one thing)."""

    RENAMED: ClassVar[dict[str, str]] = {}  # old file key -> new file key

    @model_validator(mode="before")
    @classmethod
    def _refuse_renamed(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for old, new in cls.RENAMED.items():
                if old in data:
                    raise ValueError(f"{old!r} was renamed: use {new!r} (the unit is in its name)")
        return data
