"""Trajectory optimisation in the output space (chapter 3) on Drake's MathematicalProgram.

Decision variables: the basis coefficients of the flat outputs ``(x, y, z, psi)`` (eq. 3.49), a
``(M+1) × 4`` array (24 numbers for the default 5th-order basis; the thesis's ``λ ∈ R^{4(M+1)}``).
Everything else — states, inputs, constraint values and their gradients — follows analytically
from the flat map (section 3.3) and the basis derivatives, chained by hand (section 4.4.1's
"analytical solution", the fastest exact gradient; see ``planning/gradients.py`` and ``quad-drake report --chapter 3``).

Program (eq. 3.28 with section 3.4–3.5):

* cost eq. 3.48: ``(1/T) ∫ sqrt(P1 xd² + P2 yd² + P3 zd² + ε²) dt`` by the trapezoidal rule on
  the nodes (ε smooths the square root at rest, where it is not differentiable);
* initial state equality ``x̂(0) = x0`` (eq. 3.29) for *any* measured state (all 12 states);
* terminal box ``|p(T) − goal| ≤ 0.25`` (eq. 3.42, linear in the coefficients) and final yaw;
* at every node: input limits, tilt limits, speed limit, optional stability disk, obstacles
  (``quad_drake.planning.constraints``), each tightened by ``margin``.

A solution counts as a success only when the solver converged *and* every constraint holds on a
dense grid (``dense_factor`` × nodes); otherwise the planner adds the violating instants as nodes
and re-solves from the last solution (``max_refinements`` times) before reporting the failure,
naming the violated constraint and where.
"""

from __future__ import annotations

import os
import re
import tempfile
import time
from dataclasses import dataclass, replace

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver, SolverOptions

from quad_drake.flatness import FlatnessSingularityError, flat_to_state_input_jacobian
from quad_drake.planning.bases import make_basis, refit
from quad_drake.planning.constraints import (
    InputLimits,
    ObstacleConstraint,
    TiltLimits,
    mission_constraints,
)
from quad_drake.planning.reference import Reference
from quad_drake.vehicle import DRAGANFLYER_V, G, Vehicle, get_vehicle

SOLVERS = ("snopt", "ipopt")


class PlanningError(ValueError):
    """A planning problem or option that cannot be posed (bad input, not infeasibility)."""


@dataclass(frozen=True)
class PlannerOptions:
    """How the output-space planner parameterises and solves (defaults: the thesis's choices)."""

    basis: str = "laguerre"
    """Basis of section 3.6: ``laguerre`` (default, section 3.6.4), ``chebyshev``, ``taylor``, ``monomial``."""
    order: int = 5
    """Polynomial order M (M+1 coefficients per flat output)."""
    solver: str = "snopt"
    """``snopt`` (default) or ``ipopt``."""
    nodes: int = 12
    """Optimisation nodes, uniform in time including both ends."""
    dense_factor: int = 20
    """The feasibility check uses ``dense_factor × nodes`` uniform points."""
    weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """P1, P2, P3 of eq. 3.48."""
    stability_disk: bool = False
    """Add theta² + phi² ≤ r_s² (eq. 4.13) at the nodes."""
    margin: float = 1e-3
    """Node constraints are tightened to ``g ≤ -margin`` (natural units: m, m/s, rad, m/s²)."""
    obstacle_margin: float = 0.05
    """Obstacle rows are tightened to ``g ≤ -obstacle_margin`` (m): a safety factor (section
    4.2.3: "in reality a factor of safety would be introduced here") that also covers the corner
    a path cuts between nodes (sagitta (v Δt)²/8R ≈ 2 cm for mission ii at 15 nodes)."""
    obstacle_factor: int = 4
    """Obstacle rows use a grid this many times finer than the nodes (cheap: positions only)."""
    dense_tolerance: float = 1e-6
    """Largest constraint value accepted on the dense grid."""
    terminal_rest: bool = False
    """Also require zero velocity and acceleration at T (arrive hovering). The thesis's terminal
    constraint (eq. 3.42) is on position only, which lets plans arrive at speed (1.6 m/s for
    mission ii); a vehicle that must stop at the goal wants this."""
    max_refinements: int = 8
    """Re-solves with extra nodes at dense-grid violations before giving up."""
    speed_smoothing: float = 1e-2
    """ε of the cost's sqrt(v² + ε²) (m/s)."""
    count_iterations: bool = True
    """Report iterations: IPOPT's own count (read from its output file, ~1 ms); for SNOPT, whose
    major-iteration count Drake does not expose, the number of distinct function evaluations."""

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise PlanningError(f"unknown solver {self.solver!r}; known: {', '.join(SOLVERS)}")
        if self.nodes < 4:
            raise PlanningError(f"nodes must be >= 4, got {self.nodes}")
        if self.dense_factor < 1 or self.max_refinements < 0:
            raise PlanningError("dense_factor must be >= 1 and max_refinements >= 0")
        try:
            make_basis(self.basis, self.order)
        except ValueError as err:
            raise PlanningError(str(err)) from None


@dataclass(frozen=True)
class PlanningProblem:
    """What to plan: from ``start`` (any state, docs/conventions.md order) into the goal box in ``duration`` s."""

    start: np.ndarray
    goal: np.ndarray
    duration: float
    constraints: tuple
    tolerance: float = 0.25
    goal_yaw: float = 0.0
    vehicle: Vehicle = DRAGANFLYER_V
    name: str = "plan"
    obstacles: tuple = ()

    def __post_init__(self):
        start = np.asarray(self.start, dtype=float)
        goal = np.asarray(self.goal, dtype=float)
        if start.shape != (12,) or not np.all(np.isfinite(start)):
            raise PlanningError(f"start must be 12 finite numbers, got {self.start!r}")
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise PlanningError(f"goal must be 3 finite numbers, got {self.goal!r}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise PlanningError(f"duration must be > 0 s, got {self.duration!r}")
        if not self.tolerance >= 0:
            raise PlanningError(f"goal tolerance must be >= 0, got {self.tolerance!r}")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goal", goal)

    @classmethod
    def from_mission(cls, mission, stability_disk=False, start=None, duration=None) -> "PlanningProblem":
        """The planning problem of a mission (obstacles known at t = 0)."""
        if mission.goal is None:
            raise PlanningError(f"mission {mission.id!r} has no goal to plan to")
        vehicle = get_vehicle(mission.vehicle)
        constraints = tuple(mission_constraints(mission, vehicle.limits, stability_disk=stability_disk))
        return cls(
            start=mission.start.state() if start is None else start,
            goal=np.array(mission.goal.position),
            duration=mission.duration_s if duration is None else duration,
            constraints=constraints,
            tolerance=mission.goal.tolerance_m,
            goal_yaw=mission.goal.yaw,
            vehicle=vehicle,
            name=mission.id,
            obstacles=tuple(c for c in constraints if hasattr(c, "clearance")),
        )


@dataclass
class PlanResult:
    """The outcome of a solve: a :class:`Reference` and the solve statistics."""

    success: bool
    reference: Reference
    cost: float
    iterations: int | None
    solve_time_s: float
    solver: str
    basis: str
    status: str
    message: str
    worst_violation: float
    worst_constraint: str
    worst_time_s: float
    refinements: int = 0
    nodes: int = 0
    evaluations: int = 0

    @property
    def coefficients(self) -> np.ndarray:
        return self.reference.coefficients


class _Evaluator:
    """States, inputs and their Jacobians w.r.t. the coefficients at the nodes, cached per point.

    ``Jx`` (N, 12, 4(M+1)) and ``Ju`` (N, 4, 4(M+1)) chain the flat map's Jacobian with the
    basis derivatives once per evaluation; every constraint then needs one batched matmul.
    """

    def __init__(self, basis, n_coef, tau):
        self.basis = basis
        self.n_coef = n_coef
        self.tau = np.asarray(tau, dtype=float)
        self._unit = basis.matrices(self.tau, 1.0, 4)  # derivatives w.r.t. tau
        self._key = None
        self.calls = 0
        self.set_duration(1.0)

    def set_duration(self, duration):
        self.duration = float(duration)
        scale = self.duration ** -np.arange(5.0)
        self.B = self._unit * scale[:, None, None]  # (5, N, M+1) time derivatives
        self.t = self.tau * self.duration
        self._key = None

    def sigma(self, a):
        return np.einsum("dnk,kj->djn", self.B, a.reshape(self.n_coef, 4))

    def evaluate(self, a):
        """``(x, u, Jx, Ju)`` at the nodes, or None at a degenerate point (zero thrust, 90° roll)."""
        key = a.tobytes()
        if key != self._key:
            self.calls += 1
            self._key = key
            try:
                x, u, dx, du = flat_to_state_input_jacobian(self.sigma(a), pitch_beyond_90=True)
            except FlatnessSingularityError:
                self._cache = None
            else:
                n = len(self.tau)
                Jx = np.einsum("nidj,dnk->nikj", dx, self.B).reshape(n, 12, -1)
                Ju = np.einsum("nidj,dnk->nikj", du, self.B).reshape(n, 4, -1)
                self._cache = (x, u, Jx, Ju)
        return self._cache


def _autodiff(function, scalar=False):
    """Wrap ``function(a) -> (value, jacobian)`` as a Drake evaluator for floats and AutoDiffXd
    (``scalar``: a cost, which Drake wants as a scalar)."""

    def evaluate(z):
        if z.dtype != object:
            value = function(z)[0]
        else:
            value, jac = function(ExtractValue(z).ravel())
            value = InitializeAutoDiff(value, jac @ ExtractGradient(z))[:, 0]
        return value[0] if scalar else value

    return evaluate


class OutputSpacePlanner:
    """The chapter 3 planner: build once, solve and re-solve (warm start, new start state).

    ``plan = OutputSpacePlanner(problem, options).solve()``; ``replan(start, duration, previous)``
    re-solves from a new measured state reusing the program (MBPC, section 4.1).
    """

    def __init__(self, problem: PlanningProblem, options: PlannerOptions = PlannerOptions()):
        self.problem = problem
        self.options = options
        self.basis = make_basis(options.basis, options.order)
        self.n_coef = self.basis.n_coefficients
        self.start = problem.start.copy()
        self._tau = np.linspace(0.0, 1.0, options.nodes)
        self._build(self._tau)

    # -- program ---------------------------------------------------------------------------------
    def _build(self, tau):
        opts, problem = self.options, self.problem
        self.evaluator = _Evaluator(self.basis, self.n_coef, tau)
        self.evaluator.set_duration(problem.duration)
        self._start_basis = self.basis.matrices(np.zeros(1), 1.0, 4)[:, 0, :]  # (5, M+1) at τ = 0
        points, weights = np.polynomial.legendre.leggauss(max(2 * len(tau), 32))
        self._quad_velocity = self.basis.matrices((points + 1) / 2, 1.0, 1)[1]
        self._quad_weights = weights / 2
        self._end_basis = self.basis.matrices(np.ones(1), 1.0, 0)[0, 0, :]
        n = self.n_coef * 4
        prog = MathematicalProgram()
        self.a = prog.NewContinuousVariables(n, "a")
        prog.AddCost(_autodiff(self._cost, scalar=True), self.a)
        A0, b0 = self._initial_linear_rows()
        self._initial_linear = prog.AddLinearEqualityConstraint(A0, b0, self.a)
        self._bounded, self._general, self._obstacles = split_constraints(problem.constraints)
        # Obstacles need only positions, linear in the coefficients (no flat map): check them on
        # a grid `obstacle_factor` times finer than the nodes, so paths cannot cut corners.
        factor = self.options.obstacle_factor
        self._obstacle_tau = np.union1d(tau, np.linspace(0.0, 1.0, factor * (len(tau) - 1) + 1))
        self._obstacle_B0 = self.basis.matrices(self._obstacle_tau, 1.0, 0)[0]  # (No, M+1)
        lower, upper = self._node_bounds(len(tau))
        self._node_rows = len(lower)
        # One binding for everything evaluated through the flat map at the nodes (fewer
        # Python round trips): the initial roll and pitch rates (equalities), then the limits.
        prog.AddConstraint(_autodiff(self._node_constraints), lower, upper, self.a)
        # Terminal box (eq. 3.42) and final yaw: linear in the coefficients.
        A = np.zeros((4, n))
        for j in range(4):
            A[j, j::4] = self._end_basis
        tol = problem.tolerance
        lower = np.r_[problem.goal - tol, problem.goal_yaw]
        upper = np.r_[problem.goal + tol, problem.goal_yaw]
        prog.AddLinearConstraint(A, lower, upper, self.a)
        if opts.terminal_rest:
            end = self.basis.matrices(np.ones(1), 1.0, 2)[1:, 0, :]  # d/dτ, d²/dτ² at τ = 1
            rest = np.zeros((6, n))
            for order in range(2):
                for j in range(3):
                    rest[3 * order + j, j::4] = end[order]
            prog.AddLinearEqualityConstraint(rest, np.zeros(6), self.a)
        self.prog = prog

    def _cost(self, a):
        """Eq. 3.48 by Gauss–Legendre quadrature (its own points, so the optimiser cannot hide
        speed between the constraint nodes)."""
        opts = self.options
        B1 = self._quad_velocity / self.evaluator.duration  # (Q, M+1) d/dt at the points
        v = (B1 @ a.reshape(self.n_coef, 4)[:, :3]).T  # (3, Q)
        weights = np.asarray(opts.weights)[:, None]
        speed = np.sqrt((weights * v * v).sum(axis=0) + opts.speed_smoothing**2)
        value = float(self._quad_weights @ speed)  # weights sum to 1: the mean over [0, T]
        dv = self._quad_weights * weights * v / speed  # (3, Q)
        grad = np.zeros((self.n_coef, 4))
        grad[:, :3] = B1.T @ dv.T
        return np.array([value]), grad.reshape(1, -1)

    def _initial_linear_rows(self):
        """Eq. 3.29's rows that are linear in the coefficients: position, velocity, yaw, yaw rate
        and the attitude: (phi0, theta0) fix the thrust direction ``q = (-xdd, ydd, g - zdd)``,
        i.e. ``q_x cos θ0 = q_w sin θ0`` and ``q_y cos θ0 cos φ0 = q_w sin φ0`` (eq. 2.31)."""
        x0 = self.start
        scale = self.evaluator.duration ** -np.arange(3.0)
        B = self._start_basis[:3] * scale[:, None]  # (3, M+1): value, d/dt, d²/dt² at t = 0
        n = self.n_coef * 4
        rows, rhs = [], []

        def row(order, output, factor=1.0, into=None):
            r = np.zeros(n) if into is None else into
            r[output::4] += factor * B[order]
            return r

        for j in range(3):
            rows.append(row(0, j)); rhs.append(x0[j])
            rows.append(row(1, j)); rhs.append(x0[3 + j])
        rows.append(row(0, 3)); rhs.append(x0[8])
        rows.append(row(1, 3)); rhs.append(x0[11])
        sf, cf, st, ct = np.sin(x0[6]), np.cos(x0[6]), np.sin(x0[7]), np.cos(x0[7])
        # -xdd cos θ0 - (g - zdd) sin θ0 = 0
        r = row(2, 0, -ct)
        rows.append(row(2, 2, st, into=r)); rhs.append(G * st)
        # ydd cos θ0 cos φ0 - (g - zdd) sin φ0 = 0
        r = row(2, 1, ct * cf)
        rows.append(row(2, 2, sf, into=r)); rhs.append(G * sf)
        return np.array(rows), np.array(rhs)

    def _node_bounds(self, n):
        """Bounds of the node rows: state/input boxes, then ``g <= 0`` rows; all tightened by
        ``margin`` except at the start node (the start state is given and may sit on a boundary,
        like mission iii's ground)."""
        margin = np.where(np.arange(n) == 0, 0.0, self.options.margin)
        lower, upper = [np.zeros(2)], [np.zeros(2)]  # the initial-rate rows
        for _, _, lo, hi in self._bounded:
            lower.append(lo + margin)
            upper.append(hi - margin)
        for c in self._general:
            lower.append(np.full(n * c.size, -np.inf))
            upper.append(-np.repeat(margin, c.size))
        n_obstacle = len(self._obstacle_tau)
        # The start and the end are boundary conditions: a mission may start on the ground or
        # end on a shaft's floor, so they are held to g <= 0 without the safety margin.
        ends = (np.arange(n_obstacle) == 0) | (np.arange(n_obstacle) == n_obstacle - 1)
        obstacle_margin = np.where(ends, 0.0, self.options.obstacle_margin)
        for c in self._obstacles:
            lower.append(np.full(n_obstacle * c.size, -np.inf))
            upper.append(-np.repeat(obstacle_margin, c.size))
        return np.concatenate(lower), np.concatenate(upper)

    def _node_constraints(self, a):
        cached = self.evaluator.evaluate(a)
        if cached is None:  # a degenerate iterate (zero thrust or 90° roll): push back hard
            return np.full(self._node_rows, 1e3), np.zeros((self._node_rows, a.size))
        x, u, Jx, Ju = cached
        values = [x[0, 9:11] - self.start[9:11]]  # eq. 3.29's nonlinear rows (node 0 is t = 0)
        jacobians = [Jx[0, 9:11]]
        for which, index, _, _ in self._bounded:
            values.append((x if which == "x" else u)[:, index])
            jacobians.append((Jx if which == "x" else Ju)[:, index, :])
        for c in self._general:
            g, gx, gu = c.jacobian(x, u)
            jac = gx @ Jx if not c.uses_input else gx @ Jx + gu @ Ju
            values.append(g.ravel())
            jacobians.append(jac.reshape(-1, a.size))
        if self._obstacles:
            B0 = self._obstacle_B0
            positions = np.zeros((len(B0), 12))
            positions[:, :3] = B0 @ a.reshape(self.n_coef, 4)[:, :3]
            for c in self._obstacles:
                g, gx, _ = c.jacobian(positions, None)  # (No, m), (No, m, 12)
                jac = np.zeros((len(B0), c.size, self.n_coef, 4))
                jac[..., :3] = np.einsum("nmj,nk->nmkj", gx[:, :, :3], B0)
                values.append(g.ravel())
                jacobians.append(jac.reshape(-1, a.size))
        return np.concatenate(values), np.vstack(jacobians)

    # -- solving ---------------------------------------------------------------------------------
    def _solver_options(self, print_path):
        options = SolverOptions()
        if self.options.solver == "snopt":
            sid = SnoptSolver().solver_id()
            options.SetOption(sid, "Major feasibility tolerance", 1e-7)
            options.SetOption(sid, "Major optimality tolerance", 1e-4)
            options.SetOption(sid, "Major iterations limit", 500)
            options.SetOption(sid, "Verify level", -1)  # our gradients are tested, not re-checked
        else:
            sid = IpoptSolver().solver_id()
            options.SetOption(sid, "tol", 1e-7)
            options.SetOption(sid, "constr_viol_tol", 1e-7)
            options.SetOption(sid, "print_level", 0)
            options.SetOption(sid, "max_iter", 1000)
            if print_path:
                options.SetOption(sid, "output_file", print_path)
                options.SetOption(sid, "file_print_level", 3)
        return options

    def _solve_once(self, guess):
        solver = SnoptSolver() if self.options.solver == "snopt" else IpoptSolver()
        print_path = None
        if self.options.count_iterations and self.options.solver == "ipopt":
            fd, print_path = tempfile.mkstemp(suffix=f".{self.options.solver}.txt")
            os.close(fd)
        try:
            start = time.perf_counter()
            result = solver.Solve(self.prog, guess, self._solver_options(print_path))
            elapsed = time.perf_counter() - start
            iterations = _read_iterations(print_path) if print_path else self.evaluator.calls
        finally:
            if print_path and os.path.exists(print_path):
                os.unlink(print_path)
        return result, elapsed, iterations

    def solve(self, initial_guess=None) -> PlanResult:
        """Solve from ``initial_guess`` (coefficients (M+1, 4); default all zeros, as the thesis)."""
        blocked = self._goal_blocked()
        if blocked:
            return self._failure(blocked, np.zeros((self.n_coef, 4)))
        guess = self.zero_guess() if initial_guess is None else np.asarray(initial_guess, float).ravel()
        if guess.size != self.n_coef * 4:
            raise PlanningError(f"initial guess must have {self.n_coef * 4} coefficients, got {guess.size}")
        total_time, total_iterations, evaluations = 0.0, 0, 0
        refinements = 0
        fallbacks = [self.zero_guess, self.line_guess]  # tried, per node set, after a failure
        tau = self._tau
        while True:
            self.evaluator.calls = 0
            result, elapsed, iterations = self._solve_once(guess)
            total_time += elapsed
            evaluations += self.evaluator.calls
            if iterations is not None:
                total_iterations += iterations
            coefficients = result.GetSolution(self.a).reshape(self.n_coef, 4)
            reference = Reference(self.basis, coefficients, self.problem.duration)
            worst, name, at = self._dense_check(reference)
            converged = result.is_success()
            if converged and worst <= self.options.dense_tolerance:
                break
            if not converged and fallbacks:
                # A guess (the thesis's zeros, a warm start, the previous node set's solution)
                # can stall in a local infeasibility: retry from the zeros, then from a line.
                guess = fallbacks.pop(0)()
                continue
            if not converged or refinements >= self.options.max_refinements:
                break
            # Corner cut between nodes: add the violating instants as nodes and re-solve warm.
            tau = np.union1d(tau, self._violating_tau(reference, tau))
            self._build(tau)
            guess = coefficients.ravel()
            fallbacks = [self.zero_guess, self.line_guess]
            refinements += 1
        status = _status(result, self.options.solver)
        success = converged and worst <= self.options.dense_tolerance
        if success:
            message = "feasible on the dense grid"
        elif not converged:
            message = f"{self.options.solver} failed ({status}); worst constraint {name} = {worst:.3g} at t = {at:.2f} s"
        else:
            message = f"violates {name} by {worst:.3g} at t = {at:.2f} s between nodes after {refinements} refinements"
        return PlanResult(
            success=success, reference=reference, cost=float(result.get_optimal_cost()),
            iterations=total_iterations if self.options.count_iterations else None,
            solve_time_s=total_time, solver=self.options.solver, basis=self.options.basis,
            status=status, message=message, worst_violation=worst, worst_constraint=name,
            worst_time_s=at, refinements=refinements, nodes=len(tau), evaluations=evaluations,
        )  # fmt: skip

    def zero_guess(self) -> np.ndarray:
        """The thesis's all-zero initial guess (section 3.7.1), with a 1 mm bias on z.

        Exactly zero coefficients put the first iterates on the start–goal line, which runs
        through the centre of mission ii's sphere, where the obstacle's gradient has no sideways
        component; the bias breaks that symmetry towards passing below, as the thesis's plan does.
        """
        guess = np.zeros((self.n_coef, 4))
        guess[:, 2] = 1e-3
        return guess.ravel()

    def line_guess(self) -> np.ndarray:
        """A rest-to-rest straight line from the start to the goal: the fallback guess."""
        return self.guess_through(())

    def guess_through(self, waypoints) -> np.ndarray:
        """Coefficients of a rest-to-rest polyline start → waypoints → goal, equally timed
        (quintic smoothstep per leg) and fitted in this basis by least squares."""
        points = np.vstack([self.start[:3], *np.atleast_2d(np.asarray(waypoints, float)).reshape(-1, 3),
                            self.problem.goal])
        legs = len(points) - 1
        tau = np.linspace(0.0, 1.0, 50 * legs)
        leg = np.minimum((tau * legs).astype(int), legs - 1)
        local = tau * legs - leg
        s = 10 * local**3 - 15 * local**4 + 6 * local**5
        path = np.zeros((len(tau), 4))
        path[:, :3] = points[leg] + s[:, None] * (points[leg + 1] - points[leg])
        path[:, 3] = self.start[8] + tau * (self.problem.goal_yaw - self.start[8])
        B = self.basis.matrices(tau, 1.0, 0)[0]
        return np.linalg.lstsq(B, path, rcond=None)[0].ravel()

    def replan(self, start, duration, previous: PlanResult | None = None, shift: float = 0.0) -> PlanResult:
        """Re-solve from a new measured ``start`` with ``duration`` s left (same program).

        With ``previous``, the initial guess is its trajectory restarted ``shift`` s later
        (re-expressed exactly in the new time window), i.e. a warm start.
        """
        start = np.asarray(start, dtype=float)
        if start.shape != (12,) or not np.all(np.isfinite(start)):
            raise PlanningError(f"start must be 12 finite numbers, got {start!r}")
        if not duration > 0:
            raise PlanningError(f"duration must be > 0 s, got {duration!r}")
        self.start = start
        self.problem = replace(self.problem, start=start, duration=float(duration))
        self.evaluator.set_duration(duration)
        self._initial_linear.evaluator().UpdateCoefficients(*self._initial_linear_rows())
        guess = None
        if previous is not None:
            old = previous.reference
            guess = refit(self.basis, old.coefficients, old.duration, shift, duration)
        return self.solve(guess)

    # -- feasibility -----------------------------------------------------------------------------
    def dense_times(self) -> np.ndarray:
        """The feasibility grid: ``dense_factor`` × nodes points, and at least one per 10 ms."""
        count = max(self.options.dense_factor * self.options.nodes, int(np.ceil(self.problem.duration / 0.01)) + 1)
        return np.linspace(0.0, self.problem.duration, count)

    def _pointwise_worst(self, reference, t):
        """Largest violation over every constraint at each time (and which constraint gives it).

        A constraint whose optimiser row only approximates its geometry (the mineshaft) is
        judged by its exact ``dense_violation`` instead."""
        x, u = reference.states_inputs(t)
        per = np.array([getattr(c, "dense_violation", c.evaluate)(x, u).max(axis=1)
                        for c in self.problem.constraints])
        return per.max(axis=0), per.argmax(axis=0)

    def _dense_check(self, reference):
        """Worst constraint value over the whole plan: on the dense grid, then maximised between
        grid points around its highest local maxima (so a narrow violation cannot hide)."""
        t = self.dense_times()
        if not self.problem.constraints:
            return -np.inf, "", 0.0
        try:
            worst, which = self._pointwise_worst(reference, t)
        except FlatnessSingularityError as err:
            return np.inf, f"flat map ({err.condition})", float(t[err.index])
        # Zoom twice into the five highest local maxima (vectorised sub-grids of 33 points).
        interior = (worst[1:-1] >= worst[:-2]) & (worst[1:-1] >= worst[2:])
        peaks = np.r_[0, np.flatnonzero(interior) + 1, len(t) - 1]
        centres = t[peaks[np.argsort(worst[peaks])[::-1][:5]]]
        half = t[1] - t[0]
        for _ in range(2):
            offsets = np.linspace(-half, half, 33)
            sub = np.clip(centres[:, None] + offsets[None, :], 0.0, self.problem.duration)
            values, _ = self._pointwise_worst(reference, sub.ravel())
            values = values.reshape(sub.shape)
            centres = sub[np.arange(len(sub)), values.argmax(axis=1)]
            half = offsets[1] - offsets[0]
        best = int(np.argmax(values.max(axis=1)))
        best_value, best_time = float(values[best].max()), float(centres[best])
        if worst.max() > best_value:
            best_value, best_time = float(worst.max()), float(t[int(worst.argmax())])
        _, index = self._pointwise_worst(reference, [best_time])
        constraint = self.problem.constraints[int(index[0])]
        x, u = reference.states_inputs([best_time])
        values = getattr(constraint, "dense_violation", constraint.evaluate)(x, u)[0]
        row = constraint.row_names[int(np.argmax(values))]
        return float(best_value), f"{constraint.name}: {row}", float(best_time)

    def _violating_tau(self, reference, tau):
        """New nodes (in τ) for a plan that cuts corners: the midpoint of every node interval
        that holds a violation (mesh bisection) and the worst instant inside it."""
        t = self.dense_times()
        worst, _ = self._pointwise_worst(reference, t)
        bad = t[worst > self.options.dense_tolerance] / self.problem.duration
        interval = np.searchsorted(tau, bad, side="right") - 1
        new = []
        for i in np.unique(np.clip(interval, 0, len(tau) - 2)):
            inside = (interval == i)
            new.append(0.5 * (tau[i] + tau[i + 1]))
            new.append(bad[inside][np.argmax(worst[worst > self.options.dense_tolerance][inside])])
        return np.array(new)

    def _goal_blocked(self) -> str | None:
        """A reason the goal box lies entirely inside an obstacle, else None."""
        half_diagonal = self.problem.tolerance * np.sqrt(3.0)
        for obstacle in self.problem.obstacles:
            clearance = float(obstacle.clearance(self.problem.goal[None, :])[0])
            if clearance < -half_diagonal:
                return f"goal {tuple(self.problem.goal)} ± {self.problem.tolerance} m lies inside {obstacle.name}"
        return None

    def _failure(self, message, coefficients) -> PlanResult:
        return PlanResult(
            success=False, reference=Reference(self.basis, coefficients, self.problem.duration),
            cost=float("nan"), iterations=0, solve_time_s=0.0, solver=self.options.solver,
            basis=self.options.basis, status="not solved", message=message,
            worst_violation=float("inf"), worst_constraint="goal", worst_time_s=self.problem.duration,
        )  # fmt: skip


def split_constraints(constraints):
    """Input and tilt limits become two-sided bounds on u and (phi, theta) rows; obstacles
    (positions only) go to the fine obstacle grid; the rest stay ``g <= 0`` node rows.
    Returns ``([(which, index, lower, upper)], [general constraints], [obstacles])``."""
    bounded, general, obstacles = [], [], []
    for c in constraints:
        if isinstance(c, InputLimits):
            a = c.limits.angular_accel_max
            bounded.append(("u", 0, c.limits.u1_min, c.limits.u1_max))
            bounded += [("u", k, -a, a) for k in (1, 2, 3)]
        elif isinstance(c, TiltLimits):
            bounded += [("x", 6, -c.tilt_max, c.tilt_max), ("x", 7, -c.tilt_max, c.tilt_max)]
        elif isinstance(c, ObstacleConstraint):
            obstacles.append(c)
        else:
            general.append(c)
    return bounded, general, obstacles


def _status(result, solver) -> str:
    details = result.get_solver_details()
    if solver == "snopt":
        return f"{result.get_solution_result().name}, SNOPT info {details.info}"
    return f"{result.get_solution_result().name}, IPOPT {details.ConvertStatusToString()}"


_IPOPT_ITERATIONS = re.compile(r"Number of Iterations\.+:\s+(\d+)")


def _read_iterations(path) -> int | None:
    try:
        with open(path, errors="replace") as f:
            found = _IPOPT_ITERATIONS.findall(f.read())
    except OSError:
        return None
    return int(found[-1]) if found else None
