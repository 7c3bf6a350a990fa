"""Section 4.2.3's flights: X-Pro hover, roll and north steps; the full model against the control model."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from quad_drake import flight, missions
from quad_drake.dynamics import FullModel, Mixer
from quad_drake.dynamics.full_model import full_state_from_control
from quad_drake.systems.lqr import lqr_gain
from quad_drake.vehicle import DRAGANFLYER_V


def test_xpro_hover_demo_settles_within_30_s():
    summary, log = flight.fly(missions.load("hover-xpro"), model="full")
    assert summary["reached_goal"] is True
    assert summary["settling_time_s"] is not None and summary["settling_time_s"] < 30.0
    assert summary["final_position_error_m"] < 0.25
    assert summary["saturation_fraction"] == 0.0
    assert abs(log["x"][0, 0] - 1.0) < 1e-9 and log["x_ref"][-1, 2] == -5.0  # from (1,0,0) to 5 m up


@pytest.fixture(scope="module")
def roll_step():
    return flight.fly(missions.load("step-roll"), model="full")[1]


def test_roll_step_rolls_then_reverses_then_settles_without_meeting_the_demand(roll_step):
    x = roll_step["x"]
    roll = np.degrees(x[:, 6])
    first_peak = np.argmax(roll)
    assert roll[first_peak] > 8.0  # "initially the roll angle increases as demanded"
    assert roll[first_peak:].min() < -1.0  # "the vehicle rolls the other way"
    assert abs(roll[-1]) < 0.5  # "the demanded roll angle is not met"
    # ... "but the other state errors are minimised": u2 = 0 at rest needs K_y y = K_phi phi_ref.
    K = lqr_gain(DRAGANFLYER_V, "identity")
    expected_east = K[1, 6] * np.radians(10.0) / K[1, 1]
    assert x[-1, 1] == pytest.approx(expected_east, rel=0.02)
    assert np.abs(x[-1, 3:6]).max() < 0.02


def test_north_step_pitches_both_ways_and_converges():
    _, log = flight.fly(missions.load("step-north"), model="full")
    x = log["x"]
    pitch = x[:, 7]
    assert pitch.min() < -0.02 and pitch.max() > 0.02  # pitches forward, then back (Fig. 4.9)
    assert x[-1, 0] == pytest.approx(1.0, abs=0.01)
    assert abs(x[-1, 1]) < 1e-6


def test_full_model_flown_with_control_model_inputs_stays_close():
    """The control model's closed-loop input history, replayed through the mixer into the full
    model (open loop), reproduces the control model's trajectory."""
    _, control_log = flight.fly(missions.load("step-north"), model="control")
    t, u = control_log.t, control_log["u"]
    builder = DiagramBuilder()
    plant = builder.AddSystem(FullModel())
    mixer = builder.AddSystem(Mixer())
    # u is held between controller samples; the sample logged at t_k was held on [t_(k-1), t_k).
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(t[:-1], u[1:].T)))
    calm = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(source.get_output_port(), mixer.GetInputPort("u"))
    builder.Connect(plant.GetOutputPort("x"), mixer.GetInputPort("x"))
    builder.Connect(mixer.GetOutputPort("voltages"), plant.GetInputPort("voltages"))
    builder.Connect(calm.get_output_port(), plant.GetInputPort("wind"))
    logger = LogVectorOutput(plant.GetOutputPort("x"), builder, 0.05)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    context = simulator.get_mutable_context()
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(full_state_from_control(np.zeros(12)))
    simulator.AdvanceTo(t[-1])
    full_x = logger.FindLog(context).data().T
    gap = np.linalg.norm(full_x[:, :3] - control_log["x"][: len(full_x), :3], axis=1).max()
    assert gap < 2e-3, f"full vs control model gap {gap:.2e} m"  # measured 2.6e-4 m over 20 s


def test_bluetooth_downlink_flight_is_stable_and_seeded():
    from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
    from quad_drake.simulation import simulate

    x0 = np.zeros(12)
    x0[0] = 0.5
    logs = [simulate(build_lqr_diagram(LqrConfig(model="full", weights="identity",
                                                               link="bluetooth", seed=s)), x0, 10.0)
            for s in (1, 1)]
    assert abs(logs[0]["x"][-1, 0]) < 0.05  # the 0.5 m offset is corrected through the jittery link
    np.testing.assert_array_equal(logs[0]["x"], logs[1]["x"])


def fly_as_simulate_did(built, x0, duration_s):
    """The start ``simulate`` used to assemble from the builder's parts (before
    ``set_initial_state``): x loggers' data by name."""
    from quad_drake.systems.latency import fill_delay
    from quad_drake.systems.noise import randomize

    simulator = Simulator(built.diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-4)
    simulator.get_mutable_integrator().set_maximum_step_size(built.config.control_period_s)
    context = simulator.get_mutable_context()
    randomize(built.diagram, context, built.config.seed)
    built.plant.set_state(built.plant.GetMyMutableContextFromRoot(context), x0)
    if built.config.link == "fixed":
        fill_delay(built.delay, built.delay.GetMyMutableContextFromRoot(context), x0)
    for hold, source in built.holds:
        value = source.Eval(source.get_system().GetMyContextFromRoot(context))
        hold.GetMyMutableContextFromRoot(context).SetDiscreteState(value)
    simulator.Initialize()
    simulator.AdvanceTo(duration_s)
    return {name: logger.FindLog(context).data().T for name, logger in built.loggers.items()}


@pytest.mark.parametrize("model", ["control", "full"])
@pytest.mark.parametrize("link", ["fixed", "bluetooth"])
def test_built_diagram_sets_its_own_initial_state_and_flies_as_before(model, link):
    from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
    from quad_drake.simulation import simulate
    from quad_drake.systems.wind import WindConfig

    x0 = np.array([0.3, -0.2, -1.0, 0.1, 0.0, -0.05, 0.05, -0.04, 0.3, 0.0, 0.02, 0.0])
    config = LqrConfig(model=model, link=link, weights="identity", wind=WindConfig(constant=(0.2, 0.0, 0.0)),
                       setpoints=((0.0, (0.0, 0.0, -1.5) + (0.0,) * 9), (1.0, (0.5,) + (0.0,) * 11)))
    built = build_lqr_diagram(config)
    context = built.diagram.CreateDefaultContext()
    built.set_initial_state(context, x0)  # one call: plant, delay line, reference holds
    flown = built.plant.GetOutputPort("x").Eval(built.plant.GetMyContextFromRoot(context))
    np.testing.assert_allclose(flown, x0 + np.r_[0, 0, 0, 0.2, 0, 0, np.zeros(6)], atol=1e-12)  # + wind
    if link == "fixed":
        np.testing.assert_array_equal(built.delay.get_output_port().Eval(built.delay.GetMyContextFromRoot(context)), x0)
    x_ref_hold = built.holds[0][0]
    assert x_ref_hold.get_output_port().Eval(x_ref_hold.GetMyContextFromRoot(context))[2] == -1.5

    log = simulate(build_lqr_diagram(config), x0, 2.0)
    before = fly_as_simulate_did(build_lqr_diagram(config), x0, 2.0)
    assert set(before) | {"gyro", "accel", "altitude", "altitude_valid"} == set(log.signals)
    for name, data in before.items():
        np.testing.assert_array_equal(log[name], data, err_msg=name)
