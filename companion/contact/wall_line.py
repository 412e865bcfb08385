"""The wall line of :class:`companion.contact.wallmap.WallMap`: angle/offset form in the horizontal NED plane.

Points ``x`` on the wall satisfy ``n·x = d`` with ``n = (cos θ, sin θ)`` pointing from the wall into
the vehicle side; the tangent ``t = (-sin θ, cos θ)`` is ``n`` turned +90° about NED down.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.maths.rotations import wrap_pi

Vec2 = tuple[float, float]


@dataclass(frozen=True, slots=True)
class WallLine:
    theta_rad: float  # angle of n from north, toward east, [-π, π)
    offset_m: float  # d in n·x = d
    n_xy: Vec2  # unit normal, from the wall into the vehicle side
    t_xy: Vec2  # unit tangent, n turned +90° about down
    confidence: float  # [0, 1]
    n_points: int  # stored points used by the fit
    extent: tuple[float, float]  # (s_min, s_max) of the traced span along t
    rms_m: float = 0.0  # weighted residual of the data
    source: str = "fit"  # "fit" | "prior" | "hint"

    def signed_distance(self, p_xy: Sequence[float]) -> float:
        return self.n_xy[0] * p_xy[0] + self.n_xy[1] * p_xy[1] - self.offset_m

    def along(self, p_xy: Sequence[float]) -> float:
        return self.t_xy[0] * p_xy[0] + self.t_xy[1] * p_xy[1]

    def point_at(self, s: float) -> Vec2:
        """The point of the line at tangential coordinate ``s``."""
        d = self.offset_m
        return (d * self.n_xy[0] + s * self.t_xy[0], d * self.n_xy[1] + s * self.t_xy[1])

    def to_dict(self, z_ned: float | None) -> dict:
        """map.json's line: angle and offset in NED, the traced extent as two end points at ``z_ned``."""
        p0, p1 = self.point_at(self.extent[0]), self.point_at(self.extent[1])
        zz = 0.0 if z_ned is None else z_ned
        return {
            "valid": True,
            "source": self.source,
            "theta_rad": self.theta_rad,
            "theta_deg": math.degrees(self.theta_rad),
            "offset_m": self.offset_m,
            "normal_ned": [self.n_xy[0], self.n_xy[1], 0.0],
            "tangent_ned": [self.t_xy[0], self.t_xy[1], 0.0],
            "wall_yaw_deg": math.degrees(wrap_pi(math.atan2(self.t_xy[1], self.t_xy[0]))),
            "end_points_ned": [[p0[0], p0[1], zz], [p1[0], p1[1], zz]],
            "extent_m": [self.extent[0], self.extent[1]],
            "length_m": self.extent[1] - self.extent[0],
            "z_ned": z_ned,
            "confidence": self.confidence,
            "rms_m": self.rms_m,
        }


def line_from(theta: float, offset: float, **kw) -> WallLine:
    """A WallLine from angle and offset (tests, priors)."""
    c, s = math.cos(theta), math.sin(theta)
    kw.setdefault("confidence", 1.0)
    kw.setdefault("n_points", 0)
    kw.setdefault("extent", (0.0, 0.0))
    return WallLine(wrap_pi(theta), offset, (c, s), (-s, c), **kw)


__all__ = ["WallLine", "line_from"]
