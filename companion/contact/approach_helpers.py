"""The APPROACH phase's helpers (DESIGN.md 7, thesis 2.3.1, 2.6): confidence weights, the circular
yaw mean, the cage-face yaw choice and the saturating yaw-rate law.

The APPROACH confidence weights ``w_r = 1 / (1 + k_r |ω_z|)`` and ``w_n = 1 / (1 + exp(k_n (|v_n| -
v0)))``, the confidence-weighted circular mean of the wall-normal yaw, which of the four cage faces
to square against a wall, and ``ψ̇ = sgn(e) ψ̇_max (1 - exp(-k |e|))``. Pure, plain floats.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from companion.maths.rotations import wrap_pi

Vec2 = tuple[float, float]
_EXP_MAX = 60.0  # exp() argument clamp (no overflow)

# cage faces: (name, yaw offset of the face's outward normal from the body x axis)
FACES: tuple[tuple[str, float], ...] = (("+x", 0.0), ("+y", 0.5 * math.pi), ("-x", math.pi), ("-y", -0.5 * math.pi))
_FACE_OFFSET = dict(FACES)


def w_rot(omega_z: float, k_r: float) -> float:
    """Rotational confidence ``w_r = 1 / (1 + k_r |ω_z|)`` (thesis 2.63)."""
    return 1.0 / (1.0 + k_r * abs(omega_z))


def w_normal(v_n: float, k_n: float, v0: float) -> float:
    """Translational confidence ``w_n = 1 / (1 + exp(k_n (|v_n| - v0)))`` (thesis 2.64)."""
    x = k_n * (abs(v_n) - v0)
    return 1.0 / (1.0 + math.exp(_EXP_MAX if x > _EXP_MAX else x))


def approach_weight(omega_z: float, v_n: float, k_r: float, k_n: float, v0: float) -> float:
    """``w = w_r w_n``; 0 for non-finite inputs."""
    w = w_rot(omega_z, k_r) * w_normal(v_n, k_n, v0)
    return w if w == w else 0.0  # NaN -> 0


class CircularMean:
    """Confidence-weighted mean of angles on the circle (handles the ±π wrap)."""

    __slots__ = ("c", "s", "w")

    def __init__(self) -> None:
        self.c = self.s = self.w = 0.0

    def reset(self) -> None:
        self.c = self.s = self.w = 0.0

    def add(self, angle_rad: float, weight: float) -> None:
        if weight > 0.0 and math.isfinite(weight) and math.isfinite(angle_rad):
            self.c += weight * math.cos(angle_rad)
            self.s += weight * math.sin(angle_rad)
            self.w += weight

    def add_forgetting(self, angle_rad: float, weight: float, keep: float) -> None:
        """Add a sample after scaling the earlier ones by ``keep`` (in (0, 1]): the mean follows the recent
        samples; ``total_weight`` still sums every weight (the evidence gathered), so :meth:`resultant` is
        not meaningful for a forgetting mean."""
        if weight > 0.0 and math.isfinite(weight) and math.isfinite(angle_rad):
            self.c = keep * self.c + weight * math.cos(angle_rad)
            self.s = keep * self.s + weight * math.sin(angle_rad)
            self.w += weight

    @property
    def total_weight(self) -> float:
        return self.w

    def mean(self) -> float | None:
        """Mean angle in [-π, π), or None without (or with cancelling) samples."""
        if self.w <= 0.0 or math.hypot(self.c, self.s) < 1e-9 * self.w:
            return None
        return wrap_pi(math.atan2(self.s, self.c))

    def resultant(self) -> float:
        """Mean resultant length in [0, 1] (1: all samples agree)."""
        return math.hypot(self.c, self.s) / self.w if self.w > 0.0 else 0.0


def circular_mean(angles_rad: Sequence[float], weights: Sequence[float] | None = None) -> float | None:
    cm = CircularMean()
    for i, a in enumerate(angles_rad):
        cm.add(a, 1.0 if weights is None else weights[i])
    return cm.mean()


def face_for_wall(wall_normal_xy: Sequence[float], current_yaw: float) -> tuple[float, str]:
    """(yaw, face) among the four cage faces: the yaw that puts ``face``'s outward normal square
    against the wall (along ``-n``, ``n`` from the wall into the vehicle), closest to ``current_yaw``."""
    phi = math.atan2(-wall_normal_xy[1], -wall_normal_xy[0])  # direction from the vehicle to the wall
    best, best_e, best_face = 0.0, math.inf, "+x"
    for name, off in FACES:
        yaw = wrap_pi(phi - off)
        e = abs(wrap_pi(yaw - current_yaw))
        if e < best_e - 1e-12:
            best, best_e, best_face = yaw, e, name
    return best, best_face


def face_yaw_for_wall(wall_normal_xy: Sequence[float], current_yaw: float) -> float:
    """Yaw (rad, [-π, π)) among the four face orientations (0/90/180/270° offsets) that squares a
    cage face to the wall, closest to the current heading."""
    return face_for_wall(wall_normal_xy, current_yaw)[0]


def yaw_for_face(wall_normal_xy: Sequence[float], face: str) -> float:
    """Yaw that puts a given face square against the wall."""
    return wrap_pi(math.atan2(-wall_normal_xy[1], -wall_normal_xy[0]) - _FACE_OFFSET[face])


def wall_normal_from_yaw(yaw: float, face: str) -> Vec2:
    """Wall normal (from the wall into the vehicle) when ``face`` is flush against it at ``yaw``."""
    a = yaw + _FACE_OFFSET[face]
    return (-math.cos(a), -math.sin(a))


def yaw_rate_law(yaw_err: float, yaw_rate_max: float, k: float) -> float:
    """Saturating yaw-rate law ``ψ̇ = sgn(e) ψ̇_max (1 - exp(-k |e|))`` (thesis 2.3.1); 0 for NaN."""
    if not math.isfinite(yaw_err):
        return 0.0
    x = k * abs(yaw_err)
    r = yaw_rate_max * (1.0 - math.exp(-(_EXP_MAX if x > _EXP_MAX else x)))
    return r if yaw_err >= 0.0 else -r


__all__ = [
    "FACES", "CircularMean", "approach_weight", "circular_mean", "face_for_wall", "face_yaw_for_wall",
    "w_normal", "w_rot", "wall_normal_from_yaw", "yaw_for_face", "yaw_rate_law",
]
