"""The planar impact-normal rule (:mod:`companion.contact.impact`): the tighter of two lower bounds.

At an oblique impact the estimated force ``f̂`` is rotated from the true normal by friction, against
the slip; the normal perpendicular to the contact point's post-impact velocity is rotated against
it too. Both are lower bounds on how far the normal lies toward the slip, so :func:`refine_normal`
takes the one further toward the slip (within the friction cone and beyond its own uncertainty),
or a cage face's normal when it is consistent with them. All horizontal, NED; pure, plain floats.
"""

from __future__ import annotations

import math

from companion.maths.vectors import unit_xy

Vec2 = tuple[float, float]


def rotation_rad(a: Vec2, b: Vec2) -> float:
    """Signed angle from unit ``a`` to unit ``b`` (rad, counter-clockwise in the NE plane viewed from below)."""
    return math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])


def refine_normal(f_hat_xy: Vec2, v_c_pre_xy: Vec2, v_c_post_xy: Vec2, mu_max: float, v_min: float,
                  face_xy: Vec2 | None = None, tol_rad: float = math.radians(5.0), sigma_v: float = 0.0
                  ) -> tuple[Vec2, str, str]:
    """The impact normal from the force direction and the contact point's velocity before and after
    the impact (all horizontal, NED). Returns (normal, method, why).

    ``face_xy``: the normal of the cage face the contact point lies inside (:mod:`companion.contact.geometry`);
    exact when the contact really is inside that face, so it is taken when it is consistent with the
    bounds: on the slip side of the tighter bound (within ``tol_rad``) and inside the friction cone.
    A corner contact that the contact-point estimate placed inside a face fails this test.

    ``sigma_v``: uncertainty of ``v_c_post_xy`` (m/s); the velocity bound counts only when it lies
    farther from f̂ than its angular uncertainty ``atan(sigma_v / |v_c'|)``."""
    n, method, why, side = _bound(f_hat_xy, v_c_pre_xy, v_c_post_xy, mu_max, v_min, sigma_v)
    if face_xy is None or method == "none":
        return n, method if method != "none" else "force", why
    fh = unit_xy(f_hat_xy, 1e-9)
    nf = unit_xy(face_xy, 1e-9)
    if fh is None or nf is None:
        return n, method, why
    r_face = rotation_rad(fh, nf)
    if abs(r_face) > math.atan(mu_max):
        return n, method, why + "; face normal outside the friction cone"
    if side == 0.0:
        return nf, "face", "no slip information: face normal"
    r_bound = rotation_rad(fh, n)
    if r_face * side >= r_bound * side - tol_rad:
        return nf, "face", "face normal consistent with the bounds"
    return n, method, why + "; face normal behind the velocity bound"


def _bound(f_hat_xy: Vec2, v_c_pre_xy: Vec2, v_c_post_xy: Vec2, mu_max: float, v_min: float, sigma_v: float = 0.0
           ) -> tuple[Vec2, str, str, float]:
    """The tighter of the two lower bounds (f̂ and the post-impact velocity normal): (normal, method,
    why, side) with ``side`` the sign of the slip relative to f̂ (0: no slip information; method
    "none": no horizontal force)."""
    fh = unit_xy(f_hat_xy, 1e-9)
    if fh is None:
        return (0.0, 0.0), "none", "no horizontal force", 0.0
    fx, fy = fh
    ax, ay = v_c_pre_xy
    an = ax * fx + ay * fy
    tx, ty = ax - an * fx, ay - an * fy  # pre-impact slip relative to f̂
    bx, by = v_c_post_xy
    bn = bx * fx + by * fy
    ux, uy = bx - bn * fx, by - bn * fy  # post-impact slip relative to f̂
    # the slip during the impact, which friction opposes: the post-impact slip when there is one
    # (it also covers slip that the impact's own rotation creates, e.g. an off-centre hit), else
    # the pre-impact slip (a sticking impact)
    if math.hypot(ux, uy) >= v_min:
        side = 1.0 if fx * uy - fy * ux > 0.0 else -1.0  # +1: the slip is counter-clockwise of f̂
    elif math.hypot(tx, ty) >= v_min:
        side = 1.0 if fx * ty - fy * tx > 0.0 else -1.0
    else:
        return (fx, fy), "force", "no slip", 0.0
    if not math.isfinite(side):
        return (fx, fy), "force", "no slip", 0.0
    if an >= 0.0:
        return (fx, fy), "force", "contact point not approaching along f", side
    sp = math.hypot(bx, by)
    if not math.isfinite(sp) or sp < v_min:
        return (fx, fy), "force", "contact point at rest after the impact", side
    nx, ny = -by / sp, bx / sp  # perpendicular to v_c', on the side of f̂
    if nx * fx + ny * fy < 0.0:
        nx, ny = -nx, -ny
    rot = rotation_rad((fx, fy), (nx, ny))  # from f̂ to n_v
    if rot * side <= 0.0:
        return (fx, fy), "force", "velocity bound not on the slip side", side
    if abs(rot) > math.atan(mu_max):
        return (fx, fy), "force", "velocity bound outside the friction cone", side
    if abs(rot) <= math.atan2(sigma_v, sp):
        return (fx, fy), "force", "velocity bound within its own uncertainty of f", side
    return (nx, ny), "post_impact_velocity", "ok", side


__all__ = ["refine_normal", "rotation_rad"]
