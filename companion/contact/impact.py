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

Planar kinematics (any contact): the post-impact state is computed from the *external* impulse
only, so the vehicle's own control during the window does not enter: ``v' = v_pre + J / m``,
``omega_z' = omega_z,pre + H_z / I_zz`` with ``J = ∫ f_ext dt`` and ``H_z = ∫ m_ext,z dt`` over a
window that starts a few samples before the confirmation (a ring of recent samples) and ends when
the force has decayed or ``window_s`` has passed, ``r`` the contact point found at detection.
Horizontal plane only (walls and poles are vertical).

Corner contacts (cage geometry given): a level box that meets a wall or a pole at a non-flush angle
touches it with a vertical edge. The burst's raw impulse ``J`` (below) and the window's angular
impulse ``H`` give the impulse's line of action ``r x J = H`` (:func:`companion.contact.geometry.contact_geometry`,
in the body frame of the attitude before the burst); when it meets a vertical face within
``corner_snap_cage`` cage half-sizes of its edge the contact point is that edge, and when it passes outside the box
(a later touch in the window) its closest vertical edge; the height is the one the roll and pitch
angular impulse give. The kinematics are then 3-D and taken at the impact itself: the raw
(unfiltered) impulse of the burst (the samples with at least ``raw_share`` of the peak raw force;
the filtered window also carries the thrust and drag model's error, 1 N over 70 ms is 1 cm/s), the
body rate right after the burst (the first gyro sample after it, taken back half a sample along
the slope to the next: the autopilot's rate loop damps the spin at once), the attitude before the
burst, and the pre-impact velocity of a complementary filter (the accelerometer less its hover
offset, pulled toward each LOCAL_POSITION_NED sample by ``velocity_filter_gain``):
``v_c' = v_pre + J_raw / m + R (omega' x r)``. A *sticking* impact (friction held the contact point)
leaves it moving along the normal at the restitution speed, while the impulse itself is off the
normal by the friction it took; at an off-centre corner this friction can even push along the
pre-impact slip (about 10 deg at 30 deg incidence on a mu 0.4 wall, measured from ground truth).
So when ``v_c'`` is at least ``v_min`` fast, inside the friction cone of the raw impulse and points
away from the approach, the normal is its direction (method ``sticking``, error about
``atan(sigma / |v_c'|)`` with ``sigma = stick_sigma_v + |omega'| stick_sigma_r``); otherwise the
planar rule above runs on these kinematics with the raw impulse's direction as f̂.

Without ESC telemetry (a sample with ``moment_from_torques=False`` in the window) the moment
estimate is the gyro channel's (:mod:`companion.estimation.wrench`): it carries the autopilot's control
torque, which over the window cancels much of the impact's angular impulse (measured on the
off-centre pole: 0.10 instead of 0.60 N m s about z). So the angular impulse is taken from the
burst alone, where the autopilot has not answered yet (motor lag): ``H = J (omega' - omega_pre)``
with the gyro before the burst and right after it (the corner branch's rates), rotated with the
attitude before the burst; the planar branch's post-impact yaw rate is then the measured one.
Without a burst (no pre/post samples) the window's integral is kept.

Parameters: :class:`companion.config.ImpactNormalConfig` (``impact:`` in the companion file).

The per-sample ``push`` stores the caller's tuples in a preallocated ring (one small record per
sample); the geometry runs once per impact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.config import Cage, ImpactNormalConfig, StreamRates
from companion.contact.geometry import contact_geometry
from companion.contact.normal_bounds import refine_normal, rotation_rad
from companion.maths.vectors import unit_xy
from companion.maths.rotations import Quat, Vec3, cross, norm, q_rotate, q_rotate_inv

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
    contact_point_frd: Vec3 | None = None  # the corner-contact point, when that branch ran
    raw_impulse_ned_n_s: Vec3 | None = None  # the raw burst's impulse (corner branch)
    omega_post_frd: Vec3 | None = None  # the gyro right after the burst (corner branch)


@dataclass(frozen=True, slots=True)
class ImpactSample:
    """What the estimator needs of one IMU sample (all already computed by the caller)."""

    dt: float
    f_frd: Vec3  # filtered external force
    m_frd: Vec3  # filtered external moment about the CoM
    f_raw_frd: Vec3  # raw (unfiltered) external force
    v_ned: Vec3  # the FC's velocity (LOCAL_POSITION_NED, held between updates)
    new_position: bool  # v_ned is a new LOCAL_POSITION_NED sample
    acc_frd: Vec3  # specific force from the accelerometer, less its hover-calibrated offset
    gyro_frd: Vec3
    q_ned_frd: Quat  # this sample's attitude: the body vectors are rotated with it when needed
    moment_from_torques: bool = True  # m_frd is the momentum observer's (ESC torques); False: the gyro channel


class ImpactNormalEstimator:
    """Accumulates the external impulse around a confirmed impact and refines its normal: the
    planar rule for any contact, the corner-contact kinematics and the sticking test when the
    cage geometry is given (module docstring)."""

    def __init__(self, mass_kg: float, izz_kgm2: float, cfg: ImpactNormalConfig | None = None,
                 cage: Cage | None = None, inertia_kgm2: Vec3 | None = None,
                 imu_rate_hz: float = StreamRates().highres_imu_hz):
        self.cfg = c = cfg if cfg is not None else ImpactNormalConfig()
        # the ring before the confirmation, in samples at the IMU rate (pre_s seconds)
        self.pre_samples = max(1, round(c.pre_s * imu_rate_hz))
        # corner snap distance (m): relative to the cage's half-size (none without a cage)
        self.corner_snap_m = c.corner_snap_cage * 0.5 * max(cage.size_m[0], cage.size_m[1]) if cage is not None else 0.0
        self.m = float(mass_kg)
        self.izz = float(izz_kgm2)
        # diagonal inertia for the gyro-based angular impulse (default: izz about every axis)
        self.inertia = tuple(float(j) for j in inertia_kgm2) if inertia_kgm2 is not None else (self.izz,) * 3
        self._gyro_moment = False  # a window sample had no torque information
        self.cage = cage
        n = self.pre_samples
        self._ring: list[ImpactSample | None] = [None] * n
        self._vhat_ring: list[Vec2] = [(0.0, 0.0)] * n  # filtered horizontal velocity after each sample
        self._i = 0
        self._count = 0
        self._vhat: Vec2 | None = None
        self.running = False
        self._t0 = 0.0
        self._j3 = [0.0, 0.0, 0.0]  # window integrals, NED: filtered force and moment
        self._h3 = [0.0, 0.0, 0.0]
        self._peak = 0.0
        self._v0 = (0.0, 0.0)
        self._w0 = 0.0
        self._r = (0.0, 0.0)
        self._f_hat = (0.0, 0.0)
        self._face: Vec2 | None = None
        # the raw burst
        self._b_open = False
        self._b_peak = 0.0
        self._b_j = [0.0, 0.0, 0.0]
        self._b_pre: ImpactSample | None = None  # the sample before the burst
        self._b_vpre: Vec2 = (0.0, 0.0)
        self._b_post: ImpactSample | None = None  # the first sample after it
        self._b_post2: ImpactSample | None = None  # and the next (the gyro's slope)

    # ------------------------------------------------------------------ per sample
    def push(self, s: ImpactSample) -> None:
        """Every sample (before :meth:`start` / :meth:`update` of the same sample)."""
        v = self._vhat
        vm = s.v_ned
        if v is None:
            v = (vm[0], vm[1])
        else:
            # horizontal kinematic acceleration: the first two rows of R_ned_frd times the specific
            # force (gravity is vertical)
            w, x, y, z = s.q_ned_frd
            a = s.acc_frd
            dt = s.dt
            ax = (1.0 - 2.0 * (y * y + z * z)) * a[0] + 2.0 * (x * y - w * z) * a[1] + 2.0 * (x * z + w * y) * a[2]
            ay = 2.0 * (x * y + w * z) * a[0] + (1.0 - 2.0 * (x * x + z * z)) * a[1] + 2.0 * (y * z - w * x) * a[2]
            vx, vy = v[0] + ax * dt, v[1] + ay * dt
            if s.new_position:
                g = self.cfg.velocity_filter_gain
                vx, vy = vx + g * (vm[0] - vx), vy + g * (vm[1] - vy)
            v = (vx, vy)
        if not (math.isfinite(v[0]) and math.isfinite(v[1])):  # keep the last good estimate (None: none yet)
            v = self._vhat
        self._vhat = v
        i = self._i
        self._ring[i] = s
        self._vhat_ring[i] = v if v is not None else (vm[0], vm[1])
        self._i = (i + 1) % self.pre_samples
        self._count += 1

    def start(self, t: float, r_xy: Vec2, f_hat_xy: Vec2, face_xy: Vec2 | None = None) -> None:
        """Begin a window at the confirmation: ``r_xy`` the contact point relative to the CoM (NED),
        ``f_hat_xy`` the force direction, ``face_xy`` the face normal if the point lies inside a face."""
        n = self.pre_samples
        k = min(self._count, n)
        if k == 0:  # nothing pushed yet: no impulse to refine
            return
        oldest = (self._i - k) % n
        self._j3 = [0.0, 0.0, 0.0]
        self._h3 = [0.0, 0.0, 0.0]
        self._gyro_moment = False
        self._peak = 0.0
        samples = [self._ring[(oldest + j) % n] for j in range(k)]
        vhats = [self._vhat_ring[(oldest + j) % n] for j in range(k)]
        for j, s in enumerate(samples):
            f_ned = q_rotate(s.q_ned_frd, s.f_frd)
            if j > 0:  # the oldest sample only supplies the pre-impact state
                self._add_window(s, f_ned)
            self._peak = max(self._peak, math.hypot(f_ned[0], f_ned[1]))
        first = samples[0]
        self._v0 = (first.v_ned[0], first.v_ned[1])
        g = first.gyro_frd
        self._w0 = q_rotate(first.q_ned_frd, g)[2]  # yaw rate about down
        self._r = (float(r_xy[0]), float(r_xy[1]))
        self._f_hat = (float(f_hat_xy[0]), float(f_hat_xy[1]))
        self._face = None if face_xy is None else (float(face_xy[0]), float(face_xy[1]))
        # the raw burst: the run of samples around the largest raw force in the ring
        self._b_open = False
        self._b_j = [0.0, 0.0, 0.0]
        self._b_pre = self._b_post = self._b_post2 = None
        mags = [norm(s.f_raw_frd) for s in samples]  # a rotation keeps the norm
        jp = max(range(1, k), key=lambda j: mags[j]) if k > 1 else 0
        self._b_peak = mags[jp]
        lo = jp
        share = self.cfg.raw_share * self._b_peak
        while lo > 1 and mags[lo - 1] >= share:
            lo -= 1
        self._b_pre = samples[lo - 1] if lo >= 1 else None
        self._b_vpre = vhats[lo - 1] if lo >= 1 else vhats[0]
        hi = jp
        while hi + 1 < k and mags[hi + 1] >= share:
            hi += 1
        for j in range(lo, hi + 1):
            self._add_burst(samples[j])
        if hi + 1 < k:
            self._b_post = samples[hi + 1]
            if hi + 2 < k:
                self._b_post2 = samples[hi + 2]
        else:
            self._b_open = True  # the burst may go on after the confirmation
        self._t0 = t
        self.running = True

    def _add_window(self, s: ImpactSample, f_ned: Vec3) -> None:
        dt = s.dt
        if not s.moment_from_torques:
            self._gyro_moment = True
        m_ned = q_rotate(s.q_ned_frd, s.m_frd)
        for a in range(3):
            self._j3[a] += f_ned[a] * dt
            self._h3[a] += m_ned[a] * dt

    def _add_burst(self, s: ImpactSample) -> None:
        raw = q_rotate(s.q_ned_frd, s.f_raw_frd)
        for a in range(3):
            self._b_j[a] += raw[a] * s.dt

    def update(self, t: float) -> ImpactNormal | None:
        """After :meth:`push` of this sample while running: the refined normal once the window ends."""
        if not self.running:
            return None
        s = self._ring[(self._i - 1) % self.pre_samples]
        f_ned = q_rotate(s.q_ned_frd, s.f_frd)
        if t > self._t0:  # the confirmation sample is already in the ring's sum
            self._add_window(s, f_ned)
            if self._b_post is not None and self._b_post2 is None and s is not self._b_post:
                self._b_post2 = s
            if self._b_open:
                mag = norm(s.f_raw_frd)
                if mag >= self.cfg.raw_share * self._b_peak:
                    self._add_burst(s)
                    self._b_peak = max(self._b_peak, mag)
                else:
                    self._b_open = False
                    self._b_post = s
        f = math.hypot(f_ned[0], f_ned[1])
        self._peak = max(self._peak, f)
        c = self.cfg
        if t - self._t0 < c.window_s and not (t > self._t0 and f < c.decay_ratio * self._peak):
            return None
        self.running = False
        return self.result()

    def _burst_angular_impulse(self) -> None:
        """Gyro channel: the window's angular impulse replaced by the burst's J (omega' - omega_pre), NED."""
        if not self._gyro_moment or self._b_pre is None or self._b_post is None:
            return
        w0, w1, J = self._b_pre.gyro_frd, self._omega_post(), self.inertia
        h_b = (J[0] * (w1[0] - w0[0]), J[1] * (w1[1] - w0[1]), J[2] * (w1[2] - w0[2]))
        h = q_rotate(self._b_pre.q_ned_frd, h_b)
        if all(math.isfinite(a) for a in h):
            self._h3 = [h[0], h[1], h[2]]

    def result(self) -> ImpactNormal:
        self._burst_angular_impulse()
        planar = self._planar()
        corner = self._corner()
        if corner is None:
            return planar
        r_frd, pre3, post3 = corner
        c = self.cfg
        jx, jy = self._b_j[0], self._b_j[1]
        jh = unit_xy((jx, jy), 1e-9)
        if jh is None:
            return planar
        pre, post = (pre3[0], pre3[1]), (post3[0], post3[1])
        sp = math.hypot(post[0], post[1])
        w1 = self._omega_post()
        common = dict(v_contact_pre_xy=pre, v_contact_post_xy=post, impulse_xy_n_s=(jx, jy),
                      angular_impulse_z_nms=self._h3[2], contact_point_frd=r_frd,
                      raw_impulse_ned_n_s=(self._b_j[0], self._b_j[1], self._b_j[2]), omega_post_frd=w1)
        sigma = c.stick_sigma_v_m_s + norm(w1) * c.stick_sigma_r_m
        if sp >= c.v_min_m_s and math.isfinite(sp):
            u = (post[0] / sp, post[1] / sp)
            rot = rotation_rad(jh, u)
            receding = pre[0] * u[0] + pre[1] * u[1] < 0.0  # the contact point came in against it
            if abs(rot) <= math.atan(c.mu_max) and receding:
                return ImpactNormal(u, "sticking", "contact point leaves along the normal", math.degrees(rot),
                                    **common)
        n, method, why = refine_normal(jh, pre, post, c.mu_max, c.v_min_m_s, None, sigma_v=sigma)
        fh = unit_xy(jh, 1e-9)
        rot = math.degrees(rotation_rad(fh, n)) if fh is not None and unit_xy(n, 1e-9) is not None else 0.0
        return ImpactNormal(n, method, "corner contact: " + why, rot, **common)

    def _planar(self) -> ImpactNormal:
        m, izz = self.m, self.izz
        rx, ry = self._r
        w0 = self._w0
        jx, jy, hz = self._j3[0], self._j3[1], self._h3[2]
        w1 = w0 + hz / izz
        v1x, v1y = self._v0[0] + jx / m, self._v0[1] + jy / m
        pre = (self._v0[0] - w0 * ry, self._v0[1] + w0 * rx)  # v + omega_z e3 x r
        post = (v1x - w1 * ry, v1y + w1 * rx)
        c = self.cfg
        sigma = c.sigma_v_m_s + abs(w1) * c.sigma_r_m
        n, method, why = refine_normal(self._f_hat, pre, post, c.mu_max, c.v_min_m_s, self._face, sigma_v=sigma)
        fh = unit_xy(self._f_hat, 1e-9)
        rot = math.degrees(rotation_rad(fh, n)) if fh is not None and unit_xy(n, 1e-9) is not None else 0.0
        return ImpactNormal(n, method, why, rot, pre, post, (jx, jy), hz)

    def _omega_post(self) -> Vec3:
        """Body rate right after the burst: the first post-burst gyro sample (its period's mean, ~half
        a period after the burst) taken back half a period along the slope to the next one (the
        autopilot's rate loop starts to damp the spin at once)."""
        w1 = self._b_post.gyro_frd
        p2 = self._b_post2
        if p2 is None:
            return w1
        w2 = p2.gyro_frd
        return (1.5 * w1[0] - 0.5 * w2[0], 1.5 * w1[1] - 0.5 * w2[1], 1.5 * w1[2] - 0.5 * w2[2])

    def _corner(self) -> tuple[Vec3, Vec3, Vec3] | None:
        """(contact point FRD, pre- and post-impact contact-point velocity NED) for a contact at a
        vertical cage edge, else None."""
        cage, post = self.cage, self._b_post
        if cage is None or post is None or self._b_pre is None:
            return None
        # the attitude at the impact: the sample before the burst (the vehicle was not yet turning;
        # the post-burst sample's attitude has already turned with the spin)
        q1 = self._b_pre.q_ned_frd
        j_b = q_rotate_inv(q1, (self._b_j[0], self._b_j[1], self._b_j[2]))  # the raw burst's impulse
        h_b = q_rotate_inv(q1, (self._h3[0], self._h3[1], self._h3[2]))
        geo = contact_geometry(j_b, h_b, cage, (0.0, 0.0, 0.0), q1, min_force_xy_n=0.0)  # impulses, N s
        if not geo.ok or geo.method not in ("moment_line", "closest_hull"):
            return None
        cx, cy = cage.center_m[0], cage.center_m[1]
        hx, hy = 0.5 * cage.size_m[0], 0.5 * cage.size_m[1]
        x, y, z = geo.point_frd
        snap = self.corner_snap_m
        if geo.method == "closest_hull":  # the line passes outside the box: its nearest vertical edge
            pass
        elif geo.face in ("+x", "-x") and hy - abs(y - cy) <= snap:
            y = cy + math.copysign(hy, y - cy)
        elif geo.face in ("+y", "-y") and hx - abs(x - cx) <= snap:
            x = cx + math.copysign(hx, x - cx)
        else:
            return None
        r_b = (x, y, z)
        m = self.m
        v0 = (self._b_vpre[0], self._b_vpre[1], 0.0)  # only the horizontal parts are used
        w0 = self._b_pre.gyro_frd
        pre = _add3(v0, q_rotate(q1, cross(w0, r_b)))
        v1 = (v0[0] + self._b_j[0] / m, v0[1] + self._b_j[1] / m, v0[2] + self._b_j[2] / m)
        post_v = _add3(v1, q_rotate(q1, cross(self._omega_post(), r_b)))
        if not all(math.isfinite(a) for a in pre + post_v):
            return None
        return r_b, pre, post_v


def _add3(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


__all__ = ["ImpactNormal", "ImpactNormalEstimator", "ImpactSample", "refine_normal"]
