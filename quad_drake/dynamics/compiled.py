"""The vehicle's equations evaluated by Drake's C++: control model, full model and mixer as small
Diagrams of ``SymbolicVectorSystem``s and Drake primitives (docs/decisions.md, Compiled forms).

Each builds its symbolic expressions by calling the *same* functions the readable ``LeafSystem``
forms call (:func:`~quad_drake.dynamics.control_model.control_model_derivatives`,
:func:`~quad_drake.dynamics.full_model.full_model_derivatives`, the mixer's
:func:`~quad_drake.dynamics.mixer.mixer_demands` …) on Drake symbolic variables, so the equations
are written once. The Diagrams keep the Python forms' port names and ``set_state``, so a builder
swaps one for the other; Drake's scalar conversion (``ToAutoDiffXd``, ``ToSymbolic``) and
``Linearize`` work on them as on any Diagram.

Port feedthrough is as in the Python forms: ``position`` comes from the state alone (a gain on
the dynamics system's state output), ``x`` from the state and the wind.

Drake 1.58's ``SymbolicVectorSystem`` cannot be stateless inside a Diagram with continuous state
(its ``DoCalcTimeDerivatives`` demands dynamics, and a Diagram calls it on every subsystem), so each
nonlinear output map (the full model's ``x`` and rotor signals, the mixer) carries one constant
continuous state ``z``, ``dz/dt = 0``, that nothing reads. The control model's maps are linear
(``MatrixGain``) and need none. :meth:`set_state` sets the vehicle's own 12 states.

The vehicle's constants are symbolic variables of the expressions, fed by one
``ConstantVectorSource`` named ``vehicle`` whose value is the Diagram's numeric parameter (as the
LeafSystems' :class:`~quad_drake.dynamics.ports.VehicleParameter`): the expressions are built once
per process for every vehicle, and :meth:`set_vehicle` changes the vehicle on a Context
(docs/decisions.md, "Vehicle parameters").
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from pydrake.symbolic import MakeVectorVariable
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    MatrixGain,
    Multiplexer,
    SymbolicVectorSystem,
)

from quad_drake.dynamics.control_model import (
    control_internal_state,
    control_model_derivatives,
)
from quad_drake.dynamics.full_model import (
    check_ground_effect,
    control_state_from_full,
    full_model_derivatives,
    full_state_from_control,
    ground_factors,
    rotor_signals,
)
from quad_drake.dynamics.ground_effect import GROUND_EFFECT_FIELDS, GroundEffect
from quad_drake.dynamics.mixer import body_motion, motion_demands, voltages_and_flags
from quad_drake.dynamics.ports import check_vehicle
from quad_drake.dynamics.powerplant import torque_per_thrust
from quad_drake.vehicle import DRAGANFLYER_V, Vehicle, VehicleParameters

POSITION_SELECTOR = np.hstack([np.eye(3), np.zeros((3, 9))])
"""The first three state components: the earth position (both models' internal states start with it)."""


def _symbolic(init):
    """Run a constructor that evaluates equations on symbolic variables: NumPy's ufuncs on them
    raise spurious floating-point flags (Drake's NaN probes), not real NaNs."""

    def wrapped(self, *args, **kwargs):
        with np.errstate(invalid="ignore"):
            init(self, *args, **kwargs)

    wrapped.__doc__ = init.__doc__
    return wrapped


@lru_cache(maxsize=None)
def variable(size: int, name: str):
    """The symbolic vector ``name`` of ``size`` shared by every compiled system. Systems then share
    their expression trees, built once per process (:func:`_full_model`, :func:`_control_model`,
    :func:`_mixer`), so a swarm's SymbolicVectorSystems evaluate one set of trees (about 15%
    faster for five vehicles than five copies)."""
    return MakeVectorVariable(size, name)


DERIVED = ("induced_velocity_coefficient", "thrust_per_speed_sq", "profile_torque_coefficient", "torque_per_thrust")
"""Constants derived from the vehicle's that the equations use several times: the ``vehicle``
source holds them too, computed once by the same functions on floats (an expression tree
re-evaluates every shared part: as expressions they made the mixer 50% dearer)."""
VEHICLE = len(VehicleParameters._fields) + len(DERIVED)
"""Size of the ``vehicle`` input of the expressions."""


class _Constants:
    """The vehicle as the compiled expressions see it: its constants and :data:`DERIVED` as variables."""

    def __init__(self, values):
        for name, value in zip(VehicleParameters._fields + DERIVED, values):
            setattr(self, name, value)

    inertia = VehicleParameters.inertia


def _vehicle_variables() -> _Constants:
    return _Constants(variable(VEHICLE, "vehicle"))


def constants(vehicle) -> list[float]:
    """The ``vehicle`` source's value for a vehicle: its parameters, then :data:`DERIVED`."""
    p = check_vehicle(vehicle).parameters
    return [*p, p.induced_velocity_coefficient, p.thrust_per_speed_sq, p.profile_torque_coefficient,
            float(torque_per_thrust(p))]


@lru_cache(maxsize=None)
def _control_model():
    s, u, wind = variable(12, "s"), variable(4, "u"), variable(3, "wind")
    return s, control_model_derivatives(s, u, wind)


@lru_cache(maxsize=None)
def _full_model(ground_effect: bool = False):
    s, volts, wind = variable(12, "s"), variable(4, "voltages"), variable(3, "wind")
    vehicle = _vehicle_variables()
    ground = variable(len(GROUND_EFFECT_FIELDS), "ground_effect") if ground_effect else None
    return (s, full_model_derivatives(vehicle, s, volts, wind, ground=ground), control_state_from_full(s, wind),
            rotor_signals(vehicle, volts, ground_factors(vehicle, ground, s)))


@lru_cache(maxsize=None)
def _mixer():
    u, x, m, demands = variable(4, "u"), variable(12, "x"), variable(7, "m"), variable(4, "demands")
    vehicle = _vehicle_variables()
    return ([u[0], *body_motion(u, x)], m, motion_demands(vehicle, vehicle.torque_per_thrust, m[0], m[1:]), demands,
            voltages_and_flags(vehicle, demands))


def output_map(inputs, outputs) -> SymbolicVectorSystem:
    """A ``SymbolicVectorSystem`` computing ``outputs`` (expressions) of the variables ``inputs``,
    with the one constant state of the module doc's workaround."""
    constant = variable(1, "z")
    return SymbolicVectorSystem(state=constant, input=inputs, dynamics=[0.0 * constant[0]], output=outputs)


class _Wiring:
    """A DiagramBuilder with named inputs, each fanned out to any number of internal ports; with a
    ``vehicle``, also the input ``vehicle`` fed by the ``ConstantVectorSource`` of its constants."""

    def __init__(self, inputs: dict[str, int], vehicle: Vehicle | None = None):
        self.builder = DiagramBuilder()
        self.variables = {name: variable(size, name) for name, size in inputs.items()}
        self._exported: set[str] = set()
        self._sources = {}
        if vehicle is not None:
            self.constant("vehicle", constants(vehicle))

    def constant(self, name, values) -> None:
        """The input ``name`` fed by a ``ConstantVectorSource`` of ``values`` (a Context parameter)."""
        self.variables[name] = variable(len(values), name)
        self._sources[name] = self.add(ConstantVectorSource(values), name)

    def add(self, system, name):
        return self.builder.AddNamedSystem(name, system)

    def feed(self, names, port) -> None:
        """Connect the diagram inputs ``names`` (stacked in order) to ``port``."""
        if len(names) == 1:
            self._input(names[0], port)
            return
        mux = self.add(Multiplexer([self.variables[n].size for n in names]), f"stack_{'_'.join(names)}")
        for i, name in enumerate(names):
            self._input(name, mux.get_input_port(i))
        self.builder.Connect(mux.get_output_port(0), port)

    def _input(self, name, port) -> None:
        if name in self._sources:
            self.builder.Connect(self._sources[name].get_output_port(0), port)
        elif name in self._exported:
            self.builder.ConnectInput(name, port)
        else:
            self.builder.ExportInput(port, name)
            self._exported.add(name)

    def function(self, name, names, outputs, extra=None):
        """A ``SymbolicVectorSystem`` computing ``outputs`` of the inputs ``names`` (and of the
        state-output port ``extra = (variables, port)``, stacked first); its one constant state
        is the module doc's workaround."""
        variables = [self.variables[n] for n in names]
        if extra is not None:
            variables.insert(0, extra[0])
        system = self.add(output_map(np.concatenate(variables), outputs), name)
        if extra is None:
            self.feed(names, system.get_input_port(0))
        elif not names:
            self.builder.Connect(extra[1], system.get_input_port(0))
        else:
            mux = self.add(Multiplexer([v.size for v in variables]), f"stack_{name}")
            self.builder.Connect(extra[1], mux.get_input_port(0))
            for i, n in enumerate(names, start=1):
                self._input(n, mux.get_input_port(i))
            self.builder.Connect(mux.get_output_port(0), system.get_input_port(0))
        return system

    def export_split(self, port, names_sizes) -> None:
        """Export ``port`` split into the named outputs ``names_sizes`` (``[(name, size)]``)."""
        if len(names_sizes) == 1:
            self.builder.ExportOutput(port, names_sizes[0][0])
            return
        demux = self.add(Demultiplexer([size for _, size in names_sizes]), "split")
        self.builder.Connect(port, demux.get_input_port(0))
        for i, (name, _) in enumerate(names_sizes):
            self.builder.ExportOutput(demux.get_output_port(i), name)

    def export_position(self, state_port) -> None:
        gain = self.add(MatrixGain(POSITION_SELECTOR), "position_of_state")
        self.builder.Connect(state_port, gain.get_input_port(0))
        self.builder.ExportOutput(gain.get_output_port(0), "position")


def _dynamics(wiring, state, names, derivatives):
    """The one stateful system: ``d(state)/dt = derivatives``, output = the state (no feedthrough)."""
    inputs = np.concatenate([wiring.variables[n] for n in names])
    system = wiring.add(SymbolicVectorSystem(state=state, input=inputs, dynamics=derivatives, output=state),
                        "dynamics")  # fmt: skip
    wiring.feed(names, system.get_input_port(0))
    return system


class _VehicleSource:
    """For a compiled Diagram whose subsystem ``vehicle`` holds the vehicle's constants (module doc)."""

    def set_vehicle(self, context, vehicle) -> None:
        """Make this system's ``context`` fly ``vehicle`` (its physical constants)."""
        source = self.GetSubsystemByName("vehicle")
        source.get_mutable_source_value(self.GetMutableSubsystemContext(source, context)).SetFromVector(
            constants(vehicle))

    def vehicle_parameters(self, context) -> VehicleParameters:
        """The physical constants in ``context``."""
        source = self.GetSubsystemByName("vehicle")
        values = source.get_source_value(self.GetSubsystemContext(source, context)).value()
        return VehicleParameters(*values[:len(VehicleParameters._fields)])


class _CompiledPlant(Diagram):
    """A plant Diagram whose subsystem ``dynamics`` holds the vehicle's 12 states."""

    def _internal_state(self, x, wind):
        raise NotImplementedError

    def set_state(self, context, x, wind=(0.0, 0.0, 0.0)) -> None:
        """Set this plant's ``context`` to the eq. 2.12 state ``x`` (ground velocity) in ``wind``."""
        dynamics = self.GetSubsystemByName("dynamics")
        self.GetMutableSubsystemContext(dynamics, context).SetContinuousState(self._internal_state(x, wind))


class CompiledControlModel(_CompiledPlant):
    """The control model of eq. 2.31 in C++ (see the module doc); ports and state as
    :class:`~quad_drake.dynamics.control_model.ControlModel`: inputs ``u`` (4), ``wind`` (3);
    outputs ``x`` (12, ground velocity), ``position`` (3) and ``specific_force`` (3)."""

    @_symbolic
    def __init__(self, vehicle: Vehicle = DRAGANFLYER_V):
        super().__init__()
        self.vehicle = check_vehicle(vehicle)
        """The vehicle modelled (eq. 2.31 has no vehicle constants: see ``ControlModel``)."""
        wiring = _Wiring({"u": 4, "wind": 3})
        s, derivatives = _control_model()
        dynamics = _dynamics(wiring, s, ("u", "wind"), derivatives)
        # x = [s; wind] mapped linearly: the velocity is the air-relative one plus the wind.
        ground = np.hstack([np.eye(12), np.zeros((12, 3))])
        ground[3:6, 12:15] = np.eye(3)
        x = wiring.add(MatrixGain(ground), "state_output")
        stack = wiring.add(Multiplexer([12, 3]), "stack_state_wind")
        wiring.builder.Connect(dynamics.get_output_port(0), stack.get_input_port(0))
        wiring.feed(["wind"], stack.get_input_port(1))
        wiring.builder.Connect(stack.get_output_port(0), x.get_input_port(0))
        wiring.builder.ExportOutput(x.get_output_port(0), "x")
        wiring.export_position(dynamics.get_output_port(0))
        force = wiring.add(MatrixGain(np.array([[0.0, 0, 0, 0], [0, 0, 0, 0], [-1, 0, 0, 0]])), "specific_force")
        wiring.feed(["u"], force.get_input_port(0))
        wiring.builder.ExportOutput(force.get_output_port(0), "specific_force")
        wiring.builder.BuildInto(self)
        self.set_name("compiled_control_model")

    def _internal_state(self, x, wind):
        return control_internal_state(x, wind)


class CompiledFullModel(_CompiledPlant, _VehicleSource):
    """The full model (section 2.4, Appendix A) in C++ (see the module doc); ports and state as
    :class:`~quad_drake.dynamics.full_model.FullModel`: inputs ``voltages`` (4), ``wind`` (3);
    outputs ``x``, ``position``, ``rotor_thrusts``, ``rotor_speeds``, ``specific_force``. With
    ``ground_effect``, its values are the source ``ground_effect`` (:meth:`set_ground_effect`)
    and the rotor signals read the state too."""

    @_symbolic
    def __init__(self, vehicle: Vehicle = DRAGANFLYER_V, ground_effect: GroundEffect | None = None):
        super().__init__()
        self.vehicle = check_vehicle(vehicle)
        """The vehicle of a default Context (:meth:`set_vehicle` sets another)."""
        self.ground_effect = check_ground_effect(ground_effect)
        """The ground of a default Context, or None: no ground effect."""
        wiring = _Wiring({"voltages": 4, "wind": 3}, vehicle)
        s, derivatives, state_output, (thrusts, speeds, force) = _full_model(ground_effect is not None)
        inputs = ["vehicle", "voltages"]
        if ground_effect is not None:
            wiring.constant("ground_effect", ground_effect.parameters)
            inputs.insert(1, "ground_effect")
        dynamics = _dynamics(wiring, s, (*inputs, "wind"), derivatives)
        x = wiring.function("state_output", ["wind"], state_output, extra=(s, dynamics.get_output_port(0)))
        wiring.builder.ExportOutput(x.get_output_port(0), "x")
        wiring.export_position(dynamics.get_output_port(0))
        if ground_effect is None:
            rotors = wiring.function("rotors", inputs, [*thrusts, *speeds, *force])
        else:
            rotors = wiring.function("rotors", inputs, [*thrusts, *speeds, *force], extra=(s, dynamics.get_output_port(0)))
        wiring.export_split(rotors.get_output_port(0), [("rotor_thrusts", 4), ("rotor_speeds", 4),
                                                        ("specific_force", 3)])  # fmt: skip
        wiring.builder.BuildInto(self)
        self.set_name("compiled_full_model")

    def _internal_state(self, x, wind):
        return full_state_from_control(x, wind)

    def set_ground_effect(self, context, ground_effect: GroundEffect) -> None:
        """Fly over ``ground_effect``'s ground in ``context`` (a plant built with ground effect)."""
        if self.ground_effect is None:
            raise ValueError("this plant was built without ground effect (ground_effect=None)")
        source = self.GetSubsystemByName("ground_effect")
        source.get_mutable_source_value(self.GetMutableSubsystemContext(source, context)).SetFromVector(
            check_ground_effect(ground_effect).parameters)


class CompiledMixer(Diagram, _VehicleSource):
    """The mixer (eq. 2.30, 2.32–2.36 corrected) in C++; ports as
    :class:`~quad_drake.dynamics.mixer.Mixer`: inputs ``u`` (4), ``x`` (12); outputs ``voltages``
    (4, V) and ``saturated`` (4, 1.0 where a rotor's demand was clipped)."""

    @_symbolic
    def __init__(self, vehicle: Vehicle = DRAGANFLYER_V):
        super().__init__()
        self.vehicle = check_vehicle(vehicle)
        """The vehicle of a default Context (:meth:`set_vehicle` sets another)."""
        wiring = _Wiring({"u": 4, "x": 12}, vehicle)
        # Three stages, so that each body rate and each rotor's demand is evaluated once (an
        # expression tree repeats shared parts).
        motion_of_inputs, m, demands_of_motion, demands, voltage_law = _mixer()
        motion = wiring.function("body_motion", ["u", "x"], motion_of_inputs)
        thrusts = wiring.function("thrust_demands", ["vehicle"], demands_of_motion, extra=(m, motion.get_output_port(0)))
        voltages = wiring.function("voltage_law", ["vehicle"], voltage_law, extra=(demands, thrusts.get_output_port(0)))
        wiring.export_split(voltages.get_output_port(0), [("voltages", 4), ("saturated", 4)])
        wiring.builder.BuildInto(self)
        self.set_name("compiled_mixer")
