"""STABILIZE's command law and HOLD (pure, stepped with FC time); the modes are
:class:`companion.modes.interface.ContactMode`.

NOMINAL     the mission reference goes to the SE(3) tracking controller unchanged.
STABILIZE   on a confirmed contact (thesis 2.2.2): stop tracking, level the vehicle (roll and
            pitch to zero, or to the tilt that holds it against the learned wind, with a little
            horizontal velocity damping inside a small tilt bound), hold the altitude of the impact with a vertical PD, keep yaw where the
            vehicle points (zero yaw error, so the FC's rate loop damps the yaw rate) with the
            yaw demand moving at most ``max_yaw_rate``. While the vehicle is more than 20 deg off
            the commanded attitude (an obstacle tipping it) the thrust does not drop under the
            hover value: the autopilot's allocator takes roll and pitch authority from it. Leaves when, for
            t_min, the thesis bounds have held (tilt from the wind's equilibrium < eps_tilt, |omega| < eps_rate)
            or, from ``relax_after_s`` on (half the manager's timeout), the relaxed ones (tilt from the commanded
            attitude < eps_tilt, roll and pitch rates < eps_rate, yaw rate <= max_yaw_rate); the manager's
            ``pipeline.stabilize_timeout_s`` escalates to HOLD (pressed on an obstacle, never stable).
HOLD        hold the position and heading reached at the end of STABILIZE with the tracking
            controller (contact_policy "hold" or "abort", and the safe hover every escalation of
            the slide pipeline ends in).
RETREAT, APPROACH, SLIDE, RESUME
            contact_policy "slide": the thesis sequence after STABILIZE (command laws in
            :mod:`companion.modes.retreat`, ``approach``, ``slide``, ``resume``; sequencing in
            :mod:`companion.modes.manager` by the table in :mod:`companion.modes.transitions`).

Each mode is activated with the previous command so the hand-over is bumpless (STABILIZE's
thrust starts from the last commanded thrust and converges with a 50 ms time constant). A mode's
update may return no command (unsafe input): the manager then escalates (the core sends nothing
and the FC's setpoint-loss failsafe takes over).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.config import StabilizeConfig, Vehicle
from companion.control.force import altitude_pd, attitude_from_force
from companion.maths.rotations import body_z, q_to_euler, wrap_pi, yaw_of
from companion.types import AttitudeCommand
from companion.maths.vehicle import GRAVITY_M_S2, ThrustCurve
from companion.mission.reference import RefSample, hold_sample
from companion.modes.interface import ModeInputs, ModeOutput, ModeStatus
from companion.modes.shaper import WIND_TILT_MAX_RAD, capped_wind_xy

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

THRUST_BLEND_TAU_S = 0.05  # the thrust converges from the last command's with this time constant (bumpless)
# the altitude PD's acceleration bound, in g: half a g up or down, a level vehicle's thrust in [0.5, 1.5] m g
A_Z_MAX_G = 0.5
STAB_FLOOR_COS = math.cos(math.radians(20.0))  # attitude error above which the thrust keeps its hover value


@dataclass(slots=True)
class StabilizeState:
    z_hold: float
    yaw_sp: float
    thrust_n: float
    t_enter: float
    t_stable_since: float | None = None
    b3_cmd: tuple[float, float, float] | None = None  # the last command's body z axis (NED; thrust along minus it)


class Stabilizer:
    """STABILIZE's command law (no position tracking)."""

    def __init__(self, vehicle: Vehicle, cfg: StabilizeConfig, curve: ThrustCurve, relax_after_s: float = 0.0):
        """``relax_after_s``: how long after the activation the exit test is the thesis's before it relaxes
        (:meth:`stable`)."""
        self.m = float(vehicle.mass_kg)
        self.cfg = cfg
        self.relax_after_s = float(relax_after_s)
        self.curve = curve
        self.tan_tilt = math.tan(cfg.max_tilt_rad)
        self.wind_cap_n = self.m * GRAVITY_M_S2 * math.tan(WIND_TILT_MAX_RAD)  # counteracted up to this tilt
        self.wind_n: tuple[float, float] = (0.0, 0.0)  # N, NED: the horizontal wind force counteracted
        self.state: StabilizeState | None = None

    def activate(self, now: float, state, last_cmd: AttitudeCommand | None) -> bool:
        """Hold the altitude and heading of ``state`` (a :class:`companion.modes.shaper.KinState`); the
        thrust starts from ``last_cmd``'s (hover without one)."""
        yaw = q_to_euler(state.q_ned_frd)[2]
        thrust = last_cmd.thrust_n if last_cmd is not None else self.m * GRAVITY_M_S2
        self.state = StabilizeState(state.p_ned[2], yaw, thrust, now)
        return True

    def update(self, now: float, inp: ModeInputs) -> ModeOutput:
        """One sample: DONE once stable (:meth:`stable`), NO_COMMAND on non-finite input."""
        self.wind_n = capped_wind_xy(inp.dist_ned, self.wind_cap_n)
        cmd = self._law(now, inp.dt, inp.p_ned, inp.v_ned, inp.q_ned_frd)
        if cmd is None:
            return ModeOutput(status=ModeStatus.NO_COMMAND)
        done = self.stable(now, inp.q_ned_frd, inp.omega_frd)
        return ModeOutput(cmd, None, ModeStatus.DONE if done else ModeStatus.RUNNING)

    def _law(self, t: float, dt: float, p_ned: Vec3, v_ned: Vec3, q_ned_frd: Quat) -> AttitudeCommand | None:
        st, c = self.state, self.cfg
        if st is None:
            return None
        vals = (*p_ned, *v_ned, *q_ned_frd, dt)
        if not all(math.isfinite(x) for x in vals):
            return None
        # vertical PD on the altitude at the impact; horizontal velocity damping
        az = altitude_pd(c.kp_z_1_s2, c.kd_z_1_s, st.z_hold, p_ned[2], v_ned[2], A_Z_MAX_G * GRAVITY_M_S2)
        fz = az - GRAVITY_M_S2
        ax, ay = -c.kd_xy_1_s * v_ned[0], -c.kd_xy_1_s * v_ned[1]
        h, h_lim = math.hypot(ax, ay), -fz * self.tan_tilt
        if h > h_lim:
            ax, ay = ax * h_lim / h, ay * h_lim / h
        # the learned wind counteracted (ModeInputs.dist_ned, deadbanded by the pipeline): the vehicle settles
        # at the tilt that holds it against the wind instead of drifting downwind, level
        wx, wy = self.wind_n
        F = (self.m * ax - wx, self.m * ay - wy, self.m * fz)
        # yaw demand follows the vehicle's heading at a bounded rate (zero yaw error -> rate damping)
        yaw = q_to_euler(q_ned_frd)[2]
        step = c.max_yaw_rate_rad_s * max(dt, 0.0)
        e = wrap_pi(yaw - st.yaw_sp)
        st.yaw_sp = wrap_pi(st.yaw_sp + max(-step, min(step, e)))
        q_sp = attitude_from_force(F, st.yaw_sp)
        fn = math.sqrt(F[0] * F[0] + F[1] * F[1] + F[2] * F[2])
        st.b3_cmd = (-F[0] / fn, -F[1] / fn, -F[2] / fn) if fn > 0.0 else None
        # collective thrust: projection on the current body z (Lee), blended from the previous command
        b3 = body_z(q_ned_frd)
        T = -(F[0] * b3[0] + F[1] * b3[1] + F[2] * b3[2])
        if T > 0.0:
            # far off the commanded attitude (an obstacle tipping the vehicle), no descent: PX4's allocator
            # without airmode takes roll and pitch from the collective, so a thrust cut (the altitude PD
            # answering a bounce up, the projection answering the tilt) would hand the obstacle the vehicle
            # (ControlAllocationSequentialDesaturation.cpp, MC_AIRMODE 0: thrust may only be reduced)
            fh2 = F[0] * F[0] + F[1] * F[1]
            if T < math.sqrt(fh2 + F[2] * F[2]) * STAB_FLOOR_COS:
                T = max(T, math.sqrt(fh2 + (self.m * GRAVITY_M_S2) ** 2))
        T = max(0.0, T)
        a = 1.0 - math.exp(-max(dt, 0.0) / THRUST_BLEND_TAU_S)
        st.thrust_n += a * (T - st.thrust_n)
        return AttitudeCommand(q_sp, self.curve.normalized(st.thrust_n), st.thrust_n, 0.0)

    def tilt_from_equilibrium(self, q_ned_frd: Quat) -> float:
        """The angle (rad) between the body z axis and the one that holds the vehicle against the wind it
        counteracts (level without wind)."""
        b3 = body_z(q_ned_frd)
        wx, wy = self.wind_n
        mg = self.m * GRAVITY_M_S2
        norm = math.sqrt(wx * wx + wy * wy + mg * mg)
        c = (b3[0] * wx + b3[1] * wy + b3[2] * mg) / norm
        return math.acos(max(-1.0, min(1.0, c)))

    def tilt_from_command(self, q_ned_frd: Quat) -> float:
        """The angle (rad) between the body z axis and the last command's (:meth:`tilt_from_equilibrium` before the
        first command)."""
        st = self.state
        if st is None or st.b3_cmd is None:
            return self.tilt_from_equilibrium(q_ned_frd)
        b3 = body_z(q_ned_frd)
        u = st.b3_cmd
        return math.acos(max(-1.0, min(1.0, b3[0] * u[0] + b3[1] * u[1] + b3[2] * u[2])))

    def stable(self, t: float, q_ned_frd: Quat, omega_frd: Vec3) -> bool:
        """Thesis 2.2.2 exit test: tilt and body rates below their bounds for t_min; relaxed from ``relax_after_s``
        after the activation on (the tilt from the commanded attitude, the yaw rate within :attr:`max_yaw_rate`)."""
        st, c = self.state, self.cfg
        if st is None:
            return False
        if t - st.t_enter < self.relax_after_s:
            # the thesis's bounds first: a vehicle that settles within them hands over level and still, its yaw
            # damped (what the relaxed test lets through, a 10-30 deg/s yaw rate and the damping's tilt, the next
            # mode's face turn then carries on: the sweep's ground-truth recovery time p90 0.73 -> 1.83 s)
            ok = (self.tilt_from_equilibrium(q_ned_frd) < c.eps_tilt_rad
                  and math.sqrt(omega_frd[0] ** 2 + omega_frd[1] ** 2 + omega_frd[2] ** 2) < c.eps_rate_rad_s)
        else:
            # relaxed: the tilt from the attitude STABILIZE commands (the wind's equilibrium tilt plus the velocity
            # damping's, within max_tilt): the vehicle is back under control when it follows its command. From the
            # wind's equilibrium alone, a light vehicle a gusty wind keeps drifting at 0.5-1 m/s never got within
            # eps_tilt (its damping tilt 7-12 deg) and STABILIZE ran into its timeout (seed 1's r210: the PX4 SIH
            # quad, level, rates 0.2 rad/s, no contact). Roll and pitch rates within eps_rate; the yaw rate within
            # the rate the yaw demand follows (max_yaw_rate): a heading that turns no faster is one STABILIZE holds,
            # and the next mode turns the face to the obstacle anyway. A cage hit off its centre spins a vehicle of
            # little yaw authority (PX4's SIH quad with PX4's default MC_YAWRATE_P: ~50 deg/s decaying with a 2.5 s
            # time constant, nothing touching), so a bound on |omega| including yaw ran STABILIZE into its timeout
            # with the vehicle level
            rate_rp = math.sqrt(omega_frd[0] ** 2 + omega_frd[1] ** 2)
            ok = (self.tilt_from_command(q_ned_frd) < c.eps_tilt_rad and rate_rp < c.eps_rate_rad_s
                  and abs(omega_frd[2]) <= c.max_yaw_rate_rad_s)
        if ok:
            if st.t_stable_since is None:
                st.t_stable_since = t
            return t - st.t_stable_since >= c.t_min_s
        st.t_stable_since = None
        return False


class Hold:
    """HOLD: the tracking controller on the point and heading where the mode was entered (safe hover)."""

    def __init__(self) -> None:
        self.ref: RefSample | None = None

    def activate(self, now: float, state, last_cmd: AttitudeCommand | None = None) -> bool:
        self.ref = hold_sample(state.p_ned, yaw_of(state.q_ned_frd))
        return True

    def update(self, now: float, inp: ModeInputs) -> ModeOutput:
        return ModeOutput(None, self.ref, ModeStatus.RUNNING)
