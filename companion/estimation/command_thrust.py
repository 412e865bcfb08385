"""The command thrust model of the wrench estimator (no ESC telemetry; :mod:`companion.estimation.wrench`).

* *Force.* The collective thrust is the last command through a first-order motor model times a
  thrust scale ``s``: ``T = s T_lag``. The motor lag acts on rotor *speed* (time constant
  ``vehicle.motor.time_constant_s``), so the model filters the "equivalent speed"
  ``sqrt(T_cmd)`` with that time constant and uses its square: exact for equal rotors, and its
  small-signal thrust time constant at hover equals the motor constant. The scale is unknown on
  a real vehicle (battery sag, props, the FC's thrust curve), so it is *estimated*: the hover
  calibration sets it so the window's mean vertical force is zero (the "hover thrust": the
  command that balances the weight, ``m g / s``, the quantity PX4's
  ``src/modules/mc_hover_thrust_estimator`` estimates from the vertical acceleration), and in free
  flight (``free_flight=True``: the caller knows no contact is going on) it keeps being refined
  from the force block's own vertical residual: with no external force ``f_raw_z = T - T_true``,
  so ``s <- s (1 - a_h f_raw_z / T)`` with ``a_h = 1 - exp(-Δt / hover_thrust_tau_s)``, a slow
  integrator (seconds, far slower than an impact), frozen in contact and below 30 % of the
  weight. The horizontal offsets (accelerometer bias) come from the calibration as with ESC.
* *The command model's blind spot: the mixer.* The FC's mixer gives roll/pitch torque priority
  over collective thrust (PX4's ``ControlAllocationSequentialDesaturation`` / airmode: the
  collective is shifted until the torque fits the rotors' range), so during a hard roll/pitch
  manoeuvre the true collective thrust leaves the command by up to the thrust difference the
  torque needs: measured in the aggressive free flight, a 0.26 -> -0.15 pitch-quaternion step at
  low thrust gave 12 N more thrust than commanded for ~60 ms. ESC data see it; the command model
  cannot. So the estimate carries ``thrust_sigma_n = |τ_xy| / L``: the roll/pitch torque (the gyro
  channel's ``u_xy``, which in free flight *is* the control torque), through the same first-order
  filter as the force, over the rotors' mean horizontal lever ``L`` (the thrust difference that
  torque needs: the scale of the collective shift a saturated mixer makes). The detector adds it
  to the body-z variance of the force channel (:mod:`companion.contact.detector`), so the thrust-axis
  sensitivity drops only while the FC is torquing hard; the body-x/y force (independent of the
  thrust model) keeps full sensitivity.
* *Yaw.* PX4's ``mixYaw`` adds yaw after roll/pitch, lets it push the outputs 15 % above the maximum,
  then reduces the collective until they fit: a hard yaw (a cage-edge impact spun a 1.6 kg quad X at
  2.6 rad/s; the FC braked it at its full yaw torque for 0.4 s) flies a collective below the command
  (17.2 N true against 19.9 N commanded), which the model reads as a 2.5 N downward external force.
  The gyro channel's yaw torque ``|τ_z|`` (achieved, so the mixer's real output) bounds the collective
  without any mixer model: rotors of drag-torque ratio ``κ`` (``k_m``) making ``τ_z`` differ in thrust
  by ``D = |τ_z| / κ`` between the two spin directions, so the collective lies in
  ``[N T_min + D, N T_max - D]`` (``T_min``, ``T_max`` one rotor's thrust at the motor's speed bounds).
  A modelled thrust outside that interval is at least its distance from it wrong:
  :func:`yaw_thrust_bound_n`, added to ``thrust_sigma_n``. Zero in any ordinary yaw manoeuvre (the
  interval then holds the command with room to spare).

Pure functions on plain floats (called once per IMU sample on the command path).
"""

from __future__ import annotations

import math

HOVER_REFINE_MIN_WEIGHT_SHARE = 0.3  # the scale is refined only above this share of the weight


def lagged_sqrt_thrust(s_prev: float | None, thrust_cmd_n: float, a_motor: float | None) -> float:
    """The lagged equivalent speed ``sqrt(T_cmd)`` after this sample (``a_motor``: the motor filter's
    ``1 - exp(-Δt/τ)``; None on the first sample, or ``s_prev`` None: start at the target)."""
    s_target = math.sqrt(thrust_cmd_n) if thrust_cmd_n > 0.0 else 0.0
    if s_prev is None or a_motor is None:
        return s_target
    s_prev += (s_target - s_prev) * a_motor
    return s_prev


def equivalent_speed_sum(thrust_n: float, n_rotors: int, kf_sum: float) -> float:
    """Σ rotor speeds (rad/s) of equal rotors giving ``thrust_n`` (for the rotor-drag model)."""
    return n_rotors * math.sqrt(thrust_n / kf_sum) if thrust_n > 0.0 else 0.0


def yaw_thrust_bound_n(thrust_n: float, tau_z_nm: float, kappa_m: float, t_min_n: float, t_max_n: float) -> float:
    """How far the modelled collective ``thrust_n`` lies outside what the rotors can give while making the yaw
    torque ``tau_z_nm`` (``[t_min_n + D, t_max_n - D]``, ``D = |tau_z| / kappa_m``; ``t_min_n`` / ``t_max_n``: all
    rotors at their lowest / highest speed): 0 inside it."""
    d = (tau_z_nm if tau_z_nm >= 0.0 else -tau_z_nm) / kappa_m
    over = thrust_n - (t_max_n - d)
    under = (t_min_n + d) - thrust_n
    m = over if over > under else under
    return m if m > 0.0 else 0.0


def refined_thrust_scale(scale: float, a_hover: float, f_raw_z_n: float, thrust_n: float) -> float:
    """One free-flight step of the thrust scale: ``s (1 - a_h f_raw_z / T)``."""
    scale *= 1.0 - a_hover * f_raw_z_n / thrust_n
    return scale


__all__ = ["HOVER_REFINE_MIN_WEIGHT_SHARE", "equivalent_speed_sum", "lagged_sqrt_thrust", "refined_thrust_scale",
           "yaw_thrust_bound_n"]
