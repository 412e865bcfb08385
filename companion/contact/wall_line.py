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


def line_from(theta: float, offset: float, **kw) -> WallLine:
    """A WallLine from angle and offset (tests, priors)."""
    c, s = math.cos(theta), math.sin(theta)
    kw.setdefault("confidence", 1.0)
    kw.setdefault("n_points", 0)
    kw.setdefault("extent", (0.0, 0.0))
    return WallLine(wrap_pi(theta), offset, (c, s), (-s, c), **kw)


__all__ = ["WallLine", "line_from"]
