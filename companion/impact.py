"""Impact normal from the impulse's kinematics: removes most of the friction bias of ``f̂``.

At detection the contact normal is the direction of the estimated force (DESIGN.md 6). At an
oblique impact that force includes Coulomb friction, so ``f̂`` is rotated away from the true
normal ``n`` by up to the friction angle (atan 0.4 = 22 deg on the simulated walls), on the side
*opposite* the pre-impact slip ``t`` of the contact point: ``f = N (n - mu t)``.

A second, independent bound comes from the contact point's velocity right after the impact,
``v_c' = v' + omega' x r`` (``r`` the contact point relative to the CoM). The obstacle is rigid and
not sticky: ``v_c' · n >= 0`` (restitution ``e >= 0``), ``v_c' = e a n + b' t`` with ``a`` the
pre-impact approach speed and ``b'`` the remaining slip. The normal perpendicular to ``v_c'`` is
rotated from ``n`` by ``atan(e a / b')``, again *against* the slip. Both are lower bounds on how far
``n`` lies toward the slip direction, so the estimate is the one further toward the slip: the
velocity-based normal when it lies on the slip side of ``f̂`` within the friction cone
(``atan mu_max``), else ``f̂``. The slip that friction opposed is the post-impact one when the
contact point still slips (that includes slip made by the impact's own rotation at an off-centre
hit), else the pre-impact one. It is exact for a plastic impact that keeps slipping and never
worse than ``f̂`` when the assumptions hold. It needs slip (``|t| >= v_min``) and a contact point
still moving after the impact (``|v_c'| >= v_min``), and the bound must lie farther from ``f̂``
than its own angular uncertainty (``atan((sigma_v + |omega'| sigma_r) / |v_c'|)``: velocity and
impulse errors, and the contact point's error times the post-impact rate); otherwise ``f̂`` is
kept.

The post-impact state is computed from the *external* impulse only, so the vehicle's own
control during the window does not enter: ``v' = v_pre + J / m``, ``omega_z' = omega_z,pre +
H_z / I_zz`` with ``J = ∫ f_ext dt`` and ``H_z = ∫ m_ext,z dt`` over a window that starts a few
samples before the confirmation (a ring of recent samples) and ends when the force has decayed
or ``window_s`` has passed. Horizontal plane only (walls and poles are vertical).

Parameters: :class:`companion.config.ImpactNormalConfig` (``impact:`` in the companion file).

Pure and allocation-light: the per-sample ``push`` writes floats into preallocated lists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .config import ImpactNormalConfig

Vec2 = tuple[float, float]


@dataclass(frozen=True, slots=True)
class ImpactNormal:
    normal_xy: Vec2  # unit, from the obstacle into the vehicle, NED
    method: str  # "post_impact_velocity" | "face" | "force"
    why: str
    rotation_deg: float  # signed rotation from f̂ to the returned normal
    v_contact_pre_xy: Vec2
    v_contact_post_xy: Vec2
    impulse_xy_n_s: Vec2
    angular_impulse_z_nms: float


def _rot(a: Vec2, b: Vec2) -> float:
    """Signed angle from unit ``a`` to unit ``b`` (rad, counter-clockwise in the NE plane viewed from below)."""
    return math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])


def refine_normal(f_hat_xy: Vec2, v_c_pre_xy: Vec2, v_c_post_xy: Vec2, mu_max: float, v_min: float,
                  face_xy: Vec2 | None = None, tol_rad: float = math.radians(5.0), sigma_v: float = 0.0
                  ) -> tuple[Vec2, str, str]:
    """The impact normal from the force direction and the contact point's velocity before and after
    the impact (all horizontal, NED). Returns (normal, method, why).

    ``face_xy``: the normal of the cage face the contact point lies inside (:mod:`companion.contact`);
    exact when the contact really is inside that face, so it is taken when it is consistent with the
    bounds: on the slip side of the tighter bound (within ``tol_rad``) and inside the friction cone.
    A corner contact that the contact-point estimate placed inside a face fails this test.

    ``sigma_v``: uncertainty of ``v_c_post_xy`` (m/s); the velocity bound counts only when it lies
    farther from f̂ than its angular uncertainty ``atan(sigma_v / |v_c'|)``."""
    n, method, why, side = _bound(f_hat_xy, v_c_pre_xy, v_c_post_xy, mu_max, v_min, sigma_v)
    if face_xy is None or method == "none":
        return n, method if method != "none" else "force", why
    fh = _unit(f_hat_xy)
    nf = _unit(face_xy)
    if fh is None or nf is None:
        return n, method, why
    r_face = _rot(fh, nf)
    if abs(r_face) > math.atan(mu_max):
        return n, method, why + "; face normal outside the friction cone"
    if side == 0.0:
        return nf, "face", "no slip information: face normal"
    r_bound = _rot(fh, n)
    if r_face * side >= r_bound * side - tol_rad:
        return nf, "face", "face normal consistent with the bounds"
    return n, method, why + "; face normal behind the velocity bound"


def _unit(v: Vec2) -> Vec2 | None:
    h = math.hypot(v[0], v[1])
    if not h > 1e-9 or not math.isfinite(h):
        return None
    return (v[0] / h, v[1] / h)


def _bound(f_hat_xy: Vec2, v_c_pre_xy: Vec2, v_c_post_xy: Vec2, mu_max: float, v_min: float, sigma_v: float = 0.0
           ) -> tuple[Vec2, str, str, float]:
    """The tighter of the two lower bounds (f̂ and the post-impact velocity normal): (normal, method,
    why, side) with ``side`` the sign of the slip relative to f̂ (0: no slip information; method
    "none": no horizontal force)."""
    fh = _unit(f_hat_xy)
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
    rot = _rot((fx, fy), (nx, ny))  # from f̂ to n_v
    if rot * side <= 0.0:
        return (fx, fy), "force", "velocity bound not on the slip side", side
    if abs(rot) > math.atan(mu_max):
        return (fx, fy), "force", "velocity bound outside the friction cone", side
    if abs(rot) <= math.atan2(sigma_v, sp):
        return (fx, fy), "force", "velocity bound within its own uncertainty of f", side
    return (nx, ny), "post_impact_velocity", "ok", side


class ImpactNormalEstimator:
    """Accumulates the external impulse around a confirmed impact and refines its normal."""

    def __init__(self, mass_kg: float, izz_kgm2: float, cfg: ImpactNormalConfig | None = None):
        self.cfg = c = cfg if cfg is not None else ImpactNormalConfig()
        self.m = float(mass_kg)
        self.izz = float(izz_kgm2)
        n = c.pre_samples
        # ring of recent samples: dt, f_ned x/y, m_z, v_ned x/y, omega_z
        self._dt = [0.0] * n
        self._fx = [0.0] * n
        self._fy = [0.0] * n
        self._mz = [0.0] * n
        self._vx = [0.0] * n
        self._vy = [0.0] * n
        self._wz = [0.0] * n
        self._i = 0
        self._count = 0
        self.running = False
        self._t0 = 0.0
        self._jx = self._jy = self._hz = 0.0
        self._peak = 0.0
        self._v0 = (0.0, 0.0)
        self._w0 = 0.0
        self._r = (0.0, 0.0)
        self._f_hat = (0.0, 0.0)
        self._face: Vec2 | None = None

    def push(self, dt: float, fx: float, fy: float, mz: float, vx: float, vy: float, wz: float) -> None:
        """Every sample (before :meth:`start` / :meth:`update` of the same sample)."""
        i = self._i
        self._dt[i], self._fx[i], self._fy[i], self._mz[i] = dt, fx, fy, mz
        self._vx[i], self._vy[i], self._wz[i] = vx, vy, wz
        self._i = (i + 1) % self.cfg.pre_samples
        self._count += 1

    def start(self, t: float, r_xy: Vec2, f_hat_xy: Vec2, face_xy: Vec2 | None = None) -> None:
        """Begin a window at the confirmation: ``r_xy`` the contact point relative to the CoM (NED),
        ``f_hat_xy`` the force direction, ``face_xy`` the face normal if the point lies inside a face."""
        n = self.cfg.pre_samples
        k = min(self._count, n)
        oldest = (self._i - k) % n
        self._jx = self._jy = self._hz = 0.0
        self._peak = 0.0
        for j in range(k):
            i = (oldest + j) % n
            if j > 0:  # the oldest sample only supplies the pre-impact state
                self._jx += self._fx[i] * self._dt[i]
                self._jy += self._fy[i] * self._dt[i]
                self._hz += self._mz[i] * self._dt[i]
            self._peak = max(self._peak, math.hypot(self._fx[i], self._fy[i]))
        self._v0 = (self._vx[oldest], self._vy[oldest])
        self._w0 = self._wz[oldest]
        self._r = (float(r_xy[0]), float(r_xy[1]))
        self._f_hat = (float(f_hat_xy[0]), float(f_hat_xy[1]))
        self._face = None if face_xy is None else (float(face_xy[0]), float(face_xy[1]))
        self._t0 = t
        self.running = True

    def update(self, t: float) -> ImpactNormal | None:
        """After :meth:`push` of this sample while running: the refined normal once the window ends."""
        if not self.running:
            return None
        i = (self._i - 1) % self.cfg.pre_samples
        fx, fy, dt = self._fx[i], self._fy[i], self._dt[i]
        if t > self._t0:  # the confirmation sample is already in the ring's sum
            self._jx += fx * dt
            self._jy += fy * dt
            self._hz += self._mz[i] * dt
        f = math.hypot(fx, fy)
        self._peak = max(self._peak, f)
        c = self.cfg
        if t - self._t0 < c.window_s and not (t > self._t0 and f < c.decay_ratio * self._peak):
            return None
        self.running = False
        return self.result()

    def result(self) -> ImpactNormal:
        m, izz = self.m, self.izz
        rx, ry = self._r
        w0 = self._w0
        w1 = w0 + self._hz / izz
        v1x, v1y = self._v0[0] + self._jx / m, self._v0[1] + self._jy / m
        pre = (self._v0[0] - w0 * ry, self._v0[1] + w0 * rx)  # v + omega_z e3 x r
        post = (v1x - w1 * ry, v1y + w1 * rx)
        c = self.cfg
        sigma = c.sigma_v_m_s + abs(w1) * c.sigma_r_m
        n, method, why = refine_normal(self._f_hat, pre, post, c.mu_max, c.v_min_m_s, self._face, sigma_v=sigma)
        fh = _unit(self._f_hat)
        rot = math.degrees(_rot(fh, n)) if fh is not None and _unit(n) is not None else 0.0
        return ImpactNormal(n, method, why, rot, pre, post, (self._jx, self._jy), self._hz)


__all__ = ["ImpactNormal", "ImpactNormalEstimator", "refine_normal"]
