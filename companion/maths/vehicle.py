"""Vehicle model shared by the companion and the simulated FC: allocation and thrust model.

Allocation (FRD, thrust along -z_b): ``[T, tau_x, tau_y, tau_z]^T = A (w∘w)`` with, for rotor
i at ``r_i`` with thrust ``f_i = k_f,i w_i^2``: ``tau_x = -y_i f_i``, ``tau_y = x_i f_i``,
``tau_z = s_i k_m,i f_i`` (s = +1 for a counter-clockwise rotor seen from above).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.config import Vehicle

GRAVITY_M_S2 = 9.80665


def allocation_matrix(vehicle: Vehicle) -> np.ndarray:
    """4 x N matrix mapping squared rotor speeds to [T, tau_x, tau_y, tau_z]."""
    cols = []
    for r in vehicle.rotors:
        x, y, _ = r.position_m
        cols.append([r.k_f, -y * r.k_f, x * r.k_f, r.spin_sign * r.k_m * r.k_f])
    return np.array(cols, dtype=float).T


@dataclass(frozen=True)
class ThrustCurve:
    """Normalized collective thrust u in [0, 1] <-> total thrust in newtons."""

    kind: str
    max_thrust_n: float

    def thrust_n(self, u: float) -> float:
        u = min(1.0, max(0.0, u))
        return self.max_thrust_n * (u if self.kind == "linear" else u * u)

    def normalized(self, thrust_n: float) -> float:
        """Inverse of :meth:`thrust_n`, saturated to [0, 1]; NaN maps to 0."""
        if not thrust_n > 0.0:  # also catches NaN
            return 0.0
        x = thrust_n / self.max_thrust_n
        if x >= 1.0:
            return 1.0
        return x if self.kind == "linear" else x ** 0.5


def thrust_curve(vehicle: Vehicle) -> ThrustCurve:
    tm = vehicle.thrust_model
    tmax = tm.max_thrust_n
    if tmax is None:
        tmax = sum(r.k_f for r in vehicle.rotors) * vehicle.motor.max_speed_rad_s ** 2
    return ThrustCurve(tm.kind, float(tmax))


@dataclass(frozen=True)
class DragPerMass:
    """The vehicle file's drag per unit mass: ``a_drag,i = (rotor + body_linear_i) v_i + body_quadratic_i |v_i| v_i``
    (m/s^2 against the velocity, body axes taken as world axes: level flight). ``rotor`` is the rotor drag at the
    rotors' hover speed sum."""

    rotor_1_s: float
    body_linear_1_s: tuple[float, float, float]
    body_quadratic_1_m: tuple[float, float, float]

    def horizontal_m_s2(self, vx: float, vy: float) -> float:
        """Magnitude of the horizontal drag acceleration at the horizontal velocity (vx, vy)."""
        kl, kb, cq = self.rotor_1_s, self.body_linear_1_s, self.body_quadratic_1_m
        dx = (kl + kb[0]) * vx + cq[0] * abs(vx) * vx
        dy = (kl + kb[1]) * vy + cq[1] * abs(vy) * vy
        return (dx * dx + dy * dy) ** 0.5


def drag_per_mass(vehicle: Vehicle) -> DragPerMass:
    d = vehicle.drag
    m = float(vehicle.mass_kg)
    n = len(vehicle.rotors)
    k_f = sum(r.k_f for r in vehicle.rotors) / n
    sum_w_hover = n * float(np.sqrt(m * GRAVITY_M_S2 / (n * k_f)))
    return DragPerMass(
        float(d.rotor_drag_n_per_m_s_per_rad_s) * sum_w_hover / m,
        tuple(float(c) / m for c in d.body_linear_n_per_m_s),
        tuple(float(c) / m for c in d.body_quadratic_n_per_m2s2),
    )


def hover_rotor_speed_rad_s(vehicle: Vehicle) -> float:
    """Rotor speed at which equal rotors carry the weight (assumes identical k_f)."""
    kf_sum = sum(r.k_f for r in vehicle.rotors)
    return float(np.sqrt(vehicle.mass_kg * GRAVITY_M_S2 / kf_sum))


def check_allocation(vehicle: Vehicle) -> None:
    """Raise ValueError if the rotor layout cannot produce thrust, roll, pitch and yaw independently."""
    A = allocation_matrix(vehicle)
    if np.linalg.matrix_rank(A, tol=1e-12 * float(np.abs(A).max())) < 4:
        raise ValueError(f"vehicle {vehicle.name!r}: rotor layout is not fully actuated in thrust, roll, pitch and yaw")


@dataclass(frozen=True)
class VehicleScale:
    """The vehicle's own scales, to which every contact setting is relative (issue 14): forces to its
    weight, distances to its cage, moments to weight times cage, yaw to its yaw authority.

    ``cage_half_m``: half the larger horizontal cage size (0.4 m on the X8's 0.8 m cage) — a cage
    face's half-width and the centre-to-face distance. ``moment_scale_nm``: weight times that (what a
    contact at a face's edge pressing with the whole weight would turn). ``yaw_authority_nm``: the yaw
    moment the rotors can add around hover, each rotor's reaction torque between hover and the nearer
    of its minimum and maximum thrust (PX4's allocation saturates there first)."""

    mass_kg: float
    weight_n: float
    cage_half_m: float
    moment_scale_nm: float
    yaw_authority_nm: float
    inertia_zz_kgm2: float

    @property
    def yaw_authority_ratio(self) -> float:
        """Yaw authority over the moment scale (0.17 on the X8, 0.06 on a 1.6 kg quad)."""
        return self.yaw_authority_nm / self.moment_scale_nm


def vehicle_scale(vehicle: Vehicle) -> VehicleScale:
    m = float(vehicle.mass_kg)
    w = m * GRAVITY_M_S2
    half = 0.5 * max(float(vehicle.cage.size_m[0]), float(vehicle.cage.size_m[1]))
    n = len(vehicle.rotors)
    mot = vehicle.motor
    yaw = 0.0
    for r in vehicle.rotors:
        f_hover = w / n
        f_max = r.k_f * float(mot.max_speed_rad_s) ** 2
        f_min = r.k_f * float(mot.min_speed_rad_s) ** 2
        yaw += r.k_m * max(0.0, min(f_max - f_hover, f_hover - f_min))
    return VehicleScale(m, w, half, w * half, yaw, float(vehicle.inertia_kgm2[2]))
