"""RESUME: from the last SLIDE command back to tracking, on a reference that rejoins the path. Pure.

**RESUME**: blend from the last SLIDE command to the tracking controller's command over
``t_blend_s`` (smoothstep on the force vector, yaw and thrust), and :meth:`Resume.resume_reference`
moves a reference point from the vehicle to the rejoin point on the remaining mission path at a
bounded, acceleration-limited speed (never more than ``max_lag_m`` ahead of the vehicle).

The rejoin target comes from :class:`companion.modes.rejoin.RejoinPlanner`.

Parameters: :class:`companion.config.ResumeConfig` (``resume:`` in the companion file).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.config import ResumeConfig, Vehicle
from companion.types import AttitudeCommand
from companion.maths.rotations import q_rotate, wrap_pi, yaw_of
from companion.maths.vehicle import GRAVITY_M_S2, ThrustCurve, thrust_curve
from companion.mission.reference import RefSample
from companion.modes.interface import ModeInputs, ModeOutput, ModeStatus
from companion.modes.rejoin import RejoinPlanner
from companion.maths.vectors import clamp
from companion.modes.shaper import KinState, Vec3, heading_of, smoothstep
from companion.control.force import attitude_from_force

LAG_SPEED_FRAC = 0.5  # the reference held back at max_lag_m: its speed at most this fraction of v_max
DIST_EPS_M = 1e-9  # closer to the target than this: no direction to move in
ARRIVED_EPS = 1e-6  # the reference's remaining distance (m) and yaw step (rad) below this: at the target


@dataclass(slots=True)
class ResumeDiag:
    blend: float = 0.0
    dist_to_target_m: float = 0.0
    status: str = "idle"
    rejoin_ned: Vec3 | None = None  # set at the sample the planner moved to the final rejoin point
    rejoin_segment: int = -1


@dataclass(frozen=True, slots=True)
class ResumeBlend:
    """One sample's hand-over from the frozen SLIDE command (force ``F_s``, thrust ``T_s``, heading
    ``yaw_s``) to the tracking command, with the smoothstep weight ``b``. Pure: the core applies it
    to the tracking controller's output (no call back into the mode manager)."""

    t: float  # FC time of the sample
    state_sum: float  # sum(p_ned) + sum(v_ned) + sum(q_ned_frd): with the command's, the finiteness test
    b: float
    F_s: Vec3
    T_s: float
    yaw_s: float
    curve: ThrustCurve

    def apply(self, tracking_cmd: AttitudeCommand | None) -> AttitudeCommand | None:
        """The blended command; None without a finite tracking command (no safe command)."""
        if tracking_cmd is None:
            return None
        qt, Tt = tracking_cmd.q_ned_frd, tracking_cmd.thrust_n
        if not math.isfinite(self.state_sum + sum(qt) + Tt + self.t):
            return None
        b = self.b
        if b >= 1.0:
            return tracking_cmd
        b3 = q_rotate(qt, (0.0, 0.0, 1.0))
        Ft = (-Tt * b3[0], -Tt * b3[1], -Tt * b3[2])
        Fs = self.F_s
        F = ((1.0 - b) * Fs[0] + b * Ft[0], (1.0 - b) * Fs[1] + b * Ft[1], (1.0 - b) * Fs[2] + b * Ft[2])
        if not F[2] < 0.0:
            return None
        yaw = wrap_pi(self.yaw_s + b * wrap_pi(heading_of(qt) - self.yaw_s))
        T = (1.0 - b) * self.T_s + b * Tt
        q = attitude_from_force(F, yaw)
        return AttitudeCommand(q, self.curve.normalized(T), T, b * tracking_cmd.yaw_rate_ff)


class Resume:
    """RESUME: the reference to the rejoin point (from ``planner``, or ``ModeInputs.target`` without
    one) and the blend from the last SLIDE command to the tracking command (:class:`ResumeBlend`)."""

    def __init__(self, vehicle: Vehicle, cfg: ResumeConfig | None = None, curve: ThrustCurve | None = None,
                 planner: RejoinPlanner | None = None):
        self.cfg = cfg if cfg is not None else ResumeConfig()
        self.planner = planner
        self.m = float(vehicle.mass_kg)
        self.curve = curve or thrust_curve(vehicle)
        self.status = "idle"
        self._t0 = 0.0
        self._Fs: Vec3 = (0.0, 0.0, -self.m * GRAVITY_M_S2)
        self._Ts = self.m * GRAVITY_M_S2
        self._yaw_s = 0.0
        self._ref_p: Vec3 | None = None
        self._ref_speed = 0.0
        self._ref_yaw = 0.0
        self._reached = False
        self._target: Vec3 | None = None
        self._pending_done = False  # the last sample was fully blended with the rejoin point reached
        self.blend = 0.0

    def activate(self, t: float, state: KinState, prev_cmd: AttitudeCommand | None) -> bool:
        """Start the hand-over from ``prev_cmd`` (the last SLIDE command; the hover force if None)."""
        q = state.q_ned_frd
        self._t0 = t
        self._Fs, self._Ts, self._yaw_s = (0.0, 0.0, -self.m * GRAVITY_M_S2), self.m * GRAVITY_M_S2, yaw_of(q)
        if prev_cmd is not None and math.isfinite(prev_cmd.thrust_n + sum(prev_cmd.q_ned_frd)) and prev_cmd.thrust_n > 0:
            b3 = q_rotate(prev_cmd.q_ned_frd, (0.0, 0.0, 1.0))
            T = prev_cmd.thrust_n
            self._Fs, self._Ts, self._yaw_s = (-T * b3[0], -T * b3[1], -T * b3[2]), T, heading_of(prev_cmd.q_ned_frd)
        p = state.p_ned
        self._ref_p = (float(p[0]), float(p[1]), float(p[2]))
        self._ref_yaw = yaw_of(q)
        self._ref_speed = 0.0
        self._reached = False
        self._target = None
        self._pending_done = False
        self.blend = 0.0
        self.status = "blending"
        return True

    def update(self, now: float, inp: ModeInputs) -> ModeOutput:
        """One sample: the reference toward the rejoin target and the blend to apply to the tracking
        command; DONE once the previous sample was fully blended, sent a command (``inp.last_cmd``)
        and had reached the final rejoin point."""
        diag = ResumeDiag(status=self.status)
        if self.status == "idle":
            return ModeOutput(status=ModeStatus.NO_COMMAND, diag=diag)
        if self._pending_done and inp.last_cmd is not None and self.status == "blending":
            self.status = "done"
        self._pending_done = False
        pl = self.planner
        target = inp.target
        if pl is not None:
            if self.status == "done" and pl.stage == 2:
                diag.status = self.status
                return ModeOutput(status=ModeStatus.DONE, diag=diag)
            target, switched = pl.target(inp.p_ned, yaw_of(inp.q_ned_frd))
            if switched:
                self.retarget()
                diag.rejoin_ned, diag.rejoin_segment = pl.rejoin_ned, pl.segment
        elif self.status == "done":
            return ModeOutput(status=ModeStatus.DONE, diag=diag)
        p, v, q = inp.p_ned, inp.v_ned, inp.q_ned_frd
        ref = self.resume_reference(p, target, inp.dt)
        b = smoothstep((now - self._t0) / self.cfg.t_blend_s)
        self.blend = b
        self._pending_done = b >= 1.0 and self._reached
        blend = ResumeBlend(now, sum(p) + sum(v) + sum(q), b, self._Fs, self._Ts, self._yaw_s, self.curve)
        if self._target is not None:
            diag.dist_to_target_m = math.dist(p, self._target)
        diag.blend, diag.status = b, self.status
        return ModeOutput(None, ref, ModeStatus.RUNNING, diag, blend)

    def resume_reference(self, p_ned: Sequence[float], mission_ref_target: RefSample, dt: float = 0.0) -> RefSample:
        """Reference moving from the vehicle toward ``mission_ref_target.p_ned`` (the rejoin point on the
        remaining path) at a bounded, acceleration-limited speed, decelerating into it, never more than
        ``max_lag_m`` ahead of ``p_ned``; advances by ``dt``. Once there (and the vehicle within
        ``rejoin_tol_m``) the target itself is returned (hand-over to the mission)."""
        c = self.cfg
        tp = mission_ref_target.p_ned
        self._target = tp
        if self._ref_p is None:
            self._ref_p = (float(p_ned[0]), float(p_ned[1]), float(p_ned[2]))
            self._ref_yaw = mission_ref_target.yaw_rad
        rp = self._ref_p
        if not math.isfinite(sum(p_ned) + sum(tp) + dt):
            return RefSample(rp, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self._ref_yaw, 0.0,
                             mission_ref_target.segment_index, False)
        dt = max(dt, 0.0)
        ex, ey, ez = tp[0] - rp[0], tp[1] - rp[1], tp[2] - rp[2]
        dist = math.sqrt(ex * ex + ey * ey + ez * ez)
        v_cap = c.v_rejoin_m_s if self.planner is not None and self.planner.stage == 2 else c.v_max_m_s
        v_allow = min(v_cap, math.sqrt(2.0 * c.a_max_m_s2 * dist), self._ref_speed + c.a_max_m_s2 * dt)
        step = min(v_allow * dt, dist)
        self._ref_speed = v_allow
        if dist > DIST_EPS_M:
            ux, uy, uz = ex / dist, ey / dist, ez / dist
        else:
            ux = uy = uz = 0.0
        nx_, ny_, nz_ = rp[0] + ux * step, rp[1] + uy * step, rp[2] + uz * step
        # bounded deviation: do not run away from a vehicle that cannot follow
        lx, ly, lz = nx_ - p_ned[0], ny_ - p_ned[1], nz_ - p_ned[2]
        lag = math.sqrt(lx * lx + ly * ly + lz * lz)
        if lag > c.max_lag_m:
            k = c.max_lag_m / lag
            nx_, ny_, nz_ = p_ned[0] + lx * k, p_ned[1] + ly * k, p_ned[2] + lz * k
            self._ref_speed = min(self._ref_speed, v_cap * LAG_SPEED_FRAC)
        self._ref_p = (nx_, ny_, nz_)
        ye = wrap_pi(mission_ref_target.yaw_rad - self._ref_yaw)
        ys = clamp(ye, -c.yaw_rate_max_rad_s * dt, c.yaw_rate_max_rad_s * dt)
        self._ref_yaw = wrap_pi(self._ref_yaw + ys)
        left = dist - step
        if left < ARRIVED_EPS and abs(ye - ys) < ARRIVED_EPS:
            if math.dist(p_ned, tp) < c.rejoin_tol_m:
                self._reached = True
            return mission_ref_target if self._reached else RefSample(tp, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                                                      mission_ref_target.yaw_rad, 0.0,
                                                                      mission_ref_target.segment_index, False)
        v = self._ref_speed if left > 0.0 else 0.0
        return RefSample((nx_, ny_, nz_), (ux * v, uy * v, uz * v), (0.0, 0.0, 0.0), self._ref_yaw,
                         ys / dt if dt > 0.0 else 0.0, mission_ref_target.segment_index, False)

    def done(self) -> bool:
        return self.status == "done"

    def retarget(self) -> None:
        """A new rejoin target follows (a staged rejoin): forget that the last one was reached."""
        self._reached = False
        if self.status == "done":
            self.status = "blending"
