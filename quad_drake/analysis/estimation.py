"""Open-loop estimation studies of chapter 7 (issue 22 items 2-3; docs/decisions.md, Estimation).

The LQR loop of Fig. 1.5 flies the control model on the true state (delayed 0.1 s, as every
truth-fed flight); beside it, and closing no loop, the chapter-7 chain runs on what the vehicle
would measure (:func:`~quad_drake.diagrams.estimation.add_estimation`, the path a sensors-fed
flight closes its loop through): plant -> :class:`~quad_drake.systems.sensors.SensorModel` ->
(tracking notch) -> :class:`~quad_drake.systems.estimator.ImuPacker` ->
:class:`~quad_drake.systems.latency.BluetoothLink` ->
:class:`~quad_drake.systems.estimator.ExtendedKalmanFilter` and the complementary filter, with a
position sensor beside it. The commanded voltages come from the mixer on the same commands, so
the EM frequency follows the rotors. :func:`simulate_estimation` returns the logs,
:func:`estimation_errors` the RMS and worst error per state group, :func:`notch_comparison` the
table of EM-noise error per channel with and without the notch.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Gain,
    LogVectorOutput,
    Multiplexer,
    ZeroOrderHold,
)

from quad_drake import flight, missions
from quad_drake.diagrams.estimation import Estimation, add_estimation
from quad_drake.dynamics import ControlModel, Mixer
from quad_drake.dynamics.kinematics import body_rates_zxy
from quad_drake.systems.estimator import HOVER_U, STATE_GROUPS, EkfConfig, group_errors
from quad_drake.systems.latency import measurement_delay
from quad_drake.systems.lqr import LqrTracker, lqr_gain
from quad_drake.systems.noise import randomize
from quad_drake.systems.notch import NotchConfig
from quad_drake.systems.position_sensors import Mocap
from quad_drake.systems.reference_source import ReferenceSource
from quad_drake.systems.sensors import SensorConfig
from quad_drake.systems.wind import WindConfig, WindSource
from quad_drake.vehicle import DRAGANFLYER_V

CHANNELS = ("gyro_p", "gyro_q", "gyro_r", "accel_x", "accel_y", "accel_z")
STUDY_SENSORS = SensorConfig(ground_z=3.0)
"""The studies' instruments: the ground 3 m below the start (mission ii-b's plan dips 1 m under its
sphere), so the ranger reads throughout."""


@dataclass(frozen=True)
class EstimationSetup:
    """What an estimation study flies and measures."""

    reference: object = None
    """A planned :class:`~quad_drake.planning.reference.Reference`, or None: hover at the origin."""
    position: object = field(default_factory=Mocap)
    """The position sensor (:class:`Mocap` or :class:`WallRangers`)."""
    notch: bool = True
    """Feed the estimators the notched gyro and accelerometer readings (else the RC-filtered ones)."""
    ekf: EkfConfig = field(default_factory=lambda: EkfConfig(sensors=STUDY_SENSORS))
    wind: WindConfig = WindConfig()
    weights: str = "thesis"
    seed: int = 0
    initial_error: tuple[float, ...] = (0.0,) * 12
    """The estimators' initial estimate minus the true start (12)."""


@dataclass
class EstimationDiagram:
    """A built study diagram and the handles :func:`simulate_estimation` needs."""

    diagram: object
    setup: EstimationSetup
    systems: dict
    loggers: dict
    chain: Estimation

    def set_initial_state(self, context, x0) -> None:
        """Start at the true state ``x0`` (12) in the root ``context``: realisation ``setup.seed``
        of every random source drawn (``SetRandomContext``, which resets the rest first), delay line and
        holds filled, the estimators at ``x0 + initial_error``."""
        x0 = np.asarray(x0, float)
        s = self.systems
        own = lambda name: s[name].GetMyMutableContextFromRoot(context)  # noqa: E731
        randomize(self.diagram, context, self.setup.seed)
        s["plant"].set_state(own("plant"), x0)
        s["delay"].set_state(own("delay"), x0)
        self.chain.set_initial_state(context, x0, x0 + np.asarray(self.setup.initial_error, float))


def build_estimation_diagram(setup: EstimationSetup = EstimationSetup()) -> EstimationDiagram:
    """The study diagram of the module doc for ``setup``."""
    vehicle, period = DRAGANFLYER_V, 0.05
    sensors = setup.ekf.sensors
    b = DiagramBuilder()
    add = b.AddNamedSystem
    plant = add("plant", ControlModel(vehicle=vehicle))
    wind = add("wind", WindSource(setup.wind))
    b.Connect(plant.GetOutputPort("position"), wind.GetInputPort("position"))
    b.Connect(wind.GetOutputPort("wind"), plant.GetInputPort("wind"))
    delay = add("delay", measurement_delay(12, 0.1, period))
    b.Connect(plant.GetOutputPort("x"), delay.get_input_port())
    lqr = add("lqr", LqrTracker(K=lqr_gain(vehicle, setup.weights)))
    b.Connect(delay.get_output_port(), lqr.GetInputPort("x"))
    if setup.reference is None:
        x_ref = add("x_ref", ConstantVectorSource(np.zeros(12))).get_output_port()
        u_ref = add("u_ref", ConstantVectorSource(HOVER_U)).get_output_port()
    else:
        source = add("reference", ReferenceSource(setup.reference))
        x_ref, u_ref = source.GetOutputPort("x_ref"), source.GetOutputPort("u_ref")
    for name, port in (("x_ref", x_ref), ("u_ref", u_ref)):
        hold = add(f"{name}_hold", ZeroOrderHold(period, port.size()))
        b.Connect(port, hold.get_input_port())
        b.Connect(hold.get_output_port(), lqr.GetInputPort(name))
    u = lqr.GetOutputPort("u")
    b.Connect(u, plant.GetInputPort("u"))
    mixer = add("mixer", Mixer(vehicle=vehicle))
    b.Connect(u, mixer.GetInputPort("u"))
    b.Connect(delay.get_output_port(), mixer.GetInputPort("x"))
    voltages = mixer.GetOutputPort("voltages")

    speeds = add("rotor_speeds", Gain(vehicle.speed_per_volt, 4))
    b.Connect(voltages, speeds.get_input_port())
    chain = add_estimation(b, plant, speeds.get_output_port(), voltages, u, setup.ekf, setup.position, vehicle,
                           notch=setup.notch, complementary=True)
    # The truth the readings describe, sampled with the notch: state and specific force.
    ideal = add("ideal", Multiplexer([12, 3]))
    b.Connect(plant.GetOutputPort("x"), ideal.get_input_port(0))
    b.Connect(plant.GetOutputPort("specific_force"), ideal.get_input_port(1))
    ideal_hold = add("ideal_hold", ZeroOrderHold(sensors.sample_period_s, 15, NotchConfig().sample_offset_s))
    b.Connect(ideal.get_output_port(), ideal_hold.get_input_port())

    ports = chain.ports
    logged = {"x": ports["x_true"], **{name: ports[name] for name in
              ("x_hat", "x_filtered", "covariance", "innovations", "innovation_valid", "attitude", "raw", "notched")},
              "ideal": ideal_hold.get_output_port()}  # fmt: skip
    loggers = {name: LogVectorOutput(port, b, period) for name, port in logged.items()}
    diagram = b.Build()
    systems = {"plant": plant, "delay": delay, **chain.systems}
    return EstimationDiagram(diagram, setup, systems, loggers, chain)


def simulate_estimation(built: EstimationDiagram, seconds: float, x0=None) -> dict:
    """Fly ``built`` for ``seconds`` from ``x0`` (default: the reference's start, else hover at the
    origin) in a fresh context; returns ``{"t": times, name: (samples, size)}`` for every logged
    signal, and ``"accel_scale"`` (3), the realisation's accelerometer scale factors. Flying one diagram twice gives the same numbers bit for bit (every draw is seeded
    state of the context)."""
    setup = built.setup
    if x0 is None:
        x0 = np.zeros(12) if setup.reference is None else setup.reference.states_inputs(np.array([0.0]))[0][0]
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.set_initial_state(context, x0)
    simulator.Initialize()
    simulator.AdvanceTo(seconds)
    logs = {name: logger.FindLog(context) for name, logger in built.loggers.items()}
    out = {"t": logs["x"].sample_times().copy()}
    out.update({name: log.data().T.copy() for name, log in logs.items()})
    out["accel_scale"] = built.systems["sensors"].calibration(context)[0]  # this realisation's scale errors
    return out


def estimation_errors(log: dict, skip_s: float = 1.0) -> dict:
    """RMS and worst absolute error per state group of the EKF (``ekf``) and the complementary
    filter (``complementary``: angles and rates), over ``t >= skip_s`` (the estimators' start)."""
    keep = log["t"] >= skip_s + 0.1  # the first logged estimates are those of the initial state
    out = {"ekf": group_errors((log["x_hat"] - log["x"])[keep])}
    attitude = (log["attitude"] - log["x"][:, 6:])[keep]
    out["complementary"] = {group: {"rms": float(np.sqrt(np.mean(e**2))), "worst": float(np.abs(e).max())}
                            for group, e in (("angles", attitude[:, :3]), ("rates", attitude[:, 3:]))}  # fmt: skip
    return out


def channel_errors(log: dict, accel_scale, skip_s: float = 1.0) -> dict:
    """RMS error per gyro and accelerometer channel of the RC-filtered readings (``rc``) and of the
    notched ones (``rc_notch``) against the true body rates and scaled specific force."""
    x, force = log["ideal"][:, :12], log["ideal"][:, 12:]
    truth = np.column_stack([*body_rates_zxy(x[:, 6], x[:, 8], x[:, 9], x[:, 10], x[:, 11]), force * accel_scale])
    keep = log["t"] >= skip_s
    return {kind: dict(zip(CHANNELS, np.sqrt(np.mean((log[name] - truth)[keep] ** 2, axis=0)).tolist()))
            for kind, name in (("rc", "raw"), ("rc_notch", "notched"))}  # fmt: skip


def notch_comparison(scenarios: dict | None = None, seconds: float = 10.0, seed: int = 0) -> list[dict]:
    """The EM-filtering table (issue 22 item 3): for each scenario ``{name: reference or None}``
    (default: hover), one row per gyro/accelerometer channel with the RMS error of the RC low-pass
    alone and with the tracking notch, then one row per state group with the EKF's RMS error fed
    each way (two flights with the same noise)."""
    rows = []
    for name, reference in (scenarios or {"hover": None}).items():
        logs = {}
        for notch in (False, True):
            built = build_estimation_diagram(EstimationSetup(reference=reference, notch=notch, seed=seed))
            logs[notch] = simulate_estimation(built, seconds)
        channels = channel_errors(logs[True], logs[True]["accel_scale"])
        for channel in CHANNELS:
            rows.append({"scenario": name, "signal": channel, "rc_rms": channels["rc"][channel],
                         "rc_notch_rms": channels["rc_notch"][channel]})  # fmt: skip
        errors = {notch: estimation_errors(logs[notch])["ekf"] for notch in (False, True)}
        for group in STATE_GROUPS:
            rows.append({"scenario": name, "signal": f"ekf_{group}", "rc_rms": errors[False][group]["rms"],
                         "rc_notch_rms": errors[True][group]["rms"]})  # fmt: skip
    return rows


FLIGHT_FUNCTION = "quad_drake.analysis.estimation:feedback_flight"
""":func:`feedback_flight` as a registered sweep function (the chapter-7 report's flights)."""


def feedback_flight(mission: str, feedback: str = "truth", ground_effect: bool = False, seed: int = 0) -> dict:
    """One mission flown as ``quad-drake fly MISSION --model full --feedback FEEDBACK
    [--ground-effect]`` (motion capture on sensors; the mission's own controller and planner),
    as flat metrics: the summary's goal, clearance and tracking error, the take-off's climb above
    the reference in the first 3 s, and on sensors the estimation error per state group
    (``<group>_rms``, ``<group>_worst``; NaN on the truth)."""
    overrides = flight.FlightOverrides(feedback=feedback, ground_effect=ground_effect)
    summary, log = flight.fly(missions.load(mission), model="full", seed=seed, overrides=overrides)
    early = log.t <= 3.0
    errors = summary.get("estimation_error", {})
    metrics = {key: summary.get(key) for key in ("controller", "reached_goal", "final_position_error_m",
                                                 "min_clearance_m", "collided", "max_tracking_error_m",
                                                 "realtime_factor")}
    metrics["outcome"] = summary.get("outcome", "")
    metrics["climb_overshoot_m"] = float(np.max(log["x_ref"][early, 2] - log["x"][early, 2]))  # z down: up is -z
    for group in STATE_GROUPS:
        for stat in ("rms", "worst"):
            metrics[f"{group}_{stat}"] = errors[group][stat] if errors else float("nan")
    return metrics
