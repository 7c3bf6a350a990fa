"""Baseline: Drake's general-purpose ``DirectCollocation`` on the output-space planner's problem.

Our own planner (chapter 3) optimises the flat outputs; this module poses the *same* trajectory
problem as a textbook direct-collocation program on the control model of eq. 2.31, so that the
two can be compared (speed, cost, feasibility between the knots). It is meant to be a fair and
competent use of ``pydrake.planning.DirectCollocation``:

- the plant is a C++ :class:`~pydrake.systems.primitives.SymbolicVectorSystem` (no Python
  callbacks in the collocation constraints: Drake evaluates it and its AutoDiff gradients in C++);
- bounds are ``BoundingBoxConstraint`` s, the speed limit and the sphere are
  ``QuadraticConstraint`` s (analytic gradients, no symbolic parsing at solve time);
- SNOPT (default) or IPOPT with their default tolerances and Drake's default options;
- a dynamically inconsistent but obstacle-free initial guess (see below).

Formulation (thesis section 3.4, eq. 3.42, 3.48):

- fixed total time ``T = mission.duration_s``: every time step is ``T / (knots - 1)``
  (``minimum_time_step == maximum_time_step``: DirectCollocation keeps the steps as decision
  variables pinned by equal bounds, which SNOPT and IPOPT treat as fixed);
- initial state equality (``mission.start.state()``); final position inside the terminal box
  ``goal ± tolerance_m`` on each axis (eq. 3.42); final velocity, attitude and yaw free
  (optionally ``terminal_yaw``) — the constraints of the output-space planner;
- at every knot: ``u1_min <= u1 <= u1_max``, ``|u2|, |u3|, |u4| <= angular_accel_max``,
  ``|phi|, |theta| <= tilt_bound`` (89.9° by default, just inside the vehicle's 90° so the
  formulation stays off the singularity of the flat map), ``|v|^2 <= speed_max^2`` and, per
  sphere, ``|p - c|^2 >= R^2`` (the standard way to put an obstacle in a collocation program);
- running cost ``sqrt(xd^2 + yd^2 + zd^2 + eps^2) / T`` integrated by
  ``DirectCollocation.AddRunningCost`` (trapezoidal on the knots): the mean speed of eq. 3.48,
  i.e. path length / T; ``eps = 1e-3`` m/s keeps the gradient finite at rest (bias <= eps).
  Caveat, measured on mission ii: the trapezoid sees the knots only, and with first-order-hold
  thrust SNOPT alternates ``u1`` between knots so the knot velocities are ~0 while the
  Hermite-Simpson state moves in between (e.g. a 9 cm vertical bounce every 0.5 s): the
  knot cost (0.390 m/s at 31 knots) is then below the true path length / T of the result
  (``mean_speed_dense``, 0.517 m/s). ``cost_rule="simpson"`` adds the collocation point's speed
  (Simpson's rule on the same Hermite interpolant, via ``prog.AddCost``), which removes that
  exploit (cost = dense mean speed to 1e-4); the default stays ``"trapezoid"``, the standard
  ``AddRunningCost``. Compare planners by ``mean_speed_dense``, never by the knot cost alone;
- first-order-hold inputs and cubic-Hermite states between knots (DirectCollocation's default).

Initial guess. ``"line"`` (default, used by the benchmark): the position goes in straight lines at
constant speed from the start to a waypoint 1.5 m above the first sphere's centre (0.5 m above its
top, z down) and on to the goal, reached at ``T/2`` and ``T``; velocities are the slopes of those
lines, angles and rates zero, inputs hover ``u = (g, 0, 0, 0)``. It respects every knot constraint
except the dynamics (the velocity jumps at the waypoint). A plain straight line from start to goal
would run through the sphere's centre, where the gradient of ``|p - c|^2`` vanishes: that would be
an unfair handicap, not a competent use. ``"zeros"`` is the all-zero guess the thesis uses for its
own method (section 3.7.1; it puts u1 = 0 below its bound). ``"line"`` is the fairer baseline: it
is the kind of guess any practitioner would give DirectCollocation, and it is the more reliable
one (on mission ii the zero guess converges at 31 knots but hits SNOPT's iteration limit at 61).
Missions without spheres use the straight line from start to goal.

What is judged. The solver's verdict covers the knots only. :func:`solve_program` also samples
the reconstructed trajectories on a dense grid (>= 20 samples per knot) and reports the sphere
clearance there and the largest violation of the input, speed and tilt limits. ``success`` needs
both. Collocation cuts corners between knots, and here not slightly: eq. 3.48 does not depend on
the timing, so the optimum flies the whole detour in a few intervals and the chord between two
knots runs through the sphere (mission ii: -0.22 m at 31 knots, -0.02 m at 61).

Wind is not modelled here (the planner plans in still air; the thesis's missions treat wind as a
disturbance for the tracking loop). Only spheres known at the start (``appears_at_s <= 0``) are
obstacles; any other obstacle known at the start raises ``NotImplementedError``.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.planning import DirectCollocation
from pydrake.solvers import (
    BoundingBoxConstraint,
    CommonSolverOption,
    IpoptSolver,
    MathematicalProgram,
    QuadraticConstraint,
    SnoptSolver,
    SolverOptions,
)
from pydrake.symbolic import Variable, cos, sin, sqrt
from pydrake.systems.primitives import SymbolicVectorSystem
from pydrake.trajectories import PiecewisePolynomial

from quad_drake.vehicle import DRAGANFLYER_V, G, Vehicle

SPEED_EPS = 1e-3
"""Smoothing of the speed in the running cost, m/s: ``sqrt(|v|^2 + eps^2)``."""
TILT_BOUND_DEG = 89.9
"""Default bound on |phi| and |theta| in degrees: just inside the vehicle's 90° limit."""
WAYPOINT_HEIGHT_M = 1.5
"""The "line" guess passes this far above (``-z``) the first sphere's centre, m."""
DENSE_PER_KNOT = 20
"""The dense check samples at least this many points per knot."""
DENSE_TOL = 1e-6
"""Tolerance of the dense check: limits (their units) and clearance (m)."""
SOLVERS = ("snopt", "ipopt")
INITIAL_GUESSES = ("line", "zeros")
COST_RULES = ("trapezoid", "simpson")


# --------------------------------------------------------------------------------------------
# The plant


def symbolic_control_model(g: float = G) -> SymbolicVectorSystem:
    """Eq. 2.31 (no wind) as a C++ ``SymbolicVectorSystem``: input ``u`` (4), output the state.

    State ``[x, y, z, xd, yd, zd, phi, theta, psi, phid, thetad, psid]``, input
    ``[u1, u2, u3, u4]`` (docs/conventions.md). ``xdd = -u1 sin(theta) cos(phi)``, ``ydd = u1 sin(phi)``,
    ``zdd = g - u1 cos(theta) cos(phi)``, ``phi_dd = u2``, ``theta_dd = u3``, ``psi_dd = u4``.
    """
    names = ("x", "y", "z", "xd", "yd", "zd", "phi", "theta", "psi", "phid", "thetad", "psid")
    x = np.array([Variable(n) for n in names])
    u = np.array([Variable(n) for n in ("u1", "u2", "u3", "u4")])
    phi, theta = x[6], x[7]
    f = np.array([
        x[3], x[4], x[5],
        -u[0] * sin(theta) * cos(phi), u[0] * sin(phi), g - u[0] * cos(theta) * cos(phi),
        x[9], x[10], x[11],
        u[1], u[2], u[3],
    ])  # fmt: skip
    return SymbolicVectorSystem(state=x, input=u, dynamics=f, output=x)


def _spheres(mission):
    spheres = []
    for obstacle in mission.obstacles:
        if getattr(obstacle, "appears_at_s", 0.0) > 0.0:
            continue  # detected during the flight: not part of the static planning problem
        if obstacle.kind != "sphere":
            raise NotImplementedError(
                f"mission {mission.id}: dircol baseline supports sphere obstacles only, "
                f"not {obstacle.kind!r} ({obstacle.name})"
            )
        spheres.append(obstacle)
    return spheres


# --------------------------------------------------------------------------------------------
# Building the program


@dataclass
class DirColProgram:
    """A built (not yet solved) direct-collocation program; :func:`solve_program` solves it."""

    mission_id: str
    knots: int
    duration_s: float
    initial_guess: str
    dircol: DirectCollocation
    prog: MathematicalProgram
    system: SymbolicVectorSystem
    context: object
    spheres: list
    """The sphere obstacles constrained (mission objects with ``.centre``, ``.radius``)."""
    vehicle: Vehicle
    tilt_bound_rad: float
    goal: np.ndarray
    tolerance_m: float
    x0: np.ndarray
    build_time_s: float


def _line_guess(x0, goal, spheres, T, g):
    p0 = np.asarray(x0[:3], dtype=float)
    if spheres:
        c = np.asarray(spheres[0].centre, dtype=float)
        waypoints = [p0, c + np.array([0.0, 0.0, -WAYPOINT_HEIGHT_M]), goal]
        times = [0.0, T / 2, T]
    else:
        waypoints, times = [p0, goal], [0.0, T]
    # Breaks doubled at the waypoint so the velocity can jump there.
    breaks, states = [], []
    for k in range(len(waypoints) - 1):
        v = (waypoints[k + 1] - waypoints[k]) / (times[k + 1] - times[k])
        for t, p in ((times[k], waypoints[k]), (times[k + 1], waypoints[k + 1])):
            s = np.zeros(12)
            s[:3], s[3:6] = p, v
            breaks.append(t + (1e-9 if (k > 0 and t == times[k]) else 0.0))
            states.append(s)
    x_traj = PiecewisePolynomial.FirstOrderHold(breaks, np.array(states).T)
    u_traj = PiecewisePolynomial.ZeroOrderHold([0.0, T], np.tile([[g], [0.0], [0.0], [0.0]], 2))
    return u_traj, x_traj


def _speed(v):
    return sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2 + SPEED_EPS**2)


def _add_simpson_speed_cost(dircol, knots, h, T, g):
    """Simpson's rule on the speed, using the collocation point's velocity.

    On each interval the Hermite state at the midpoint is ``(x_k + x_k1)/2 + h/8 (f_k - f_k1)``,
    so its velocity is ``(v_k + v_k1)/2 + h/8 (a_k - a_k1)`` with ``a`` the accelerations of
    eq. 2.31 at the knots. The interval cost is ``h/6 (s_k + 4 s_mid + s_k1) / T``.
    """

    def accel(xk, uk):
        phi, theta, u1 = xk[6], xk[7], uk[0]
        st, ct, sf, cf = sin(theta), cos(theta), sin(phi), cos(phi)
        return np.array([-u1 * st * cf, u1 * sf, g - u1 * ct * cf])

    prog = dircol.prog()
    for k in range(knots - 1):
        xa, xb = dircol.state(k), dircol.state(k + 1)
        ua, ub = dircol.input(k), dircol.input(k + 1)
        v_mid = (xa[3:6] + xb[3:6]) / 2 + h / 8 * (accel(xa, ua) - accel(xb, ub))
        prog.AddCost(h / 6 * (_speed(xa[3:6]) + 4 * _speed(v_mid) + _speed(xb[3:6])) / T)


def build_program(
    mission,
    knots: int = 31,
    initial_guess: str = "line",
    vehicle: Vehicle = DRAGANFLYER_V,
    tilt_bound_deg: float = TILT_BOUND_DEG,
    terminal_yaw: float | None = None,
    cost_rule: str = "trapezoid",
    g: float = G,
) -> DirColProgram:
    """Build the DirectCollocation program of the module docstring for ``mission``.

    ``terminal_yaw``: None leaves the final yaw free; a number (rad) fixes it.
    ``cost_rule``: ``"trapezoid"`` (``AddRunningCost``, knots only) or ``"simpson"`` (also the
    speed at each interval's collocation point; see the module docstring).
    """
    if cost_rule not in COST_RULES:
        raise ValueError(f"cost_rule must be one of {COST_RULES}, got {cost_rule!r}")
    if knots < 3:
        raise ValueError(f"knots must be >= 3, got {knots}")
    if initial_guess not in INITIAL_GUESSES:
        raise ValueError(f"initial_guess must be one of {INITIAL_GUESSES}, got {initial_guess!r}")
    if mission.goal is None:
        raise ValueError(f"mission {mission.id} has no goal")
    t_start = time.perf_counter()
    limits = vehicle.limits
    T = float(mission.duration_s)
    h = T / (knots - 1)
    spheres = _spheres(mission)
    x0 = np.asarray(mission.start.state(), dtype=float)
    goal = np.asarray(mission.goal.position, dtype=float)
    tol = float(mission.goal.tolerance_m)
    tilt = math.radians(min(tilt_bound_deg, math.degrees(limits.tilt_max)))

    system = symbolic_control_model(g)
    context = system.CreateDefaultContext()
    dircol = DirectCollocation(system, context, knots, h, h)
    prog = dircol.prog()
    x, u = dircol.state(), dircol.input()

    # Boundary conditions.
    prog.AddBoundingBoxConstraint(x0, x0, dircol.initial_state())
    xf = dircol.final_state()
    prog.AddBoundingBoxConstraint(goal - tol, goal + tol, xf[:3])
    if terminal_yaw is not None:
        prog.AddBoundingBoxConstraint(terminal_yaw, terminal_yaw, xf[8])

    # Knot constraints.
    a = limits.angular_accel_max
    dircol.AddConstraintToAllKnotPoints(
        BoundingBoxConstraint([limits.u1_min, -a, -a, -a], [limits.u1_max, a, a, a]), u
    )
    dircol.AddConstraintToAllKnotPoints(BoundingBoxConstraint([-tilt] * 2, [tilt] * 2), x[6:8])
    speed = QuadraticConstraint(2.0 * np.eye(3), np.zeros(3), -np.inf, limits.speed_max**2)
    dircol.AddConstraintToAllKnotPoints(speed, x[3:6])
    for s in spheres:
        c = np.asarray(s.centre, dtype=float)
        # |p - c|^2 >= R^2  as  0.5 p'(2I)p - 2c'p >= R^2 - c'c
        sphere = QuadraticConstraint(2.0 * np.eye(3), -2.0 * c, s.radius**2 - c @ c, np.inf)
        dircol.AddConstraintToAllKnotPoints(sphere, x[:3])

    # Cost: mean speed (eq. 3.48), the integral of the speed over T.
    if cost_rule == "trapezoid":
        dircol.AddRunningCost(sqrt(x[3] ** 2 + x[4] ** 2 + x[5] ** 2 + SPEED_EPS**2) / T)
    else:
        _add_simpson_speed_cost(dircol, knots, h, T, g)

    if initial_guess == "line":
        u_traj, x_traj = _line_guess(x0, goal, spheres, T, g)
        dircol.SetInitialTrajectory(u_traj, x_traj)
    else:
        prog.SetInitialGuessForAllVariables(np.zeros(prog.num_vars()))

    return DirColProgram(
        mission_id=mission.id, knots=knots, duration_s=T, initial_guess=initial_guess,
        dircol=dircol, prog=prog, system=system, context=context, spheres=spheres,
        vehicle=vehicle, tilt_bound_rad=tilt, goal=goal, tolerance_m=tol, x0=x0,
        build_time_s=time.perf_counter() - t_start,
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# Solving and judging


@dataclass
class DirColResult:
    """Outcome of one DirectCollocation solve, judged at the knots and on a dense grid."""

    success: bool
    """``solver_success`` and the dense check passed (clearance and limits within ``DENSE_TOL``)."""
    solver_success: bool
    """The solver reported an optimal (locally) solution."""
    solver: str
    solution_result: str
    """Drake's ``SolutionResult`` name."""
    solver_status: int | None
    """SNOPT ``info`` code or IPOPT ``status``."""
    solve_time_s: float
    """Wall time of ``Solve`` only (not building, not the dense check)."""
    build_time_s: float
    cost: float
    """Optimal cost: trapezoidal mean speed on the knots, m/s (eq. 3.48)."""
    iterations: int | None
    """SNOPT major iterations or IPOPT iterations (parsed from the solver's print file)."""
    knots: int
    initial_guess: str
    t_knots: np.ndarray
    """(knots,) s."""
    x_knots: np.ndarray
    """(knots, 12) state at the knots."""
    u_knots: np.ndarray
    """(knots, 4) input at the knots."""
    t_dense: np.ndarray
    """(n_dense,) dense grid, includes the knots, n_dense >= 20 * knots."""
    x_dense: np.ndarray
    """(n_dense, 12) ``ReconstructStateTrajectory`` (cubic Hermite) on the dense grid."""
    u_dense: np.ndarray
    """(n_dense, 4) ``ReconstructInputTrajectory`` (first-order hold) on the dense grid."""
    min_clearance_knots_m: float
    """min over knots and spheres of ``|p - c| - R`` (inf without spheres), m."""
    min_clearance_dense_m: float
    """Same on the dense grid: collocation cuts corners between knots, m."""
    clearance_by_sphere: dict = field(default_factory=dict)
    """``{sphere name: (min at knots, min on the dense grid)}``, m."""
    dense_max_violation: dict = field(default_factory=dict)
    """Largest violation (>= 0, in the limit's unit) on the dense grid of ``u1_min``, ``u1_max``,
    ``angular_accel`` (rad/s^2), ``speed`` (m/s), ``tilt`` (rad, against the enforced bound)."""
    dense_dynamics_residual: float = float("nan")
    """max over the dense grid of |d/dt x_hermite - f(x, u)| (informative; zero at the knots and
    collocation points only)."""
    mean_speed_dense: float = float("nan")
    """Path length of the dense reconstruction / T, m/s (the exact eq. 3.48 of the result)."""
    final_position_error: np.ndarray | None = None
    """Final position - goal, m (each |.| <= tolerance when feasible)."""

    def summary(self) -> str:
        return (
            f"dircol {self.solver} knots={self.knots} guess={self.initial_guess}: "
            f"{self.solution_result} success={self.success} solve={self.solve_time_s:.3f}s "
            f"iters={self.iterations} cost={self.cost:.4f} m/s (dense {self.mean_speed_dense:.4f}) "
            f"clearance knots={self.min_clearance_knots_m:.2e} m "
            f"dense={self.min_clearance_dense_m:.2e} m "
            f"violations={ {k: float(f'{v:.2e}') for k, v in self.dense_max_violation.items()} }"
        )


def _solver(name: str):
    if name not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {name!r}")
    solver = SnoptSolver() if name == "snopt" else IpoptSolver()
    if not solver.available() or not solver.enabled():
        raise RuntimeError(f"{name} is not available in this pydrake build")
    return solver


def _solver_options(name: str, print_file: str | None, options: dict | None) -> SolverOptions:
    solver_options = SolverOptions()
    if print_file is not None:
        solver_options.SetOption(CommonSolverOption.kPrintFileName, print_file)
    solver_id = SnoptSolver.id() if name == "snopt" else IpoptSolver.id()
    for key, value in (options or {}).items():
        solver_options.SetOption(solver_id, key, value)
    return solver_options


def _parse_iterations(name: str, print_file: str) -> int | None:
    try:
        with open(print_file, errors="replace") as fh:
            text = fh.read()
    except OSError:
        return None
    if name == "snopt":
        pattern = r"No\. of major iterations\s+(\d+)"
    else:
        pattern = r"Number of Iterations\.*:\s*(\d+)"
    found = re.findall(pattern, text)
    return int(found[-1]) if found else None


def _clearance(spheres, p):
    out = {}
    for s in spheres:
        out[s.name] = np.linalg.norm(p - np.asarray(s.centre, dtype=float), axis=-1) - s.radius
    return out


def _derivatives(x, u, g=G):
    """Eq. 2.31 on arrays (..., 12), (..., 4)."""
    phi, theta = x[..., 6], x[..., 7]
    u1 = u[..., 0]
    return np.stack([
        x[..., 3], x[..., 4], x[..., 5],
        -u1 * np.sin(theta) * np.cos(phi), u1 * np.sin(phi), g - u1 * np.cos(theta) * np.cos(phi),
        x[..., 9], x[..., 10], x[..., 11],
        u[..., 1], u[..., 2], u[..., 3],
    ], axis=-1)  # fmt: skip


def solve_program(
    program: DirColProgram,
    solver: str = "snopt",
    options: dict | None = None,
    record_iterations: bool = True,
    dense_per_knot: int = DENSE_PER_KNOT,
    dense_tol: float = DENSE_TOL,
    g: float = G,
) -> DirColResult:
    """Solve a built program and judge the result on a dense grid.

    ``options``: solver-specific options (e.g. ``{"Major iterations limit": 500}`` for SNOPT,
    ``{"max_iter": 500}`` for IPOPT); Drake's defaults otherwise. ``record_iterations`` makes the
    solver write a print file to count iterations (the benchmark switches it off).
    """
    drake_solver = _solver(solver)
    tmpdir = tempfile.mkdtemp(prefix="dircol_") if record_iterations else None
    print_file = os.path.join(tmpdir, f"{solver}.out") if tmpdir else None
    solver_options = _solver_options(solver, print_file, options)
    prog, dircol = program.prog, program.dircol
    try:
        t0 = time.perf_counter()
        result = drake_solver.Solve(prog, None, solver_options)
        solve_time = time.perf_counter() - t0
        iterations = _parse_iterations(solver, print_file) if print_file else None
    finally:
        if tmpdir:
            shutil.rmtree(tmpdir, ignore_errors=True)

    details = result.get_solver_details()
    status = getattr(details, "info", getattr(details, "status", None))
    limits = program.vehicle.limits
    T = program.duration_s
    t_knots = np.asarray(dircol.GetSampleTimes(result), dtype=float)
    x_knots = np.asarray(dircol.GetStateSamples(result), dtype=float).T
    u_knots = np.asarray(dircol.GetInputSamples(result), dtype=float).T
    x_traj = dircol.ReconstructStateTrajectory(result)
    u_traj = dircol.ReconstructInputTrajectory(result)
    per = max(2, math.ceil((dense_per_knot * program.knots - 1) / (program.knots - 1)))
    n_dense = per * (program.knots - 1) + 1
    t_dense = np.linspace(t_knots[0], t_knots[-1], n_dense)
    x_dense = np.asarray(x_traj.vector_values(t_dense), dtype=float).T
    u_dense = np.asarray(u_traj.vector_values(t_dense), dtype=float).T
    xdot_dense = np.asarray(x_traj.MakeDerivative(1).vector_values(t_dense), dtype=float).T

    c_knots = _clearance(program.spheres, x_knots[:, :3])
    c_dense = _clearance(program.spheres, x_dense[:, :3])
    clearance_by_sphere = {k: (float(c_knots[k].min()), float(c_dense[k].min())) for k in c_knots}
    min_knots = min((v[0] for v in clearance_by_sphere.values()), default=math.inf)
    min_dense = min((v[1] for v in clearance_by_sphere.values()), default=math.inf)

    speed = np.linalg.norm(x_dense[:, 3:6], axis=1)
    violation = {
        "u1_min": float(max(0.0, np.max(limits.u1_min - u_dense[:, 0]))),
        "u1_max": float(max(0.0, np.max(u_dense[:, 0] - limits.u1_max))),
        "angular_accel": float(max(0.0, np.max(np.abs(u_dense[:, 1:]) - limits.angular_accel_max))),
        "speed": float(max(0.0, np.max(speed - limits.speed_max))),
        "tilt": float(max(0.0, np.max(np.abs(x_dense[:, 6:8]) - program.tilt_bound_rad))),
    }
    residual = float(np.max(np.abs(xdot_dense - _derivatives(x_dense, u_dense, g))))
    path_length = float(np.sum(np.linalg.norm(np.diff(x_dense[:, :3], axis=0), axis=1)))

    solver_success = bool(result.is_success())
    dense_ok = min_dense >= -dense_tol and max(violation.values()) <= dense_tol
    return DirColResult(
        success=solver_success and dense_ok,
        solver_success=solver_success,
        solver=solver,
        solution_result=result.get_solution_result().name,
        solver_status=None if status is None else int(status),
        solve_time_s=solve_time,
        build_time_s=program.build_time_s,
        cost=float(result.get_optimal_cost()),
        iterations=iterations,
        knots=program.knots,
        initial_guess=program.initial_guess,
        t_knots=t_knots, x_knots=x_knots, u_knots=u_knots,
        t_dense=t_dense, x_dense=x_dense, u_dense=u_dense,
        min_clearance_knots_m=float(min_knots),
        min_clearance_dense_m=float(min_dense),
        clearance_by_sphere=clearance_by_sphere,
        dense_max_violation=violation,
        dense_dynamics_residual=residual,
        mean_speed_dense=path_length / T,
        final_position_error=x_knots[-1, :3] - program.goal,
    )  # fmt: skip


def solve_dircol(
    mission,
    knots: int = 31,
    solver: str = "snopt",
    initial_guess: str = "line",
    options: dict | None = None,
    **build_kwargs,
) -> DirColResult:
    """Build and solve the DirectCollocation baseline for ``mission`` (see module docstring).

    ``build_kwargs`` go to :func:`build_program` (``vehicle``, ``tilt_bound_deg``,
    ``terminal_yaw``, ``cost_rule``); ``options`` to the solver.
    """
    program = build_program(mission, knots=knots, initial_guess=initial_guess, **build_kwargs)
    return solve_program(program, solver=solver, options=options)
