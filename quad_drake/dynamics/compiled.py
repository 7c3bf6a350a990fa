"""The vehicle's equations at machine speed, in two ways chosen by measurement (docs/decisions.md,
Compiled forms):

* :class:`CompiledControlModel` is a Diagram of Drake C++ systems: a ``SymbolicVectorSystem`` of
  eq. 2.31's derivatives and ``MatrixGain``s for its outputs, which are linear.
* :class:`CompiledFullModel` and :class:`CompiledMixer` *are* their readable LeafSystems
  (subclasses of :class:`~quad_drake.dynamics.full_model.FullModel` and
  :class:`~quad_drake.dynamics.mixer.Mixer`: the same ports, state, parameters, ``set_state``,
  ``set_vehicle`` and cached outputs) with their float evaluations replaced by compiled kernels
  (:func:`~quad_drake.jit.expression_kernel`). Their outputs are nonlinear, and a
  ``SymbolicVectorSystem`` output map needs a continuous state of its own in Drake 1.58
  (:func:`output_map`), which made every map an evaluation at every integrator stage; a
  LeafSystem's output is cached on exactly what it reads (the mixer's voltages change only with
  its inputs, which a digital controller holds between samples).

Both are built by calling the *same* Python functions the LeafSystems call
(:func:`~quad_drake.dynamics.control_model.control_model_derivatives`,
:func:`~quad_drake.dynamics.full_model.full_model_derivatives`, the mixer's
:func:`~quad_drake.dynamics.mixer.mixer_demands` …) on Drake symbolic variables, once per
process, so the equations are written once. Drake's scalar conversion (``ToAutoDiffXd``) of the
full model and mixer gives the LeafSystem of that scalar, so ``Linearize`` differentiates the
readable equations.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from pydrake.symbolic import MakeVectorVariable
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer, SymbolicVectorSystem

from quad_drake.dynamics.control_model import control_internal_state, control_model_derivatives
from quad_drake.dynamics.full_model import (
    FullModel,
    control_state_from_full,
    full_model_derivatives,
    ground_factors,
    rotor_signals,
)
from quad_drake.dynamics.ground_effect import GROUND_EFFECT_FIELDS
from quad_drake.dynamics.mixer import Mixer, mixer_demands, voltages_and_flags
from quad_drake.dynamics.ports import check_vehicle, finite_input
from quad_drake.jit import expression_kernel
from quad_drake.vehicle import DRAGANFLYER_V, Vehicle, VehicleParameters


@lru_cache(maxsize=None)
def variable(size: int, name: str):
    """The symbolic vector ``name`` of ``size`` shared by every compiled kernel and map."""
    return MakeVectorVariable(size, name)


KERNEL_VARIABLES = (("s", 12), ("u", 4), ("wind", 3), ("voltages", 4), ("x", 12),
                    ("vehicle", len(VehicleParameters._fields)), ("ground_effect", len(GROUND_EFFECT_FIELDS)))
"""Every symbolic vector of the kernels, made at import in this order: Drake orders a sum's and
a product's terms by their variables' IDs, so a fixed order of creation gives every process the
same kernel source (and the same rounding) whichever system it builds first."""
for _name, _size in KERNEL_VARIABLES:
    variable(_size, _name)


def _vehicle_variables():
    """The vehicle's physical constants (a Context's numeric parameter 0) as symbolic variables."""
    return variable(len(VehicleParameters._fields), "vehicle")


def _symbolic(build):
    """Build expressions on symbolic variables: NumPy's ufuncs on them raise spurious
    floating-point flags (Drake's NaN probes), not real NaNs."""

    def wrapped(*args):
        with np.errstate(invalid="ignore"):
            return build(*args)

    wrapped.__doc__ = build.__doc__
    return lru_cache(maxsize=None)(wrapped)


@_symbolic
def _control_model():
    """eq. 2.31's state, input and wind variables and its derivatives: one set of expression trees
    for every :class:`CompiledControlModel` of the process."""
    s, u, wind = variable(12, "s"), variable(4, "u"), variable(3, "wind")
    return s, u, wind, control_model_derivatives(s, u, wind)


@_symbolic
def _full_model_kernels(ground_effect: bool):
    """The full model's derivatives of ``(s, voltages, wind, vehicle[, ground])``, its ``x`` of
    ``(s, wind)`` and its rotor signals (thrusts, speeds, specific force) of ``(voltages,
    vehicle[, s, ground])``."""
    s, volts, wind, values = variable(12, "s"), variable(4, "voltages"), variable(3, "wind"), _vehicle_variables()
    vehicle = VehicleParameters(*values)
    ground = variable(len(GROUND_EFFECT_FIELDS), "ground_effect") if ground_effect else None
    extra = [ground] if ground_effect else []
    suffix = "_in_ground_effect" if ground_effect else ""
    thrusts, speeds, force = rotor_signals(vehicle, volts, ground_factors(vehicle, ground, s))
    return (
        expression_kernel(f"full_model_derivatives{suffix}", [s, volts, wind, values, *extra],
                          full_model_derivatives(vehicle, s, volts, wind, ground=ground)),
        expression_kernel("control_state_from_full", [s, wind], control_state_from_full(s, wind)),
        expression_kernel(f"rotor_signals{suffix}", [volts, values, *([s, ground] if ground_effect else [])],
                          [*thrusts, *speeds, *force]),
    )


@_symbolic
def _mixer_kernel():
    """The mixer's voltages and saturation flags (8) of ``(u, x, vehicle)``."""
    u, x, values = variable(4, "u"), variable(12, "x"), _vehicle_variables()
    vehicle = VehicleParameters(*values)
    return expression_kernel("mixer_voltages_and_flags", [u, x, values],
                             voltages_and_flags(vehicle, mixer_demands(vehicle, u, x)))


def output_map(inputs, outputs) -> SymbolicVectorSystem:
    """A ``SymbolicVectorSystem`` computing ``outputs`` (expressions) of the variables ``inputs``.
    Drake 1.58's ``SymbolicVectorSystem`` cannot be stateless inside a Diagram with continuous
    state (a Diagram calls ``CalcTimeDerivatives`` on every subsystem, and it demands dynamics),
    so it carries one constant state ``z``, ``dz/dt = 0``, that nothing reads."""
    constant = variable(1, "z")
    return SymbolicVectorSystem(state=constant, input=inputs, dynamics=[0.0 * constant[0]], output=outputs)


class CompiledControlModel(Diagram):
    """The control model of eq. 2.31 in Drake's C++: one ``SymbolicVectorSystem`` of its
    derivatives (its state, the vehicle's 12) and ``MatrixGain``s for its outputs, which are
    linear (so no output needs the workaround of :func:`output_map`). Ports and state as
    :class:`~quad_drake.dynamics.control_model.ControlModel`: inputs ``u`` (4), ``wind`` (3);
    outputs ``x`` (12, ground velocity), ``position`` (3) and ``specific_force`` (3). A Diagram of
    C++ systems scalar-converts (``ToAutoDiffXd``, ``ToSymbolic``) as a whole."""

    def __init__(self, vehicle: Vehicle = DRAGANFLYER_V):
        super().__init__()
        self.vehicle = check_vehicle(vehicle)
        """The vehicle modelled (eq. 2.31 has no vehicle constants: see ``ControlModel``)."""
        s, u, wind, derivatives = _control_model()
        builder = DiagramBuilder()
        inputs = builder.AddNamedSystem("stack_u_wind", Multiplexer([4, 3]))
        dynamics = builder.AddNamedSystem("dynamics", SymbolicVectorSystem(
            state=s, input=np.concatenate([u, wind]), dynamics=derivatives, output=s))
        builder.Connect(inputs.get_output_port(0), dynamics.get_input_port(0))
        # x = [s; wind] mapped linearly: the velocity is the air-relative one plus the wind.
        ground = np.hstack([np.eye(12), np.zeros((12, 3))])
        ground[3:6, 12:15] = np.eye(3)
        stack = builder.AddNamedSystem("stack_state_wind", Multiplexer([12, 3]))
        builder.Connect(dynamics.get_output_port(0), stack.get_input_port(0))
        maps = {"x": (MatrixGain(ground), stack.get_output_port(0)),
                "position": (MatrixGain(np.eye(3, 12)), dynamics.get_output_port(0))}
        for name, (gain, source) in maps.items():
            builder.Connect(source, builder.AddNamedSystem(name, gain).get_input_port(0))
            builder.ExportOutput(gain.get_output_port(0), name)
        force = builder.AddNamedSystem("specific_force", MatrixGain(np.array([[0.0, 0, 0, 0], [0, 0, 0, 0],
                                                                              [-1, 0, 0, 0]])))
        for name, port in (("u", inputs.get_input_port(0)), ("wind", inputs.get_input_port(1))):
            builder.ExportInput(port, name)
        builder.ConnectInput("u", force.get_input_port(0))
        builder.ConnectInput("wind", stack.get_input_port(1))
        builder.ExportOutput(force.get_output_port(0), "specific_force")
        builder.BuildInto(self)
        self.set_name("compiled_control_model")

    def set_state(self, context, x, wind=(0.0, 0.0, 0.0)) -> None:
        """Set this plant's ``context`` to the eq. 2.12 state ``x`` (ground velocity) in ``wind``."""
        dynamics = self.GetSubsystemByName("dynamics")
        self.GetMutableSubsystemContext(dynamics, context).SetContinuousState(control_internal_state(x, wind))


class CompiledFullModel(FullModel):
    """:class:`~quad_drake.dynamics.full_model.FullModel` (section 2.4, Appendix A) with its
    derivatives, ``x`` and rotor signals compiled kernels (see the module doc)."""

    def __init__(self, vehicle: Vehicle = DRAGANFLYER_V, ground_effect=None):
        super().__init__(vehicle=vehicle, ground_effect=ground_effect)
        self._kernels = _full_model_kernels(ground_effect is not None)
        self.set_name("compiled_full_model")

    def _parameters(self, context):
        """The kernels' trailing arguments: the vehicle, and the ground when there is one."""
        vehicle = context.get_numeric_parameter(0).value()
        return (vehicle,) if self.ground_effect is None else (vehicle, context.get_numeric_parameter(1).value())

    def DoCalcTimeDerivatives(self, context, derivatives):
        out = np.empty(12)
        vehicle, *ground = self._parameters(context)
        self._kernels[0](out, context.get_continuous_state_vector().value(), finite_input(self._voltages, context),
                         finite_input(self._wind, context), vehicle, *ground)
        derivatives.get_mutable_vector().SetFromVector(out)

    def _calc_x(self, context, output):
        out = np.empty(12)
        self._kernels[1](out, context.get_continuous_state_vector().value(), self._wind.Eval(context))
        output.SetFromVector(out)

    def _rotor_signals(self, context):
        out = np.empty(11)
        vehicle, *ground = self._parameters(context)
        state = [context.get_continuous_state_vector().value()] if ground else []
        self._kernels[2](out, self._voltages.Eval(context), vehicle, *state, *ground)
        return out[:4], out[4:8], out[8:]


class CompiledMixer(Mixer):
    """:class:`~quad_drake.dynamics.mixer.Mixer` (eq. 2.30, 2.32–2.36 corrected) with its voltages
    and saturation flags one compiled kernel (see the module doc)."""

    def __init__(self, vehicle: Vehicle = DRAGANFLYER_V):
        super().__init__(vehicle=vehicle)
        self._kernel = _mixer_kernel()
        self.set_name("compiled_mixer")

    def _voltages_and_flags(self, context):
        out = np.empty(8)
        self._kernel(out, self._u.Eval(context), self._x.Eval(context), context.get_numeric_parameter(0).value())
        return out

    def _calc_voltages(self, context, output):
        output.SetFromVector(self._voltages_and_flags(context)[:4])

    def _calc_saturated(self, context, output):
        output.SetFromVector(self._voltages_and_flags(context)[4:])
