"""The mixer: control inputs and state → rotor voltages (eq. 2.30, 2.32–2.36 corrected: docs/conventions.md).

This is what connects a controller designed on the control model (eq. 2.31) to the full model.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from quad_drake.dynamics import kinematics as kin
from quad_drake.dynamics.powerplant import torque_per_thrust
from quad_drake.vehicle import DRAGANFLYER_V, Vehicle


def actuator_outputs(vehicle, u, x):
    """Actuator outputs ``(m u1, L, M, N)`` (N, N m) for control inputs ``u`` at state ``x``.

    Body accelerations from eq. 2.30 (corrected: its left side is ``[u2~/Ix, u3~/Iy, u4~/Iz]``),
    moments from Euler's equations eq. 2.6–2.8 *including* the ``omega × I omega`` terms that the
    thesis drops in eq. 2.9–2.11 (they are exact and cost nothing here).
    """
    phi, psi = x[6], x[8]
    phid, thetad, psid = x[9], x[10], x[11]
    p, q, r = kin.body_rates_zxy(phi, psi, phid, thetad, psid)
    pd, qd, rd = kin.body_accels_zxy(phi, psi, phid, thetad, psid, u[1], u[2], u[3])
    ix, iy, iz = vehicle.inertia
    return (
        vehicle.mass * u[0],
        ix * pd + q * r * (iz - iy),
        iy * qd + r * p * (ix - iz),
        iz * rd + p * q * (iy - ix),
    )


def rotor_thrust_demands(vehicle, total, roll, pitch, yaw):
    """Rotor thrusts for a total thrust and body moments (eq. 2.32–2.35 corrected: docs/conventions.md)."""
    arm, ct = vehicle.arm_length, torque_per_thrust(vehicle)
    return (
        (total + 2.0 * pitch / arm - yaw / ct) / 4.0,
        (total - 2.0 * pitch / arm - yaw / ct) / 4.0,
        (total - 2.0 * roll / arm + yaw / ct) / 4.0,
        (total + 2.0 * roll / arm + yaw / ct) / 4.0,
    )


@TemplateSystem.define("Mixer_", T_list=[float, AutoDiffXd])
def Mixer_(T):
    class Impl(LeafSystem_[T]):
        """Mixer: ``u`` (4) and state ``x`` (12) → rotor ``voltages`` (4, V), eq. 2.36.

        Each rotor thrust is saturated to ``[0, max_rotor_thrust]`` before the voltage law
        ``v = sqrt(tau / k)``; the ``saturated`` output (4) is 1.0 for a rotor whose demand was
        clipped, so a logger records how often the mixer saturated.
        Feed it the *measured* (delayed) state: the mixer runs where the controller runs.
        """

        def _construct(self, converter=None, vehicle: Vehicle = DRAGANFLYER_V):
            super().__init__(converter)
            self.vehicle = vehicle
            self._u = self.DeclareVectorInputPort("u", 4)
            self._x = self.DeclareVectorInputPort("x", 12)
            self.DeclareVectorOutputPort("voltages", 4, self._calc_voltages)
            self.DeclareVectorOutputPort("saturated", 4, self._calc_saturated)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, converter=converter, vehicle=other.vehicle)

        def _demands(self, context):
            u = self._u.Eval(context)
            x = self._x.Eval(context)
            return rotor_thrust_demands(self.vehicle, *actuator_outputs(self.vehicle, u, x))

        def _calc_voltages(self, context, output):
            top, k = self.vehicle.max_rotor_thrust, self.vehicle.thrust_per_volt_sq
            volts = []
            for tau in self._demands(context):
                tau = top + 0.0 * tau if tau > top else (0.0 * tau if tau < 0.0 else tau)
                volts.append(np.sqrt(tau / k) if tau > 0.0 else 0.0 * tau)
            output.SetFromVector(volts)

        def _calc_saturated(self, context, output):
            top = self.vehicle.max_rotor_thrust
            output.SetFromVector([1.0 if (tau > top or tau < 0.0) else 0.0 for tau in self._demands(context)])

    return Impl


Mixer = Mixer_[None]
"""Default (double) instantiation of :func:`Mixer_`."""
