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
