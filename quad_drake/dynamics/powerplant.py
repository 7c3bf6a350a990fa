"""Powerplant of the full model (section 2.4.2, Appendix A): voltage → thrust, speed, torque.

Thrust ``tau = k v^2`` (eq. A.1), rotor speed ``Omega = c v`` (a linear fit of Fig. A.2, which the
thesis does not print; linear because thrust ∝ Omega^2 and ∝ v^2), torque by blade-element theory
(eq. 2.45–2.47). Negative voltages give no thrust (the motors do not reverse).
Functions accept floats or Drake scalars (AutoDiffXd, symbolic: :mod:`quad_drake.dynamics.scalar`).
"""

from __future__ import annotations

from quad_drake.dynamics.scalar import positive, sqrt_positive


def rotor_thrust(vehicle, voltage):
    """Thrust of one rotor (N) at ``voltage`` (V), eq. A.1."""
    v = positive(voltage)
    return vehicle.thrust_per_volt_sq * v * v


def rotor_speed(vehicle, voltage):
    """Speed of one rotor (rad/s) at ``voltage`` (V)."""
    return vehicle.speed_per_volt * positive(voltage)


def rotor_torque(vehicle, thrust, speed, climb_speed):
    """Reaction torque of one rotor (N m), eq. 2.47.

    ``Q = T (V_C + V_I) / Omega + 0.125 rho b c R^4 Omega^2 C_d`` with the induced velocity
    ``V_I = sqrt(T / (2 rho A_d))`` (eq. 2.46) and ``V_C`` the climb speed through the disk (m/s).
    ``T / Omega`` is taken as ``(k / c^2) Omega`` so the torque is smooth and zero at rest.
    """
    induced = sqrt_positive(thrust * vehicle.induced_velocity_coefficient)
    return vehicle.thrust_per_speed_sq * speed * (climb_speed + induced) + vehicle.profile_torque_coefficient * speed * speed


def torque_per_thrust(vehicle):
    """C_T of eq. 2.32–2.35: one rotor's torque/thrust at hover from eq. 2.47 (m)."""
    v = vehicle.hover_voltage
    thrust = vehicle.thrust_per_volt_sq * v * v
    return rotor_torque(vehicle, thrust, vehicle.speed_per_volt * v, 0.0) / thrust
