"""Real-time iteration (quad_drake/online/rti.py): a few MBPC ticks of mission ii-a by DAQP QP
steps, each dense-check feasible and starting exactly at the measured state; SNOPT when the
linearisation is infeasible; the same inputs give the same result."""

import numpy as np
import pytest

from quad_drake.missions import load
from quad_drake.online.config import OnlineConfig
from quad_drake.online.planners import FlightPlanner, mbpc_planner
from quad_drake.online.rti import RtiPlanner, RtiResult
from quad_drake.online.world import world_at
from quad_drake.planning.direct.planner import DirectMethodPlanner
from quad_drake.planning.feasibility import dense_check, is_feasible
from quad_drake.planning.output_space import OutputSpacePlanner
from quad_drake.planning.solve import Planner

TICKS = 4


def measured_states(previous, t, rng):
    x = previous.reference.states_inputs([t - previous.start_time])[0][0].copy()
    x[:3] += rng.normal(0.0, 0.02, 3)
    x[3:6] += rng.normal(0.0, 0.02, 3)
    return x


def run_chain(ticks=TICKS, seed=0):
    mission = load("ii-a")
    flight, world = FlightPlanner(mission, rti=True), world_at(mission, 0.0)
    previous = flight.plan(world)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(1, ticks + 1):
        t = 0.1 * k
        x = measured_states(previous, t, rng)
        result = flight.replan(world, t, previous, measured=x)
        out.append((t, x, result))
        previous = result
    return flight, world, out


@pytest.fixture(scope="module")
def chain():
    return run_chain()


def test_rti_ticks_are_feasible_and_start_at_the_measured_state(chain):
    flight, world, ticks = chain
    planner = flight.planner(world, in_flight=True)
    assert isinstance(planner, RtiPlanner) and isinstance(planner, Planner)
    for t, x, result in ticks:
        assert isinstance(result, RtiResult)
        assert result.solver == "daqp" and result.fallback == "" and result.success and result.feasible, result.message
        assert 1 <= result.qp_steps <= (planner.steps + planner.extra_steps) * (1 + result.refinements)
        assert result.start_time == t and result.reference.duration == pytest.approx(15.0 - t)
        assert [a.guess for a in result.attempts][0] == "rti step 1"
        assert result.evaluations <= 1 + result.qp_steps + result.refinements
        # the planning core's verdict, recomputed here
        assert is_feasible(dense_check(result.reference, planner.problem.constraints))
        start = result.reference.states_inputs([0.0])[0][0]
        np.testing.assert_allclose(start, x, rtol=0, atol=1e-6)


def test_rti_is_deterministic(chain):
    _, _, ticks = chain
    _, _, again = run_chain()
    for (_, x, first), (_, y, second) in zip(ticks, again):
        np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(first.coefficients, second.coefficients)
        assert first.evaluations == second.evaluations and first.qp_steps == second.qp_steps


def test_an_infeasible_linearisation_falls_back_to_snopt(chain):
    """Measured inside the sphere: the start rows fix the first node inside the obstacle, so the
    linearised obstacle row there cannot hold (the QP is infeasible); the SNOPT fallback is asked
    next, and answers at once that no plan can start there (PlanningProblem.blocked)."""
    flight, world, ticks = chain
    t, _, previous = ticks[-1]
    x = previous.reference.states_inputs([0.1])[0][0].copy()
    x[:3] = (3.0, 0.0, -0.5)  # 0.5 m inside the 1 m sphere at (3, 0, 0)
    result = flight.replan(world, t + 0.1, previous, measured=x)
    assert result.fallback.startswith("QP of step 1 not solved") and "Infeasible" in result.fallback
    assert "SNOPT fallback: the start (3, 0, -0.5) lies inside sphere" in result.message
    assert result.attempts[0].guess == "rti step 1" and not result.attempts[0].converged
    assert len(result.attempts) == 1 and result.solver == "snopt"  # SNOPT not run from where no plan exists
    assert not result.feasible  # no plan starts inside an obstacle


def test_rti_is_the_default_for_output_space_re_plans_only():
    mission = load("ii-a")
    world = world_at(mission, 0.0)
    assert OnlineConfig().rti and not OnlineConfig(rti=False).rti
    assert isinstance(FlightPlanner(mission).planner(world, in_flight=True), RtiPlanner)
    assert isinstance(FlightPlanner(mission).planner(world), OutputSpacePlanner)  # SNOPT initialises
    assert isinstance(FlightPlanner(mission, rti=False).planner(world, in_flight=True), OutputSpacePlanner)
    assert isinstance(FlightPlanner(mission, "direct").planner(world, in_flight=True), DirectMethodPlanner)
    assert FlightPlanner(mission).planner(world, in_flight=True).fallback
    assert not mbpc_planner(mission).planner(world, in_flight=True).fallback  # a failed tick flies the last plan
    with pytest.raises(ValueError, match="output-space"):
        RtiPlanner(object())


def test_without_fallback_a_failed_iteration_is_returned_as_such(chain):
    flight, world, ticks = chain
    t, _, previous = ticks[-1]
    x = previous.reference.states_inputs([0.1])[0][0].copy()
    x[:3] = (3.0, 0.0, -0.5)
    bare = RtiPlanner(flight.planner(world, in_flight=True).planner, fallback=False)
    result = bare.replan(x, t + 0.1, previous)
    assert not result.feasible and result.reference is None and result.solver == "daqp"
    assert [a.guess for a in result.attempts] == ["rti step 1"]
    assert result.message.startswith("real-time iteration failed: QP of step 1 not solved")
