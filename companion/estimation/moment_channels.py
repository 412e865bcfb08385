"""The moment channels of the wrench estimator (:mod:`companion.estimation.wrench`).

**Moment block** (momentum observer, thesis (2.31)). ``r_k = K_m [p_k - p_0 - Σ (τ - ω×Jω + r) Δt]``
with ``p = Jω``. Subtracting consecutive steps gives the identical incremental form
``r_k = r_{k-1} + K_m Δt (Δp/Δt - (τ - ω×Jω) - r_{k-1})``, which is what is implemented (no
ever-growing ``p_0`` / sum), with ``K_m Δt`` replaced by the exact ``1 - exp(-K_m Δt)``. ``Δp``
is a difference of momenta over one step, i.e. the integral of ``dp/dt``: the gyro is never
differentiated and divided by a step of its own. ``τ`` and ``ω×Jω`` are averaged over the step
(trapezoid). ``ṙ = K_m (M_ext - r)``, so ``m̂ = r``.

**Without torques** (no ESC data: the command model):

* *Moment.* Without rotor speeds the control torque ``τ`` is unknown and the momentum observer
  has no input. The channel becomes a gyro channel: ``u = Δp/Δt + ω×Jω`` (= ``τ + M_ext``) with
  ``τ`` taken as slowly varying, ``τ̂ <- LP(u, gyro_torque_tau_s)``, and ``m̂`` filtered toward
  ``u - τ̂`` with the observer gains: an impact's moment shows at once (the FC's rate loop and
  motors need tens of ms to answer), a manoeuvre's torque too (it is not slow), so this estimate
  is *not* used for detection (``moment_valid=False``; the detector runs on the force channel
  alone) but it feeds the contact point and the impact refinement's angular impulse (both
  degrade gracefully: the first samples of an impact are dominated by the impact's moment).
  ``moment_source`` says which moment estimate is given ("esc", "gyro", "none"). When ESC data
  return the observer restarts from the current momentum.

Hot path: plain floats; the state lives in :class:`MomentChannels`, stepped once per IMU sample.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from companion.maths.rotations import Vec3

_ZERO3: Vec3 = (0.0, 0.0, 0.0)
MomentStep = tuple[list[float], list[float], Vec3 | None, Vec3 | None]  # (r, its low-pass, raw input, input)


def follow3(x: list[float], ah: float, y: list[float]) -> None:
    """``x += ah (y - x)`` per axis: the low-pass whose difference from y is the high-pass copy."""
    x[0] += ah * (y[0] - x[0])
    x[1] += ah * (y[1] - x[1])
    x[2] += ah * (y[2] - x[2])


class MomentChannels:
    """The moment estimate's state: the momentum observer (``r``, ``m_lp``) and the gyro channel
    (``rg``, ``mg_lp``, the slow torque), kept apart so the observer resumes from its own estimate
    when ESC data return. ``a``: the estimator's per-Δt factors (moment x y z at 3..5, high-pass 6,
    gyro torque 9; force z at 2 for the roll/pitch torque filter)."""

    def __init__(self, inertia_kgm2: Vec3, k_ang_nm_per_rad_s: Vec3, max_gap_s: float) -> None:
        self._J = inertia_kgm2
        self._k_ang = k_ang_nm_per_rad_s
        self._max_gap = max_gap_s
        self.m_off: Vec3 = _ZERO3  # the hover moment offset (observer input), N m
        self.reset()

    def reset(self) -> None:
        """Forget the filter state (keeps the offset)."""
        self.r = [0.0, 0.0, 0.0]
        self.m_lp = [0.0, 0.0, 0.0]
        self._p_prev: Vec3 | None = None  # None: the moment observer (re)starts at the next ESC sample
        self._drive_prev: Vec3 = _ZERO3  # τ - ω×Jω of the previous sample
        self._g_prev: Vec3 | None = None  # gyro channel: previous momentum (None: restart)
        self._gyro_prev: Vec3 = _ZERO3  # gyro channel: previous -ω×Jω
        self._tau_slow = [0.0, 0.0, 0.0]  # gyro channel: the slowly varying (control) torque estimate
        # the gyro channel's own states (the observer's r / m_lp are kept through an ESC dropout:
        # when ESC data return the observer goes on from its last estimate, not from the gyro's)
        self._rg = [0.0, 0.0, 0.0]
        self._mg_lp = [0.0, 0.0, 0.0]
        self._tau_start = True
        self.tau_xy_f = 0.0  # filtered |u_xy| of the gyro channel (roll/pitch torque), N m
        self.tau_z_f = 0.0  # filtered |u_z| of the gyro channel (yaw torque), N m
        self.source = "none"  # the channel of the last step: "esc" | "gyro" | "none"

    def observer(self, gx: float, gy: float, gz: float, tx: float, ty: float, tz: float,
                 a: Sequence[float] | None, dt: float) -> MomentStep:
        """The momentum observer on the ESC torque ``τ`` (FRD, N m) and the gyro (rad/s)."""
        J = self._J
        px, py, pz = J[0] * gx, J[1] * gy, J[2] * gz
        if self.source != "esc":
            self._p_prev = None  # (re)start from the current momentum
        self.source = "esc"
        self._g_prev = None
        # drive = τ - ω × Jω
        dx, dy, dz = tx + -(gy * pz - gz * py), ty + -(gz * px - gx * pz), tz + -(gx * py - gy * px)
        ka = self._k_ang
        dx, dy, dz = dx - ka[0] * gx, dy - ka[1] * gy, dz - ka[2] * gz  # modelled rotational damping
        pp = self._p_prev
        r = self.r
        mlp = self.m_lp
        mraw = m_in = None
        if pp is not None and a is not None and dt <= self._max_gap:
            dp = self._drive_prev
            inv = 1.0 / dt
            mo = self.m_off
            # Δp/Δt - mean drive over the step - offset: the quantity r is filtered towards
            ux = (px - pp[0]) * inv - 0.5 * (dx + dp[0])
            uy = (py - pp[1]) * inv - 0.5 * (dy + dp[1])
            uz = (pz - pp[2]) * inv - 0.5 * (dz + dp[2])
            mraw = (ux, uy, uz)
            m_in = (ux - mo[0], uy - mo[1], uz - mo[2])
            r[0] += a[3] * (ux - mo[0] - r[0])
            r[1] += a[4] * (uy - mo[1] - r[1])
            r[2] += a[5] * (uz - mo[2] - r[2])
            follow3(mlp, a[6], r)
        # else: (re)start the integration from the current momentum, r held
        self._p_prev = (px, py, pz)
        self._drive_prev = (dx, dy, dz)
        return r, mlp, mraw, m_in

    def gyro(self, gx: float, gy: float, gz: float, a: Sequence[float] | None, dt: float) -> MomentStep:
        """The gyro channel (no torque input): u = Δp/Δt + ω×Jω = τ + M_ext, τ slowly varying."""
        J = self._J
        px, py, pz = J[0] * gx, J[1] * gy, J[2] * gz
        # -ω × Jω
        cx = -(gy * pz - gz * py)
        cy = -(gz * px - gx * pz)
        cz = -(gx * py - gy * px)
        if self.source != "gyro":
            self._g_prev = None
        self.source = "gyro"
        self._p_prev = None  # the observer restarts when torque information returns
        gp = self._g_prev
        r = self._rg
        mlp = self._mg_lp
        mraw = None
        if gp is not None and a is not None and dt <= self._max_gap:
            inv = 1.0 / dt
            cp = self._gyro_prev
            ux = (px - gp[0]) * inv - 0.5 * (cx + cp[0])
            uy = (py - gp[1]) * inv - 0.5 * (cy + cp[1])
            uz = (pz - gp[2]) * inv - 0.5 * (cz + cp[2])
            ts = self._tau_slow
            if self._tau_start:  # first torque sample: it is the slow part (no moment at the start)
                ts[0], ts[1], ts[2] = ux, uy, uz
                self._tau_start = False
            mraw = (ux - ts[0], uy - ts[1], uz - ts[2])
            r[0] += a[3] * (mraw[0] - r[0])
            r[1] += a[4] * (mraw[1] - r[1])
            r[2] += a[5] * (mraw[2] - r[2])
            self.tau_xy_f += a[2] * (math.sqrt(ux * ux + uy * uy) - self.tau_xy_f)
            self.tau_z_f += a[2] * ((uz if uz >= 0.0 else -uz) - self.tau_z_f)
            ag = a[9]
            ts[0] += ag * (ux - ts[0])
            ts[1] += ag * (uy - ts[1])
            ts[2] += ag * (uz - ts[2])
            follow3(mlp, a[6], r)
        elif gp is None:  # (re)start: no moment, the next torque sample is the slow part
            r[0] = r[1] = r[2] = 0.0
            mlp[0] = mlp[1] = mlp[2] = 0.0
            self._tau_start = True
        self._g_prev = (px, py, pz)
        self._gyro_prev = (cx, cy, cz)
        return r, mlp, mraw, mraw

    def shift(self, dm: Vec3) -> None:
        """Subtract a new offset's change from the observer's states (no transient)."""
        for i in range(3):
            self.r[i] -= dm[i]
            self.m_lp[i] -= dm[i]


__all__ = ["MomentChannels", "MomentStep", "follow3"]
