"""Per-obstacle contact forces from pybullet's contact points (:meth:`SimWorld.contacts_from`)."""

from __future__ import annotations

from dataclasses import dataclass

from sitl_shim.physics.shim_math import world_to_body

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ContactSample:
    obstacle: str
    force_ned: Vec3  # total contact force ON THE VEHICLE from this obstacle (normal + friction)
    point_ned: Vec3 | None  # force-weighted mean contact point on the vehicle; None without contact
    in_contact: bool


def _accumulate(pts, body: int, obstacle_index: dict[int, int], nobs: int, pc) -> tuple:
    """Per obstacle: force sum F, point sums P (force-weighted, else plain), weights W, unweighted
    point counts, touch flags; and the total moment (mx, my, mz) about ``pc``, NED."""
    F = [[0.0, 0.0, 0.0] for _ in range(nobs)]
    P = [[0.0, 0.0, 0.0] for _ in range(nobs)]
    W = [0.0] * nobs
    cnt = [0] * nobs
    touch = [False] * nobs
    mx = my = mz = 0.0
    for cp in pts:
        # The force on the manifold's body A is fnrm * contactNormalOnB (B to A) + the friction;
        # on body B it is the opposite. The vehicle may be either.
        if cp[1] == body:
            sgn, other, pa = 1.0, cp[2], cp[5]
        elif cp[2] == body:
            sgn, other, pa = -1.0, cp[1], cp[6]
        else:
            continue
        j = obstacle_index.get(other)
        if j is None:
            continue
        fnrm = cp[9]
        n, d1, d2 = cp[7], cp[11], cp[13]
        f1, f2 = cp[10], cp[12]
        fx = sgn * (fnrm * n[0] + f1 * d1[0] + f2 * d2[0])
        fy = sgn * (fnrm * n[1] + f1 * d1[1] + f2 * d2[1])
        fz = sgn * (fnrm * n[2] + f1 * d1[2] + f2 * d2[2])
        f_ned = (fx, -fy, -fz)
        pt = (pa[0], -pa[1], -pa[2])
        Fj = F[j]
        Fj[0] += f_ned[0]
        Fj[1] += f_ned[1]
        Fj[2] += f_ned[2]
        _add_point(P[j], W, cnt, j, fnrm, pt)
        if fnrm > 0.0 or cp[8] <= 0.0:
            touch[j] = True
        rx, ry, rz = pt[0] - pc[0], pt[1] - pc[1], pt[2] - pc[2]
        mx += ry * f_ned[2] - rz * f_ned[1]
        my += rz * f_ned[0] - rx * f_ned[2]
        mz += rx * f_ned[1] - ry * f_ned[0]
    return F, P, W, cnt, touch, (mx, my, mz)


def _add_point(Pj: list[float], W: list[float], cnt: list[int], j: int, fnrm: float, pt) -> None:
    """Add one contact point of obstacle ``j``: weighted by its normal force once any point is loaded."""
    wgt = fnrm if fnrm > 0.0 else 0.0
    if wgt > 0.0:
        if W[j] == 0.0:  # first loaded point: discard unloaded ones
            Pj[0] = Pj[1] = Pj[2] = 0.0
            cnt[j] = 0
        Pj[0] += wgt * pt[0]
        Pj[1] += wgt * pt[1]
        Pj[2] += wgt * pt[2]
        W[j] += wgt
    elif W[j] == 0.0:
        Pj[0] += pt[0]
        Pj[1] += pt[1]
        Pj[2] += pt[2]
        cnt[j] += 1


def sum_contacts(pts, q, pc, body: int, obstacle_index: dict[int, int],
                 obstacle_names: list[str]) -> tuple[list[ContactSample], Vec3, Vec3]:
    """(per-obstacle samples, total contact force FRD, total contact moment about ``pc`` FRD) of
    the contact points ``pts`` (pybullet's getContactPoints) on the vehicle ``body``."""
    F, P, W, cnt, touch, m = _accumulate(pts, body, obstacle_index, len(obstacle_names), pc)
    out = []
    Ft = [0.0, 0.0, 0.0]
    for j, name in enumerate(obstacle_names):
        Fj = F[j]
        Ft[0] += Fj[0]
        Ft[1] += Fj[1]
        Ft[2] += Fj[2]
        if touch[j]:
            d = W[j] if W[j] > 0.0 else float(cnt[j])
            Pj = P[j]
            point = (Pj[0] / d, Pj[1] / d, Pj[2] / d)
        else:
            point = None
        out.append(ContactSample(name, (Fj[0], Fj[1], Fj[2]), point, touch[j]))
    return out, world_to_body(q, (Ft[0], Ft[1], Ft[2])), world_to_body(q, m)
