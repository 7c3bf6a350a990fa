"""The output-space planner (chapter 3): feasibility proven on dense grids, by independent routes."""

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from quad_drake import missions
from quad_drake.dynamics.control_model import control_model_derivatives
from quad_drake.planning.bases import BASES
from quad_drake.planning.constraints import worst_violation
from quad_drake.reports.plan_files import plan_json
from quad_drake.planning.output_space import OutputSpacePlanner, PlannerOptions
from quad_drake.planning.problem import PlanningError, PlanningProblem

MISSIONS = ("i-b", "ii-b", "iii-b")


def plan(mission_id, **options):
    problem = PlanningProblem.from_mission(missions.load(mission_id))
    return problem, OutputSpacePlanner(problem, PlannerOptions(**options)).solve()


def assert_feasible_everywhere(problem, result, points=4001):
    """Every constraint on a grid far denser than the planner's own check."""
    t = np.linspace(0, result.reference.duration, points)
    x, u = result.reference.states_inputs(t)
    value, constraint, row, at = worst_violation(problem.constraints, t, x, u)
    assert value <= 1e-6, f"{constraint} {row} violated by {value} at t = {at}"
    np.testing.assert_allclose(x[0], problem.start, atol=1e-6)  # eq. 3.29
    assert np.all(np.abs(x[-1, :3] - problem.goal) <= problem.tolerance + 1e-9)  # eq. 3.42


@pytest.fixture(scope="module")
def laguerre_plans():
    return {m: plan(m) for m in MISSIONS}


@pytest.mark.parametrize("basis", BASES)
@pytest.mark.parametrize("mission_id", MISSIONS)
def test_every_basis_solves_missions_i_to_iii_feasibly(mission_id, basis):
    problem, result = plan(mission_id, basis=basis)
    assert result.success, result.message
    assert_feasible_everywhere(problem, result)


def test_plan_json_states_follow_from_integrating_its_own_inputs(laguerre_plans):
    """Integrate eq. 2.31 (SciPy, not the flat map) from the JSON's own inputs."""
    for mission_id, (_, result) in laguerre_plans.items():
        data = json.loads(json.dumps(plan_json(mission_id, "output-space", result, samples=1001)))
        t = np.array(data["samples"]["t"])
        x = np.array(data["samples"]["x"])
        u = np.array(data["samples"]["u"])

        def rhs(time, state):
            inputs = [np.interp(time, t, u[:, i]) for i in range(4)]
            return control_model_derivatives(state, inputs, np.zeros(3))

        sol = solve_ivp(rhs, (t[0], t[-1]), x[0], t_eval=t, rtol=1e-10, atol=1e-10, max_step=0.05)
        error = np.abs(sol.y.T[:, :3] - x[:, :3]).max()
        assert error < 1e-3, f"{mission_id}: JSON states drift {error:.2e} m from eq. 2.31"


@pytest.mark.parametrize("order, velocity, tilt_deg, rates_deg", [
    (5, (0.5, 0.2, 0.0), (2.0, -3.0), (1.0, -1.0, 0.0)),
    # A hard start fixes position, velocity, thrust direction and roll/pitch rates: 5th order
    # leaves two coefficients per horizontal axis, too few; 7th order plans it.
    (7, (1.0, 0.5, -0.3), (8.0, -5.0), (3.0, -2.0, 1.0)),
])
def test_plan_from_a_moving_tilted_state_starts_there(order, velocity, tilt_deg, rates_deg):
    start = np.zeros(12)
    start[3:6] = velocity
    start[6:8] = np.radians(tilt_deg)
    start[9:12] = np.radians(rates_deg)
    problem = PlanningProblem.from_mission(missions.load("ii-b"), start=start)
    result = OutputSpacePlanner(problem, PlannerOptions(order=order)).solve()
    assert result.success, result.message
    assert_feasible_everywhere(problem, result)


def test_warm_replan_after_a_shift_continues_the_plan(laguerre_plans):
    problem, first = laguerre_plans["ii-b"]
    planner = OutputSpacePlanner(problem)
    x_shift, _ = first.reference.states_inputs([0.1])
    again = planner.replan(x_shift[0], 0.1, previous=first)
    assert again.success, again.message
    np.testing.assert_allclose(again.reference.states_inputs([0.0])[0][0], x_shift[0], atol=1e-6)
    assert again.cost == pytest.approx(first.cost, rel=0.05)


def test_a_warm_replan_depends_on_its_arguments_not_on_the_solves_before(laguerre_plans):
    """Re-plans solve on their working set (planning/program.py): the same re-plan after another
    gives the same plan, so one diagram flown twice flies one flight."""
    problem, first = laguerre_plans["ii-b"]
    planner = OutputSpacePlanner(problem)
    (x_a, x_b), _ = first.reference.states_inputs([0.1, 2.0])
    once = planner.replan(x_a, 0.1, previous=first)
    planner.replan(x_b, 2.0, previous=first)
    again = planner.replan(x_a, 0.1, previous=first)
    assert once.success and again.success
    assert again.evaluations == once.evaluations
    np.testing.assert_array_equal(again.reference.coefficients, once.reference.coefficients)


def test_snopt_and_ipopt_agree_on_mission_ii(laguerre_plans):
    _, snopt = laguerre_plans["ii-b"]
    _, ipopt = plan("ii-b", solver="ipopt")
    assert snopt.success and ipopt.success
    assert ipopt.cost == pytest.approx(snopt.cost, rel=0.01)
    assert ipopt.iterations > 0


def write_mission(tmp_path, goal, duration=15.0):
    path = tmp_path / "custom.toml"
    path.write_text(
        'description = "test"\nkind = "trajectory"\n'
        f"duration_s = {duration}\n[goal]\nposition = {list(goal)}\n"
        '[[obstacles]]\nkind = "sphere"\nname = "ball"\ncentre = [3.0, 0.0, 0.0]\nradius = 1.0\n'
    )
    return path


def test_goal_inside_an_obstacle_is_infeasible_with_the_reason(tmp_path, cli):
    result = cli("plan", str(write_mission(tmp_path, (3.0, 0.0, 0.0))), "--out", str(tmp_path / "fig"))
    assert result.returncode == 1, result.stderr
    assert "inside ball" in result.stdout


def test_goal_out_of_reach_in_the_time_given_is_infeasible(tmp_path, cli):
    out = tmp_path / "plan.json"
    result = cli("plan", str(write_mission(tmp_path, (60.0, 0.0, 0.0), duration=5.0)), "--json", str(out),
                      "--out", str(tmp_path / "fig"))
    assert result.returncode == 1, result.stderr
    data = json.loads(out.read_text())
    assert data["success"] is False and "INFEASIBLE" in result.stdout
    assert data["worst_violation"] > 0 and data["worst_constraint"]


@pytest.mark.parametrize("args", [["ii-b", "--basis", "fourier"], ["ii-b", "--samples", "1"],
                                  ["ii-b", "--order", "0"], ["nowhere"], ["ii-b", "--solver", "cplex"]])
def test_bad_plan_input_exits_2_with_one_line(args, cli):
    result = cli("plan", *args)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_plan_cli_writes_the_json_contract_and_figures(tmp_path, cli):
    out = tmp_path / "ii.json"
    result = cli("plan", "ii-b", "--json", str(out), "--samples", "101", "--out", str(tmp_path / "fig"))
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    for key in ("mission", "method", "basis", "solver", "success", "cost", "iterations", "solve_time_s", "t_final"):
        assert key in data
    assert len(data["samples"]["t"]) == 101 and len(data["samples"]["x"][0]) == 12 and len(data["samples"]["u"][0]) == 4
    assert data["samples"]["t"][-1] == data["t_final"] == 15.0
    assert (tmp_path / "fig" / "path3d.png").exists() and (tmp_path / "fig" / "states.png").exists()


def test_bad_problem_is_refused():
    with pytest.raises(PlanningError, match="unknown solver"):
        PlannerOptions(solver="cplex")
    with pytest.raises(PlanningError, match="start"):
        PlanningProblem(start=np.full(12, np.nan), goal=np.zeros(3), duration=5.0, constraints=())


def test_the_node_rows_are_named_blocks_with_their_bounds():
    """The output-space planner's node rows come from one registry of row blocks, shared with the
    direct method (quad_drake.planning.rows): rows and bounds in step, the obstacle rows (and only
    they) free of the yaw coefficients."""
    planner = OutputSpacePlanner(PlanningProblem.from_mission(missions.load("iii-a")))
    kinds = [b.kind for b in planner.blocks]
    assert kinds[0] == "start" and "limit" in kinds and kinds[-1] == "obstacle"
    a = planner.zero_guess()
    values, jacobian = planner._node_constraints(a)
    program = planner.program()
    assert len(values) == jacobian.shape[0] == planner.blocks.rows
    lower, upper = planner.blocks.bounds()
    assert (upper >= lower).all() and len(lower) == len(values)
    obstacle_rows = np.concatenate([np.arange(b.rows.start, b.rows.stop) for b in planner.blocks.of("obstacle")])
    assert not np.any(jacobian[obstacle_rows][:, 3::4]) and program is not None
