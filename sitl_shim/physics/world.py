"""pybullet world for the SITL shim: floor, walls, cylinders and the vehicle as one rigid body.

Pure and synchronous: no sockets, no clocks. Everything public is NED / FRD / SI; pybullet's
z-up frames are reached only through :mod:`sitl_shim.physics.frames`.

Per physics step (:meth:`SimWorld.step`):

* motors: first-order lag toward the command saturated to ``[0, max_speed]``, discretized
  exactly, ``w += (cmd - w) (1 - exp(-dt / tau))``;
* rotor thrust ``k_f w^2`` along ``-z_b``, as total force at the CoM plus the torque
  ``tau_x = -y f``, ``tau_y = x f``, reaction ``tau_z = s k_m f`` (see companion.maths.vehicle);
* drag with ``v_rel = v - wind``: rotor drag ``F_xy_b = -k_rd sum(w) v_rel_b,xy`` and body drag
  ``-c_i |v_rel_i| v_rel_i`` per FRD axis;
* gravity (pybullet), and the optional persistent test wrench;
* ``stepSimulation``, then the cached true state.

Wind = constant mean + per-axis Ornstein-Uhlenbeck gusts (exact discretization), from a numpy
Generator seeded with ``seed``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p

from scenario_schema import Scenario, Vehicle
from sitl_shim.physics.shim_math import GRAVITY_M_S2, body_to_world, quat_matrix, world_to_body

from sitl_shim.physics.bodies import connect_engine, create_obstacles, create_vehicle_body
from sitl_shim.physics.contacts import ContactSample, sum_contacts
from sitl_shim.physics.frames import ned_to_pb, q_ned_frd_to_pb

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_GUST_BATCH = 4096


@dataclass(frozen=True, slots=True)
class TrueState:
    t_s: float
    p_ned: Vec3
    v_ned: Vec3
    q_ned_frd: Quat
    omega_frd: Vec3
    acc_ned: Vec3  # mean acceleration over the last physics step (v_k - v_{k-1}) / dt, contacts included
    rotor_speed_rad_s: tuple[float, ...]


class SimWorld:
    def __init__(self, scenario: Scenario, vehicle: Vehicle, *, gui: bool = False, seed: int | None = None):
        self.scenario = scenario
        self.vehicle = vehicle
        self._no_contact: tuple | None = None
        sim = scenario.sim
        self.dt: float = 1.0 / sim.physics_hz
        self._cid = cid = connect_engine(self.dt, gui)
        self.obstacle_names, self._obstacle_ids = create_obstacles(cid, scenario.world)
        self._obstacle_index = {bid: i for i, bid in enumerate(self._obstacle_ids)}
        self._body = create_vehicle_body(cid, vehicle)
        self._mass = float(vehicle.mass_kg)
        self._J = tuple(float(j) for j in vehicle.inertia_kgm2)
        self._f_ext_frd: Vec3 = _ZERO3
        self._m_ext_frd: Vec3 = _ZERO3
        self._init_model(vehicle)
        self._init_wind(sim, seed)
        self._test_f_ned: Vec3 = _ZERO3
        self._test_m_frd: Vec3 = _ZERO3
        # scripted pushes (scenario world.pushes): applied like the test wrench, logged as obstacles
        self._pushes = tuple(scenario.world.pushes)
        self.push_names = [q.name for q in self._pushes]
        self._push_f_ned: Vec3 = _ZERO3
        self._push_m_frd: Vec3 = _ZERO3
        self._push_now: tuple[tuple[Vec3, Vec3 | None], ...] = tuple((_ZERO3, None) for _ in self._pushes)

        # spawn landed at scenario.start
        cage = vehicle.cage
        st = scenario.start
        z_ned = -(cage.center_m[2] + 0.5 * cage.size_m[2])  # cage bottom on the floor
        half_yaw = 0.5 * st.yaw_rad
        q0 = (math.cos(half_yaw), 0.0, 0.0, math.sin(half_yaw))
        self._t = 0.0
        self.reset_pose((st.position_m[0], st.position_m[1], z_ned), q0)

    def _init_model(self, vehicle: Vehicle) -> None:
        """Rotor, motor and drag constants."""
        # rotor constants: per rotor (k_f, -y k_f, x k_f, s k_m k_f)
        self._n = len(vehicle.rotors)
        self._rotor_coef = tuple(
            (r.k_f, -r.position_m[1] * r.k_f, r.position_m[0] * r.k_f, r.spin_sign * r.k_m * r.k_f) for r in vehicle.rotors
        )
        m = vehicle.motor
        self._motor_alpha = 1.0 - math.exp(-self.dt / m.time_constant_s)
        self._max_speed = float(m.max_speed_rad_s)
        self._c_body = tuple(float(c) for c in vehicle.drag.body_quadratic_n_per_m2s2)
        self._k_rd = float(vehicle.drag.rotor_drag_n_per_m_s_per_rad_s)
        self._k_lin = tuple(float(c) for c in vehicle.drag.body_linear_n_per_m_s)
        self._k_ang = tuple(float(c) for c in vehicle.drag.angular_nm_per_rad_s)

    def _init_wind(self, sim, seed: int | None) -> None:
        """Mean wind and the gusts' Ornstein-Uhlenbeck state (a stationary start drawn from the seed)."""
        wind = sim.wind
        self._rng = np.random.default_rng(sim.seed if seed is None else seed)
        self._wind_mean = tuple(float(x) for x in wind.mean_ned_m_s)
        self._gust_std = float(wind.gust_std_m_s)
        self._gust_a = math.exp(-self.dt / wind.gust_tau_s)
        self._gust_b = self._gust_std * math.sqrt(1.0 - self._gust_a * self._gust_a)
        self._gust = [0.0, 0.0, 0.0]
        if self._gust_std > 0.0:  # stationary start
            self._gust = [float(x) for x in self._rng.standard_normal(3) * self._gust_std]
        self._gust_buf = np.empty((0, 3))
        self._gust_i = 0
        self._wind: Vec3 = self._current_wind()

    # ------------------------------------------------------------------ helpers

    def _current_wind(self) -> Vec3:
        g = self._gust
        m = self._wind_mean
        return (m[0] + g[0], m[1] + g[1], m[2] + g[2])

    def _advance_gust(self) -> None:
        if self._gust_i >= len(self._gust_buf):
            self._gust_buf = self._rng.standard_normal((_GUST_BATCH, 3)).tolist()
            self._gust_i = 0
        n = self._gust_buf[self._gust_i]
        self._gust_i += 1
        a, b, g = self._gust_a, self._gust_b, self._gust
        g[0] = a * g[0] + b * n[0]
        g[1] = a * g[1] + b * n[1]
        g[2] = a * g[2] + b * n[2]
        self._wind = self._current_wind()

    def _read_pose(self) -> None:
        cid = self._cid
        pos, orn = p.getBasePositionAndOrientation(self._body, physicsClientId=cid)
        lin, ang = p.getBaseVelocity(self._body, physicsClientId=cid)
        self._p = (pos[0], -pos[1], -pos[2])
        self._q = (orn[3], orn[0], -orn[1], -orn[2])
        self._v = (lin[0], -lin[1], -lin[2])
        self._omega = world_to_body(self._q, (ang[0], -ang[1], -ang[2]))
        self._pos_pb = pos

    # ------------------------------------------------------------------ API

    def step(self, rotor_cmd_rad_s: Sequence[float]) -> None:
        n = self._n
        if len(rotor_cmd_rad_s) != n:
            raise ValueError(f"expected {n} rotor commands, got {len(rotor_cmd_rad_s)}")
        T, tx, ty, tz, wsum = self._motors(rotor_cmd_rad_s)
        # R(q) rows, built once for this step's four rotations (shim_math's matrix)
        R = quat_matrix(self._q)
        if self._gust_std > 0.0:
            self._advance_gust()
        fn = self._thrust_drag_ned(R, T, wsum)
        if self._pushes:
            self._apply_pushes(R)
        ka = self._k_ang
        if ka[0] or ka[1] or ka[2]:  # rotational damping (PX4 SIH's SIH_KDW): a modelled torque, not external
            om = self._omega
            tx -= ka[0] * om[0]
            ty -= ka[1] * om[1]
            tz -= ka[2] * om[2]
        self._apply_and_step(R, fn, tx, ty, tz)
        v_prev, w_prev = self._v, self._omega
        self._read_pose()
        self._update_external_wrench(R, fn, (tx, ty, tz), v_prev, w_prev)
        self._state = None
        self._contacts = None
        self._contacts_valid = True

    def _apply_pushes(self, R) -> None:
        """This step's scripted pushes: their total force (NED) and moment about the CoM (FRD), and each one's
        force and world point for the ground truth."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
        fx = fy = fz = mx = my = mz = 0.0
        now = []
        pc = self._p
        for q in self._pushes:
            k = q.scale_at(self._t)
            if k <= 0.0:
                now.append((_ZERO3, None))
                continue
            f = (k * q.force_ned_n[0], k * q.force_ned_n[1], k * q.force_ned_n[2])
            fb = (r00 * f[0] + r10 * f[1] + r20 * f[2], r01 * f[0] + r11 * f[1] + r21 * f[2],
                  r02 * f[0] + r12 * f[1] + r22 * f[2])
            r = q.point_frd_m
            fx, fy, fz = fx + f[0], fy + f[1], fz + f[2]
            mx += r[1] * fb[2] - r[2] * fb[1]
            my += r[2] * fb[0] - r[0] * fb[2]
            mz += r[0] * fb[1] - r[1] * fb[0]
            pt = (pc[0] + r00 * r[0] + r01 * r[1] + r02 * r[2], pc[1] + r10 * r[0] + r11 * r[1] + r12 * r[2],
                  pc[2] + r20 * r[0] + r21 * r[1] + r22 * r[2])
            now.append((f, pt))
        self._push_f_ned, self._push_m_frd, self._push_now = (fx, fy, fz), (mx, my, mz), tuple(now)

    def push_snapshot(self) -> tuple[tuple[Vec3, Vec3 | None], ...]:
        """Each scripted push's force (NED, on the vehicle) and world point (None while off) in the last step."""
        return self._push_now

    def _motors(self, rotor_cmd_rad_s: Sequence[float]) -> tuple[float, float, float, float, float]:
        """Motor lag toward the saturated commands; (thrust, rotor torques x y z FRD, sum of speeds)."""
        alpha = self._motor_alpha
        wmax = self._max_speed
        w = self._w
        T = tx = ty = tz = 0.0
        wsum = 0.0
        for i in range(self._n):
            c = rotor_cmd_rad_s[i]
            if not c > 0.0:  # also NaN -> 0
                c = 0.0
            elif c > wmax:
                c = wmax
            wi = w[i] + (c - w[i]) * alpha
            w[i] = wi
            wsum += wi
            w2 = wi * wi
            k = self._rotor_coef[i]
            T += k[0] * w2
            tx += k[1] * w2
            ty += k[2] * w2
            tz += k[3] * w2
        return T, tx, ty, tz, wsum

    def _thrust_drag_ned(self, R, T: float, wsum: float) -> Vec3:
        """Thrust plus rotor and body drag (relative to the wind), NED."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
        wind = self._wind
        v = self._v
        ux, uy, uz = v[0] - wind[0], v[1] - wind[1], v[2] - wind[2]
        vr = (r00 * ux + r10 * uy + r20 * uz, r01 * ux + r11 * uy + r21 * uz, r02 * ux + r12 * uy + r22 * uz)
        cb = self._c_body
        kl = self._k_lin
        krd = self._k_rd * wsum
        fb = (
            -krd * vr[0] - cb[0] * abs(vr[0]) * vr[0] - kl[0] * vr[0],
            -krd * vr[1] - cb[1] * abs(vr[1]) * vr[1] - kl[1] * vr[1],
            -T - cb[2] * abs(vr[2]) * vr[2] - kl[2] * vr[2],
        )
        return (r00 * fb[0] + r01 * fb[1] + r02 * fb[2], r10 * fb[0] + r11 * fb[1] + r12 * fb[2],
                r20 * fb[0] + r21 * fb[1] + r22 * fb[2])

    def _apply_and_step(self, R, fn: Vec3, tx: float, ty: float, tz: float) -> None:
        """Apply the force ``fn`` (NED) plus the test force, the rotor torques plus the test moment; step."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
        cid = self._cid
        tf = self._test_f_ned
        tm = self._test_m_frd
        if self._pushes:
            pf, pm = self._push_f_ned, self._push_m_frd
            tf = (tf[0] + pf[0], tf[1] + pf[1], tf[2] + pf[2])
            tm = (tm[0] + pm[0], tm[1] + pm[1], tm[2] + pm[2])
        mb0, mb1, mb2 = tx + tm[0], ty + tm[1], tz + tm[2]
        mn = (r00 * mb0 + r01 * mb1 + r02 * mb2, r10 * mb0 + r11 * mb1 + r12 * mb2, r20 * mb0 + r21 * mb1 + r22 * mb2)
        p.applyExternalForce(
            self._body,
            -1,
            (fn[0] + tf[0], -(fn[1] + tf[1]), -(fn[2] + tf[2])),
            self._pos_pb,
            p.WORLD_FRAME,
            physicsClientId=cid,
        )
        p.applyExternalTorque(self._body, -1, (mn[0], -mn[1], -mn[2]), p.WORLD_FRAME, physicsClientId=cid)
        p.stepSimulation(physicsClientId=cid)
        self._t += self.dt

    def _update_external_wrench(self, R, fn: Vec3, t_rot: Vec3, v_prev: Vec3, w_prev: Vec3) -> None:
        """This step's acceleration and the external wrench the engine applied, from the motion."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
        tx, ty, tz = t_rot
        v = self._v
        inv = 1.0 / self.dt
        acc = self._acc = ((v[0] - v_prev[0]) * inv, (v[1] - v_prev[1]) * inv, (v[2] - v_prev[2]) * inv)
        # The external wrench the engine actually applied this step (contacts + test wrench), from
        # the motion: m a = m g e3 + F_thrust+drag + F_ext,  J w' + w x Jw = tau_rotors + M_ext.
        # This is what the IMU senses; pybullet's per-point contact reports (contacts()) do not
        # always add up to it (solver position correction, friction anchors).
        m = self._mass
        f0, f1, f2 = m * acc[0] - fn[0], m * acc[1] - fn[1], m * (acc[2] - GRAVITY_M_S2) - fn[2]
        self._f_ext_frd = (r00 * f0 + r10 * f1 + r20 * f2, r01 * f0 + r11 * f1 + r21 * f2, r02 * f0 + r12 * f1 + r22 * f2)
        w = self._omega
        J = self._J
        ax, ay, az = (w[0] - w_prev[0]) * inv, (w[1] - w_prev[1]) * inv, (w[2] - w_prev[2]) * inv
        mx, my, mz = 0.5 * (w[0] + w_prev[0]), 0.5 * (w[1] + w_prev[1]), 0.5 * (w[2] + w_prev[2])
        self._m_ext_frd = (
            J[0] * ax + (my * J[2] * mz - mz * J[1] * my) - tx,
            J[1] * ay + (mz * J[0] * mx - mx * J[2] * mz) - ty,
            J[2] * az + (mx * J[1] * my - my * J[0] * mx) - tz,
        )

    def state(self) -> TrueState:
        s = self._state
        if s is None:
            s = self._state = TrueState(self._t, self._p, self._v, self._q, self._omega, self._acc, tuple(self._w))
        return s

    def contact_snapshot(self) -> tuple:
        """Raw contact data of the last step (cheap); turn it into samples later with :meth:`contacts_from`.

        Lets a caller take the data at physics rate and do the processing off its critical path.
        """
        # Unfiltered: the points come in the engine's own body order. Filtering by bodyA makes
        # pybullet swap a manifold whose body A is the obstacle, and it then flips the normal but
        # not the friction (which is always the force on the manifold's body A), so a filtered
        # query reports the friction on the vehicle with the wrong sign for such pairs (walls).
        pts = p.getContactPoints(physicsClientId=self._cid) if self._contacts_valid else ()
        return (pts, self._p, self._q)

    def _compute_contacts(self) -> tuple[list[ContactSample], Vec3, Vec3]:
        return self.contacts_from(self.contact_snapshot())

    def contacts_from(self, snapshot: tuple) -> tuple[list[ContactSample], Vec3, Vec3]:
        """(per-obstacle samples, total contact force FRD, total contact moment about the CoM FRD)."""
        pts, pc, q = snapshot
        if not pts:  # free flight: nothing to add up
            if self._no_contact is None:
                self._no_contact = ([ContactSample(name, _ZERO3, None, False) for name in self.obstacle_names],
                                    _ZERO3, _ZERO3)
            return self._no_contact
        return sum_contacts(pts, q, pc, self._body, self._obstacle_index, self.obstacle_names)

    def _ensure_contacts(self):
        if self._contacts is None:
            self._contacts = self._compute_contacts()
        return self._contacts

    def contacts(self) -> list[ContactSample]:
        return list(self._ensure_contacts()[0])

    def contact_wrench_frd(self) -> tuple[Vec3, Vec3]:
        c = self._ensure_contacts()
        return c[1], c[2]

    def external_wrench_frd(self) -> tuple[Vec3, Vec3]:
        """True external force and moment (FRD, about the CoM) applied during the last step: contacts
        plus the test wrench, from the engine's motion (see step()). Excludes thrust, rotor torques,
        modelled drag and gravity."""
        return self._f_ext_frd, self._m_ext_frd

    def set_test_wrench(self, force_ned: Vec3, moment_frd: Vec3) -> None:
        self._test_f_ned = tuple(float(x) for x in force_ned)
        self._test_m_frd = tuple(float(x) for x in moment_frd)

    def test_wrench(self) -> tuple[Vec3, Vec3]:
        return self._test_f_ned, self._test_m_frd

    def wind_ned(self) -> Vec3:
        return self._wind

    def reset_pose(self, p_ned, q_ned_frd, v_ned=(0.0, 0.0, 0.0), omega_frd=(0.0, 0.0, 0.0), rotor_speed_rad_s=None) -> None:
        cid = self._cid
        qn = math.sqrt(sum(x * x for x in q_ned_frd))
        q = tuple(float(x) / qn for x in q_ned_frd)
        p.resetBasePositionAndOrientation(self._body, ned_to_pb(p_ned), q_ned_frd_to_pb(q), physicsClientId=cid)
        w_ned = body_to_world(q, tuple(float(x) for x in omega_frd))
        p.resetBaseVelocity(self._body, ned_to_pb(v_ned), ned_to_pb(w_ned), physicsClientId=cid)
        if rotor_speed_rad_s is None:
            self._w = [0.0] * self._n
        else:
            if len(rotor_speed_rad_s) != self._n:
                raise ValueError(f"expected {self._n} rotor speeds")
            self._w = [min(max(float(x), 0.0), self._max_speed) for x in rotor_speed_rad_s]
        self._read_pose()
        self._acc = _ZERO3
        self._state = None
        self._contacts = None
        self._contacts_valid = False  # pybullet's manifolds are stale until the next step

    def close(self) -> None:
        if self._cid is not None and self._cid >= 0:
            try:
                p.disconnect(physicsClientId=self._cid)
            except p.error:
                pass
            self._cid = -1

    def __del__(self):  # best effort
        try:
            self.close()
        except Exception:
            pass


__all__ = ["ContactSample", "SimWorld", "TrueState"]
