"""Chapter 7's position sensing, state estimation and EM-noise filtering (issue 22 items 1-3)."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, LinearSystem, LogVectorOutput, Sine

from quad_drake import OutputSpacePlanner, PlannerOptions, PlanningProblem, load_mission
from quad_drake.analysis.estimation import (
    STUDY_SENSORS,
    EstimationSetup,
    build_estimation_diagram,
    estimation_errors,
    notch_comparison,
    simulate_estimation,
)
from quad_drake.systems.estimator import (
    HOVER_U,
    EkfConfig,
    EkfSteps,
    hover_kalman_gain,
    hover_model,
    hover_observer,
    rk4_step,
    value_and_jacobian,
)
from quad_drake.systems.noise import randomize
from quad_drake.systems.notch import NotchConfig, TrackingNotch
from quad_drake.systems.position_sensors import Mocap, PositionSensor, Room, WallRangers
from quad_drake.systems.sensors import SensorConfig
from quad_drake.vehicle import DRAGANFLYER_V

ROOM = Room((-2.0, -3.0, -4.0), (4.0, 3.0, 0.0))
FLIGHT_ROOM = Room((-1.5, -3.0, -2.0), (7.5, 3.0, 3.0))
"""Holds mission ii-b's flight; its floor is the studies' ground, 3 m below the start."""


@pytest.fixture(scope="module")
def plan_ii_b():
    result = OutputSpacePlanner(PlanningProblem.from_mission(load_mission("ii-b")), PlannerOptions()).solve()
    assert result.success
    return result.reference


# -- bad input -------------------------------------------------------------------------------------


@pytest.mark.parametrize("make, named", [
    (lambda: Mocap(rate_hz=0.0), "Mocap.rate_hz"),
    (lambda: Mocap(rate_hz=20_000.0), "Mocap.rate_hz"),
    (lambda: Mocap(position_std_m=-0.001), "Mocap.position_std_m"),
    (lambda: Mocap(dropout_probability=1.0), "Mocap.dropout_probability"),
    (lambda: Mocap(latency_s=0.015), "Mocap.latency_s"),
    (lambda: WallRangers(ROOM, sensors=SensorConfig(sample_rate_hz=20_000.0)), "sample_rate_hz"),
    (lambda: EkfConfig(rate_hz=0.0), "EkfConfig.rate_hz"),
    (lambda: EkfConfig(gyro_std=-1.0), "EkfConfig.gyro_std"),
    (lambda: NotchConfig(rate_hz=1e5), "NotchConfig.rate_hz"),
    (lambda: Room((0, 0, 0), (1, -1, 1)), "low"),
])  # fmt: skip
def test_bad_input_is_one_line_naming_the_argument(make, named):
    with pytest.raises(ValueError) as error:
        make()
    assert named in str(error.value) and "\n" not in str(error.value)


def test_a_room_not_containing_a_point_is_refused_in_one_line():
    ROOM.require_contains((0.0, 0.0, -1.0), "start")
    with pytest.raises(ValueError, match=r"^the room .* does not contain the goal \(5\.0, 0\.0, -1\.0\)$"):
        ROOM.require_contains((5.0, 0.0, -1.0), "goal")


# -- position sensors ------------------------------------------------------------------------------


def test_wall_ranges_match_a_hand_computed_case():
    """Level at (1, 0.5, -1) yawed 10 deg in the room [-2, 4] x [-3, 3]: each ray meets its wall
    at distance / cos(10 deg); the right pair sits 0.15 m fore and aft, so their ranges differ."""
    rangers = WallRangers(ROOM)
    x = np.zeros(12)
    x[:3], x[8] = (1.0, 0.5, -1.0), math.radians(10.0)
    c, s = math.cos(x[8]), math.sin(x[8])
    expected = [3.0 / c, 3.0 / c, (3.0 - 0.5 - 0.15 * s) / c, (3.0 - 0.5 + 0.15 * s) / c, 3.5 / c]
    np.testing.assert_allclose(rangers.measure(x), expected, rtol=1e-12)
    reading, valid = rangers.sample(x, np.full(5, 0.5), np.ones(5))  # no error draw: 12-bit steps only
    np.testing.assert_allclose(reading, expected, atol=5.0 / 4096)
    assert valid.all()

    x[8], x[0] = math.radians(50.0), 3.5  # yawed 50 deg, 0.5 m from the front wall
    _, valid = rangers.sample(x, np.full(5, 0.5), np.ones(5))
    # front and right meet their walls at 50 deg incidence (beyond 45); back and left at 40 deg
    np.testing.assert_array_equal(valid, [0, 1, 0, 0, 1])
    np.testing.assert_allclose(rangers.measure(x)[4], 0.5 / math.sin(x[8]), rtol=1e-12)
    x[8], x[0], x[6] = 0.0, 1.0, math.radians(50.0)  # rolled 50 deg right: the right pair reads the floor
    np.testing.assert_allclose(rangers.measure(x)[2:4], 1.0 / math.sin(x[6]), rtol=1e-12)
    x[6], x[0] = 0.0, 3.9  # 5.9 m from the back wall: beyond the 5 m range; 10 cm from the front: in range
    _, valid = rangers.sample(x, np.full(5, 0.5), np.ones(5))
    np.testing.assert_array_equal(valid, [1, 0, 1, 1, 1])


def _log_packets(sensor, x, seconds, seed=3):
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(x))
    system = builder.AddSystem(PositionSensor(sensor))
    builder.Connect(source.get_output_port(), system.GetInputPort("x"))
    logger = LogVectorOutput(system.GetOutputPort("packet"), builder, sensor.period_s)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    randomize(diagram, simulator.get_mutable_context(), seed)
    simulator.AdvanceTo(seconds)
    log = logger.FindLog(simulator.get_context())
    return log.sample_times(), log.data().T


def test_motion_capture_noise_latency_and_dropouts_are_as_stated():
    sensor = Mocap(dropout_probability=0.2)
    x = np.zeros(12)
    x[:3], x[8] = (1.0, 2.0, -3.0), 0.3
    t, packets = _log_packets(sensor, x, 20.0)
    taken = packets[:, -1] >= 0
    # A logger reads before the update at its own instant: the newest packet is one frame older.
    np.testing.assert_allclose((t - packets[:, -1])[taken], sensor.latency_s + sensor.period_s, atol=1e-9)
    valid = packets[taken, 4] > 0.5
    assert np.all(packets[taken, 4:8] == packets[taken, 4:5])  # a dropout loses the whole frame
    assert abs(valid.mean() - 0.8) < 4 * math.sqrt(0.2 * 0.8 / taken.sum())
    assert np.all(packets[taken][~valid, :4] == 0.0)
    error = packets[taken][valid, :4] - np.r_[x[:3], x[8]]
    np.testing.assert_allclose(error.std(axis=0), sensor.std, rtol=0.08)
    assert np.all(np.abs(error.mean(axis=0)) < 4 * sensor.std / math.sqrt(valid.sum()))


def test_wall_rangers_miss_echoes_at_the_stated_rate():
    x = np.zeros(12)
    x[:3] = (1.0, 0.5, -1.0)
    sensor = WallRangers(ROOM, dropout_probability=0.3)
    _, packets = _log_packets(sensor, x, 50.0)
    valid = packets[packets[:, -1] >= 0, 5:10]
    assert abs(valid.mean() - 0.7) < 4 * math.sqrt(0.3 * 0.7 / valid.size)


# -- the estimator's parts -------------------------------------------------------------------------


def _finite_difference(function, x, h=1e-6):
    columns = []
    for i in range(len(x)):
        step = np.zeros(len(x))
        step[i] = h
        columns.append((np.asarray(function(x + step), float) - np.asarray(function(x - step), float)) / (2 * h))
    return np.column_stack(columns)


def test_ekf_jacobians_match_finite_differences():
    rng = np.random.default_rng(5)
    x = np.r_[rng.uniform(-0.5, 0.5, 3), rng.uniform(-1, 1, 3), rng.uniform(-0.4, 0.4, 3), rng.uniform(-0.5, 0.5, 3)]
    u = np.r_[10.0, rng.uniform(-0.5, 0.5, 3)]
    steps = EkfSteps(EkfConfig(), Mocap())
    rangers = WallRangers(ROOM)
    models = [lambda s: rk4_step(s, u, 0.05), steps.imu_model, Mocap().measure, rangers.measure]
    for model in models:
        value, jacobian = value_and_jacobian(model, x)
        np.testing.assert_allclose(value, np.asarray(model(x), float), rtol=1e-14)
        np.testing.assert_allclose(jacobian, _finite_difference(model, x), atol=1e-7)


def test_the_steady_state_kalman_gain_at_hover_is_the_converged_ekf_gain():
    """Drake's DARE on the hover linearisation (Drake's Taylor approximation, discretised by the
    matrix exponential, C written out) against the EKF's own recursion at hover (AutoDiff through
    RK4 steps of eq. 2.31, Joseph updates) run to convergence: L = F K."""
    config, mocap = EkfConfig(), Mocap()
    L = hover_kalman_gain(config, mocap)
    F = hover_model(config, mocap)[0]
    steps = EkfSteps(config, mocap)
    x, P = np.zeros(12), np.diag(np.asarray(config.initial_std) ** 2)
    packet = np.r_[np.zeros(5), -9.81, 0.0, 1.0, 0.0]  # at hover, the ranger at height 0 (z = ground)
    for _ in range(2000):
        x, P = steps.predict(x, P, HOVER_U, config.period_s)
        x, P, _, K = steps.update(x, P, [steps.imu_block(packet), steps.position_block(np.zeros(4), np.ones(4, bool))])
    np.testing.assert_allclose(F @ K, L, atol=1e-4 * np.abs(L).max())


def test_drakes_luenberger_observer_on_the_hover_model_converges():
    config, mocap = EkfConfig(), Mocap()
    F, G, C, _, _ = hover_model(config, mocap)
    builder = DiagramBuilder()
    plant = builder.AddSystem(LinearSystem(F, G, C, np.zeros((len(C), 4)), config.period_s))
    observer = builder.AddSystem(hover_observer(config, mocap))
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(4)))
    builder.Connect(zero.get_output_port(), plant.get_input_port())
    builder.Connect(zero.get_output_port(), observer.GetInputPort("observed_system_input"))
    builder.Connect(plant.get_output_port(), observer.GetInputPort("observed_system_output"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    x0 = np.r_[0.3, -0.2, 0.1, 0.0, 0.0, 0.0, 0.05, -0.05, 0.1, 0.0, 0.0, 0.0]
    plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()).SetDiscreteState(x0)
    simulator.AdvanceTo(30.0)
    context = simulator.get_context()
    estimate = observer.GetOutputPort("estimated_state").Eval(observer.GetMyContextFromRoot(context))
    truth = plant.GetMyContextFromRoot(context).get_discrete_state_vector().CopyToVector()
    F, _, C, _, _ = hover_model(config, mocap)
    assert np.abs(np.linalg.eigvals(F - hover_kalman_gain(config, mocap) @ C)).max() < 1.0
    # The estimate started at hover, 0.38 away; roll and pitch converge slowest (seen through x'' = -g theta).
    assert np.linalg.norm(estimate - truth) < 0.02 * np.linalg.norm(x0)


# -- the EKF in flight -----------------------------------------------------------------------------


def test_the_ekf_converges_to_the_truth_in_hover():
    error0 = (0.2, -0.2, 0.1, 0.1, 0.0, -0.1, 0.03, -0.03, 0.02, 0.0, 0.0, 0.0)
    log = simulate_estimation(build_estimation_diagram(EstimationSetup(initial_error=error0)), 6.0)
    late = log["t"] >= 3.0
    error = (log["x_hat"] - log["x"])[late]
    assert np.abs(error[:, :3]).max() < 0.01 and np.abs(error[:, 3:6]).max() < 0.1
    assert np.abs(error[:, 6:9]).max() < 0.01 and np.abs(error[:, 9:]).max() < 0.03
    sigma = np.sqrt(log["covariance"][late][:, np.arange(12) * 13])
    assert np.mean(np.abs(log["x_filtered"][late] - log["x"][late]) < 6 * sigma) > 0.5  # staleness aside
    assert np.all(sigma[-1, :3] < 0.005) and np.all(sigma[-1, 6:9] < 0.05)  # the measurements taught it


@pytest.fixture(scope="module")
def flight_ii_b(plan_ii_b):
    return simulate_estimation(build_estimation_diagram(EstimationSetup(reference=plan_ii_b)), 15.0)


def test_the_ekf_follows_a_truth_fed_lqr_flight_with_motion_capture(flight_ii_b):
    errors = estimation_errors(flight_ii_b)["ekf"]
    assert errors["position"]["rms"] < 0.01 and errors["velocity"]["rms"] < 0.05
    assert errors["angles"]["rms"] < 0.01 and errors["rates"]["rms"] < 0.01
    assert np.abs(flight_ii_b["x"][-1, :3] - [6.0, 0.0, 0.0]).max() < 0.25  # the flight did fly


def test_the_estimate_is_predicted_through_the_link_delay(flight_ii_b):
    """The filtered estimate describes the packets' stamp, ~56 ms ago; predicted to now with the
    commands sent since, the position error is several times smaller."""
    keep = flight_ii_b["t"] >= 1.0
    now = np.abs(flight_ii_b["x_hat"] - flight_ii_b["x"])[keep, :3]
    stale = np.abs(flight_ii_b["x_filtered"] - flight_ii_b["x"])[keep, :3]
    assert np.sqrt(np.mean(now**2)) < 0.3 * np.sqrt(np.mean(stale**2))


def test_the_ekf_follows_the_flight_on_wall_rangers(plan_ii_b):
    setup = EstimationSetup(reference=plan_ii_b, position=WallRangers(FLIGHT_ROOM, sensors=STUDY_SENSORS))
    errors = estimation_errors(simulate_estimation(build_estimation_diagram(setup), 15.0))["ekf"]
    assert errors["position"]["rms"] < 0.05 and errors["angles"]["rms"] < 0.02


@pytest.mark.parametrize("position", [Mocap(dropout_probability=0.1),
                                      WallRangers(FLIGHT_ROOM, dropout_probability=0.1, sensors=STUDY_SENSORS)])
def test_one_diagram_flown_twice_is_bit_identical(position):
    setup = EstimationSetup(position=position, seed=11, initial_error=(0.05,) * 12)
    built = build_estimation_diagram(setup)
    x0 = np.r_[1.0, 0.5, -1.0, np.zeros(9)]
    first, second = simulate_estimation(built, 2.0, x0), simulate_estimation(built, 2.0, x0)
    for name, values in first.items():
        assert np.array_equal(values, second[name]), name
    other = simulate_estimation(build_estimation_diagram(EstimationSetup(position=setup.position, seed=12)), 2.0, x0)
    assert not np.array_equal(first["raw"], other["raw"])  # the seed matters


# -- EM-noise filtering ----------------------------------------------------------------------------


def test_the_notch_removes_a_sinusoid_at_the_tracked_frequency_and_passes_slow_motion():
    volts = 6.2
    omega = DRAGANFLYER_V.speed_per_volt * volts  # rad/s: the rotor frequency it tracks
    final = {}
    for frequency in (omega, 2 * math.pi * 1.0):
        builder = DiagramBuilder()
        sine = builder.AddSystem(Sine(1.0, frequency, 0.4, 1))
        dc = builder.AddSystem(ConstantVectorSource([0.3]))
        total = builder.AddSystem(Adder(2, 1))
        notch = builder.AddSystem(TrackingNotch(1, NotchConfig()))
        voltages = builder.AddSystem(ConstantVectorSource(np.full(4, volts)))
        builder.Connect(sine.get_output_port(0), total.get_input_port(0))
        builder.Connect(dc.get_output_port(), total.get_input_port(1))
        builder.Connect(total.get_output_port(), notch.GetInputPort("signal"))
        builder.Connect(voltages.get_output_port(), notch.GetInputPort("voltages"))
        logger = LogVectorOutput(notch.GetOutputPort("filtered"), builder, 0.05)
        simulator = Simulator(builder.Build())
        simulator.AdvanceTo(8.0)
        log = logger.FindLog(simulator.get_context())
        final[frequency] = log.data()[0, log.sample_times() > 6.0]
    np.testing.assert_allclose(final[omega], 0.3, atol=1e-6)  # the rotor-frequency wave is gone, DC kept
    assert np.ptp(final[2 * math.pi]) > 2 * 0.95  # a 1 Hz motion passes almost whole


def test_the_notch_reduces_the_em_noise_error_at_hover():
    rows = notch_comparison(seconds=5.0)
    channels = [row for row in rows if not row["signal"].startswith("ekf_")]
    assert len(channels) == 6
    for row in channels:
        assert row["rc_notch_rms"] < (0.8 if row["signal"].startswith("gyro") else 0.4) * row["rc_rms"], row
    assert {row["signal"] for row in rows} >= {"ekf_position", "ekf_velocity", "ekf_angles", "ekf_rates"}


def test_a_frame_a_rounding_off_the_imu_stamp_is_fused_with_it():
    """A 100 Hz motion capture's stamps (k x 0.01 s) land on the IMU's (k x 0.05 s) only to a
    rounding (15 x 0.01 = 3 x 0.05 - 3e-17): the frame of the IMU packet's instant is still fused
    with it, in one joint update."""
    from quad_drake.systems.estimator import EkfConfig, ExtendedKalmanFilter

    ekf = ExtendedKalmanFilter(EkfConfig(), Mocap(rate_hz=100.0, latency_s=0.01))
    context = ekf.CreateDefaultContext()
    ekf.set_state(context, np.zeros(12))
    stamp_imu, stamp_frame = 3 * 0.05, 15 * 0.01
    assert stamp_frame != stamp_imu
    context.SetTime(stamp_imu + 0.056)
    ekf.GetInputPort("imu_packet").FixValue(context, np.r_[np.zeros(6), 0.5, 1.0, stamp_imu])
    ekf.GetInputPort("position_packet").FixValue(context, np.r_[0.0, 0.0, -0.5, 0.0, np.ones(4), stamp_frame])
    ekf.GetInputPort("u").FixValue(context, [9.81, 0.0, 0.0, 0.0])
    updates = []
    update = ekf.steps.update
    ekf.steps.update = lambda x, P, blocks: updates.append(len(blocks)) or update(x, P, blocks)
    fused = ekf.EvalUniquePeriodicDiscreteUpdate(context).get_vector(4).CopyToVector()
    assert updates == [2]  # one update, the IMU and the frame together
    np.testing.assert_array_equal(fused, np.ones(8))  # gyros, ranger, then x, y, z, psi
