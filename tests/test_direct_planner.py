"""Taranenko's direct method planner (thesis chapter 5; docs/conventions.md), proven by independent routes:
the bang-bang optimum, finite differences, SciPy integration of eq. 2.31, the flat map's start."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from quad_drake import missions
from quad_drake.dynamics.control_model import control_model_derivatives
from quad_drake.planning.constraints import InputLimits, worst_violation
from quad_drake.planning.direct import jets
from quad_drake.planning.direct.planner import (
    Boundary,
    DirectMethodPlanner,
    DirectOptions,
    PlanningError,
    ZeroSpeedError,
)
from quad_drake.reports.plan_files import plan_json
from quad_drake.planning.output_space import OutputSpacePlanner
from quad_drake.planning.problem import PlanningProblem
from quad_drake.vehicle import DRAGANFLYER_V, G


def bang_bang_time(distance, u1_max, u1_min, g=G):
    """Rest-to-rest vertical minimum time: accelerate up at (u1_max − g), decelerate at
    (g − u1_min). Peak speed v: v²/2 (1/a1 + 1/a2) = d, t = v (1/a1 + 1/a2)."""
    a1, a2 = u1_max - g, g - u1_min
    s = 1.0 / a1 + 1.0 / a2
    v = math.sqrt(2.0 * distance / s)
    return v * s


def assert_feasible_everywhere(planner, result, points=4001):
    """Every constraint of the problem on a grid far denser than the planner's own check."""
    t = np.linspace(0.0, result.reference.duration, points)
    x, u = result.reference.states_inputs(t)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(u))
    value, constraint, row, at = worst_violation(planner.problem.constraints, t, x, u)
    assert value <= 1e-6, f"{constraint} {row} violated by {value} at t = {at}"
    assert result.reference.duration <= planner.problem.duration + 1e-9
    return t, x, u


@pytest.fixture(scope="module")
def min_time():
    m = missions.load("i-min-time")
    planner = DirectMethodPlanner(m)
    return m, planner, planner.solve()


@pytest.fixture(scope="module")
def obstacle_plan():
    planner = DirectMethodPlanner(missions.load("ii-b"))
    return planner, planner.solve()


# -- series and gradients ---------------------------------------------------------------------
def series_time_derivatives(p, lam):
    """Independent route: apply d/dt = λ d/dτ four times to truncated Taylor series."""
    f, lam = jets.to_series(p[None]), jets.to_series(lam[None])
    out = [f[:, 0]]
    for _ in range(4):
        k = np.arange(1, f.shape[1], dtype=float).reshape((1, -1) + (1,) * (f.ndim - 2))
        f = jets.series_mul(lam, f[:, 1:] * k, f.shape[1] - 1)
        out.append(f[:, 0])
    return np.stack(out, axis=1)[0]


def test_time_derivatives_match_closed_forms():
    """The series route (d/dt = λ d/dτ) against eq. 5.16–5.18 and the derived 4th order, and the
    planner's closed forms (jets with gradients, and the reference's plain arrays) against it."""
    from quad_drake.planning.direct.plan import time_derivatives

    rng = np.random.default_rng(0)
    p = rng.normal(size=(5, 7))
    lam = rng.normal(size=(4, 7))
    l0, l1, l2, l3 = lam
    x0, x1, x2, x3, x4 = p
    out = series_time_derivatives(p, lam)
    np.testing.assert_allclose(time_derivatives(p, lam), out, rtol=1e-12, atol=1e-12)
    grad_p, grad_l = rng.normal(size=(3, 5, 7)), rng.normal(size=(3, 4, 7))
    jet = jets.time_derivatives(np.concatenate([p[None], grad_p]), np.concatenate([lam[None], grad_l]))
    np.testing.assert_allclose(jet[0], out, rtol=1e-12, atol=1e-12)
    h = 1e-6  # the jets' gradient is the directional derivative along (grad_p, grad_l)
    for g in range(3):
        plus = series_time_derivatives(p + h * grad_p[g], lam + h * grad_l[g])
        minus = series_time_derivatives(p - h * grad_p[g], lam - h * grad_l[g])
        np.testing.assert_allclose(jet[1 + g], (plus - minus) / (2 * h), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out[1], l0 * x1)  # eq. 5.16
    np.testing.assert_allclose(out[2], l0**2 * x2 + l0 * l1 * x1)  # eq. 5.17
    np.testing.assert_allclose(out[3], l0**3 * x3 + 3 * l0**2 * l1 * x2 + (l0**2 * l2 + l0 * l1**2) * x1)
    x4t = (l0**4 * x4 + 6 * l0**3 * l1 * x3 + (7 * l0**2 * l1**2 + 4 * l0**3 * l2) * x2
           + l0 * (l1**3 + 4 * l0 * l1 * l2 + l0**2 * l3) * x1)
    np.testing.assert_allclose(out[4], x4t)


@pytest.mark.parametrize("mission_id, speed, moving", [("ii-b", "lambda", True), ("i-w075", "V", False)])
def test_optimiser_nodes_agree_with_the_reference(mission_id, speed, moving):
    """The optimiser's jets route (λ from Ṽ/|Q| as series, or the λ polynomial) and the
    reference's plain closed forms (eq. 5.16–5.18) give the same node states, inputs and times."""
    from quad_drake.flatness import flat_to_state_input

    start = None
    if moving:
        flat = np.zeros((4, 4))
        flat[:, :3] = [[0.5, 0.2, -0.3], [1.0, 0.4, -0.2], [0.3, -0.5, 0.4], [0.2, 0.1, -0.3]]
        start = Boundary.from_flat(flat)
    p = DirectMethodPlanner(missions.load(mission_id), DirectOptions(speed=speed, w=1.0, arrival=10.0, escalation=()),
                            start=start)
    res = p.solve()
    assert res.success, res.message
    t, x, u = p.nodes_of(res.variables)
    ref = res.reference
    xs, us = flat_to_state_input(ref.plan.flat(p.s_nodes))
    np.testing.assert_allclose(x, xs, atol=1e-9)
    np.testing.assert_allclose(u, us, atol=1e-9)
    np.testing.assert_allclose(t, ref.plan.cumulative_time(p.s_nodes), rtol=1e-9, atol=1e-12)
    xr, _ = ref.states_inputs(t)  # and through the reference's own time inversion
    np.testing.assert_allclose(x, xr, atol=1e-6)


@pytest.mark.parametrize("mission_id, options, moving", [
    ("ii-c", dict(cost="distance", w=0.3, arrival=8.0), False),
    ("ii-c", dict(cost="radial", w=0.1, arrival=0.0), False),
    ("ii-c", dict(cost="fuel", speed="V"), False),
    ("iii-b", dict(order=9), True),
    ("ii-b", dict(speed="V"), True),
])  # fmt: skip
def test_exact_gradients_match_central_differences(mission_id, options, moving):
    m = missions.load(mission_id)
    start = None
    if moving:  # a moving, tilted, accelerating start: τ_f and the V″ terms take part
        flat = np.zeros((4, 4))
        flat[:, :3] = [[0.5, 0.2, -0.3], [1.0, 0.4, -0.2], [0.3, -0.5, 0.4], [0.2, 0.1, -0.3]]
        start = Boundary.from_flat(flat)
    p = DirectMethodPlanner(m, DirectOptions(**options), start=start)
    z = p.initial_guess()
    cost, dcost, g, jac = p.evaluate(z)
    num_c, num_g = np.zeros_like(dcost), np.zeros_like(jac)
    for i in range(p.n_var):
        h = 1e-6 * max(1.0, abs(z[i]))
        zp, zm = z.copy(), z.copy()
        zp[i] += h
        zm[i] -= h
        cp, _, gp, _ = p.evaluate(zp)
        cm, _, gm, _ = p.evaluate(zm)
        num_c[i] = (cp - cm) / (2 * h)
        num_g[:, i] = (gp - gm) / (2 * h)
    np.testing.assert_allclose(dcost, num_c, rtol=1e-5, atol=1e-6 * (1 + np.abs(dcost).max()))
    np.testing.assert_allclose(jac, num_g, rtol=1e-5, atol=1e-6 * (1 + np.abs(jac).max()))


# -- minimum time and arrival ------------------------------------------------------------------
def test_bang_bang_reference_value():
    # eq. 5.51–5.52 corrected (docs/conventions.md): about 2.25 s for u1 <= 12.28 (and u1 >= 0.5)
    assert bang_bang_time(5.0, 12.28, 0.5) == pytest.approx(2.25, abs=0.02)


def test_min_time_climb_respects_bang_bang_and_every_constraint(min_time):
    m, planner, res = min_time
    lim = DRAGANFLYER_V.limits
    assert res.success, res.message
    tbb = bang_bang_time(5.0, lim.u1_max, lim.u1_min)
    ratio = res.t_final / tbb
    print(f"direct t_f = {res.t_final:.3f} s, bang-bang = {tbb:.3f} s, ratio = {ratio:.3f}, "
          f"eq. 5.13 estimate = {res.t_final_eq513:.3f} s, solve {res.solve_time_s * 1e3:.0f} ms")
    assert res.t_final >= tbb - 1e-6  # a plan beating the optimum has a bug
    assert ratio <= 1.25  # issue target (thesis: about 1.45)
    assert res.cost == pytest.approx(res.t_final**2, rel=1e-4)
    _, _, u = assert_feasible_everywhere(planner, res)
    assert u[:, 0].max() <= lim.u1_max + 1e-6 and u[:, 0].min() >= lim.u1_min - 1e-6


def test_min_time_plan_starts_and_ends_hovering(min_time):
    m, _, res = min_time
    x, u = res.reference.states_inputs([0.0, res.reference.duration])
    np.testing.assert_allclose(x[0], m.start.state(), atol=1e-9)
    goal = np.zeros(12)
    goal[:3] = m.goal.position
    np.testing.assert_allclose(x[1], goal, atol=1e-9)
    np.testing.assert_allclose(u[:, 0], [G, G], atol=1e-9)


def test_reference_is_consistent_in_time(min_time):
    """Velocities from λ integrate to the positions of the time map t(s) = ∫ ds/λ; eq. 5.13's
    trapezoid estimate of t_f is close to the exact one."""
    _, _, res = min_time
    t, x, _ = res.reference.sample(4001)
    z_int = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:, 5] + x[:-1, 5]) * np.diff(t))])
    np.testing.assert_allclose(z_int, x[:, 2], atol=2e-4)
    assert np.all(np.diff(x[:, 2]) <= 1e-12)  # monotone climb (z down)
    assert abs(res.t_final_eq513 - res.t_final) < 0.05 * res.t_final


@pytest.mark.parametrize("mission_id, arrival", [("i-t5", 5.0), ("i-t10", 10.0)])
def test_fixed_arrival(mission_id, arrival):
    m = missions.load(mission_id)
    res = DirectMethodPlanner(m).solve()
    assert res.success, res.message
    assert res.t_final == pytest.approx(arrival, abs=0.02)
    x, _ = res.reference.states_inputs([res.t_final])
    np.testing.assert_allclose(x[0, :3], m.goal.position, atol=1e-9)


@pytest.mark.parametrize("speed", ["lambda", "V"])
def test_both_speed_parametrisations_plan_the_climb(speed):
    planner = DirectMethodPlanner(missions.load("i-w075"), DirectOptions(speed=speed, escalation=()))
    res = planner.solve()
    assert res.success, res.message
    assert_feasible_everywhere(planner, res)


# -- obstacles, JSON, moving starts -----------------------------------------------------------
def test_obstacle_mission_is_feasible_and_json_states_integrate(obstacle_plan):
    planner, res = obstacle_plan
    assert res.success, res.message
    assert_feasible_everywhere(planner, res)
    data = json.loads(json.dumps(plan_json("ii-b", "direct", res, samples=4001)))
    t, x, u = (np.array(data["samples"][k]) for k in ("t", "x", "u"))

    def rhs(time, state):
        return control_model_derivatives(state, [np.interp(time, t, u[:, i]) for i in range(4)], np.zeros(3))

    sol = solve_ivp(rhs, (t[0], t[-1]), x[0], t_eval=t, rtol=1e-10, atol=1e-10, max_step=0.05)
    error = np.abs(sol.y.T[:, :3] - x[:, :3]).max()
    assert error < 1e-3, f"JSON states drift {error:.2e} m from eq. 2.31"


def test_mineshaft_mission_is_feasible():
    planner = DirectMethodPlanner(missions.load("iii-b"))
    res = planner.solve()
    assert res.success, res.message
    t, x, _ = assert_feasible_everywhere(planner, res)
    assert np.linalg.norm(x[-1, :3] - planner.problem.goal) <= planner.problem.tolerance


def test_plan_from_a_moving_tilted_state_starts_exactly_there():
    """A measured state in flight (velocity, tilt, rates): the plan's state at t = 0 is it."""
    start = np.zeros(12)
    start[3:6] = (1.0, 0.4, -0.2)
    start[6:8] = np.radians((4.0, -3.0))
    start[9:11] = np.radians((2.0, -1.0))
    problem = PlanningProblem.from_mission(missions.load("ii-b"), start=start)
    planner = DirectMethodPlanner(problem, DirectOptions(w=1.0, arrival=12.0))
    assert planner.start.moving and planner.i_tau is not None
    res = planner.solve()
    assert res.success, res.message
    x, _ = res.reference.states_inputs([0.0])
    np.testing.assert_allclose(x[0], start, atol=1e-9)
    assert_feasible_everywhere(planner, res)


def test_costs_fuel_radial_and_callable_run():
    m = missions.load("ii-c")
    fuel = DirectMethodPlanner(m, DirectOptions(cost="fuel")).solve()
    assert fuel.success, fuel.message
    t, _, u = fuel.reference.sample(4001)
    assert fuel.cost == pytest.approx(np.trapezoid(u[:, 0] ** 2, t), rel=0.02)  # eq. 5.50 as decided
    calls = []

    def arrival_cost(t, x, u):
        calls.append(len(t))
        return (t[-1] - 6.0) ** 2

    mine = DirectMethodPlanner(missions.load("i-d"), DirectOptions(cost=arrival_cost)).solve()
    assert mine.success, mine.message
    assert mine.t_final == pytest.approx(6.0, abs=0.05) and calls


def test_mid_flight_zero_speed_is_refused_not_nan():
    planner = DirectMethodPlanner(missions.load("i-min-time"))
    z = planner.initial_guess()
    assert planner.reference_of(z).duration > 0
    bad = z.copy()
    bad[planner.i_speed] = [1.0, -2.0]  # λ = 1 − 2s crosses zero at s = 1/2
    with pytest.raises(ZeroSpeedError, match="zero speed during flight"):
        planner.reference_of(bad)
    bad = z.copy()
    bad[planner.i_j0] *= -20.0  # start jerk against the flight: the path folds back
    bad[planner.i_jf] *= -20.0
    with pytest.raises(ZeroSpeedError, match="path tangent .* vanishes at s = "):
        planner.reference_of(bad)


def test_bad_requests_get_clear_errors():
    m = missions.load("i-min-time")
    problem = PlanningProblem(np.zeros(12), np.zeros(3), 5.0, ())
    with pytest.raises(ZeroSpeedError, match="coincide"):
        DirectMethodPlanner(problem)
    for bad, expected in ((dict(solver="nope"), "unknown solver 'nope'"), (dict(cost="cheap"), "unknown cost 'cheap'"),
                          (dict(w=2.0), r"w must be in \[0, 1\], got 2"), (dict(arrival=-1.0), "arrival must be in"),
                          (dict(order=4), r"order must be in \[5, 20\], got 4"),
                          (dict(speed="x"), "unknown speed parametrisation 'x'"),
                          (dict(nodes=2), r"nodes must be in \[4, 200\], got 2")):
        with pytest.raises(PlanningError, match=expected):
            DirectMethodPlanner(m, DirectOptions(**bad))
    with pytest.raises(PlanningError, match="finite"):
        Boundary.from_flat(np.full((4, 4), np.nan))


def test_plan_cli_direct_method_writes_the_json_contract(tmp_path, cli):
    out = tmp_path / "ii.json"
    result = cli("plan", "ii-b", "--method", "direct", "--json", out, "--samples", "51", "--out", tmp_path / "fig")
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert data["method"] == "direct" and data["success"] and abs(data["t_final"] - 15.0) < 0.05
    assert len(data["samples"]["x"]) == 51 and len(data["samples"]["u"][0]) == 4
    assert data["worst_violation"] <= 1e-6 and data["tau_f"] > 0
    assert (tmp_path / "fig" / "speed.png").exists()
    refused = cli("plan", "ii-b", "--method", "direct", "--w", "1.5")
    assert refused.returncode == 2 and "Traceback" not in refused.stderr and "--w: must be in [0, 1]" in refused.stderr


def test_time_scaled_guess_flies_the_path_at_the_limits():
    """λ × k scales the m-th time derivative by k^m: the scaled guess keeps every node limit,
    3 % faster breaks one, and the path is unchanged."""
    p = DirectMethodPlanner(missions.load("i-min-time"))
    z = p.initial_guess()
    fast = p.time_scaled(z)
    k = fast[p.i_speed][0] / z[p.i_speed][0]
    assert k > 1.0  # the cruise guess was slower than the limits allow
    lb, ub = p.blocks.bounds()

    def inside(zz):
        g = p._rows(p._evaluate(zz))[0]
        return bool(np.all(g <= ub) and np.all(g >= lb))

    assert inside(fast)
    too_fast = z.copy()
    too_fast[p.i_speed] *= k / 0.97 * 1.03
    assert not inside(too_fast)
    s = np.linspace(0, 1, 11)
    np.testing.assert_allclose(p.plan_of(fast).positions(s), p.plan_of(z).positions(s), atol=1e-12)
    t_slow, t_fast = p.reference_of(z).duration, p.reference_of(fast).duration
    assert t_fast == pytest.approx(t_slow / k, rel=1e-9)


def test_the_row_blocks_name_every_row_and_bound_it():
    """The constraint rows are filled block by block of one registry (issue 21 item 1), so rows
    and bounds cannot fall out of step: a block whose bounds no longer fit its rows is named."""
    planner = DirectMethodPlanner(missions.load("iii-retarget"))
    blocks = list(planner.blocks)
    assert blocks[0].rows.start == 0 and all(a.rows.stop == b.rows.start for a, b in zip(blocks, blocks[1:]))
    names = [b.name for b in blocks]
    assert len(set(names)) == len(names) and names[-1] == "t_f <= duration"
    assert planner.blocks.of("obstacle") and any("u[0]" in b.name for b in planner.blocks.of("limit"))
    z = planner.default_guess()
    _, _, g, jac = planner.evaluate(z)
    lower, upper = planner.blocks.bounds()
    assert len(g) == jac.shape[0] == len(lower) == len(upper) == planner.blocks.rows
    last = blocks[-1]
    planner.blocks.blocks = tuple(blocks[:-1]) + (replace(last, rows=slice(last.rows.start, last.rows.stop + 1)),)
    with pytest.raises(AssertionError, match="row block 't_f <= duration': 1 rows, its bounds have 2"):
        planner.evaluate(z)


def test_two_limits_on_one_input_are_two_row_blocks():
    """A limit declared twice (a stricter one beside the vehicle's) is two blocks, not a clash
    of names; the output-space planner's node rows alike."""
    problem = PlanningProblem.from_mission(missions.load("i-a"))
    limits = next(c for c in problem.constraints if isinstance(c, InputLimits))
    doubled = replace(problem, constraints=tuple(problem.constraints) + (limits,))
    single, planner = DirectMethodPlanner(problem), DirectMethodPlanner(doubled)
    _, _, g, _ = planner.evaluate(planner.default_guess())
    assert len(g) == planner.blocks.rows and len(planner.blocks.of("limit")) > len(single.blocks.of("limit"))
    output_space = OutputSpacePlanner(doubled)
    values, _ = output_space._node_constraints(output_space.zero_guess())
    assert len(values) == output_space.blocks.rows
