"""The only place that knows pybullet is z-up.

Project frames: world NED, body FRD, quaternions ``(w, x, y, z)`` ``q_ned_frd`` (body to world).
pybullet frames used by the shim: world NWU (x north, y west, z up), body FLU (x forward,
y left, z up). Both conversions are the same constant rotation ``D = diag(1, -1, -1)`` (a half
turn about x), so for vectors ``v_pb = D v_ned`` (and ``D`` is its own inverse), and for
attitudes ``R_nwu_flu = D R_ned_frd D``; for a quaternion that is ``(w, x, -y, -z)``.
pybullet orders quaternions ``(x, y, z, w)``.
"""

from __future__ import annotations

from collections.abc import Sequence

Vec3 = tuple[float, float, float]


def ned_to_pb(v: Sequence[float]) -> Vec3:
    """NED (or FRD) vector to pybullet NWU (or FLU)."""
    return (v[0], -v[1], -v[2])


def pb_to_ned(v: Sequence[float]) -> Vec3:
    """pybullet NWU (or FLU) vector to NED (or FRD)."""
    return (v[0], -v[1], -v[2])


def q_ned_frd_to_pb(q_wxyz: Sequence[float]) -> tuple[float, float, float, float]:
    """q_ned_frd (w, x, y, z) -> pybullet q_nwu_flu in pybullet order (x, y, z, w)."""
    return (q_wxyz[1], -q_wxyz[2], -q_wxyz[3], q_wxyz[0])


def q_pb_to_ned_frd(q_xyzw: Sequence[float]) -> tuple[float, float, float, float]:
    """pybullet q_nwu_flu (x, y, z, w) -> q_ned_frd (w, x, y, z)."""
    return (q_xyzw[3], q_xyzw[0], -q_xyzw[1], -q_xyzw[2])


def yaw_ned_to_pb(yaw: float) -> float:
    """Heading from north clockwise (NED) -> rotation about pybullet +z (counter-clockwise)."""
    return -yaw


def yaw_pb_to_ned(yaw: float) -> float:
    return -yaw
