"""The DirectCollocation baseline (quad_drake.baselines.dircol) on mission ii."""

import math

import numpy as np
import pytest

from quad_drake import missions
from quad_drake.dynamics.control_model import control_model_derivatives
from quad_drake.baselines.dircol import (
    DENSE_PER_KNOT,
    DirColResult,
    build_program,
    solve_dircol,
    symbolic_control_model,
)


def test_symbolic_model_equals_control_model_derivatives():
    system = symbolic_control_model()
    context = system.CreateDefaultContext()
    assert context.num_continuous_states() == 12 and system.get_input_port(0).size() == 4
    rng = np.random.default_rng(7)
    for _ in range(25):
        x = rng.uniform(-2.0, 2.0, 12)
        x[6:8] = rng.uniform(-1.5, 1.5, 2)
        u = np.array([rng.uniform(0.5, 12.18), *rng.uniform(-0.5, 0.5, 3)])
        context.SetContinuousState(x)
        system.get_input_port(0).FixValue(context, u)
        xdot = system.EvalTimeDerivatives(context).CopyToVector()
        expected = control_model_derivatives(x, u, wind=np.zeros(3))
        np.testing.assert_allclose(xdot, expected, rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def mission_ii():
    return missions.load("ii-b")


@pytest.fixture(scope="module")
def result_ii(mission_ii) -> DirColResult:
    return solve_dircol(mission_ii, knots=31, solver="snopt", initial_guess="line")


def test_program_is_built_separately_with_fixed_time_steps(mission_ii):
    program = build_program(mission_ii, knots=11)
    # DirectCollocation keeps the steps as variables, pinned by min = max = T / (knots - 1).
    prog, h = program.prog, mission_ii.duration_s / 10
    assert prog.num_vars() == 11 * (12 + 4) + 10
    steps = [program.dircol.time_step(k)[0] for k in range(10)]
    bounds = [b for b in prog.bounding_box_constraints() if b.variables()[0].get_id() in
              {s.get_id() for s in steps}]
    assert bounds and all(np.allclose(b.evaluator().lower_bound(), h) and
                          np.allclose(b.evaluator().upper_bound(), h) for b in bounds)
    assert program.spheres and program.spheres[0].radius == 1.0


def test_mission_ii_solves_with_snopt(mission_ii, result_ii):
    r = result_ii
    assert r.solver_success, r.summary()
    assert r.solve_time_s > 0 and r.iterations is not None and r.iterations > 0
    # Fixed total time, knots equally spaced.
    np.testing.assert_allclose(r.t_knots, np.linspace(0.0, mission_ii.duration_s, 31), atol=1e-12)
    assert r.x_knots.shape == (31, 12) and r.u_knots.shape == (31, 4)
    # Initial state and terminal box (eq. 3.42).
    np.testing.assert_allclose(r.x_knots[0], mission_ii.start.state(), atol=1e-8)
    tol = mission_ii.goal.tolerance_m
    assert np.all(np.abs(r.x_knots[-1, :3] - np.asarray(mission_ii.goal.position)) <= tol + 1e-6)
    # Limits at the knots.
    lim = 1e-6
    assert np.all(r.u_knots[:, 0] >= 0.5 - lim) and np.all(r.u_knots[:, 0] <= 12.18 + lim)
    assert np.all(np.abs(r.u_knots[:, 1:]) <= 0.5 + lim)
    assert np.all(np.linalg.norm(r.x_knots[:, 3:6], axis=1) <= 5.0 + lim)
    assert np.all(np.abs(r.x_knots[:, 6:8]) <= math.radians(89.9) + lim)


def test_clearance_at_knots_and_on_the_dense_grid(result_ii):
    r = result_ii
    assert r.min_clearance_knots_m >= -1e-6
    knot_clearance = np.linalg.norm(r.x_knots[:, :3] - [3.0, 0.0, 0.0], axis=1) - 1.0
    assert r.min_clearance_knots_m == pytest.approx(knot_clearance.min(), abs=1e-12)
    # Dense grid: >= 20 samples per knot, includes the knots, reported (typically negative:
    # collocation cuts the corner between knots).
    assert len(r.t_dense) >= DENSE_PER_KNOT * len(r.t_knots)
    assert np.isfinite(r.min_clearance_dense_m)
    assert r.min_clearance_dense_m <= r.min_clearance_knots_m + 1e-9
    assert set(r.dense_max_violation) == {"u1_min", "u1_max", "angular_accel", "speed", "tilt"}
    assert all(np.isfinite(v) and v >= 0 for v in r.dense_max_violation.values())
    if r.min_clearance_dense_m < -1e-6:
        assert not r.success  # the dense check is part of success


def test_cost_is_a_sane_mean_speed(result_ii):
    r = result_ii
    # Path length / T is at least the straight line from the start to the nearest point of the
    # terminal box, 5.75 m / 15 s (6/15 = 0.4 m/s without the box). The dense path satisfies it
    # exactly; the knot (trapezoidal) cost is only an approximation of it, so allow a small margin.
    lower = 5.75 / 15.0
    assert lower - 1e-9 <= r.mean_speed_dense < 1.0
    assert lower - 0.01 <= r.cost < 1.0


def test_unsupported_inputs_are_rejected(mission_ii):
    with pytest.raises(ValueError, match="initial_guess"):
        build_program(mission_ii, initial_guess="straight")
    with pytest.raises(ValueError, match="solver"):
        from quad_drake.baselines.dircol import solve_program

        solve_program(build_program(mission_ii, knots=5), solver="gurobi")
