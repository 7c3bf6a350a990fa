"""LQR tracker (section 4.2.1): Drake's gain and closed loop against python-control, and in flight."""

import control
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import Linearize

from quad_drake.dynamics import hover_linearization
from quad_drake.dynamics.full_model import full_state_from_control
from quad_drake.systems.lqr import WEIGHTS, LqrTracker, lqr_gain, weight_matrices
from quad_drake.vehicle import DRAGANFLYER_V, XPRO

from loops import closed_loop_diagram


def python_control_poles(weights, vehicle=DRAGANFLYER_V):
    Q, R = weight_matrices(weights)
    sys = hover_linearization(vehicle).statespace
    _, _, poles = control.lqr(sys, Q, R)
    return poles


@pytest.mark.parametrize("weights", sorted(WEIGHTS))
def test_drake_gain_equals_python_control_gain(weights):
    Q, R = weight_matrices(weights)
    K_pc, _, _ = control.lqr(hover_linearization().statespace, Q, R)
    K = lqr_gain(DRAGANFLYER_V, weights)
    # each of the 12 nonzero gains to a relative 1e-6 (the thesis weights' smallest is 3.2e-7: an
    # absolute tolerance would not see the x/y position and velocity gains at all); python-control's
    # Riccati solve leaves ~1e-5 noise in the structural zeros (the weights span 13 decades), Drake's none
    nonzero = np.abs(K) > 1e-9 * np.abs(K).max()
    assert nonzero.sum() == 12
    np.testing.assert_allclose(K[nonzero], K_pc[nonzero], rtol=1e-6, atol=0)
    assert np.abs(K_pc[~nonzero]).max() < 1e-4


@pytest.mark.parametrize("full", [False, True], ids=["control-model", "full-model+mixer"])
@pytest.mark.parametrize("weights", sorted(WEIGHTS))
def test_closed_loop_spectral_abscissa_matches_python_control(weights, full):
    """Drake linearises the *nonlinear* closed-loop diagram; python-control solves the LQR."""
    diagram, plant = closed_loop_diagram(weights, full=full)
    context = diagram.CreateDefaultContext()
    state = full_state_from_control(np.zeros(12)) if full else np.zeros(12)
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(state)
    diagram.get_input_port(0).FixValue(context, np.zeros(3))
    lin = Linearize(diagram, context, equilibrium_check_tolerance=1e-9)
    ours = np.linalg.eigvals(lin.A())
    theirs = python_control_poles(weights)
    abscissa = max(ours.real)
    assert abscissa < 0
    assert abscissa == pytest.approx(max(theirs.real), rel=1e-6)
    if not full:  # same spectrum, not just the same abscissa
        np.testing.assert_allclose(np.sort_complex(ours), np.sort_complex(theirs), rtol=1e-6, atol=1e-9)


def test_nonlinear_flight_from_small_offset_follows_linear_closed_loop():
    """A 5 cm / 1° offset decays like python-control's initial response of A − BK."""
    diagram, plant = closed_loop_diagram("identity")
    x0 = np.zeros(12)
    x0[0], x0[1], x0[2], x0[6] = 0.05, -0.03, 0.02, np.radians(1.0)
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-9)
    context = simulator.get_mutable_context()
    diagram.get_input_port(0).FixValue(context, np.zeros(3))
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(x0)
    lin = hover_linearization()
    K = lqr_gain(DRAGANFLYER_V, "identity")
    closed = control.ss(lin.A - lin.B @ K, np.zeros((12, 1)), np.eye(12), np.zeros((12, 1)))
    times = np.linspace(0, 8, 17)
    predicted = control.initial_response(closed, times, x0).outputs.T
    for t, expected in zip(times[1:], predicted[1:]):
        simulator.AdvanceTo(t)
        flown = diagram.get_output_port(0).Eval(context)
        np.testing.assert_allclose(flown[:3], expected[:3], atol=5e-4)  # ≤ 1 % of the offset: 2nd-order terms


def test_tracker_rejects_wrong_gain_shape():
    with pytest.raises(ValueError, match="4×12"):
        LqrTracker(K=np.zeros((12, 4)))
    with pytest.raises(ValueError, match="unknown LQR weights"):
        lqr_gain(XPRO, "bogus")
