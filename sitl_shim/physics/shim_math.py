"""The simulated FC's own rotation math, written apart from the companion's on purpose.

The shim checks the companion: if both sides shared one quaternion library, a convention error
(scalar order, active/passive rotation, body/world direction) would cancel out and no test
could see it. This module is written from the definitions, through the rotation matrix, and
not from ``companion.maths.rotations``:

- quaternions are ``(w, x, y, z)``, Hamilton convention, ``q_ned_frd`` maps body FRD vectors
  into the world NED frame: ``v_ned = R(q) v_frd``;
- Euler angles are PX4's: ZYX, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

Plain floats (this runs at the physics rate).
"""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

GRAVITY_M_S2 = 9.80665  # standard gravity (the shim's own constant)


def quat_unit(q) -> Quat:
    """``q`` scaled to unit norm; ValueError for a zero or non-finite quaternion."""
    w, x, y, z = (float(c) for c in q)
    s = w * w + x * x + y * y + z * z
    if not (s > 1e-12 and math.isfinite(s)):
        raise ValueError(f"not a rotation quaternion: {q!r}")
    k = 1.0 / math.sqrt(s)
    return (w * k, x * k, y * k, z * k)


def quat_product(p: Quat, q: Quat) -> Quat:
    """Hamilton product ``p q`` (apply ``q`` first, then ``p``)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw)


def quat_inverse(q: Quat) -> Quat:
    """Inverse of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_matrix(q: Quat) -> Mat3:
    """Rows of ``R(q)`` (body to world for ``q_ned_frd``)."""
    w, x, y, z = q
    return ((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)),
            (2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)),
            (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)))


def body_to_world(q: Quat, v: Vec3) -> Vec3:
    """``R(q) v``."""
    r0, r1, r2 = quat_matrix(q)
    return (r0[0] * v[0] + r0[1] * v[1] + r0[2] * v[2],
            r1[0] * v[0] + r1[1] * v[1] + r1[2] * v[2],
            r2[0] * v[0] + r2[1] * v[1] + r2[2] * v[2])


def world_to_body(q: Quat, v: Vec3) -> Vec3:
    """``R(q)^T v``."""
    r0, r1, r2 = quat_matrix(q)
    return (r0[0] * v[0] + r1[0] * v[1] + r2[0] * v[2],
            r0[1] * v[0] + r1[1] * v[1] + r2[1] * v[2],
            r0[2] * v[0] + r1[2] * v[1] + r2[2] * v[2])


def matrix_quat(R: Mat3) -> Quat:
    """Unit quaternion with ``w >= 0`` of a rotation matrix given by rows (largest-pivot method)."""
    (a, b, c), (d, e, f), (g, h, i) = R
    tr = a + e + i
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (h - f) / s, (c - g) / s, (d - b) / s)
    elif a >= e and a >= i:
        s = 2.0 * math.sqrt(max(1e-300, 1.0 + a - e - i))
        q = ((h - f) / s, 0.25 * s, (b + d) / s, (c + g) / s)
    elif e >= i:
        s = 2.0 * math.sqrt(max(1e-300, 1.0 + e - a - i))
        q = ((c - g) / s, (b + d) / s, 0.25 * s, (f + h) / s)
    else:
        s = 2.0 * math.sqrt(max(1e-300, 1.0 + i - a - e))
        q = ((d - b) / s, (c + g) / s, (f + h) / s, 0.25 * s)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return quat_unit(q)


def euler_zyx(q: Quat) -> Vec3:
    """``(roll, pitch, yaw)`` in radians of ``R = Rz(yaw) Ry(pitch) Rx(roll)``, from the matrix."""
    r0, r1, r2 = quat_matrix(q)
    pitch = math.asin(max(-1.0, min(1.0, -r2[0])))
    roll = math.atan2(r2[1], r2[2])
    yaw = math.atan2(r1[0], r0[0])
    return (roll, pitch, yaw)


def quat_from_euler_zyx(roll: float, pitch: float, yaw: float) -> Quat:
    """Quaternion of ``Rz(yaw) Ry(pitch) Rx(roll)``, as the product of the three axis rotations."""
    qz = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
    qy = (math.cos(0.5 * pitch), 0.0, math.sin(0.5 * pitch), 0.0)
    qx = (math.cos(0.5 * roll), math.sin(0.5 * roll), 0.0, 0.0)
    return quat_product(quat_product(qz, qy), qx)


def heading(q: Quat) -> float:
    """Yaw (rad) of the body x axis projected on the horizontal plane."""
    r0, r1, _ = quat_matrix(q)
    return math.atan2(r1[0], r0[0])
