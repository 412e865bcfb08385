"""Scalar and small-vector helpers every layer shares (plain floats and tuples: the per-sample path)."""

from __future__ import annotations

import math
from collections.abc import Sequence

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


def clamp(x: float, lo: float, hi: float) -> float:
    """``x`` within ``[lo, hi]`` (NaN stays NaN)."""
    return lo if x < lo else hi if x > hi else x


def unit_xy(v: Sequence[float], eps: float = 1e-6) -> Vec2 | None:
    """The horizontal unit vector along ``(v[0], v[1])``; None when shorter than ``eps`` or not finite."""
    h = math.hypot(v[0], v[1])
    if not (h > eps and math.isfinite(h)):
        return None
    return (v[0] / h, v[1] / h)


def unit3_or_zero(v: Sequence[float], eps: float = 1e-12) -> Vec3:
    """The unit vector along ``v``; the zero vector when ``|v| <= eps``."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n) if n > eps else (0.0, 0.0, 0.0)
