"""The mixer: control inputs and state → rotor voltages (eq. 2.30, 2.32–2.36 corrected: docs/conventions.md).

This is what connects a controller designed on the control model (eq. 2.31) to the full model.
"""

from __future__ import annotations

from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from quad_drake.dynamics import kinematics as kin
from quad_drake.dynamics.ports import VehicleParameter
from quad_drake.dynamics.powerplant import torque_per_thrust
from quad_drake.dynamics.scalar import clip, outside, sqrt_positive
from quad_drake.leaf_systems import WithoutContinuousState
from quad_drake.vehicle import DRAGANFLYER_V, Vehicle


def body_motion(u, x):
    """Body rates ``(p, q, r)`` and angular accelerations ``(pd, qd, rd)`` that control inputs ``u``
    ask for at state ``x``: eq. 2.29 and eq. 2.30 (corrected: its left side is
    ``[u2~/Ix, u3~/Iy, u4~/Iz]``)."""
    phi, psi = x[6], x[8]
    phid, thetad, psid = x[9], x[10], x[11]
    return (*kin.body_rates_zxy(phi, psi, phid, thetad, psid),
            *kin.body_accels_zxy(phi, psi, phid, thetad, psid, u[1], u[2], u[3]))  # fmt: skip


def body_moments(vehicle, u1, p, q, r, pd, qd, rd):
    """Actuator outputs ``(m u1, L, M, N)`` (N, N m) for a body motion (:func:`body_motion`):
    Euler's equations eq. 2.6–2.8 *including* the ``omega × I omega`` terms that the thesis drops
    in eq. 2.9–2.11 (they are exact and cost nothing here)."""
    ix, iy, iz = vehicle.inertia
    return (
        vehicle.mass * u1,
        ix * pd + q * r * (iz - iy),
        iy * qd + r * p * (ix - iz),
        iz * rd + p * q * (iy - ix),
    )


def actuator_outputs(vehicle, u, x):
    """Actuator outputs ``(m u1, L, M, N)`` (N, N m) for control inputs ``u`` at state ``x``."""
    return body_moments(vehicle, u[0], *body_motion(u, x))


def rotor_thrust_demands(vehicle, ct, total, roll, pitch, yaw):
    """Rotor thrusts for a total thrust and body moments (eq. 2.32–2.35 corrected: docs/conventions.md),
    ``ct`` the vehicle's :func:`~quad_drake.dynamics.powerplant.torque_per_thrust`."""
    arm = vehicle.arm_length
    return (
        (total + 2.0 * pitch / arm - yaw / ct) / 4.0,
        (total - 2.0 * pitch / arm - yaw / ct) / 4.0,
        (total - 2.0 * roll / arm + yaw / ct) / 4.0,
        (total + 2.0 * roll / arm + yaw / ct) / 4.0,
    )


def mixer_demands(vehicle, u, x):
    """Rotor thrust demands (N) for control inputs ``u`` at state ``x``, before saturation."""
    return rotor_thrust_demands(vehicle, torque_per_thrust(vehicle), *actuator_outputs(vehicle, u, x))


def motion_demands(vehicle, ct, u1, motion):
    """Rotor thrust demands (N) for thrust/mass ``u1`` and the body ``motion`` of :func:`body_motion`
    (``ct`` as in :func:`rotor_thrust_demands`)."""
    return rotor_thrust_demands(vehicle, ct, *body_moments(vehicle, u1, *motion))


def voltages_and_flags(vehicle, demands):
    """:func:`rotor_voltages` then :func:`saturation_flags` (8) for rotor thrust ``demands``."""
    return [*rotor_voltages(vehicle, demands), *saturation_flags(vehicle, demands)]


def rotor_voltages(vehicle, demands):
    """Voltages (V) for rotor thrust ``demands``: each saturated to ``[0, max_rotor_thrust]``, then
    ``v = sqrt(tau / k)`` (eq. 2.36, A.1)."""
    top, k = vehicle.max_rotor_thrust, vehicle.thrust_per_volt_sq
    return [sqrt_positive(clip(tau, 0.0, top) / k) for tau in demands]


def saturation_flags(vehicle, demands):
    """1.0 for each rotor whose thrust demand lies outside ``[0, max_rotor_thrust]``, else 0.0."""
    return [outside(tau, 0.0, vehicle.max_rotor_thrust) for tau in demands]


@TemplateSystem.define("Mixer_", T_list=[float, AutoDiffXd])
def Mixer_(T):
    class Impl(LeafSystem_[T], VehicleParameter):
        """Mixer: ``u`` (4) and state ``x`` (12) → rotor ``voltages`` (4, V), eq. 2.36.

        Each rotor thrust is saturated to ``[0, max_rotor_thrust]`` before the voltage law
        ``v = sqrt(tau / k)``; the ``saturated`` output (4) is 1.0 for a rotor whose demand was
        clipped, so a logger records how often the mixer saturated.
        Feed it the *measured* (delayed) state: the mixer runs where the controller runs. The
        vehicle's constants are the Context's numeric parameter (the controller's model of the
        vehicle; :class:`~quad_drake.dynamics.ports.VehicleParameter`): ``vehicle`` is its default.
        """

        def _construct(self, vehicle: Vehicle = DRAGANFLYER_V, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._declare_vehicle(T, vehicle)
            self._u = self.DeclareVectorInputPort("u", 4)
            self._x = self.DeclareVectorInputPort("x", 12)
            # The voltages change only with the inputs and the vehicle (held between samples).
            needs = {self.all_input_ports_ticket(), self.all_parameters_ticket()}
            self.DeclareVectorOutputPort("voltages", 4, self._calc_voltages, prerequisites_of_calc=needs)
            self.DeclareVectorOutputPort("saturated", 4, self._calc_saturated, prerequisites_of_calc=needs)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.vehicle, converter=converter)

        DoCalcTimeDerivatives = WithoutContinuousState.DoCalcTimeDerivatives  # no state: see the mixin

        def _demands(self, context, vehicle):
            return mixer_demands(vehicle, self._u.Eval(context), self._x.Eval(context))

        def _calc_voltages(self, context, output):
            vehicle = self.vehicle_parameters(context)
            output.SetFromVector(rotor_voltages(vehicle, self._demands(context, vehicle)))

        def _calc_saturated(self, context, output):
            vehicle = self.vehicle_parameters(context)
            output.SetFromVector(saturation_flags(vehicle, self._demands(context, vehicle)))

    return Impl


Mixer = Mixer_[None]
"""Default (double) instantiation of :func:`Mixer_`."""
