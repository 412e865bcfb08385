"""What the simulated FC does by itself each IMU period (:mod:`sitl_shim.fc.endpoint`): the estimator's
readiness, the OFFBOARD failsafe, the AUTO modes' progress, the land detector, auto-disarm."""

from __future__ import annotations

import math

from sitl_shim.fc.px4_defs import (
    COM_DISARM_LAND_S, COM_DISARM_PRFLT_S, ESTIMATOR_READY_FLAGS, LAND_DETECT_S, LIFTOFF_HEIGHT_M, MAV_SEVERITY_INFO,
    MPC_LAND_SPEED_M_S, PX4_AUTO_LAND, PX4_AUTO_LOITER, PX4_AUTO_TAKEOFF, PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD,
)
from sitl_shim.physics.shim_math import GRAVITY_M_S2


class Supervision:
    """Px4Endpoint's supervision (a mixin: the state is the endpoint's)."""

    def supervise(self, t_s: float, p_ned, v_ned, yaw: float, on_ground: bool, height_m: float = 0.0) -> None:
        """What the FC does by itself (called each IMU period): estimator, failsafes, mode
        completion, land detector, auto-disarm. ``on_ground``: resting on the floor;
        ``height_m``: height of the vehicle's bottom above the floor (simulator's truth)."""
        if self.home is None:
            self._set_home(p_ned, yaw, t_s)  # the SITL has a home (and answers REQUEST_MESSAGE 242) from boot
        if not self.estimator_ready:
            self.estimator_flags = self._flags_at(t_s)
            if t_s >= self.ready_after_s:
                self.estimator_ready = True
                self.estimator_flags = ESTIMATOR_READY_FLAGS
                self.statustext(t_s, MAV_SEVERITY_INFO, "Ready for takeoff!")
        p_fc = self.to_fc(p_ned, t_s)
        if self.armed and self._is(PX4_MAIN_OFFBOARD):
            sp = self.setpoint
            if sp is None or t_s - sp.t_s > self.sim.setpoint_loss_timeout_s:
                self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER, t_s, p_ned, yaw)
                self.statustext(t_s, 3, "Offboard setpoints lost: failsafe HOLD")
        if self._is(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF) and self._takeoff_p is not None:
            tp = self._takeoff_p
            done = abs(p_fc[2] - tp[2]) < 0.1 and abs(v_ned[2]) < 0.3
            if done and not self.landed and math.hypot(p_fc[0] - tp[0], p_fc[1] - tp[1]) < 1.0:
                # takeoff.cpp: item reached -> mode completed, commander switches to Hold (on the
                # ground, "Already higher than takeoff altitude", the SITL stays in AUTO.TAKEOFF)
                self.main_mode, self.sub_mode = PX4_MAIN_AUTO, PX4_AUTO_LOITER
                self._hold_p, self._hold_yaw = tp, self._takeoff_yaw
        if self._is(PX4_MAIN_AUTO, PX4_AUTO_LAND) and self._land_xy is not None:
            dt = max(0.0, t_s - self._land_t)
            self._land_t = t_s
            # the descent setpoint moves at MPC_LAND_SPEED, never more than 1 m ahead of the vehicle
            self._land_z_sp = min(self._land_z_sp + MPC_LAND_SPEED_M_S * dt, p_fc[2] + 1.0)
        self._land_detector(t_s, on_ground, height_m)
        if self.armed:
            self._auto_disarm(t_s)

    def _land_detector(self, t_s: float, on_ground: bool, height_m: float) -> None:
        """land_detector (MC): landed after LAND_DETECT_S on the ground (in OFFBOARD with low thrust)."""
        if not self.armed:
            self.landed = True
            self._ground_since = None
            return
        if self.landed:
            if height_m > LIFTOFF_HEIGHT_M:
                self.landed = False
                self.taken_off = True
                self._ground_since = self._landed_since = None
            return
        low_thrust = True
        if self._is(PX4_MAIN_OFFBOARD) and self.setpoint is not None:
            low_thrust = self.setpoint.thrust_n < 0.3 * self.vehicle.mass_kg * GRAVITY_M_S2
        if on_ground and low_thrust:
            if self._ground_since is None:
                self._ground_since = t_s
            if t_s - self._ground_since >= LAND_DETECT_S:
                self.landed = True
                self._landed_since = t_s
        else:
            self._ground_since = None

    def _auto_disarm(self, t_s: float) -> None:
        """Commander::checkForAutoDisarm with COM_DISARM_LAND and COM_DISARM_PRFLT."""
        if self.taken_off:
            if self.landed and self._landed_since is not None and t_s - self._landed_since >= COM_DISARM_LAND_S:
                self._disarm(t_s, "landing")
        elif t_s - self.t_armed >= COM_DISARM_PRFLT_S:
            self._disarm(t_s, "auto preflight disarming")
