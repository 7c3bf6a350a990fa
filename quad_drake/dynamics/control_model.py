"""The control model of eq. 2.31 as a Drake LeafSystem (scalar-convertible, so ``Linearize`` works)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from quad_drake.dynamics.ports import check_vehicle, declare_state_outputs, finite_input
from quad_drake.schema import numbers_of
from quad_drake.vehicle import DRAGANFLYER_V, G, Vehicle


def control_model_derivatives(x, u, wind, g=G):
    """Right-hand side of eq. 2.31 with wind as kinematic drift (docs/conventions.md, Wind).

    ``x`` is the internal state ``[position, air-relative velocity, angles, angle rates]``;
    the position moves with the air mass: ``d(position)/dt = v_air + wind``.
    Works for floats and Drake scalars.
    """
    sin, cos = (math.sin, math.cos) if isinstance(x[6], float) else (np.sin, np.cos)
    u1 = u[0]
    sf, cf, st, ct = sin(x[6]), cos(x[6]), sin(x[7]), cos(x[7])
    return [
        x[3] + wind[0], x[4] + wind[1], x[5] + wind[2],
        -u1 * st * cf, u1 * sf, g - u1 * ct * cf,
        x[9], x[10], x[11],
        u[1], u[2], u[3],
    ]  # fmt: skip


def control_internal_state(x, wind=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The control model's internal state (air-relative velocity) for an eq. 2.12 state ``x``
    (ground velocity) flown in ``wind``."""
    x = np.array(numbers_of(x, "x", 12))
    x[3:6] = x[3:6] - np.asarray(numbers_of(wind, "wind", 3))
    return x


@TemplateSystem.define("ControlModel_")
def ControlModel_(T):
    class Impl(LeafSystem_[T]):
        """Control model of eq. 2.31: 12 states, 4 inputs (orders of docs/conventions.md).

        Ports: input ``u`` (4), input ``wind`` (3, earth axes, m/s); outputs ``x`` (12, the state in
        docs/conventions.md order with *ground* velocity = air-relative velocity + wind), ``position`` (3, no
        feedthrough: safe to feed a position-dependent wind source) and ``specific_force`` (3, body
        axes, m/s^2: what an ideal accelerometer reads, ``[0, 0, -u1]``).
        Supports double, AutoDiffXd and symbolic scalars.

        The continuous state is a plain 12-vector ``[position, air-relative velocity, angles,
        angle rates]``, as in Drake's own ``QuadrotorPlant``, not 6 generalized positions q and 6
        velocities v: the position moves with the *ground* velocity (air velocity + wind), and
        the Euler-angle rates are not a generalized velocity with ``q̇ = N(q) v``.
        Set it from an eq. 2.12 state with :meth:`set_state`.

        Eq. 2.31 is normalised by the vehicle (``u1`` is thrust/mass, ``u2``–``u4`` angular
        accelerations), so no mass, inertia or rotor constant enters it and it has no numeric
        parameters; ``vehicle`` only names the vehicle it models (docs/decisions.md, "Vehicle
        parameters").
        """

        def _construct(self, vehicle: Vehicle = DRAGANFLYER_V, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.vehicle = check_vehicle(vehicle)
            self.DeclareContinuousState(12)
            self._u = self.DeclareVectorInputPort("u", 4)
            self._wind = self.DeclareVectorInputPort("wind", 3)
            declare_state_outputs(self, self._wind, self._calc_x, self._calc_position)
            self.DeclareVectorOutputPort("specific_force", 3, self._calc_specific_force)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.vehicle, converter=converter)

        def set_state(self, context, x, wind=(0.0, 0.0, 0.0)) -> None:
            """Set this plant's ``context`` to the eq. 2.12 state ``x`` (ground velocity) in ``wind``."""
            context.SetContinuousState(control_internal_state(x, wind))

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            u = finite_input(self._u, context)
            wind = finite_input(self._wind, context)
            with np.errstate(invalid="ignore"):  # Drake's symbolic sparsity probe, not a NaN
                derivatives.get_mutable_vector().SetFromVector(control_model_derivatives(x, u, wind))

        def _calc_x(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            wind = self._wind.Eval(context)
            output.SetFromVector([*x[:3], x[3] + wind[0], x[4] + wind[1], x[5] + wind[2], *x[6:]])

        def _calc_position(self, context, output):
            output.SetFromVector(context.get_continuous_state_vector().CopyToVector()[:3])

        def _calc_specific_force(self, context, output):
            u1 = self._u.Eval(context)[0]
            output.SetFromVector([0.0 * u1, 0.0 * u1, -u1])

    return Impl


ControlModel = ControlModel_[None]
"""Default (double) instantiation of :func:`ControlModel_`."""
