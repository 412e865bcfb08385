"""The output-stage math every controller shares: a desired force (NED, N) to an attitude, the lift
floor, and the altitude PD of the contact modes. Written once; the SE(3) tracking controller, STABILIZE
and the contact modes' force shaper all call it.
"""

from __future__ import annotations

import math

from companion.maths.rotations import R_to_q
from companion.maths.vectors import clamp

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

MIN_LIFT_FRACTION = 0.2  # never command less than 20 % of the weight as lift (a_z <= 0.8 g)


def attitude_from_force(F_ned: Vec3, yaw_rad: float) -> Quat:
    """Attitude ``q_ned_frd`` whose body z points along ``-F`` (the thrust, along ``-z_b``, produces
    ``F``) with heading ``yaw_rad`` (Lee, Leok, McClamroch 2010: ``b2 = b3 x b1c``, ``b1c =
    (cos yaw, sin yaw, 0)``). ``F`` must not be horizontal or zero (the callers keep a lift floor)."""
    Fx, Fy, Fz = F_ned
    n = math.sqrt(Fx * Fx + Fy * Fy + Fz * Fz)
    b3x, b3y, b3z = -Fx / n, -Fy / n, -Fz / n
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    b2x, b2y, b2z = -b3z * s, b3z * c, b3x * s - b3y * c
    m = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    b2x, b2y, b2z = b2x / m, b2y / m, b2z / m
    b1x = b2y * b3z - b2z * b3y
    b1y = b2z * b3x - b2x * b3z
    b1z = b2x * b3y - b2y * b3x
    return R_to_q(((b1x, b2x, b3x), (b1y, b2y, b3y), (b1z, b2z, b3z)))


def altitude_pd(kp_1_s2: float, kd_1_s: float, z_ref_ned: float, z_ned: float, vz_ned: float,
                a_max_m_s2: float) -> float:
    """Vertical acceleration (NED, m/s^2, before gravity) holding ``z_ref_ned``, within ``±a_max``."""
    return clamp(kp_1_s2 * (z_ref_ned - z_ned) - kd_1_s * vz_ned, -a_max_m_s2, a_max_m_s2)
