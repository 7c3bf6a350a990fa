"""The full dynamic model (section 2.4, Appendix A) as a Drake LeafSystem.

Body-axis 6-DOF rigid body (eq. 2.54–2.61) driven by the powerplant (eq. 2.45–2.51) and gravity
through the DCM (eq. 2.52). Internal state: earth position, body-axis air-relative velocity
``(u, v, w)``, conventional Euler angles ``(phi^, theta^, psi^)`` of ``R_xyz`` (eq. 2.14) and body
rates ``(p, q, r)``. The ``x`` output converts this to the control model's state (docs/conventions.md order,
``R_zxy`` Euler set, ground velocity) so that a controller never cares which plant it flies.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from quad_drake.dynamics import kinematics as kin
from quad_drake.dynamics.ground_effect import GroundEffect, rotor_factors
from quad_drake.dynamics.ports import VehicleParameter, declare_state_outputs, finite_input
from quad_drake.dynamics.powerplant import rotor_speed, rotor_thrust, rotor_torque
from quad_drake.schema import numbers_of
from quad_drake.vehicle import DRAGANFLYER_V, G, Vehicle


def rotor_forces(vehicle, voltages, w_body, factors=None):
    """Thrusts ``T_i`` and torques ``Q_i`` of the four rotors (eq. A.1, 2.47).

    The climb speed through each disk is ``-w_body`` (air-relative, body z down). ``factors``
    (ground effect, :func:`~quad_drake.dynamics.ground_effect.rotor_factors`) scale the thrusts;
    the torques stay those out of ground effect (the same voltage and speed).
    """
    thrusts = [rotor_thrust(vehicle, v) for v in voltages]
    torques = [rotor_torque(vehicle, t, rotor_speed(vehicle, v), -w_body) for t, v in zip(thrusts, voltages)]
    if factors is not None:
        thrusts = [t * f for t, f in zip(thrusts, factors)]
    return thrusts, torques


def propulsive_wrench(vehicle, thrusts, torques):
    """Body force ``Z_p`` and moments ``(L_p, M_p, N_p)`` (eq. 2.48–2.51 in the sign convention of
    eq. 2.2–2.5: rotor 1 front, 2 back, 3 right, 4 left)."""
    t1, t2, t3, t4 = thrusts
    q1, q2, q3, q4 = torques
    arm = vehicle.arm_length
    return -(t1 + t2 + t3 + t4), arm * (t4 - t3), arm * (t1 - t2), (q3 + q4) - (q1 + q2)


def ground_factors(vehicle, ground, s):
    """The rotors' ground-effect factors at the internal state ``s``, or None without ``ground``
    (:data:`~quad_drake.dynamics.ground_effect.GROUND_EFFECT_FIELDS`)."""
    if ground is None:
        return None
    return rotor_factors(vehicle, ground, s[:3], kin.dcm_xyz(s[6], s[7], s[8]))


def full_model_derivatives(vehicle, s, voltages, wind, g=G, ground=None):
    """Time derivative of the internal state ``s`` (eq. 2.54–2.61), in ground effect over
    ``ground`` (:mod:`quad_drake.dynamics.ground_effect`) when given."""
    m = vehicle.mass
    ix, iy, iz = vehicle.inertia
    u, v, w = s[3], s[4], s[5]
    phi, theta, psi = s[6], s[7], s[8]
    p, q, r = s[9], s[10], s[11]
    thrusts, torques = rotor_forces(vehicle, voltages, w, ground_factors(vehicle, ground, s))
    z_force, l_mom, m_mom, n_mom = propulsive_wrench(vehicle, thrusts, torques)
    dcm = kin.dcm_xyz(phi, theta, psi)
    gx, gy, gz = dcm[0, 2] * g, dcm[1, 2] * g, dcm[2, 2] * g  # gravity in body axes, eq. 2.52
    ud = r * v - q * w + gx
    vd = -r * u + p * w + gy
    wd = q * u - p * v + gz + z_force / m
    # Euler's equations with the principal inertia matrix (eq. 2.57–2.58).
    pd = (l_mom - q * r * (iz - iy)) / ix
    qd = (m_mom - r * p * (ix - iz)) / iy
    rd = (n_mom - p * q * (iy - ix)) / iz
    xd = dcm[0, 0] * u + dcm[1, 0] * v + dcm[2, 0] * w + wind[0]  # eq. 2.59: R_xyz^T (u, v, w)
    yd = dcm[0, 1] * u + dcm[1, 1] * v + dcm[2, 1] * w + wind[1]
    zd = dcm[0, 2] * u + dcm[1, 2] * v + dcm[2, 2] * w + wind[2]
    phid, thetad, psid = kin.euler_rates_xyz(phi, theta, p, q, r)
    return [xd, yd, zd, ud, vd, wd, phid, thetad, psid, pd, qd, rd]


def rotor_signals(vehicle, voltages, factors=None):
    """Rotor thrusts (4, N), rotor speeds (4, rad/s) and the specific force (3, body axes, m/s^2:
    ``[0, 0, -sum(T_i) / m]``, what an ideal accelerometer reads) at rotor ``voltages``, the
    thrusts scaled by ground-effect ``factors`` when given."""
    thrusts = [rotor_thrust(vehicle, v) for v in voltages]
    if factors is not None:
        thrusts = [t * f for t, f in zip(thrusts, factors)]
    total = thrusts[0] + thrusts[1] + thrusts[2] + thrusts[3]
    return thrusts, [rotor_speed(vehicle, v) for v in voltages], [0.0 * total, 0.0 * total, -total / vehicle.mass]


def control_state_from_full(s, wind):
    """The state (docs/conventions.md: control-model Euler set, ground velocity) from the full model's state."""
    dcm = kin.dcm_xyz(s[6], s[7], s[8])
    vel = dcm.T @ np.array([s[3], s[4], s[5]]) + np.asarray(wind)
    phi, theta, psi = kin.angles_zxy_from_dcm(dcm)
    phid, thetad, psid = kin.euler_rates_zxy(phi, psi, s[9], s[10], s[11])
    return [s[0], s[1], s[2], vel[0], vel[1], vel[2], phi, theta, psi, phid, thetad, psid]


def full_state_from_control(x, wind=(0.0, 0.0, 0.0)):
    """The full model's internal state for a state ``x`` (docs/conventions.md) flown in ``wind``."""
    x, wind = np.array(numbers_of(x, "x", 12)), numbers_of(wind, "wind", 3)
    dcm = kin.dcm_zxy(x[6], x[7], x[8])
    uvw = dcm @ (x[3:6] - np.asarray(wind, dtype=float))
    phi, theta, psi = kin.angles_xyz_from_dcm(dcm)
    pqr = kin.body_rates_zxy(x[6], x[8], x[9], x[10], x[11])
    return np.concatenate([x[:3], uvw, [phi, theta, psi], pqr])


def check_ground_effect(ground_effect):
    """``ground_effect`` if it is None or a :class:`~quad_drake.dynamics.ground_effect.GroundEffect`,
    else a one-line ``ValueError``."""
    if ground_effect is not None and not isinstance(ground_effect, GroundEffect):
        raise ValueError(f"ground_effect must be a quad_drake.dynamics.ground_effect.GroundEffect or None, "
                         f"got {type(ground_effect).__name__}")
    return ground_effect


@TemplateSystem.define("FullModel_", T_list=[float, AutoDiffXd])
def FullModel_(T):
    class Impl(LeafSystem_[T], VehicleParameter):
        """Full dynamic model (section 2.4, Appendix A).

        Inputs ``voltages`` (4, V) and ``wind`` (3, earth axes, m/s, kinematic drift).
        Outputs ``x`` (12, docs/conventions.md order), ``position`` (3, no feedthrough), ``rotor_thrusts``
        (4, N), ``rotor_speeds`` (4, rad/s) and ``specific_force`` (3, body axes, m/s^2).
        With ``ground_effect`` (a :class:`~quad_drake.dynamics.ground_effect.GroundEffect`, its
        values numeric parameter group 1) the thrusts carry the in-ground-effect factor
        (section 7.3); without it (the default) there is none.

        The continuous state is a plain 12-vector (see the module doc), as in Drake's own
        ``QuadrotorPlant``, not 6 generalized positions q and 6 velocities v: the position moves
        with the ground velocity ``R_xyz^T (u, v, w) + wind`` (eq. 2.59), not with ``(u, v, w)``.
        Set it from a state in docs/conventions.md order with :meth:`set_state`. The vehicle's mass,
        inertia, rotor and powerplant constants are the Context's numeric parameter
        (:class:`~quad_drake.dynamics.ports.VehicleParameter`): ``vehicle`` is its default.
        """

        def _construct(self, vehicle: Vehicle = DRAGANFLYER_V, ground_effect: GroundEffect | None = None,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._declare_vehicle(T, vehicle)
            self.ground_effect = check_ground_effect(ground_effect)
            """The ground of a default Context, or None: no ground effect."""
            if ground_effect is not None:
                self.DeclareNumericParameter(BasicVector_[T](ground_effect.parameters))
            self.DeclareContinuousState(12)
            self._voltages = self.DeclareVectorInputPort("voltages", 4)
            self._wind = self.DeclareVectorInputPort("wind", 3)
            declare_state_outputs(self, self._wind, self._calc_x, self._calc_position)
            self.DeclareVectorOutputPort("rotor_thrusts", 4, self._calc_thrusts)
            self.DeclareVectorOutputPort("rotor_speeds", 4, self._calc_speeds)
            self.DeclareVectorOutputPort("specific_force", 3, self._calc_specific_force)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.vehicle, other.ground_effect, converter=converter)

        def set_state(self, context, x, wind=(0.0, 0.0, 0.0)) -> None:
            """Set this plant's ``context`` to the eq. 2.12 state ``x`` (ground velocity) in ``wind``
            (:func:`full_state_from_control`)."""
            context.SetContinuousState(full_state_from_control(x, wind))

        def set_ground_effect(self, context, ground_effect: GroundEffect) -> None:
            """Fly over ``ground_effect``'s ground in ``context`` (a plant built with ground effect)."""
            if self.ground_effect is None:
                raise ValueError("this plant was built without ground effect (ground_effect=None)")
            context.get_mutable_numeric_parameter(1).SetFromVector(check_ground_effect(ground_effect).parameters)

        def _ground(self, context):
            return None if self.ground_effect is None else context.get_numeric_parameter(1).value()

        def _state(self, context):
            return context.get_continuous_state_vector().CopyToVector()

        def DoCalcTimeDerivatives(self, context, derivatives):
            s = self._state(context)
            volts = finite_input(self._voltages, context)
            wind = finite_input(self._wind, context)
            derivatives.get_mutable_vector().SetFromVector(
                full_model_derivatives(self.vehicle_parameters(context), s, volts, wind, ground=self._ground(context))
            )

        def _calc_x(self, context, output):
            wind = self._wind.Eval(context)
            output.SetFromVector(control_state_from_full(self._state(context), wind))

        def _calc_position(self, context, output):
            output.SetFromVector(self._state(context)[:3])

        def _rotor_signals(self, context):
            vehicle = self.vehicle_parameters(context)
            factors = ground_factors(vehicle, self._ground(context), self._state(context))
            return rotor_signals(vehicle, self._voltages.Eval(context), factors)

        def _calc_thrusts(self, context, output):
            output.SetFromVector(self._rotor_signals(context)[0])

        def _calc_speeds(self, context, output):
            output.SetFromVector(self._rotor_signals(context)[1])

        def _calc_specific_force(self, context, output):
            output.SetFromVector(self._rotor_signals(context)[2])

    return Impl


FullModel = FullModel_[None]
"""Default (double) instantiation of :func:`FullModel_`."""
