"""The planning core both planners stand on: the Planner protocol, the one dense check, one
problem, one result type, and the defects the core fixed (each test failed before)."""

from dataclasses import replace

import numpy as np
import pytest

from quad_drake import missions
from quad_drake.planning.constraints import StabilityDisk
from quad_drake.planning.direct.planner import DirectMethodPlanner, DirectOptions
from quad_drake.planning.feasibility import dense_check
from quad_drake.planning.output_space import OutputSpacePlanner, PlannerOptions
from quad_drake.planning.problem import PlanningError, PlanningProblem
from quad_drake.planning.result import PlanResult
from quad_drake.planning.solve import Planner
from quad_drake.vehicle import DRAGANFLYER_V

MISSIONS = ("i-b", "ii-b", "iii-b")
PLANNERS = {
    "output-space": lambda problem: OutputSpacePlanner(problem, PlannerOptions(order=9, terminal_rest=True)),
    "direct": lambda problem: DirectMethodPlanner(problem, DirectOptions()),
}


@pytest.fixture(scope="module")
def solved():
    """Every planner on every mission, through the protocol only."""
    out = {}
    for mission_id in MISSIONS:
        problem = PlanningProblem.from_mission(missions.load(mission_id))
        for name, make in PLANNERS.items():
            planner = make(problem)
            out[mission_id, name] = (problem, planner, planner.solve())
    return out


@pytest.mark.parametrize("mission_id", MISSIONS)
@pytest.mark.parametrize("name", PLANNERS)
def test_both_planners_share_the_protocol_result_and_verdict(solved, mission_id, name):
    problem, planner, result = solved[mission_id, name]
    assert isinstance(planner, Planner)
    assert isinstance(result, PlanResult) and result.success, result.message
    reference = result.reference
    assert reference.duration > 0
    flat = reference.flat([0.0, reference.duration / 2])
    assert flat.shape[:2] == (5, 4)
    x, u = reference.states_inputs([0.0])
    # a rest start leaves the direct method's jerk free (eq. 5.30-5.31): rates may start non-zero
    np.testing.assert_allclose(x[0, :9], problem.start[:9], atol=1e-6)
    # the verdict is the one dense check's on the reference, whichever planner made it
    assert result.worst == dense_check(reference, problem.constraints)
    assert result.attempts and result.attempts[0].guess == "default"
    assert result.evaluations == sum(a.evaluations for a in result.attempts)
    assert set(result.timing) == {"setup_s", "solver_s", "evaluations_s", "dense_check_s"}


@pytest.mark.parametrize("mission_id", MISSIONS)
def test_the_dense_check_judges_a_plan_the_same_for_either_planner(solved, mission_id):
    """Each planner's reference gets the same verdict under the other planner's problem (the
    same constraints), and both are feasible."""
    problem_a, _, a = solved[mission_id, "output-space"]
    problem_b, _, b = solved[mission_id, "direct"]
    assert dense_check(a.reference, problem_b.constraints) == a.worst
    assert dense_check(b.reference, problem_a.constraints) == b.worst


@pytest.mark.parametrize("mission_id", ("ii-b", "iii-b"))
@pytest.mark.parametrize("name", PLANNERS)
def test_a_replan_from_a_moving_tilted_state_starts_exactly_there(solved, mission_id, name):
    problem, planner, first = solved[mission_id, name]
    t_now = 3.0
    x, _ = first.reference.states_inputs([t_now])
    state = x[0]
    assert np.linalg.norm(state[3:6]) > 0.1 and np.abs(state[6:8]).max() > 1e-3  # moving and tilted
    again = planner.replan(state, t_now, previous=first)
    assert again.feasible, again.message
    assert again.start_time == t_now
    x0, _ = again.reference.states_inputs([0.0])
    np.testing.assert_allclose(x0[0], state, atol=1e-6)


def test_output_space_solve_is_idempotent_and_reports_its_nodes():
    """iii-b refines its nodes; a second solve() gave another cost and reported 12 nodes and no
    refinement while the program held 18."""
    problem = PlanningProblem.from_mission(missions.load("iii-b"))
    planner = OutputSpacePlanner(problem)
    first, second = planner.solve(), planner.solve()
    assert first.refinements > 0
    assert second.cost == pytest.approx(first.cost, rel=1e-9)
    assert (second.nodes, second.refinements) == (first.nodes, first.refinements)
    assert planner.nodes == first.nodes
    # a re-plan keeps the nodes that refinement added
    x, _ = first.reference.states_inputs([1.0])
    again = planner.replan(x[0], 1.0, previous=first)
    assert again.nodes >= first.nodes


def test_stability_disk_option_constrains_the_plan():
    """PlannerOptions(stability_disk=True) had no effect; only from_mission(stability_disk=) did."""
    limits = replace(DRAGANFLYER_V.limits, stability_disk=np.radians(0.8))
    vehicle = replace(DRAGANFLYER_V, limits=limits)
    problem = replace(PlanningProblem.from_mission(missions.load("ii-b")), vehicle=vehicle)
    free = OutputSpacePlanner(problem).solve()
    tilt = lambda result: np.hypot(*result.reference.sample(2001)[1][:, 6:8].T).max()  # noqa: E731
    assert tilt(free) > np.radians(0.8)
    planner = OutputSpacePlanner(problem, PlannerOptions(stability_disk=True))
    assert any(isinstance(c, StabilityDisk) for c in planner.problem.constraints)
    held = planner.solve()
    assert held.success, held.message
    assert tilt(held) <= np.radians(0.8) + 1e-6


def test_a_problem_means_the_same_by_hand_and_from_a_mission():
    """DirectMethodPlanner(problem) flew minimum time (w = 1, T = 0) while
    DirectMethodPlanner(mission) flew to the mission's arrival time."""
    mission = missions.load("i-b")
    from_mission = PlanningProblem.from_mission(mission)
    by_hand = PlanningProblem(start=mission.start.state(), goal=np.array(mission.goal.position),
                              duration=mission.duration_s, constraints=from_mission.constraints,
                              tolerance=mission.goal.tolerance_m)
    assert (by_hand.w, by_hand.arrival) == (from_mission.w, from_mission.arrival) == (1.0, mission.duration_s)
    a, b = DirectMethodPlanner(mission), DirectMethodPlanner(by_hand)
    assert (a.w, a.arrival) == (b.w, b.arrival)
    assert a.solve().t_final == pytest.approx(b.solve().t_final, rel=1e-9)


@pytest.mark.parametrize("name", PLANNERS)
@pytest.mark.parametrize("t_now", [-1.0, float("nan"), 7.0, 1e9])
def test_a_replan_outside_the_problem_s_time_is_refused(name, t_now):
    problem = PlanningProblem.from_mission(missions.load("i-b"))  # 7 s
    with pytest.raises(PlanningError, match="t_now"):
        PLANNERS[name](problem).replan(problem.start, t_now)


@pytest.mark.parametrize("mission_id", MISSIONS)
def test_a_cold_solve_on_its_working_set_plans_what_every_row_plans(mission_id, monkeypatch):
    """The zero guess and each refinement are solved on the rows near a bound plus every obstacle
    row (docs/decisions.md, a cold solve's working set): the same Laguerre plan as every row's."""
    problem = PlanningProblem.from_mission(missions.load(mission_id))
    working = OutputSpacePlanner(problem).solve()
    monkeypatch.setattr(OutputSpacePlanner, "_kept_rows", lambda self: None)  # cold guesses: every row
    every = OutputSpacePlanner(problem).solve()
    assert working.success and every.success
    assert working.nodes == every.nodes and working.refinements == every.refinements
    assert working.cost == pytest.approx(every.cost, rel=1e-7)
