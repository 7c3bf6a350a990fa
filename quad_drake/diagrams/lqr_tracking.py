"""LQR tracking diagram (Fig. 1.5, section 4.2): reference → LQR → mixer → plant, with wind,
measurement delay, sensors and loggers. With set-points it is section 4.2.3's regulation demo;
with a planned :class:`~quad_drake.planning.reference.Reference` it tracks a trajectory.

::

    wind ──► plant ──x──► delay ──x_meas──► LqrTracker ──u──► Mixer ──voltages──► plant
     ▲         │                               ▲  ▲                (full model only)
     └position─┘──► SensorModel         x_ref ZOH  u_ref ZOH ◄── ReferenceSource (plan)
                                                              or set-points + hover thrust

With ``feedback="sensors"`` (chapter 7, issue 22 item 4) the controller flies on what the
sensors measure instead: ``x_meas`` is the estimate of
:func:`~quad_drake.diagrams.estimation.add_estimation` (sensors → Bluetooth link → EKF), sampled
at the control period, in place of the delayed true state; the mixer and every reference side
(the MBPC controller, the update switch, the generator) read it.

Everything the controller sees is sampled at ``control_period_s`` (a digital controller). In the
logs, a sampled signal recorded at ``t_k`` is the value held on ``[t_(k-1), t_k)``: Drake
publishes before the discrete updates of the same instant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Gain,
    LogVectorOutput,
    TrajectorySource,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from quad_drake.dynamics.compiled import (
    CompiledControlModel,
    CompiledFullModel,
    CompiledMixer,
)
from quad_drake.dynamics.control_model import ControlModel
from quad_drake.dynamics.full_model import FullModel, check_ground_effect
from quad_drake.dynamics.ground_effect import GroundEffect
from quad_drake.dynamics.mixer import Mixer
from quad_drake.dynamics.ports import check_vehicle
from quad_drake.diagrams.estimation import add_estimation
from quad_drake.limits import CONTROL_PERIOD, DELAY, SEED
from quad_drake.missions import ControlSpec
from quad_drake.names import FEEDBACKS, FORMS, LINKS, MODELS
from quad_drake.schema import integer, number, numbers_of
from quad_drake.systems.abstract_ports import check_abstract_connections
from quad_drake.systems.estimator import EkfConfig
from quad_drake.systems.latency import BluetoothLink, measurement_delay
from quad_drake.systems.lqr import LqrTracker, lqr_gain
from quad_drake.systems.position_sensors import Mocap
from quad_drake.systems.reference_source import ReferenceSource, SampledReferenceSource
from quad_drake.systems.sensors import (
    SENSOR_OUTPUTS,
    SensorConfig,
    SensorModel,
    SensorSteps,
    readings_from_samples,
    sensor_noise,
)
from quad_drake.systems.wind import WindConfig, WindSource
from quad_drake.vehicle import DRAGANFLYER_V, G, Vehicle


@dataclass(frozen=True)
class LqrConfig:
    """Everything an LQR flight needs; defaults are the small vehicle's hover, controlled as a
    mission file's ``[control]`` defaults say."""

    vehicle: Vehicle = DRAGANFLYER_V
    """The controller's model of the vehicle: LQR gain, mixer and planned feed-forward."""
    plant_vehicle: Vehicle | None = None
    """The vehicle actually flown, when it differs from the model (section 4.2.4's mass error)."""
    reference: object = None
    """A planned :class:`~quad_drake.planning.reference.Reference` to track; ``None`` flies
    ``setpoints`` instead."""
    model: str = ControlSpec.model
    """Plant: ``"control"`` (eq. 2.31) or ``"full"`` (Appendix A, flown through the mixer)."""
    form: str = FORMS[0]
    """``"compiled"``: the plant and mixer evaluated by compiled code (Drake's C++ for the control
    model, compiled kernels of the equations for the full model and mixer:
    :mod:`quad_drake.dynamics.compiled`) and a planned reference by Drake's C++; ``"python"``:
    the readable LeafSystems. Both fly the same flight (to rounding)."""
    weights: str = ControlSpec.weights
    """LQR weight set (``"thesis"``: eq. 4.8–4.10, ``"identity"``: Q = I, R = I); the default is
    a mission file's."""
    setpoints: tuple[tuple[float, tuple[float, ...]], ...] = ((0.0, (0.0,) * 12),)
    """Piecewise-constant reference: ``(t_s, x_ref)`` pairs, times increasing (s, state of docs/conventions.md)."""
    wind: WindConfig = WindConfig()
    seed: int = 0
    """The flight's realisation of every random source (gusts, sensor noise and calibration, link
    jitter): :func:`~quad_drake.simulation.flight_simulator` calls
    ``diagram.SetRandomContext(context, RandomGenerator(seed))``."""
    delay_s: float = ControlSpec.delay_s
    """Measurement-to-control delay (s), section 4.2.3; a whole number of control periods."""
    link: str = ControlSpec.link
    """``"fixed"``: a pure delay of ``delay_s``; ``"bluetooth"``: chapter 7's 50 ± 5 ms downlink."""
    control_period_s: float = 0.05
    """Sampling period of the measured state, the controller and the loggers (s): the 20 Hz
    update rate of chapter 7's instrumentation (section 7.2.1)."""
    sensors: SensorConfig | None = field(default_factory=SensorConfig)
    """Sensor models to log (chapter 7), or ``None`` to leave them out."""
    feedback: str = FEEDBACKS[0]
    """What the controller sees (:data:`~quad_drake.names.FEEDBACKS`): ``"truth"``, the true
    state through ``link``; ``"sensors"``, the EKF's estimate from ``sensors`` and ``position``
    through chapter 7's Bluetooth link (``delay_s`` and ``link`` then unused)."""
    estimate_delay_s: float = 0.0
    """Sensors-fed: how much later than the EKF's update the controller receives its estimate (s,
    a whole number of control periods): the groundstation's computation and command uplink
    (section 7.2.2), which the EKF's prediction through the downlink does not see
    (:mod:`~quad_drake.analysis.latency_margin`); 0 on a truth-fed loop."""
    position: object = field(default_factory=Mocap)
    """The position sensor of a sensors-fed flight (:class:`~quad_drake.systems.position_sensors.Mocap`
    or ``WallRangers``)."""
    ground_effect: GroundEffect | None = None
    """The full model's in-ground-effect thrust over this ground (section 7.3,
    :mod:`~quad_drake.dynamics.ground_effect`); None (the default): none."""

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"unknown model {self.model!r}; known: {', '.join(MODELS)}")
        if self.form not in FORMS:
            raise ValueError(f"unknown form {self.form!r}; known: {', '.join(FORMS)}")
        if self.link not in LINKS:
            raise ValueError(f"unknown link {self.link!r}; known: {', '.join(LINKS)}")
        if self.feedback not in FEEDBACKS:
            raise ValueError(f"unknown feedback {self.feedback!r}; known: {', '.join(FEEDBACKS)}")
        if self.feedback == "sensors" and self.sensors is None:
            raise ValueError("feedback 'sensors' needs the sensors (sensors=None leaves them out)")
        check_vehicle(self.vehicle)
        check_ground_effect(self.ground_effect)
        if self.ground_effect is not None and self.model != "full":
            raise ValueError("ground effect acts on the rotors of the full model; the control model (eq. 2.31) has "
                             "none (give model 'full')")
        if self.plant_vehicle is not None:
            check_vehicle(self.plant_vehicle)
        integer(self.seed, "seed", SEED)
        number(self.control_period_s, "control_period_s", CONTROL_PERIOD)
        for name in ("delay_s", "estimate_delay_s"):
            value = number(getattr(self, name), name, DELAY)
            if abs(round(value / self.control_period_s) * self.control_period_s - value) > 1e-9:
                raise ValueError(f"{name} = {value} s is not a whole number of control periods "
                                 f"({self.control_period_s} s)")
        if self.estimate_delay_s and self.feedback != "sensors":
            raise ValueError("estimate_delay_s delays the EKF's estimate on feedback 'sensors'; a truth-fed loop's "
                             "delay is delay_s")
        times = [t for t, _ in self.setpoints]
        if not times or any(b < a for a, b in zip(times, times[1:])):
            raise ValueError(f"setpoint times must be non-empty and non-decreasing, got {times}")
        for k, (_, x_ref) in enumerate(self.setpoints):
            numbers_of(x_ref, f"setpoints[{k}] state", 12)

    @property
    def measurement_age_s(self) -> float:
        """How old the measured state is when a system updated at the control instants reads it
        (s): the delay plus one period (at an instant it reads the value held since the period
        before; Drake applies simultaneous updates to the state before them). The Bluetooth
        link delivers a sample 50 ± 5 ms after it is taken: the one of two periods before is
        always there. Sensors-fed, the hold read a period before the estimate of the EKF's latest
        update then, predicted to that update's instant (0.094 s with no ``estimate_delay_s``; the
        same at every control instant when the control period is a multiple of the EKF's, as
        flown: 0.05 s both)."""
        T = self.control_period_s
        if self.feedback == "sensors":  # the hold sampled, a period before, the EKF's latest update
            ekf = self.ekf_config
            t = 1000 * T  # any control instant after the start
            held = t - T - self.estimate_delay_s
            update = math.floor((held - ekf.sample_offset_s) / ekf.period_s + 1e-9) * ekf.period_s
            return round(t - update - ekf.sample_offset_s, 9)
        return self.delay_s + T if self.link == "fixed" else 2 * T

    @property
    def ekf_config(self) -> EkfConfig:
        """The EKF of a sensors-fed loop: on ``sensors``, predicting with the controller's commands."""
        return EkfConfig(sensors=self.sensors, command_period_s=self.control_period_s, vehicle=self.vehicle)


@dataclass
class LqrDiagram:
    """A built LQR diagram with handles to what a user inspects after a flight."""

    diagram: object
    plant: object
    delay: object
    loggers: dict
    config: LqrConfig
    holds: list = field(default_factory=list)
    """``(ZeroOrderHold, source output port)`` pairs; :meth:`set_initial_state` starts each hold at
    its source's value."""
    parts: dict = field(default_factory=dict)
    """The reference side's systems by name (an on-line diagram's generator, switch, environment)."""
    estimation: object = None
    """A sensors-fed diagram's :class:`~quad_drake.diagrams.estimation.Estimation` (else None)."""
    sensor_logs: dict = field(default_factory=dict)
    """The compiled form's loggers of the sensors' inputs (:data:`~quad_drake.systems.sensors.SENSOR_INPUTS`)
    at their sample instants; :meth:`sensor_readings` turns them into readings."""

    def sensor_readings(self, context) -> dict:
        """The compiled form's sensor readings after a flight in the root ``context``, as the
        Python form's loggers record them: ``{name: (sample_times, values)}`` for each of
        :data:`~quad_drake.systems.sensors.SENSOR_OUTPUTS` (empty without sensors or in the
        Python form, whose loggers hold them)."""
        if not self.sensor_logs:
            return {}
        logs = {name: logger.FindLog(context) for name, logger in self.sensor_logs.items()}
        samples = {name: log.data().T for name, log in logs.items()}
        steps = SensorSteps(self.config.sensors)
        times = logs["x"].sample_times().copy()
        return {name: (times, values) for name, values in readings_from_samples(steps, samples).items()}

    def history(self, context):
        """The on-line generator's record (a :class:`~quad_drake.online.generator.GeneratorState`)
        in the root ``context``, or None for a diagram without one."""
        generator = self.parts.get("generator")
        return None if generator is None else generator.history(generator.GetMyContextFromRoot(context))

    def set_plant_vehicle(self, context, vehicle) -> None:
        """Fly ``vehicle`` in the root ``context``: the plant's vehicle parameters (section 4.2.4's
        model error; the controller keeps ``config.vehicle``). The same flight as a diagram built
        with ``plant_vehicle=vehicle``. The control model (eq. 2.31) has no vehicle constants, so
        on it this only checks ``vehicle``."""
        if hasattr(self.plant, "set_vehicle"):
            self.plant.set_vehicle(self.plant.GetMyMutableContextFromRoot(context), vehicle)
        else:
            check_vehicle(vehicle)

    def set_initial_state(self, context, x0) -> None:
        """Start a flight from the eq. 2.12 state ``x0`` (12) in the diagram's root ``context``.

        The vehicle was at rest in still air before t = 0, when the wind starts (section 3.1.1's
        "initial disturbance"), so ``x0``'s velocity is air-relative. A fixed delay line starts
        filled with ``x0`` (the vehicle has been sitting there); the Bluetooth link samples its
        input at t = 0 itself. On sensors the estimate starts at ``x0`` too (the vehicle's start
        is known: docs/decisions.md, Flying on estimates). The reference holds start at their
        sources' current values. The random sources keep the realisation ``context`` holds
        (``SetRandomContext`` first).
        """
        x0 = np.array(numbers_of(x0, "x0", 12))
        self.plant.set_state(self.plant.GetMyMutableContextFromRoot(context), x0)
        if self.config.link == "fixed" or self.estimation is not None:
            self.delay.set_state(self.delay.GetMyMutableContextFromRoot(context), x0)
        if self.estimation is not None:
            self.estimation.set_initial_state(context, x0, x0)
        for hold, source in self.holds:
            value = source.Eval(source.get_system().GetMyContextFromRoot(context))
            hold.SetVectorState(hold.GetMyMutableContextFromRoot(context), value)


def _reference_source(setpoints):
    times = [t for t, _ in setpoints]
    values = np.array([x for _, x in setpoints], dtype=float).T
    if len(times) == 1:
        return ConstantVectorSource(values[:, 0])
    # A held step at each set-point time; the last value extends forever.
    times = np.array(times + [times[-1] + 1.0])
    values = np.hstack([values, values[:, -1:]])
    return TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, values))


def build_lqr_diagram(config: LqrConfig = LqrConfig()) -> LqrDiagram:
    """Build the LQR diagram of Fig. 1.5 for ``config``."""

    def references(builder, plant, measured):
        if config.reference is not None:
            source = (SampledReferenceSource(config.reference, config.control_period_s)
                      if config.form == "compiled" else ReferenceSource(config.reference))  # fmt: skip
            generator = builder.AddNamedSystem("reference", source)
            return {name: generator.GetOutputPort(name) for name in ("x_ref", "u_ref")}, {}
        return {
            "x_ref": builder.AddNamedSystem("x_ref", _reference_source(config.setpoints)).get_output_port(),
            "u_ref": builder.AddNamedSystem("u_ref", ConstantVectorSource([G, 0.0, 0.0, 0.0])).get_output_port(),
        }, {}

    return build_tracking_diagram(config, references, f"lqr_{config.model}")


def build_tracking_diagram(config: LqrConfig, references, diagram_name: str, logs: tuple | None = None,
                           wind_input: bool = False) -> LqrDiagram:
    """The loop of Fig. 1.5 around any reference side: plant, wind, delay, LQR, mixer, sensors
    and loggers. ``references(builder, plant, measured)`` adds the systems that make the
    references and returns ``({"x_ref": port, "u_ref": port}, parts)``; the LQR samples both
    at the control period. ``logs`` names the signals to log (None: every one; ``"x"`` at least).
    ``wind_input``: the plant's wind is the diagram's input ``wind`` (a swarm's one steady wind,
    :mod:`~quad_drake.diagrams.swarm`) instead of its own :class:`WindSource` of ``config.wind``;
    ``"wind"`` is then not logged."""
    if wind_input and logs is not None and "wind" in logs:
        raise ValueError("logs: a diagram whose wind is its input (wind_input=True) has no wind to log")
    vehicle = config.vehicle
    flown = config.plant_vehicle or vehicle
    builder = DiagramBuilder()
    compiled = config.form == "compiled"
    if config.model == "full":
        plant = builder.AddNamedSystem("plant", (CompiledFullModel if compiled else FullModel)(
            vehicle=flown, ground_effect=config.ground_effect))
    else:
        plant = builder.AddNamedSystem("plant", (CompiledControlModel if compiled else ControlModel)(vehicle=flown))
    if wind_input:
        builder.ExportInput(plant.GetInputPort("wind"), "wind")
    else:
        wind = builder.AddNamedSystem("wind", WindSource(config.wind))
        builder.Connect(plant.GetOutputPort("position"), wind.GetInputPort("position"))
        builder.Connect(wind.GetOutputPort("wind"), plant.GetInputPort("wind"))

    on_sensors = config.feedback == "sensors"
    if on_sensors:  # the estimate, sampled by the digital controller (fed below)
        delay = builder.AddNamedSystem("estimate_hold", measurement_delay(12, config.estimate_delay_s,
                                                                                config.control_period_s))
    elif config.link == "bluetooth":
        delay = builder.AddNamedSystem("downlink", BluetoothLink(12))
    else:
        delay = builder.AddNamedSystem(
            "delay", measurement_delay(12, config.delay_s, config.control_period_s)
        )
    if not on_sensors:
        builder.Connect(plant.GetOutputPort("x"), delay.get_input_port(0))
    measured = delay.get_output_port(0)

    period = config.control_period_s
    gain = lqr_gain(vehicle, config.weights)
    tracker = builder.AddNamedSystem("lqr", LqrTracker(K=gain))
    builder.Connect(measured, tracker.GetInputPort("x"))
    # The controller is digital: it samples its references at its own rate, like the state.
    holds = []
    signals, parts = references(builder, plant, measured)
    for name, signal in signals.items():
        hold = builder.AddNamedSystem(f"{name}_hold", ZeroOrderHold(period, signal.size()))
        builder.Connect(signal, hold.get_input_port())
        builder.Connect(hold.get_output_port(), tracker.GetInputPort(name))
        holds.append((hold, signal))
    x_ref, u_ref = (hold for hold, _ in holds)

    logged = {"x": plant.GetOutputPort("x"), "x_ref": x_ref.get_output_port(), "u_ref": u_ref.get_output_port(),
              "u": tracker.GetOutputPort("u")}
    if not wind_input:
        logged["wind"] = wind.GetOutputPort("wind")
    if config.model == "full":
        mixer = builder.AddNamedSystem("mixer", (CompiledMixer if compiled else Mixer)(vehicle=vehicle))
        builder.Connect(tracker.GetOutputPort("u"), mixer.GetInputPort("u"))
        builder.Connect(measured, mixer.GetInputPort("x"))
        builder.Connect(mixer.GetOutputPort("voltages"), plant.GetInputPort("voltages"))
        logged["voltages"], logged["saturated"] = mixer.GetOutputPort("voltages"), mixer.GetOutputPort("saturated")
        rotor_speeds = plant.GetOutputPort("rotor_speeds")
    else:
        builder.Connect(tracker.GetOutputPort("u"), plant.GetInputPort("u"))
        if on_sensors:  # the commanded voltages set the EM frequency (the study's way)
            mixer = builder.AddNamedSystem("mixer", (CompiledMixer if compiled else Mixer)(vehicle=vehicle))
            builder.Connect(tracker.GetOutputPort("u"), mixer.GetInputPort("u"))
            builder.Connect(measured, mixer.GetInputPort("x"))
            speeds = builder.AddNamedSystem("rotor_speeds", Gain(vehicle.speed_per_volt, 4))
            builder.Connect(mixer.GetOutputPort("voltages"), speeds.get_input_port())
            rotor_speeds = speeds.get_output_port()
        else:
            hover_speed = vehicle.speed_per_volt * vehicle.hover_voltage
            rotor_speeds = builder.AddNamedSystem(
                "hover_rotor_speeds", ConstantVectorSource(np.full(4, hover_speed))
            ).get_output_port()

    estimation = None
    if on_sensors:
        estimation = add_estimation(builder, plant, rotor_speeds, mixer.GetOutputPort("voltages"),
                                    tracker.GetOutputPort("u"), config.ekf_config, config.position, vehicle)
        builder.Connect(estimation.ports["x_hat"], delay.get_input_port(0))
        for name in ("x_hat", "covariance_diag"):
            logged[name] = estimation.ports[name]
        logged["x_hat_truth"] = estimation.ports["x_true"]

    loggers = {name: LogVectorOutput(port, builder, period) for name, port in logged.items()
               if logs is None or name in logs}
    sensor_logs = {}
    if on_sensors:  # the sensors close the loop: their readings are logged as they are made
        sensors = estimation.systems["sensors"]
        for name in SENSOR_OUTPUTS:
            loggers[name] = LogVectorOutput(sensors.GetOutputPort(name), builder, config.sensors.sample_period_s)
    elif config.sensors is not None:
        sample = config.sensors.sample_period_s
        inputs = {"x": plant.GetOutputPort("x"), "specific_force": plant.GetOutputPort("specific_force"),
                  "rotor_speeds": rotor_speeds}  # fmt: skip
        if compiled:
            # The sensors close no loop: log what they read at each sample, evaluate them after.
            inputs.update(sensor_noise(builder, config.sensors))
            for name, port in inputs.items():
                sensor_logs[name] = LogVectorOutput(port, builder, sample)
                sensor_logs[name].set_name(f"log_sensor_{name}")
        else:
            sensors = builder.AddNamedSystem("sensors", SensorModel(config.sensors))
            for name, port in inputs.items():
                builder.Connect(port, sensors.GetInputPort(name))
            for name in SENSOR_OUTPUTS:
                loggers[name] = LogVectorOutput(sensors.GetOutputPort(name), builder, sample)

    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    diagram = builder.Build()
    check_abstract_connections(diagram)
    diagram.set_name(diagram_name)
    return LqrDiagram(diagram, plant, delay, loggers, config, holds, parts, estimation, sensor_logs)
