"""Wind as kinematic drift (docs/conventions.md): steady state, the linear prediction, gusts and reproducibility."""

import numpy as np
import pytest
from loops import closed_loop_diagram
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Linearize, VectorLogSink

from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.dynamics.full_model import full_state_from_control
from quad_drake.simulation import simulate
from quad_drake.systems.noise import randomize
from quad_drake.systems.wind import CalmShaft, WindConfig, WindSource

STEADY = (0.3, -0.2, 0.1)


def linear_steady_state(wind, weights="identity", full=False):
    """x_ss of the Drake-linearised closed loop: 0 = A x + B_w w → y = C x + D w."""
    diagram, plant = closed_loop_diagram(weights, full=full)
    context = diagram.CreateDefaultContext()
    state = full_state_from_control(np.zeros(12)) if full else np.zeros(12)
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(state)
    diagram.get_input_port(0).FixValue(context, np.zeros(3))
    lin = Linearize(diagram, context)
    x_ss = -np.linalg.solve(lin.A(), lin.B() @ np.asarray(wind))
    return lin.C() @ x_ss + lin.D() @ np.asarray(wind)


@pytest.mark.parametrize("model", ["control", "full"])
def test_constant_wind_settles_where_the_linear_closed_loop_predicts(model):
    config = LqrConfig(model=model, weights="identity", wind=WindConfig(constant=STEADY), sensors=None)
    log = simulate(build_lqr_diagram(config), np.zeros(12), 40.0)
    predicted = linear_steady_state(STEADY, full=(model == "full"))
    final = log["x"][-1]
    # Kinematic drift: the vehicle holds its ground position by flying at -wind through the air.
    np.testing.assert_allclose(final[:3], predicted[:3], atol=2e-3)
    np.testing.assert_allclose(final[3:6], predicted[3:6], atol=2e-3)  # ground velocity ~ 0
    assert np.linalg.norm(final[:3]) < 5e-3  # near the hover point
    assert np.max(np.abs(log["x"][:, :3])) < 0.5  # the transient (wind from t = 0) stays bounded


def test_wind_pushes_the_vehicle_before_the_loop_reacts():
    config = LqrConfig(model="control", weights="identity", wind=WindConfig(constant=(1.0, 0, 0)), sensors=None)
    log = simulate(build_lqr_diagram(config), np.zeros(12), 0.5)
    # During the first 0.1 s delay the controller sees nothing: the vehicle drifts at 1 m/s.
    i = np.searchsorted(log.t, 0.1)
    assert log["x"][i, 0] == pytest.approx(0.1, abs=0.01)


def gusts(config, seed, count):
    """The first ``count`` gust samples of a WindSource in realisation ``seed``, minus the steady wind (m/s)."""
    builder = DiagramBuilder()
    source = builder.AddSystem(WindSource(config))
    position = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(position.get_output_port(), source.GetInputPort("position"))
    # Half a period after each redraw, so the log never depends on event order at k T.
    logger = builder.AddSystem(VectorLogSink(3, config.gust_period_s))
    builder.Connect(source.GetOutputPort("wind"), logger.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    randomize(diagram, simulator.get_mutable_context(), seed)
    simulator.AdvanceTo((count + 0.5) * config.gust_period_s)
    data = logger.FindLog(simulator.get_context()).data().T[1 : count + 1]
    return data - np.asarray(config.constant)


def test_gusts_have_the_stated_variance_and_are_reproducible():
    config = WindConfig(constant=(0.1, 0, 0), gust_variance=(0.01, 0.04, 0.0))
    samples = gusts(config, 5, 4000)
    assert len(np.unique(samples[:, 0])) == 4000  # a fresh draw every gust period
    np.testing.assert_allclose(samples.var(axis=0), [0.01, 0.04, 0.0], rtol=0.1, atol=1e-12)
    np.testing.assert_allclose(samples.mean(axis=0), 0.0, atol=0.01)
    lag = np.corrcoef(samples[1:, 0], samples[:-1, 0])[0, 1]
    assert abs(lag) < 0.05  # independent samples
    np.testing.assert_array_equal(samples[:50], gusts(config, 5, 50))
    assert not np.allclose(samples[:50], gusts(config, 6, 50))


def test_same_seed_same_log_different_seed_different_log():
    wind = WindConfig(constant=(0.1, 0.1, 0.1), gust_variance=(0.01, 0.01, 0.01))

    def fly(seed):
        config = LqrConfig(model="full", weights="identity", wind=wind, seed=seed)
        return simulate(build_lqr_diagram(config), np.zeros(12), 5.0)

    a, b, c = fly(3), fly(3), fly(4)
    for name in ("x", "wind", "u", "gyro", "accel", "altitude"):
        np.testing.assert_array_equal(a[name], b[name])
    assert not np.allclose(a["x"], c["x"])
    assert not np.allclose(a["gyro"], c["gyro"])


def test_no_wind_inside_the_shaft_below_ground():
    calm = CalmShaft(x=10.0, y=0.0, radius=2.0)
    source = WindSource(WindConfig(constant=(1.0, 0, 0), calm=calm))
    context = source.CreateDefaultContext()
    for position, expected in (((10.5, 0.5, 1.0), 0.0), ((10.5, 0.5, -1.0), 1.0), ((13.0, 0.0, 1.0), 1.0)):
        source.get_input_port(0).FixValue(context, position)
        assert source.get_output_port(0).Eval(context)[0] == expected


def test_bad_wind_is_refused():
    with pytest.raises(ValueError, match="gust_variance"):
        WindConfig(gust_variance=(-0.1, 0, 0))
    with pytest.raises(ValueError, match="constant"):
        WindConfig(constant=(np.nan, 0, 0))
