"""Contact point and normal from the estimated wrench and the cage geometry (DESIGN.md 6, thesis 2.2.1).

Point contact: ``m = r × f`` (about the CoM, FRD). In the horizontal plane
``m_z = r_x f_y − r_y f_x`` leaves a line of candidates ``r(α) = p0 + α f_xy`` with
``p0 = (f_xy × m_z e3) / |f_xy|² = m_z (f_y, −f_x) / |f_xy|²`` (check: ``p0_x f_y − p0_y f_x = m_z``).
The force pushes *into* the vehicle, so moving along ``+f`` from the contact point enters the cage:
the contact is the line's entry point into the box, i.e. its intersection with a vertical face
whose outward normal has ``n·f < 0`` and that lies inside that face (smallest α among those).

* ``method="moment_line"``: that intersection exists (within a 1 mm tolerance, then clamped onto
  the face).
* ``method="closest_hull"``: the line misses the box (moment too large for the force and the
  cage): the hull point closest to the line (a vertical edge of the box; of two equally close
  edges the one where the force enters), on the face most opposed to the force. This is the
  thesis's "closest point between the line and the hull".
* ``method="force_only"``: ``|f_xy|`` too small (``< min_force_xy_n`` or below 10 % of ``|f|``)
  or the moment is not finite: the hull point along ``−f`` from the cage centre (3D: covers top
  and bottom faces).
* ``ok=False``: ``|f|`` is ~0 or not finite; the point is the cage centre and the normal zero.

Height of a point on a vertical face: from ``m_x = r_y f_z − r_z f_y`` and ``m_y = r_z f_x − r_x f_z``
in the least-squares sense, ``r_z = (f_x (m_y + r_x f_z) − f_y (m_x − r_y f_z)) / |f_xy|²`` when
``|f_xy|`` is large enough (``use_moment_z``) and the result lies on the face (±2 cm, then
clamped); otherwise the cage-centre height. Note that roll/pitch moments are noisier than yaw.

World: ``point_ned = p_ned + R r``, ``normal_ned = R f / |f|`` (from the obstacle into the vehicle).

Face normal (``face_margin_m`` given): when the moment line meets a vertical face farther than
``face_margin_m`` from both of its vertical edges, the contact is inside a flat face, and the
contact normal is the face's (inward) normal whatever the friction: a flat face meets a wall flush,
or a pole or an edge with its surface tangent to the face. Accepted only if ``f̂`` lies inside that
normal's friction cone (``atan mu_max``); ``normal_method`` says which normal was returned.
Near an edge (a corner contact) the normal stays ``f̂`` (see :mod:`companion.contact.impact`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.config import Cage
from companion.maths.rotations import Quat, Vec3, q_rotate, q_rotate_inv

_TOL_M = 1e-3
_TOL_Z_M = 0.02


@dataclass(frozen=True, slots=True)
class ContactGeometry:
    point_frd: Vec3
    point_ned: Vec3
    normal_frd: Vec3  # unit, from the obstacle into the vehicle (direction of f̂)
    normal_ned: Vec3
    face: str  # "+x" "-x" "+y" "-y" "+z" "-z" or ""
    method: str  # "moment_line" | "closest_hull" | "force_only"
    ok: bool
    normal_method: str = "force"  # "force" (f̂) | "face" (the face normal: contact inside a flat face)


def _ray_from_centre(c: Vec3, h: Vec3, d: Vec3) -> tuple[Vec3, str]:
    """Hull point c + t d (d unit) where the ray from the centre leaves the box; and its face."""
    best_t = math.inf
    face = ""
    for i, name in ((0, "x"), (1, "y"), (2, "z")):
        if abs(d[i]) > 1e-12:
            t = h[i] / abs(d[i])
            if t < best_t:
                best_t = t
                face = ("+" if d[i] > 0.0 else "-") + name
    return (c[0] + best_t * d[0], c[1] + best_t * d[1], c[2] + best_t * d[2]), face


def _moment_line_face(c: Vec3, h: Vec3, fx: float, fy: float, p0x: float, p0y: float) -> tuple[Vec3 | None, str]:
    """The moment line's entry point into the box through a vertical face (smallest α), and its face."""
    point: Vec3 | None = None
    face = ""
    best_a = math.inf
    # vertical faces: (axis, sign, name)
    for axis, sgn, name in ((0, 1.0, "+x"), (0, -1.0, "-x"), (1, 1.0, "+y"), (1, -1.0, "-y")):
        fa = fx if axis == 0 else fy
        if not sgn * fa < 0.0:  # force must push inward through this face
            continue
        plane = c[axis] + sgn * h[axis]
        p0a = p0x if axis == 0 else p0y
        alpha = (plane - p0a) / fa
        other = 1 - axis
        po = (p0y + alpha * fy) if axis == 0 else (p0x + alpha * fx)
        if abs(po - c[other]) <= h[other] + _TOL_M and alpha < best_a:
            best_a = alpha
            po = max(c[other] - h[other], min(c[other] + h[other], po))
            point = (plane, po, c[2]) if axis == 0 else (po, plane, c[2])
            face = name
    return point, face


def _closest_edge(c: Vec3, h: Vec3, fx: float, fy: float, fxy: float, p0x: float, p0y: float) -> tuple[Vec3, str]:
    """The line misses the box: the vertical edge closest to it (upstream of two), and the face at
    that edge most opposed to the force."""
    ux, uy = fx / fxy, fy / fxy
    # signed offset of the line from the centre, perpendicular direction e
    off = ux * (p0y - c[1]) - uy * (p0x - c[0])
    ex, ey = (-uy, ux) if off > 0.0 else (uy, -ux)
    corners = [(c[0] + sx * h[0], c[1] + sy * h[1]) for sx in (1.0, -1.0) for sy in (1.0, -1.0)]
    sup = [ex * (x - c[0]) + ey * (y - c[1]) for x, y in corners]
    smax = max(sup)
    cand = [corners[i] for i in range(4) if sup[i] >= smax - 1e-9]
    x, y = min(cand, key=lambda p: ux * p[0] + uy * p[1])  # upstream: where the force enters
    # face most opposed to the force among the two at that edge
    fx_face = ("+x" if x > c[0] else "-x", (1.0 if x > c[0] else -1.0) * ux)
    fy_face = ("+y" if y > c[1] else "-y", (1.0 if y > c[1] else -1.0) * uy)
    return (x, y, c[2]), fx_face[0] if fx_face[1] <= fy_face[1] else fy_face[0]


def _with_moment_height(point: Vec3, c: Vec3, h: Vec3, f: Vec3, mx: float, my: float, fxy2: float) -> Vec3:
    """The point's height from the roll / pitch moments (least squares) when it lies on the face."""
    fx, fy, fz = f
    rx, ry = point[0], point[1]
    rz = (fx * (my + rx * fz) - fy * (mx - ry * fz)) / fxy2
    if math.isfinite(rz) and abs(rz - c[2]) <= h[2] + _TOL_Z_M:
        rz = max(c[2] - h[2], min(c[2] + h[2], rz))
        return (rx, ry, rz)
    return point


def _face_normal(point: Vec3, face: str, c: Vec3, h: Vec3, fx: float, fy: float, fxy: float,
                 face_margin_m: float, mu_max: float) -> Vec3 | None:
    """A contact inside a flat face (not near its vertical edges): the common normal of the two
    surfaces is the face's (inward), whatever the friction; returned if f̂ lies in its friction cone."""
    axis = 0 if face[1] == "x" else 1
    other = 1 - axis
    inward = [0.0, 0.0, 0.0]
    inward[axis] = -1.0 if face[0] == "+" else 1.0
    inside = abs(point[other] - c[other]) <= h[other] - face_margin_m
    fxy_n = fx * inward[0] + fy * inward[1]
    if inside and fxy > 0.0 and fxy_n > 0.0 and math.acos(min(1.0, fxy_n / fxy)) <= math.atan(mu_max):
        return (inward[0], inward[1], inward[2])
    return None


def contact_geometry(
    f_frd: Vec3,
    m_frd: Vec3,
    cage: Cage,
    p_ned: Vec3,
    q_ned_frd: Quat,
    *,
    min_force_xy_n: float = 0.5,
    use_moment_z: bool = True,
    face_margin_m: float | None = None,
    mu_max: float = 0.6,
) -> ContactGeometry:
    """Contact point and normal (body and world) from the wrench and the cage box (module docstring)."""
    fx, fy, fz = (float(v) for v in f_frd)
    c = tuple(float(v) for v in cage.center_m)
    h = tuple(0.5 * float(s) for s in cage.size_m)
    fn = math.sqrt(fx * fx + fy * fy + fz * fz)
    if not (fn > 1e-9 and math.isfinite(fn)):
        pn = q_rotate(q_ned_frd, c)
        return ContactGeometry(c, (p_ned[0] + pn[0], p_ned[1] + pn[1], p_ned[2] + pn[2]), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "", "force_only", False)
    n_b = (fx / fn, fy / fn, fz / fn)
    mx, my, mz = (float(v) for v in m_frd)
    fxy2 = fx * fx + fy * fy
    fxy = math.sqrt(fxy2)
    m_ok = math.isfinite(mx) and math.isfinite(my) and math.isfinite(mz)

    point: Vec3 | None = None
    face = ""
    method = "force_only"
    if m_ok and fxy >= min_force_xy_n and fxy >= 0.1 * fn:
        p0x, p0y = mz * fy / fxy2, -mz * fx / fxy2
        point, face = _moment_line_face(c, h, fx, fy, p0x, p0y)
        if point is not None:
            method = "moment_line"
        else:
            point, face = _closest_edge(c, h, fx, fy, fxy, p0x, p0y)
            method = "closest_hull"
        if use_moment_z:
            point = _with_moment_height(point, c, h, (fx, fy, fz), mx, my, fxy2)
    if point is None:
        point, face = _ray_from_centre(c, h, (-n_b[0], -n_b[1], -n_b[2]))
        method = "force_only"
    normal_method = "force"
    if face_margin_m is not None and method == "moment_line" and face in ("+x", "-x", "+y", "-y"):
        n_face = _face_normal(point, face, c, h, fx, fy, fxy, face_margin_m, mu_max)
        if n_face is not None:
            n_b = n_face
            normal_method = "face"
    pw = q_rotate(q_ned_frd, point)
    nw = q_rotate(q_ned_frd, n_b)
    return ContactGeometry(point, (p_ned[0] + pw[0], p_ned[1] + pw[1], p_ned[2] + pw[2]), n_b, nw, face, method, True,
                           normal_method)

def support_point_ned(cage: Cage, p_ned: Vec3, q_ned_frd: Quat, normal_ned: Vec3,
                      flush_sin: float = math.sin(math.radians(10.0))) -> Vec3 | None:
    """Where the cage box meets an obstacle whose surface normal (into the vehicle) is ``normal_ned``, when the
    wrench gives no contact point (a contact found by the velocity jump or by being held): the box's farthest
    point along ``-normal`` (horizontal), at the cage centre's height. That is its vertical edge when the box
    meets the surface at an angle (a yawed box hits a wall with a corner, a cage half-diagonal from the centre),
    the face centre along a body axis within ``flush_sin`` of flush. None for a non-finite or vertical normal."""
    nx, ny = float(normal_ned[0]), float(normal_ned[1])
    h = math.hypot(nx, ny)
    if not (h > 1e-6 and math.isfinite(h)) or not all(math.isfinite(v) for v in (*p_ned, *q_ned_frd)):
        return None
    d = q_rotate_inv(q_ned_frd, (-nx / h, -ny / h, 0.0))  # toward the obstacle, body frame
    c = cage.center_m
    r = [float(c[0]), float(c[1]), float(c[2])]
    for a in (0, 1):
        if abs(d[a]) > flush_sin:
            r[a] += math.copysign(0.5 * float(cage.size_m[a]), d[a])
    w = q_rotate(q_ned_frd, (r[0], r[1], r[2]))
    return (p_ned[0] + w[0], p_ned[1] + w[1], p_ned[2] + w[2])


__all__ = ["ContactGeometry", "contact_geometry", "support_point_ned"]
