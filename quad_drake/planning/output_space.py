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

The program goes to SNOPT/IPOPT through :class:`~quad_drake.planning.program.NonlinearProgram`
and the solve loop of :mod:`quad_drake.planning.solve` (guess, fallbacks, the one dense check of
:mod:`quad_drake.planning.feasibility`, node refinement at its violations). This module holds the
transcription (coefficients → flat outputs → states, inputs and rows) and the guesses.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from quad_drake.flatness import FlatnessSingularityError, flat_to_state_input_jacobian
from quad_drake.limits import (
    COST_WEIGHT,
    GRID_FACTOR,
    ITERATIONS,
    NODE_MARGIN,
    NODES,
    OBSTACLE_MARGIN,
    ORDER,
    REFINEMENTS,
    SPEED_SMOOTHING,
)
from quad_drake.planning.bases import make_basis, refit
from quad_drake.planning.constraints import Violation, clear_goal, split_constraints, xu_column
from quad_drake.planning.feasibility import TOLERANCE, dense_samples, worst_per_point
from quad_drake.planning.problem import PlanningError, PlanningProblem
from quad_drake.planning.program import SOLVERS, NonlinearProgram, SolverSettings
from quad_drake.planning.reference import Reference
from quad_drake.planning.result import PlanResult
from quad_drake.planning.rows import RowBlocks
from quad_drake.planning.solve import solve_loop, time_left
from quad_drake.schema import flag, integer, number, numbers_of
from quad_drake.vehicle import G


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
    weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """P1, P2, P3 of eq. 3.48."""
    stability_disk: bool = False
    """Add theta² + phi² ≤ r_s² (eq. 4.13) to the problem's constraints (nodes and dense check)."""
    margin: float = 1e-3
    """Node constraints are tightened to ``g ≤ -margin`` (natural units: m, m/s, rad, m/s²)."""
    obstacle_margin: float = 0.05
    """Obstacle rows are tightened to ``g ≤ -obstacle_margin`` (m): a safety factor (section
    4.2.3: "in reality a factor of safety would be introduced here") that also covers the corner
    a path cuts between nodes (sagitta (v Δt)²/8R ≈ 2 cm for mission ii at 15 nodes)."""
    obstacle_factor: int = 4
    """Obstacle rows use a grid this many times finer than the nodes (cheap: positions only)."""
    terminal_rest: bool = False
    """Also require zero velocity and acceleration at T (arrive hovering). The thesis's terminal
    constraint (eq. 3.42) is on position only, which lets plans arrive at speed (1.6 m/s for
    mission ii); a vehicle that must stop at the goal wants this."""
    max_refinements: int = 8
    """Re-solves with extra nodes at dense-grid violations before giving up."""
    major_iterations: int = 500
    """SNOPT's major-iteration limit per solve (IPOPT gets twice as many)."""
    retries: bool = True
    """After a solver failure, resume once from its last iterate and try the fallback guesses
    (an MBPC tick has no time for them: it flies its last plan instead)."""
    speed_smoothing: float = 1e-2
    """ε of the cost's sqrt(v² + ε²) (m/s)."""
    count_iterations: bool = True
    """Report IPOPT's own iteration count (read from its output file, ~1 ms)."""

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise PlanningError(f"unknown solver {self.solver!r}; known: {', '.join(SOLVERS)}")
        for name, bounds in (("order", ORDER), ("nodes", NODES), ("obstacle_factor", GRID_FACTOR),
                             ("max_refinements", REFINEMENTS), ("major_iterations", ITERATIONS)):
            integer(getattr(self, name), name, bounds, PlanningError)
        for name, bounds in (("margin", NODE_MARGIN), ("obstacle_margin", OBSTACLE_MARGIN),
                             ("speed_smoothing", SPEED_SMOOTHING)):
            number(getattr(self, name), name, bounds, PlanningError)
        numbers_of(self.weights, "weights", 3, COST_WEIGHT, PlanningError)
        for name in ("stability_disk", "terminal_rest", "retries", "count_iterations"):
            flag(getattr(self, name), name, PlanningError)
        try:
            make_basis(self.basis, self.order)
        except ValueError as err:
            raise PlanningError(str(err)) from None

    @property
    def settings(self) -> SolverSettings:
        return SolverSettings(self.solver, major_iterations=self.major_iterations,
                              count_iterations=self.count_iterations)


@dataclass
class OutputSpaceResult(PlanResult):
    """A :class:`~quad_drake.planning.result.PlanResult` whose reference is a basis polynomial."""

    basis: str = "laguerre"
    tau: tuple = ()
    """The nodes it was solved on (fractions of its duration): a re-plan warm-started from it
    starts on them (:meth:`OutputSpacePlanner.restart`)."""

    @property
    def coefficients(self) -> np.ndarray:
        return self.reference.coefficients


class _Evaluator:
    """States, inputs and their Jacobians w.r.t. the coefficients at the nodes, cached per point.

    ``J`` (N, 16, 4(M+1)) stacks ``dx/da`` and ``du/da``: the flat map's Jacobian times
    ``d sigma / da`` (constant per node set and duration), one batched matmul per evaluation;
    every constraint then needs one more.
    """

    def __init__(self, basis, n_coef, tau):
        self.basis = basis
        self.n_coef = n_coef
        self.tau = np.asarray(tau, dtype=float)
        self._unit = basis.matrices(self.tau, 1.0, 4)  # derivatives w.r.t. tau
        # d sigma[d, j](t_n) / d a[k, j'] = B[d, n, k] δ(j, j'), as (N, 5·4, (M+1)·4), at T = 1
        self._unit_dsigma = np.einsum("dnk,ij->ndikj", self._unit, np.eye(4)).reshape(len(self.tau), 20, -1)
        self._key = None
        self.calls = 0
        self.set_duration(1.0)

    def set_duration(self, duration):
        self.duration = float(duration)
        scale = self.duration ** -np.arange(5.0)
        self.B = self._unit * scale[:, None, None]  # (5, N, M+1) time derivatives
        self.t = self.tau * self.duration
        self._dsigma = self._unit_dsigma * np.repeat(scale, 4)[:, None]
        self._key = None

    def sigma(self, a):
        return (self.B @ a.reshape(self.n_coef, 4)).transpose(0, 2, 1)

    def evaluate(self, a):
        """``(x, u, J)`` at the nodes, or None at a degenerate point (zero thrust, 90° roll)."""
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
                J = np.concatenate([dx.reshape(n, 12, 20), du.reshape(n, 4, 20)], axis=1) @ self._dsigma
                self._cache = (x, u, J)
        return self._cache


@cache
def _unit_grid(points: int) -> np.ndarray:
    """``linspace(0, 1, points)``, read-only (a re-plan's :meth:`OutputSpacePlanner.pushed_clear`)."""
    grid = np.linspace(0.0, 1.0, points)
    grid.setflags(write=False)
    return grid


@cache
def _gauss_legendre(points: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre points and weights on [-1, 1] (read-only; numpy's ``leggauss`` takes
    0.3 ms, a node refinement builds the program again)."""
    x, w = np.polynomial.legendre.leggauss(points)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


class OutputSpacePlanner:
    """The chapter 3 planner: build once, solve and re-solve (warm start, new start state).

    ``plan = OutputSpacePlanner(problem, options).solve()``; ``replan(state, t_now, previous)``
    re-solves from a measured state reusing the program (MBPC, section 4.1). Implements
    :class:`~quad_drake.planning.solve.Planner`.
    """

    def __init__(self, problem: PlanningProblem, options: PlannerOptions = PlannerOptions()):
        self.problem = problem.with_stability_disk() if options.stability_disk else problem
        self.original = self.problem
        """The problem as built: re-plans keep its goal and its arrival instant (eq. 4.2)."""
        self.options = options
        self.basis = make_basis(options.basis, options.order)
        self.n_coef = self.basis.n_coefficients
        self._weights = np.asarray(options.weights, dtype=float)
        self._weights.setflags(write=False)
        self._bounded, self._general, self._obstacles = split_constraints(self.problem.constraints)
        self._bounded_index = [xu_column(which, index) for which, index, _, _ in self._bounded]
        self._names = ([f"limit {k}: {which}[{index}]" for k, (which, index, _, _) in enumerate(self._bounded)],
                       [f"general {k}" for k in range(len(self._general))],
                       [f"obstacle {k}" for k in range(len(self._obstacles))])
        """The row blocks' names (:meth:`_node_blocks`): limits, general constraints, obstacles."""
        self._base_tau = np.linspace(0.0, 1.0, options.nodes)
        self._build(self._base_tau)

    @property
    def nodes(self) -> int:
        return len(self._tau)

    @property
    def tau(self) -> tuple:
        """The current nodes (fractions of the duration)."""
        return tuple(self._tau.tolist())

    # -- program ---------------------------------------------------------------------------------
    def _build(self, tau):
        """The program on the nodes ``tau`` (fractions of the duration)."""
        opts, problem = self.options, self.problem
        self._tau = np.asarray(tau, dtype=float)
        self.evaluator = _Evaluator(self.basis, self.n_coef, tau)
        self.evaluator.set_duration(problem.duration)
        self._start_basis = self.basis.matrices(np.zeros(1), 1.0, 4)[:, 0, :]  # (5, M+1) at τ = 0
        points, weights = _gauss_legendre(max(2 * len(tau), 32))
        self._quad_velocity = self.basis.matrices((points + 1) / 2, 1.0, 1)[1]
        self._quad_weights = weights / 2
        # B1[q, k] B1[q, l] at unit duration (Q, (M+1)²): the Hessian's blocks in one matmul
        self._quad_outer = (self._quad_velocity[:, :, None] * self._quad_velocity[:, None, :]).reshape(len(points), -1)
        self._end_basis = self.basis.matrices(np.ones(1), 1.0, 0)[0, 0, :]
        n = self.n_coef * 4
        # Obstacles need only positions, linear in the coefficients (no flat map): check them on
        # a grid `obstacle_factor` times finer than the nodes, so paths cannot cut corners.
        factor = opts.obstacle_factor
        self._obstacle_tau = np.union1d(tau, np.linspace(0.0, 1.0, factor * (len(tau) - 1) + 1))
        self._obstacle_B0 = self.basis.matrices(self._obstacle_tau, 1.0, 0)[0]  # (No, M+1)
        # d p / d a (No, 3, 4(M+1)): the positions are linear in the coefficients
        self._obstacle_dp = np.einsum("nk,ij->nikj", self._obstacle_B0, np.eye(4)[:3]).reshape(
            len(self._obstacle_tau), 3, 4 * self.n_coef)
        self.blocks = self._node_blocks(len(tau))
        lower, upper = self.blocks.bounds()
        A0, b0 = self._initial_linear_rows()
        linear = [(A0, b0, b0)]
        # Terminal box (eq. 3.42) and final yaw: linear in the coefficients.
        A = np.zeros((4, n))
        for j in range(4):
            A[j, j::4] = self._end_basis
        tol = problem.tolerance
        linear.append((A, np.r_[problem.goal - tol, problem.goal_yaw], np.r_[problem.goal + tol, problem.goal_yaw]))
        if opts.terminal_rest:
            end = self.basis.matrices(np.ones(1), 1.0, 2)[1:, 0, :]  # d/dτ, d²/dτ² at τ = 1
            rest = np.zeros((6, n))
            for order in range(2):
                for j in range(3):
                    rest[3 * order + j, j::4] = end[order]
            linear.append((rest, np.zeros(6), np.zeros(6)))
        # One vectorised constraint for everything evaluated through the flat map at the nodes:
        # the initial roll and pitch rates (equalities), then the limits, then the obstacles.
        self._program = NonlinearProgram(n, self.evaluate, lower, upper, opts.settings, linear=linear,
                                         name="a", kept=self._kept_rows())

    def _kept_rows(self) -> np.ndarray:
        """The obstacle rows (distances, m): the zero guess's working set holds them all (its
        distance to an obstacle says nothing about where the path will go), a refinement's those
        near their bound (:data:`~quad_drake.planning.solve.GUESS_KINDS`)."""
        kept = np.zeros(self.blocks.rows, dtype=bool)
        for block in self.blocks.of("obstacle"):
            kept[block.rows] = True
        return kept

    def program(self) -> NonlinearProgram:
        """The program of the current nodes (for :func:`~quad_drake.planning.solve.solve_loop`)."""
        return self._program

    def reference_of(self, a) -> Reference:
        """The reference of coefficients ``a``, copied: a reference does not change (the dense
        check keeps its samples)."""
        return Reference(self.basis, np.array(a, dtype=float).reshape(self.n_coef, 4), self.problem.duration)

    def refine(self, reference, violation: Violation) -> None:
        """Corner cut between nodes: add the violating instants as nodes (the planner keeps them)."""
        self._build(np.union1d(self._tau, self._violating_tau(reference)))

    def evaluate(self, a):
        """``(cost, gradient (n,), rows (m,), Jacobian (m, n))`` at coefficients ``a``."""
        cost, grad = self._cost(a)
        g, jac = self._node_constraints(a)
        return float(cost[0]), grad.ravel(), g, jac

    def _cost(self, a):
        """Eq. 3.48 by Gauss–Legendre quadrature (its own points, so the optimiser cannot hide
        speed between the constraint nodes)."""
        opts = self.options
        B1 = self._quad_velocity / self.evaluator.duration  # (Q, M+1) d/dt at the points
        v = (B1 @ a.reshape(self.n_coef, 4)[:, :3]).T  # (3, Q)
        weights = self._weights[:, None]
        speed = np.sqrt((weights * v * v).sum(axis=0) + opts.speed_smoothing**2)
        value = float(self._quad_weights @ speed)  # weights sum to 1: the mean over [0, T]
        dv = self._quad_weights * weights * v / speed  # (3, Q)
        grad = np.zeros((self.n_coef, 4))
        grad[:, :3] = B1.T @ dv.T
        return np.array([value]), grad.reshape(1, -1)

    def cost_hessian(self, a) -> np.ndarray:
        """The exact Hessian (n, n) of eq. 3.48 at coefficients ``a``: positive semi-definite
        (the cost is a mean of weighted norms of velocity, convex in ``a``); zero in yaw."""
        opts = self.options
        B1 = self._quad_velocity / self.evaluator.duration  # (Q, M+1)
        v = B1 @ a.reshape(self.n_coef, 4)[:, :3]  # (Q, 3)
        weights = self._weights
        pv = weights * v
        speed = np.sqrt((pv * v).sum(axis=1) + opts.speed_smoothing**2)
        # d²/dv² sqrt(vᵀPv + ε²) = P/s - (Pv)(Pv)ᵀ/s³ at each point, weighted by the quadrature
        w = self._quad_weights / speed
        c = -(w / speed**2) * pv.T[:, None, :] * pv.T[None, :, :]  # (3, 3, Q)
        c[[0, 1, 2], [0, 1, 2]] += w * weights[:, None]
        blocks = (c.reshape(9, -1) @ self._quad_outer).reshape(3, 3, self.n_coef, self.n_coef)  # at T = 1
        hessian = np.zeros((self.n_coef, 4, self.n_coef, 4))
        hessian[:, :3, :, :3] = blocks.transpose(2, 0, 3, 1) / self.evaluator.duration**2  # the (3, 3) blocks
        return hessian.reshape(self.n_coef * 4, self.n_coef * 4)

    def _initial_linear_rows(self):
        """Eq. 3.29's rows that are linear in the coefficients: position, velocity, yaw, yaw rate
        and the attitude: (phi0, theta0) fix the thrust direction ``q = (-xdd, ydd, g - zdd)``,
        i.e. ``q_x cos θ0 = q_w sin θ0`` and ``q_y cos θ0 cos φ0 = q_w sin φ0`` (eq. 2.31)."""
        x0 = self.problem.start
        scale = self.evaluator.duration ** -np.arange(3.0)
        B = self._start_basis[:3] * scale[:, None]  # (3, M+1): value, d/dt, d²/dt² at t = 0
        sf, cf, st, ct = np.sin(x0[6]), np.cos(x0[6]), np.sin(x0[7]), np.cos(x0[7])
        rows = np.zeros((10, self.n_coef, 4))
        outputs = np.arange(4)  # position, velocity (x, y, z), then yaw and yaw rate
        rows[2 * outputs, :, outputs], rows[2 * outputs + 1, :, outputs] = B[0], B[1]
        rows[8, :, 0], rows[8, :, 2] = -ct * B[2], st * B[2]  # -xdd cos θ0 - (g - zdd) sin θ0 = 0
        rows[9, :, 1], rows[9, :, 2] = ct * cf * B[2], sf * B[2]  # ydd cos θ0 cos φ0 - (g - zdd) sin φ0 = 0
        rhs = np.concatenate((x0[[0, 3, 1, 4, 2, 5, 8, 11]], (G * st, G * sf)))  # np.r_ is 10x dearer
        return rows.reshape(10, -1), rhs

    def _node_blocks(self, n) -> RowBlocks:
        """The node rows (:mod:`~quad_drake.planning.rows`; kinds in brackets): the initial roll
        and pitch rates (``start``, equalities), the state/input boxes (``limit``), then the
        ``g <= 0`` rows (``general``, ``obstacle``, the obstacles on their finer grid); all
        tightened by ``margin`` except at the start node (the start state is given and may sit on
        a boundary, like mission iii's ground)."""
        margin = np.where(np.arange(n) == 0, 0.0, self.options.margin)
        blocks = RowBlocks()
        blocks.add("start rates", "start", np.zeros(2), np.zeros(2))
        limits, general, obstacles = self._names
        for name, (_, _, lo, hi) in zip(limits, self._bounded):
            blocks.add(name, "limit", hi - margin, lo + margin)
        for name, c in zip(general, self._general):
            blocks.add(name, "general", -np.repeat(margin, c.size))
        n_obstacle = len(self._obstacle_tau)
        # The start and the end are boundary conditions: a mission may start on the ground or
        # end on a shaft's floor, so they are held to g <= 0 without the safety margin.
        ends = (np.arange(n_obstacle) == 0) | (np.arange(n_obstacle) == n_obstacle - 1)
        obstacle_margin = np.where(ends, 0.0, self.options.obstacle_margin)
        for name, c in zip(obstacles, self._obstacles):
            blocks.add(name, "obstacle", -np.repeat(obstacle_margin, c.size))
        return blocks

    def _node_constraints(self, a):
        cached = self.evaluator.evaluate(a)
        if cached is None:  # a degenerate iterate (zero thrust or 90° roll): push back hard
            return np.full(self.blocks.rows, 1e3), np.zeros((self.blocks.rows, a.size))
        x, u, J = cached
        xu = np.concatenate([x, u], axis=1)
        filled = {"start rates": (x[0, 9:11] - self.problem.start[9:11], J[0, 9:11])}  # eq. 3.29's nonlinear rows
        limits, general, obstacles = self._names
        for name, column in zip(limits, self._bounded_index):
            filled[name] = xu[:, column], J[:, column]
        for name, c in zip(general, self._general):
            g, gx, gu = c.jacobian(x, u)
            filled[name] = g.ravel(), (np.concatenate([gx, gu], axis=2) @ J).reshape(-1, a.size)
        if self._obstacles:
            positions = self._obstacle_B0 @ a.reshape(self.n_coef, 4)[:, :3]
            for name, c in zip(obstacles, self._obstacles):
                g, dp = c.position_jacobian(positions)  # (No,), (No, 3)
                filled[name] = g, (dp[:, None, :] @ self._obstacle_dp).reshape(-1, a.size)
        return self.blocks.assemble(filled)

    # -- solving ---------------------------------------------------------------------------------
    def solve(self, initial_guess=None) -> OutputSpaceResult:
        """Solve from ``initial_guess`` (coefficients (M+1, 4); default all zeros, as the thesis).

        Idempotent: every call plans the problem the planner was built with from the options'
        node set (a :meth:`replan` starts on its warm start's nodes)."""
        if self.problem is not self.original or len(self._tau) != len(self._base_tau):
            self.problem = self.original
            self._build(self._base_tau)
        return self._solve(initial_guess)

    def _solve(self, initial_guess, warm: bool = False) -> OutputSpaceResult:
        blocked = self.problem.blocked()
        if blocked:
            return self._failure(blocked)
        guess = self.zero_guess() if initial_guess is None else np.asarray(initial_guess, float).ravel()
        if guess.size != self.n_coef * 4:
            raise PlanningError(f"initial guess must have {self.n_coef * 4} coefficients, got {guess.size}")

        def fallbacks():  # a guess can stall in a local infeasibility: the zeros, then a line
            return [("zeros", self.zero_guess), ("line", self.line_guess)] if self.options.retries else []

        base, _ = solve_loop(self, self.problem.constraints, guess, fallbacks, self.options.max_refinements,
                             "default" if initial_guess is None else ("warm" if warm else "caller"),
                             resume=self.options.retries)
        return OutputSpaceResult.extending(base, basis=self.options.basis, tau=self.tau)

    def pushed_clear(self, coefficients, samples: int = 60) -> np.ndarray:
        """``coefficients`` (M+1, 4), unchanged unless the path runs through an obstacle; then
        with every sample within the obstacle margin + 5 cm of one moved out to that distance
        (along the obstacle row's gradient, as :func:`~quad_drake.planning.constraints.clear_goal`
        moves a goal) and fitted again: the warm start of a re-plan whose old path runs through a
        newly known obstacle."""
        a = np.asarray(coefficients, dtype=float).reshape(self.n_coef, 4)
        tau = _unit_grid(samples)
        B = self.basis.matrices(tau * self.problem.duration, self.problem.duration, 0)[0]
        path = B @ a
        if not any(np.any(o.clearance(path[1:, :3]) < 0.0) for o in self.problem.obstacles):
            # Not through any obstacle: left as it is. A plan that keeps exactly its margin (the
            # ground and shaft rim of iii-a, 0.25 m) was otherwise "pushed" to 0.30 m at every
            # re-plan and refitted by positions alone, a warm start 0.3 m and 0.9 m/s² off the
            # plan being flown, its start and terminal rows broken (docs/decisions.md, "On-line
            # control").
            return a.ravel()
        margin = self.options.obstacle_margin + 0.05
        moved = path.copy()
        for k in range(1, samples):  # the start stays where it is
            moved[k, :3] = clear_goal(moved[k, :3], self.problem.obstacles, margin)
        if np.array_equal(moved, path):
            return a.ravel()
        return np.linalg.lstsq(B, moved, rcond=None)[0].ravel()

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
        points = np.vstack([self.problem.start[:3], *np.atleast_2d(np.asarray(waypoints, float)).reshape(-1, 3),
                            self.problem.goal])
        legs = len(points) - 1
        tau = np.linspace(0.0, 1.0, 50 * legs)
        leg = np.minimum((tau * legs).astype(int), legs - 1)
        local = tau * legs - leg
        s = 10 * local**3 - 15 * local**4 + 6 * local**5
        path = np.zeros((len(tau), 4))
        path[:, :3] = points[leg] + s[:, None] * (points[leg + 1] - points[leg])
        path[:, 3] = self.problem.start[8] + tau * (self.problem.goal_yaw - self.problem.start[8])
        B = self.basis.matrices(tau, 1.0, 0)[0]
        return np.linalg.lstsq(B, path, rcond=None)[0].ravel()

    def replan(self, state, t_now: float, previous: PlanResult | None = None,
               arrival: float | None = None) -> OutputSpaceResult:
        """Re-solve from the measured ``state`` at ``t_now`` s on the mission clock, arriving at
        the original arrival instant (the horizon shrinks, eq. 4.2), or at ``arrival`` (mission
        time, > ``t_now``) when given, reusing the program.

        With ``previous`` (the plan being flown), the initial guess is its trajectory restarted
        at ``t_now`` (re-expressed exactly in the new time window), i.e. a warm start."""
        result = self._solve(self.restart(state, t_now, previous, arrival), warm=previous is not None)
        result.start_time = float(t_now)
        return result

    def restart(self, state, t_now: float, previous: PlanResult | None = None,
                arrival: float | None = None) -> np.ndarray | None:
        """Pose the re-plan of :meth:`replan` without solving it: the problem starts from the
        measured ``state`` at ``t_now`` with the time left, on ``previous``'s nodes (the options'
        without one; the program's start rows and time scaling updated in place: the re-plan
        depends on its arguments alone, not on what the planner solved before); returns the warm start (``previous`` refitted into the new
        window and pushed clear of obstacles it now crosses, :meth:`pushed_clear`; None
        without one). The real-time iteration (``quad_drake.online.rti``) uses it."""
        state = np.asarray(state, dtype=float)
        if state.shape != (12,) or not np.all(np.isfinite(state)):
            raise PlanningError(f"start must be 12 finite numbers, got {state!r}")
        duration = time_left(t_now, self.original.duration if arrival is None else float(arrival))
        self.problem = self.problem.restarted(state, duration)
        nodes = np.asarray(getattr(previous, "tau", ()) or self._base_tau, dtype=float)
        if not np.array_equal(self._tau, nodes):  # the warm start's nodes, whatever was solved before
            self._build(nodes)
        self.evaluator.set_duration(duration)
        A0, b0 = self._initial_linear_rows()
        self._program.linear[0].evaluator().UpdateCoefficients(A0, b0, b0)
        if previous is None:
            return None
        old = previous.reference
        guess = refit(self.basis, old.coefficients, old.duration, float(t_now) - previous.start_time, duration)
        return self.pushed_clear(guess)

    # -- feasibility -----------------------------------------------------------------------------
    def _violating_tau(self, reference):
        """New nodes (in τ) for a plan that cuts corners: the midpoint of every node interval
        that holds a violation (mesh bisection) and the worst instant inside it."""
        tau = self._tau
        _, t, x, u = dense_samples(reference)
        worst = worst_per_point(self.problem.constraints, x, u, terminal=False)
        violating = worst > TOLERANCE
        bad = t[violating] / self.problem.duration
        interval = np.searchsorted(tau, bad, side="right") - 1
        new = []
        for i in np.unique(np.clip(interval, 0, len(tau) - 2)):
            inside = (interval == i)
            new.append(0.5 * (tau[i] + tau[i + 1]))
            new.append(bad[inside][np.argmax(worst[violating][inside])])
        return np.array(new)

    def _failure(self, message) -> OutputSpaceResult:
        return OutputSpaceResult(
            success=False, feasible=False, reference=self.reference_of(np.zeros(self.n_coef * 4)),
            cost=float("nan"), solve_time_s=0.0, evaluations=0, message=message,
            worst=Violation(float("inf"), "goal", None, self.problem.duration), solver=self.options.solver,
            status="not solved", nodes=self.nodes, basis=self.options.basis,
        )  # fmt: skip
