"""Open-loop estimation studies of chapter 7 (issue 22 items 2-3; docs/decisions.md, Estimation).

The LQR loop of Fig. 1.5 flies the control model on the true state (delayed 0.1 s, as every
truth-fed flight); beside it, and closing no loop, the chapter-7 chain runs on what the vehicle
would measure: plant -> :class:`~quad_drake.systems.sensors.SensorModel` -> (tracking notch) ->
:class:`~quad_drake.systems.estimator.ImuPacker` -> :class:`~quad_drake.systems.latency.BluetoothLink`
-> :class:`~quad_drake.systems.estimator.ExtendedKalmanFilter` and the complementary filter, with a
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
    Demultiplexer,
    Gain,
    LogVectorOutput,
    Multiplexer,
    ZeroOrderHold,
)

from quad_drake.dynamics import ControlModel, Mixer
from quad_drake.dynamics.kinematics import body_rates_zxy
from quad_drake.systems.estimator import (
    HOVER_U,
    STATE_GROUPS,
    ComplementaryFilter,
    EkfConfig,
    ExtendedKalmanFilter,
    ImuPacker,
)
from quad_drake.systems.latency import BluetoothLink, measurement_delay
from quad_drake.systems.lqr import LqrTracker, lqr_gain
from quad_drake.systems.noise import randomize
from quad_drake.systems.notch import NotchConfig, TrackingNotch
from quad_drake.systems.position_sensors import Mocap, PositionSensor
from quad_drake.systems.reference_source import ReferenceSource
from quad_drake.systems.sensors import SensorConfig, SensorModel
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
        s["truth_hold"].SetVectorState(own("truth_hold"), x0)
        guess = x0 + np.asarray(self.setup.initial_error, float)
        s["ekf"].set_state(own("ekf"), guess)
        s["complementary"].set_state(own("complementary"), guess[6:])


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

    imu = add("sensors", SensorModel(sensors))
    speeds = add("rotor_speeds", Gain(vehicle.speed_per_volt, 4))
    b.Connect(voltages, speeds.get_input_port())
    b.Connect(plant.GetOutputPort("x"), imu.GetInputPort("x"))
    b.Connect(plant.GetOutputPort("specific_force"), imu.GetInputPort("specific_force"))
    b.Connect(speeds.get_output_port(), imu.GetInputPort("rotor_speeds"))
    raw = add("raw", Multiplexer([3, 3]))
    b.Connect(imu.GetOutputPort("gyro"), raw.get_input_port(0))
    b.Connect(imu.GetOutputPort("accel"), raw.get_input_port(1))
    notch = add("notch", TrackingNotch(6, NotchConfig(rate_hz=sensors.sample_rate_hz, vehicle=vehicle)))
    b.Connect(raw.get_output_port(), notch.GetInputPort("signal"))
    b.Connect(voltages, notch.GetInputPort("voltages"))
    # The truth the readings describe, sampled with the notch: state and specific force.
    ideal = add("ideal", Multiplexer([12, 3]))
    b.Connect(plant.GetOutputPort("x"), ideal.get_input_port(0))
    b.Connect(plant.GetOutputPort("specific_force"), ideal.get_input_port(1))
    ideal_hold = add("ideal_hold", ZeroOrderHold(sensors.sample_period_s, 15, NotchConfig().sample_offset_s))
    b.Connect(ideal.get_output_port(), ideal_hold.get_input_port())

    packer = add("packer", ImuPacker(sensors))
    readings = add("readings", Demultiplexer([3, 3]))
    b.Connect((notch.GetOutputPort("filtered") if setup.notch else raw.get_output_port()), readings.get_input_port())
    b.Connect(readings.get_output_port(0), packer.GetInputPort("gyro"))
    b.Connect(readings.get_output_port(1), packer.GetInputPort("accel"))
    b.Connect(imu.GetOutputPort("altitude"), packer.GetInputPort("altitude"))
    b.Connect(imu.GetOutputPort("altitude_valid"), packer.GetInputPort("altitude_valid"))
    downlink = add("downlink", BluetoothLink(9, sample_period_s=sensors.sample_period_s,
                                             sample_offset_s=2e-4))  # fmt: skip

    position = add("position", PositionSensor(setup.position))
    b.Connect(plant.GetOutputPort("x"), position.GetInputPort("x"))
    position_packet = position.GetOutputPort("packet")
    if not isinstance(setup.position, Mocap):  # onboard rangers share the vehicle's downlink
        link = add("position_link", BluetoothLink(2 * setup.position.size + 1, sample_period_s=sensors.sample_period_s,
                                                  sample_offset_s=2e-4))  # fmt: skip
        b.Connect(position_packet, link.get_input_port(0))
        position_packet = link.get_output_port(0)
    b.Connect(packer.GetOutputPort("packet"), downlink.get_input_port(0))
    ekf = add("ekf", ExtendedKalmanFilter(setup.ekf, setup.position))
    b.Connect(downlink.get_output_port(0), ekf.GetInputPort("imu_packet"))
    b.Connect(position_packet, ekf.GetInputPort("position_packet"))
    b.Connect(u, ekf.GetInputPort("u"))
    complementary = add("complementary", ComplementaryFilter())
    b.Connect(downlink.get_output_port(0), complementary.GetInputPort("imu_packet"))
    truth_hold = add("truth_hold", ZeroOrderHold(setup.ekf.period_s, 12, setup.ekf.sample_offset_s))
    b.Connect(plant.GetOutputPort("x"), truth_hold.get_input_port())

    logged = {"x": truth_hold.get_output_port(), "x_hat": ekf.GetOutputPort("x_hat"),
              "x_filtered": ekf.GetOutputPort("x_filtered"),
              "covariance": ekf.GetOutputPort("covariance"), "innovations": ekf.GetOutputPort("innovations"),
              "innovation_valid": ekf.GetOutputPort("innovation_valid"),
              "attitude": complementary.GetOutputPort("attitude"),
              "raw": raw.get_output_port(), "notched": notch.GetOutputPort("filtered"),
              "ideal": ideal_hold.get_output_port()}  # fmt: skip
    loggers = {name: LogVectorOutput(port, b, period) for name, port in logged.items()}
    diagram = b.Build()
    systems = {"plant": plant, "delay": delay, "truth_hold": truth_hold, "ekf": ekf, "complementary": complementary,
               "sensors": imu, "notch": notch, "position": position}  # fmt: skip
    return EstimationDiagram(diagram, setup, systems, loggers)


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
    error = (log["x_hat"] - log["x"])[keep]
    out = {"ekf": {}, "complementary": {}}
    for group, cut in STATE_GROUPS.items():
        e = error[:, cut]
        out["ekf"][group] = {"rms": float(np.sqrt(np.mean(e**2))), "worst": float(np.abs(e).max())}
    attitude = (log["attitude"] - log["x"][:, 6:])[keep]
    for group, cut in (("angles", slice(0, 3)), ("rates", slice(3, 6))):
        e = attitude[:, cut]
        out["complementary"][group] = {"rms": float(np.sqrt(np.mean(e**2))), "worst": float(np.abs(e).max())}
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
