"""Real-time iteration (RTI) for MBPC: a few dense QP steps per tick instead of a SNOPT solve.

The scheme behind acados-style embedded MPC (Diehl, Bock & Schlöder 2005): between two ticks
the optimum moves little, so rather than solving the nonlinear program to convergence each tick,
linearise it at the previous plan and take one to three sequential-QP steps, each a small dense
QP solved by Drake's :class:`~pydrake.solvers.DaqpSolver` (a dual active-set solver for
strictly convex QPs). The first plan is SNOPT's; SNOPT stays the fallback.

One tick of :meth:`RtiPlanner.replan`:

1. pose the re-plan exactly as :meth:`OutputSpacePlanner.replan` does, through its
   :meth:`~quad_drake.planning.output_space.OutputSpacePlanner.restart` (start rows, time
   scaling, the previous coefficients refitted into the shrunk window: the warm start ``z``);
2. evaluate the cost, its gradient, the nonlinear rows and their Jacobian at ``z`` (the
   planner's one vectorised ``evaluate``) and solve the QP

       min_d  ∇f·d + ½ dᵀ H d   s.t.  lo ≤ g(z) + J d ≤ hi,   linear rows of ``z + d``,   box,

   built once (its cost and constraint bindings are updated in place, ``UpdateCoefficients``);
3. step ``z ← z + d``; repeat up to ``steps`` times, stopping early once the start rows hold
   to ``start_tolerance``, the node rows hold and the step no longer changes the plan (RMS change
   of the flat outputs below ``step_tolerance``), and up to ``extra_steps`` more while the rows
   do not hold yet (a large correction: the linearisation's error is second order in the step).
   The extra steps are *projections*: the smallest change of the trajectory (metric ``M``
   below) onto the linearised rows, without the cost. With the cost, a row of high curvature
   that is active never settled: each step slid along it by what the cost asked and missed it
   by the second-order error again (the shaft's rim, whose corner is rounded over 2 cm: iii-a's
   MBPC ticks failed from 1 s to 10 s with the rim rows 1–3.5 cm short after six steps, where
   SNOPT planned every one); a projection's step is only as long as the miss, so its error
   shrinks quadratically;
4. require the start rows (to ``start_tolerance``) and the node rows within the planner's
   tightened bounds (to ``row_tolerance``), then run the planning core's dense check on the
   reference; a violation between the nodes refines the nodes, as SNOPT's solve loop does, and
   steps again (at most ``max_refinements`` times). A QP that is infeasible (or fails), a row
   not met, or a dense-check violation left falls back to the planner's own SNOPT
   :meth:`replan`; the result says so (``message``, ``attempts``, :attr:`RtiResult.fallback`).

The Hessian ``H = ∇²f(z) + μ M``: the *exact* Hessian of eq. 3.48 (the cost, a mean of weighted
speeds, is convex in the coefficients, so it is positive semi-definite; it is the Gauss–Newton
choice of RTI: the constraints' curvature is left out, as acados does for least-squares costs),
plus a proximal term on the change of the trajectory, ``M`` = the Gram matrix of the basis and
its first two derivatives in normalised time (``∫₀¹ |Δσ|² + |Δσ'|² + |Δσ''|² dτ`` per flat output),
which makes ``H`` positive definite (the cost is flat in yaw, and along the velocity where the
speed is well above its smoothing ε; DAQP needs it strictly convex) and keeps the step near the
warm start where the linearisation holds. Leaving out the obstacles' curvature is also safe for a
convex obstacle (mission ii's sphere): its row is minus the distance to a convex set, concave in
the coefficients, so its linearisation is an upper bound and a step that satisfies it stays clear (the price: steps along a curved active obstacle
are short, the iteration approaches SNOPT's optimum linearly). ``μ = 1e-5`` was chosen on the
``mbpc_step_ii_a`` chain (100 ticks): 1e-3 and 1e-2 crawl (cost 3e-4 and 2e-3 above SNOPT's,
median) and fell back once; 1e-4, 1e-5 and 1e-6 reach 8e-5, 2e-5 and 6e-6, and 1e-6 met one
infeasible QP (SNOPT found no plan there either). ``M`` is measured in the trajectory, not the coefficients, so ``μ`` does not
depend on the basis or its scaling. A BFGS matrix carried from tick to tick was not chosen: it
would make each tick depend on every tick before it (results no longer a function of the tick's
inputs) and it needs multipliers and many updates to become good, while the cost's own Hessian is
exact and cheap (one (40 × 40) product).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import DaqpSolver, MathematicalProgram, SolverOptions

from quad_drake.flatness import FlatnessSingularityError
from quad_drake.planning.constraints import Violation
from quad_drake.planning.feasibility import dense_check, is_feasible
from quad_drake.planning.output_space import OutputSpacePlanner, OutputSpaceResult
from quad_drake.planning.problem import PlanningError
from quad_drake.planning.result import Attempt, PlanResult

START_ROWS = 2
"""The first rows of the planner's nonlinear constraint are the start's roll and pitch rates
(eq. 3.29's nonlinear part); the program's first linear binding holds the other start rows."""


@dataclass
class RtiResult(OutputSpaceResult):
    """An :class:`OutputSpaceResult` of a real-time-iteration tick: ``solver`` is ``"daqp"`` when
    the QP steps made the plan, else the fallback's (``fallback`` says why, "" when none)."""

    fallback: str = ""
    qp_steps: int = 0


class RtiPlanner:
    """Real-time iteration around an :class:`OutputSpacePlanner` (module docstring).

    ``steps``: QP steps per tick (1–3 is the scheme; ``extra_steps`` more only while the rows do
    not hold); ``damping``: the ``μ`` of the proximal term; ``start_tolerance``: how closely the
    start rows must hold; ``row_tolerance``: how far the node rows may exceed their tightened
    bounds (default 1e-4: a tenth of the smallest margin, 1e-3; the dense check still holds the
    constraints themselves to 1e-6); ``max_refinements``: node refinements within a tick; ``fallback``:
    re-plan with SNOPT when the iteration fails (else return the failure). ``solve()`` is the
    planner's own (SNOPT initialises). Implements :class:`~quad_drake.planning.solve.Planner`.
    """

    def __init__(self, planner: OutputSpacePlanner, steps: int = 3, damping: float = 1e-5,
                 start_tolerance: float = 1e-6, row_tolerance: float = 1e-4, step_tolerance: float = 1e-4,
                 extra_steps: int = 3, max_refinements: int = 2, fallback: bool = True):
        if not isinstance(planner, OutputSpacePlanner):
            raise ValueError(f"real-time iteration needs an output-space planner, got {type(planner).__name__}")
        if not 1 <= int(steps) <= 10 or not 0 <= int(extra_steps) <= 10:
            raise ValueError(f"RTI steps must be 1 to 10 (extra steps 0 to 10), got {steps!r} ({extra_steps!r})")
        if not damping > 0:
            raise ValueError(f"RTI damping must be > 0, got {damping!r}")
        solver = DaqpSolver()
        if not solver.available():
            raise ValueError("real-time iteration needs Drake's DaqpSolver, which this pydrake lacks")
        self.planner, self.steps, self.damping = planner, int(steps), float(damping)
        self.start_tolerance, self.step_tolerance, self.fallback = start_tolerance, step_tolerance, fallback
        self.extra_steps, self.max_refinements = int(extra_steps), int(max_refinements)
        self.row_tolerance = float(row_tolerance)
        self._solver = solver
        self._options = SolverOptions()
        # DAQP accepts rows violated by up to primal_tol (1e-6 by default); the start rows must
        # hold to 1e-6 after the step, so the QP's own tolerance is tighter.
        self._options.SetOption(solver.solver_id(), "primal_tol", 1e-9)
        self._metric = np.kron(_trajectory_metric(planner.basis), np.eye(4))
        self._gram = np.kron(_trajectory_metric(planner.basis, derivatives=0), np.eye(4))
        self._qp = None
        self._rows = None

    # -- the Planner protocol --------------------------------------------------------------------
    @property
    def problem(self):
        return self.planner.problem

    @property
    def options(self):
        return self.planner.options

    @property
    def nodes(self) -> int:
        return self.planner.nodes

    def guess_through(self, waypoints) -> np.ndarray:
        return self.planner.guess_through(waypoints)

    def solve(self) -> PlanResult:
        """The first plan: SNOPT's (:meth:`OutputSpacePlanner.solve`)."""
        return self.planner.solve()

    def replan(self, state, t_now: float, previous: PlanResult | None = None,
               arrival: float | None = None) -> RtiResult:
        """One tick: QP steps from ``previous`` re-posed at ``t_now`` from ``state`` (arriving at
        ``arrival``, mission time; None: the problem's own arrival); SNOPT's
        :meth:`OutputSpacePlanner.replan` when there is no previous plan or the steps fail."""
        if previous is None or getattr(previous, "reference", None) is None:
            return self._fall_back(state, t_now, previous, "no previous plan to linearise", [], 0.0, {}, 0,
                                   arrival=arrival)
        start = time.perf_counter()
        z = np.asarray(self.planner.restart(state, t_now, previous, arrival), dtype=float).ravel()
        timing = {"setup_s": 0.0, "solver_s": 0.0, "evaluations_s": 0.0, "dense_check_s": 0.0}
        attempts, reason, refinements = [], "", 0
        self._evaluations = 0
        self._rows_of(self.planner.program())
        value = self._evaluate(z, timing)
        while True:
            z, value, reason = self._steps(z, value, attempts, timing)
            reason = reason or (self._unmet(z, value) if value is not None else "")
            if reason:
                break
            checked = time.perf_counter()
            try:
                reference = self.planner.reference_of(z)
                worst = dense_check(reference, self.planner.problem.constraints)
            except (PlanningError, FlatnessSingularityError) as err:
                reason = f"solution rejected: {err}"
            finally:
                timing["dense_check_s"] += time.perf_counter() - checked
            if reason or is_feasible(worst):
                break
            if refinements >= self.max_refinements or not np.isfinite(worst.value):
                reason = f"violates {_describe(worst)} on the dense grid after {refinements} refinement(s)"
                break
            self.planner.refine(reference, worst)  # corner cut between nodes: more nodes, as SNOPT's loop
            refinements += 1
            self._rows_of(self.planner.program())
            value = self._evaluate(z, timing)
        steps, evaluations = len(attempts), self._evaluations
        if reason:
            return self._fall_back(state, t_now, previous, reason, attempts,
                                   time.perf_counter() - start, timing, evaluations, refinements, z, arrival)
        return RtiResult(
            success=True, feasible=True, reference=reference, cost=float(value[0]),
            solve_time_s=time.perf_counter() - start, evaluations=evaluations,
            message=f"real-time iteration: {steps} QP step(s) (DAQP), feasible on the dense grid",
            worst=worst, solver="daqp", status=attempts[-1].status, nodes=self.nodes, refinements=refinements,
            attempts=attempts, iterations=evaluations, timing=timing, start_time=float(t_now),
            basis=self.planner.options.basis, qp_steps=steps, tau=self.planner.tau,
        )  # fmt: skip

    def _steps(self, z, value, attempts, timing):
        """Up to ``steps`` QP steps from ``z`` (``value``: the evaluation there); returns the new
        point, its evaluation and why the steps failed ("" when they did not)."""
        if value is None:
            return z, value, "the warm start is a flat-map singularity"
        for taken in range(1, self.steps + self.extra_steps + 1):
            built = time.perf_counter()
            qp = self._update_qp(z, value, project=taken > self.steps)
            timing["setup_s"] += time.perf_counter() - built
            solved = time.perf_counter()
            result = self._solver.Solve(qp.prog, None, self._options)
            elapsed = time.perf_counter() - solved
            timing["solver_s"] += elapsed
            status = f"{result.get_solution_result().name}, DAQP exitflag {result.get_solver_details().exitflag}"
            attempts.append(Attempt(f"rti step {len(attempts) + 1}", self.nodes, bool(result.is_success()), status,
                                    1, elapsed))
            if not result.is_success():
                return z, value, f"QP of step {len(attempts)} not solved ({status})"
            d = result.GetSolution(qp.d)
            z = z + d
            value = self._evaluate(z, timing)
            if value is None:
                return z, value, f"step {len(attempts)} reached a flat-map singularity"
            start_rows, others = self._row_violation(z, value)
            if start_rows <= self.start_tolerance and others <= self.row_tolerance:
                if taken >= self.steps or np.sqrt(d @ self._gram @ d) <= self.step_tolerance:
                    break  # RMS change of the flat outputs over the horizon (m, rad) below the tolerance
        return z, value, ""

    # -- the iteration ---------------------------------------------------------------------------
    def _evaluate(self, z, timing):
        """``(cost, gradient, rows, Jacobian)`` at ``z``, or None at a flat-map singularity."""
        started = time.perf_counter()
        self._evaluations += 1
        try:
            cached = self.planner.evaluator.evaluate(z)
            value = None if cached is None else self.planner.evaluate(z)
        finally:
            timing["evaluations_s"] += time.perf_counter() - started
        return value

    def _rows_of(self, program):
        """The rows of ``program`` (read again when the planner's program changed, a node
        refinement; else only the start rows, which each re-plan updates in place)."""
        if self._rows is None or self._rows.program is not program:
            self._rows = _Rows(program)
        else:
            self._rows.refresh()

    def _update_qp(self, z, value, project: bool = False):
        """The QP at ``z`` (built once, updated in place: its rows may change in number);
        ``project``: the feasibility projection (no cost, the trajectory metric alone)."""
        rows = self._rows
        _, grad, g, jac = value
        A = rows.stacked(jac)
        if self._qp is None:
            self._qp = _Qp(z.size, rows.box is not None)
        az = np.concatenate([g, rows.A @ z])
        if project:
            hessian, grad = self._metric, np.zeros_like(grad)
        else:
            hessian = self.planner.cost_hessian(z) + self.damping * self._metric
        self._qp.update(hessian, grad, A, rows.lower - az, rows.upper - az, z, rows.box)
        return self._qp

    def _row_violation(self, z, value) -> tuple[float, float]:
        """The start rows' largest residual and the other rows' largest violation of their bounds."""
        rows = self._rows
        values = np.concatenate([value[2], rows.A @ z])
        outside = np.maximum(rows.lower - values, values - rows.upper)
        return float(np.abs(outside[rows.start]).max()), float(outside[rows.others].max(initial=-np.inf))

    def _unmet(self, z, value) -> str:
        """Why the last step's point is not a plan of the program (the start rows, or the node rows
        within their tightened bounds: the dense check alone would not keep the margins), or ""."""
        start_rows, others = self._row_violation(z, value)
        if start_rows > self.start_tolerance:
            return f"start rows met only to {start_rows:.2g} after {self.steps + self.extra_steps} QP steps"
        if others > self.row_tolerance:
            return f"node rows violated by {others:.2g} after {self.steps + self.extra_steps} QP steps"
        return ""

    def _fall_back(self, state, t_now, previous, reason, attempts, spent_s, timing, evaluations,
                   refinements=0, z=None, arrival=None) -> RtiResult:
        """The planner's SNOPT re-plan, its result marked with why the iteration did not do
        (without :attr:`fallback`: the failure, with the worst constraint where it stopped)."""
        steps = len(attempts)
        if not self.fallback:
            worst = self._worst_at(z)
            where = f"; worst constraint {_describe(worst)}" if worst.constraint and not is_feasible(worst) else ""
            return RtiResult(
                success=False, feasible=False, reference=None, cost=float("nan"), solve_time_s=spent_s,
                evaluations=evaluations, message=f"real-time iteration failed: {reason}{where}", worst=worst, solver="daqp",
                status=attempts[-1].status if attempts else "not solved", nodes=self.nodes,
                refinements=refinements, attempts=list(attempts), timing=timing, start_time=float(t_now),
                basis=self.planner.options.basis, fallback=reason, qp_steps=steps,
            )  # fmt: skip
        result = self.planner.replan(state, t_now, previous, arrival)
        fields = {name: getattr(result, name) for name in OutputSpaceResult.__dataclass_fields__}
        fields.update(
            solve_time_s=result.solve_time_s + spent_s,
            evaluations=result.evaluations + evaluations,
            message=f"real-time iteration failed ({reason}); SNOPT fallback: {result.message}",
            refinements=result.refinements + refinements,
            attempts=list(attempts) + list(result.attempts),
            timing={key: result.timing.get(key, 0.0) + timing.get(key, 0.0) for key in result.timing},
        )
        return RtiResult(**fields, fallback=reason, qp_steps=steps)


    def _worst_at(self, z) -> Violation:
        """The dense check's worst constraint of the plan at coefficients ``z`` (none: unknown)."""
        if z is not None:
            try:
                return dense_check(self.planner.reference_of(z), self.planner.problem.constraints)
            except (PlanningError, FlatnessSingularityError):
                pass
        return Violation(np.inf, None, None, None)


class _Rows:
    """A program's rows as a tick's steps read them (fixed until a refinement rebuilds the
    program, but for the start rows, :meth:`refresh`): the linear rows' dense ``A``, the bounds
    of the nonlinear then the linear rows, which of them are start rows (the first
    :data:`START_ROWS` nonlinear rows and the first linear binding), and the box."""

    def __init__(self, program):
        self.program = program
        nonlinear = program.constraint.evaluator()
        linear = [b.evaluator() for b in program.linear]
        self.A = np.vstack([e.GetDenseA() for e in linear])
        self.lower = np.concatenate([nonlinear.lower_bound()] + [e.lower_bound() for e in linear])
        self.upper = np.concatenate([nonlinear.upper_bound()] + [e.upper_bound() for e in linear])
        self._m, self._k = m, k = nonlinear.num_constraints(), linear[0].num_constraints()
        self.start = np.zeros(len(self.lower), dtype=bool)
        self.start[:START_ROWS] = True
        self.start[m:m + k] = True
        self.others = ~self.start
        self.box = getattr(program, "box", None)
        self._stacked = np.vstack([np.zeros((m, self.A.shape[1])), self.A])

    def refresh(self) -> None:
        """Read the start rows (the first linear binding) again: each re-plan poses them."""
        e, m, k = self.program.linear[0].evaluator(), self._m, self._k
        self.A[:k] = self._stacked[m:m + k] = e.GetDenseA()
        self.lower[m:m + k], self.upper[m:m + k] = e.lower_bound(), e.upper_bound()

    def stacked(self, jacobian) -> np.ndarray:
        """The QP's rows ``[jacobian; A]`` (a buffer of the rows, overwritten each step)."""
        self._stacked[:self._m] = jacobian
        return self._stacked


class _Qp:
    """``min ½ dᵀHd + gᵀd`` s.t. ``lower ≤ A d ≤ upper`` (and a box), built once per planner
    (Drake's ``UpdateCoefficients`` takes any number of rows: a refinement's program has more)."""

    def __init__(self, n, box: bool):
        prog = MathematicalProgram()
        self.d = prog.NewContinuousVariables(n, "d")
        self.cost = prog.AddQuadraticCost(np.eye(n), np.zeros(n), self.d, is_convex=True)
        self.rows = prog.AddLinearConstraint(np.zeros((1, n)), np.full(1, -np.inf), np.full(1, np.inf), self.d)
        self.box = prog.AddBoundingBoxConstraint(np.full(n, -np.inf), np.full(n, np.inf), self.d) if box else None
        self.prog = prog

    def update(self, hessian, gradient, A, lower, upper, z, box):
        self.cost.evaluator().UpdateCoefficients(0.5 * (hessian + hessian.T), gradient, 0.0, True)
        self.rows.evaluator().UpdateCoefficients(A, lower, upper)
        if self.box is not None:
            e = box.evaluator()
            self.box.evaluator().set_bounds(e.lower_bound() - z, e.upper_bound() - z)


def _trajectory_metric(basis, derivatives: int = 2, points: int = 32) -> np.ndarray:
    """``M[k, l] = ∫₀¹ Σ_{d ≤ derivatives} Γ_k^(d)(τ) Γ_l^(d)(τ) dτ`` (derivatives in normalised
    time τ = t/T): the squared size of a change of one flat output's trajectory, independent of
    ``T`` (with ``derivatives=0``: its mean square over the horizon)."""
    x, w = np.polynomial.legendre.leggauss(points)
    B = basis.matrices((x + 1) / 2, 1.0, derivatives)  # (derivatives + 1, Q, M+1)
    return np.einsum("q,dqk,dql->kl", w / 2, B, B)


def _describe(worst: Violation) -> str:
    row = f": {worst.row}" if worst.row else ""
    at = f" at t = {worst.time:.2f} s" if worst.time is not None else ""
    return f"{worst.constraint}{row} = {worst.value:.3g}{at}"
