"""The one bridge from a planner to Drake's ``MathematicalProgram`` and SNOPT/IPOPT.

A planner hands over one function of its decision variables ``z`` that returns the cost, its
gradient, the nonlinear constraint rows and their Jacobian together (one flat-map pass per
point). The bridge makes that one vectorised cost and one vectorised constraint (values read
with ``ExtractValue``, returned with ``InitializeAutoDiff`` in one call), puts rows that are
linear in ``z`` into ``AddLinearConstraint`` (SNOPT keeps them in its constant matrix), caches
the evaluation per point, and calls the solver's ``Solve`` directly. A planner builds its
program once per node set, bounds and linear rows updated in place; planners built again and
again with one shape (re-plans) share theirs through a :class:`ProgramCache`.
"""

from __future__ import annotations

import os
import re
import tempfile
import time
from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import (
    IpoptSolver,
    MathematicalProgram,
    SnoptSolver,
    SolutionResult,
    SolverOptions,
)

SOLVERS = ("snopt", "ipopt")
SOLVE_KINDS = ("all", "warm", "cold", "refined")
"""The kinds of guess :meth:`NonlinearProgram.solve` knows."""


@dataclass(frozen=True)
class SolverSettings:
    """Solver choice and the options both planners share (tolerances in the solvers' units)."""

    solver: str = "snopt"
    major_iterations: int = 500
    """SNOPT's major-iteration limit; IPOPT gets ``ipopt_iteration_factor`` times as many."""
    ipopt_iteration_factor: int = 2
    feasibility_tolerance: float = 1e-7
    optimality_tolerance: float = 1e-4
    count_iterations: bool = False
    """Read IPOPT's iteration count from its output file (~1 ms)."""
    working_set: bool = True
    """SNOPT solves a warm guess (and a planner's first or a refinement's, for a program with
    ``kept`` rows) with the nonlinear rows that can bind only (:meth:`NonlinearProgram.solve`);
    False: with every row."""

    def options(self, print_path: str | None = None) -> SolverOptions:
        options = SolverOptions()
        if self.solver == "snopt":
            sid = SnoptSolver().solver_id()
            options.SetOption(sid, "Major feasibility tolerance", self.feasibility_tolerance)
            options.SetOption(sid, "Major optimality tolerance", self.optimality_tolerance)
            options.SetOption(sid, "Major iterations limit", self.major_iterations)
            options.SetOption(sid, "Verify level", -1)  # our gradients are tested, not re-checked
            options.SetOption(sid, "Summary file", 0)  # no "singular basis" chatter on stdout
        else:
            sid = IpoptSolver().solver_id()
            options.SetOption(sid, "tol", self.feasibility_tolerance)
            options.SetOption(sid, "constr_viol_tol", self.feasibility_tolerance)
            options.SetOption(sid, "print_level", 0)
            options.SetOption(sid, "max_iter", self.ipopt_iteration_factor * self.major_iterations)
            if print_path:
                options.SetOption(sid, "output_file", print_path)
                options.SetOption(sid, "file_print_level", 3)
        return options


@dataclass
class SolveStats:
    """One solver run: the solution and where its time went."""

    solution: np.ndarray
    converged: bool
    status: str
    iteration_limit: bool
    """The solver stopped at its iteration limit (its last iterate is a fair warm start)."""
    cost: float
    evaluations: int
    solver_s: float
    evaluations_s: float
    iterations: int | None


class NonlinearProgram:
    """``min cost(z)`` s.t. ``lower <= g(z) <= upper``, linear rows and a box on ``z``.

    ``evaluate(z) -> (cost, gradient (n,), g (m,), jacobian (m, n))`` is called at most once per
    distinct point (its Jacobian goes to the solver dense: declaring a sparsity pattern cost more
    than it saved, docs/decisions.md). ``linear``:
    ``[(A, lower, upper)]``; ``box``: ``(lower (n,), upper (n,))``. ``kept``: rows ((m,) bool)
    whose values are distances (m), which the working set of a planner's first guess always
    holds and a refinement's when within :data:`KEPT_REACH` of a bound (None: both are solved
    on every row).
    """

    def __init__(self, n, evaluate, lower, upper, settings: SolverSettings, linear=(), box=None,
                 name="z", kept=None):
        self.settings = settings
        self._evaluate = evaluate
        self._key = None
        self.evaluations = 0
        self.evaluations_s = 0.0
        prog = MathematicalProgram()
        self.z = prog.NewContinuousVariables(n, name)
        if box is not None:
            self.box = prog.AddBoundingBoxConstraint(box[0], box[1], self.z)
        self.linear = [prog.AddLinearConstraint(np.atleast_2d(A), lo, hi, self.z) for A, lo, hi in linear]
        prog.AddCost(self._cost, self.z)
        self.constraint = prog.AddConstraint(self._constraints, np.asarray(lower, float),
                                             np.asarray(upper, float), self.z)
        self._kept = None if kept is None else np.asarray(kept, dtype=bool)
        self._working = None
        """``(rows key, program, variables, box, linear and nonlinear bindings)`` of the last working set."""
        self.prog = prog
        self.solver = SnoptSolver() if settings.solver == "snopt" else IpoptSolver()
        self._options = settings.options()

    def _cached(self, z):
        key = z.tobytes()
        if key != self._key:
            start = time.perf_counter()
            self._value = self._evaluate(z)
            self.evaluations_s += time.perf_counter() - start
            self.evaluations += 1
            self._key = key
        return self._value

    def _cost(self, z):
        if z.dtype != object:
            return self._cached(z)[0]
        cost, grad, _, _ = self._cached(ExtractValue(z).ravel())
        return InitializeAutoDiff(np.array([cost]), np.atleast_2d(grad) @ ExtractGradient(z))[0, 0]

    def _constraints(self, z):
        if z.dtype != object:
            return self._cached(z)[2]
        _, _, g, jac = self._cached(ExtractValue(z).ravel())
        return InitializeAutoDiff(g, jac @ ExtractGradient(z))[:, 0]

    def _rows(self, z):
        """The nonlinear rows' values at ``z`` (the evaluation cache's)."""
        return self._cached(np.asarray(z, dtype=float))[2]

    def _binding(self, g, margin: float | None = None) -> np.ndarray:
        """Which rows (bool, m) are within ``margin`` (None: :data:`WORKING_MARGIN`) of a bound at
        the values ``g``, or outside one (rows with no finite bound never)."""
        e = self.constraint.evaluator()
        lower, upper = e.lower_bound(), e.upper_bound()
        scale = np.maximum.reduce([np.abs(g), _magnitude(lower), _magnitude(upper), np.full(g.shape, 1e-3)])
        margin = WORKING_MARGIN if margin is None else margin
        return (g > upper - margin * scale) | (g < lower + margin * scale)

    def _working_program(self, rows: np.ndarray):
        """A program with the nonlinear rows ``rows`` only, the cost, and the box and linear rows
        as they are now (kept for the next solve with the same rows, its bounds refreshed)."""
        key = rows.tobytes()
        if self._working is None or self._working[0] != key:
            self._working = (key, *self._build_working(rows))
        _, prog, z, box, linear, nonlinear = self._working
        if box is not None:
            e = self.box.evaluator()
            box.evaluator().set_bounds(e.lower_bound(), e.upper_bound())
        for mine, theirs in zip(linear, self.linear):
            e = theirs.evaluator()
            mine.evaluator().UpdateCoefficients(e.GetDenseA(), e.lower_bound(), e.upper_bound())
        e, index = self.constraint.evaluator(), np.flatnonzero(rows)
        nonlinear.evaluator().UpdateLowerBound(e.lower_bound()[index])
        nonlinear.evaluator().UpdateUpperBound(e.upper_bound()[index])
        return prog, z

    def _build_working(self, rows: np.ndarray):
        prog = MathematicalProgram()
        z = prog.NewContinuousVariables(len(self.z), "z")
        box = prog.AddBoundingBoxConstraint(np.full(len(z), -np.inf), np.full(len(z), np.inf), z) \
            if hasattr(self, "box") else None
        linear = [prog.AddLinearConstraint(b.evaluator().GetDenseA(), b.evaluator().lower_bound(),
                                           b.evaluator().upper_bound(), z) for b in self.linear]
        prog.AddCost(self._cost, z)
        index = np.flatnonzero(rows)
        e = self.constraint.evaluator()

        def constraints(x):
            if x.dtype != object:
                return self._cached(x)[2][index]
            _, _, g, jac = self._cached(ExtractValue(x).ravel())
            return InitializeAutoDiff(g[index], jac[index] @ ExtractGradient(x))[:, 0]

        binding = prog.AddConstraint(constraints, e.lower_bound()[index], e.upper_bound()[index], z)
        return prog, z, box, linear, binding

    def rebind(self, evaluate, lower, upper, linear=(), box=None) -> None:
        """This program for another problem of its shape (:class:`ProgramCache`): the evaluation,
        the rows' bounds, the linear rows and the box replaced in place; Drake's programs (this
        one and its working sets) are kept. A program holds nothing of its solves (SNOPT starts
        from the guess each time), so a rebound program solves as a new one."""
        self._evaluate, self._key = evaluate, None
        self.constraint.evaluator().UpdateLowerBound(np.asarray(lower, float))
        self.constraint.evaluator().UpdateUpperBound(np.asarray(upper, float))
        for binding, (A, lo, hi) in zip(self.linear, linear):
            binding.evaluator().UpdateCoefficients(np.atleast_2d(A), lo, hi)
        if box is not None:
            self.box.evaluator().set_bounds(box[0], box[1])

    def solve(self, guess, kind: str = "all") -> SolveStats:
        """Run the solver from ``guess``; the statistics cover this run only. ``kind`` says what
        the guess is (:mod:`~quad_drake.planning.solve`): ``"warm"`` (a re-plan's, near the last
        solution) is solved on its working set, the rows near a bound at the guess
        (:meth:`_solve_working_set`); ``"refined"`` (a refinement's, the last solution) on that
        working set plus the program's ``kept`` rows within :data:`KEPT_REACH` of a bound, and
        ``"cold"`` (a planner's own first guess) on the rows within :data:`COLD_MARGIN` of a bound
        plus every ``kept`` row, both on every row for a program without ``kept`` rows; ``"all"`` on every row. A working set
        needs SNOPT and ``settings.working_set``."""
        if kind not in SOLVE_KINDS:
            raise ValueError(f"unknown kind of guess {kind!r}; known: {', '.join(SOLVE_KINDS)}")
        guess = np.asarray(guess, dtype=float)
        self.evaluations, self.evaluations_s, self._key = 0, 0.0, None
        print_path = None
        options = self._options
        if self.settings.count_iterations and self.settings.solver == "ipopt":
            fd, print_path = tempfile.mkstemp(suffix=".ipopt.txt")
            os.close(fd)
            options = self.settings.options(print_path)
        try:
            start = time.perf_counter()
            rows = self._working_rows(guess, kind)
            if rows is not None:
                result, solution = self._solve_working_set(guess, rows, options, kind != "warm")
            else:
                result = self.solver.Solve(self.prog, guess, options)
                solution = result.GetSolution(self.z)
            elapsed = time.perf_counter() - start
            iterations = _read_iterations(print_path) if print_path else None
        finally:
            if print_path and os.path.exists(print_path):
                os.unlink(print_path)
        return SolveStats(
            solution=solution, converged=result.is_success(),
            status=_status(result, self.settings.solver),
            iteration_limit=result.get_solution_result() == SolutionResult.kIterationLimit,
            cost=float(result.get_optimal_cost()),
            evaluations=self.evaluations, solver_s=elapsed, evaluations_s=self.evaluations_s,
            iterations=iterations,
        )  # fmt: skip

    def _working_rows(self, guess, kind: str):
        """The first working set of a solve from a ``kind`` of ``guess`` (:meth:`solve`), or None
        for every row."""
        if kind == "all" or not (self.settings.working_set and self.settings.solver == "snopt"):
            return None
        if kind == "warm":
            return self._binding(self._rows(guess))
        if self._kept is None:
            return None
        g = self._rows(guess)
        if kind == "cold":
            return self._binding(g, COLD_MARGIN) | self._kept
        e = self.constraint.evaluator()  # a refinement's: the kept rows within reach of a bound
        near = (g > e.upper_bound() - KEPT_REACH) | (g < e.lower_bound() + KEPT_REACH)
        return self._binding(g) | (self._kept & near)

    def _solve_working_set(self, guess, rows, options, once: bool):
        """SNOPT on the rows that can bind, ``rows`` (those within :data:`WORKING_MARGIN` of a
        bound at the guess, a cold guess's within :data:`COLD_MARGIN`, a cold guess's ``kept``
        rows and a refined guess's within :data:`KEPT_REACH`: the guess alone, so a re-plan depends on its arguments
        and not on what the program solved before, and one diagram flown twice flies one
        flight), then every row at the solution (to the feasibility
        tolerance on the bound's scale; a NaN row is violated). A row left out binds nowhere on
        the way, so the solution is one of the whole program's. A warm guess is solved again from
        the solution with the rows it violates or nears added, until none is violated (at most
        :data:`WORKING_ROUNDS` runs, then one with every row from the last solution), and a run
        that fails is the re-plan's failure (each run has the settings' major iterations: a
        failing re-plan stops within one run's). Any other guess whose run fails or violates a row
        is solved on every row from the guess, as without a working set (from a far guess each
        new round restarts SNOPT's Hessian). SNOPT's cost grows with the rows it factorises (a
        dense 24 × 112 problem of this shape: 9.0 ms with every row, 2.2 ms with the 18 near its
        solution; docs/decisions.md)."""
        e = self.constraint.evaluator()
        lower, upper = e.lower_bound(), e.upper_bound()
        tolerance = self.settings.feasibility_tolerance
        slack_low = tolerance * np.maximum(1.0, _magnitude(lower))
        slack_high = tolerance * np.maximum(1.0, _magnitude(upper))
        for _ in range(1 if once else WORKING_ROUNDS):
            prog, z = self._working_program(rows)
            result = self.solver.Solve(prog, guess, options)
            solution = result.GetSolution(z)
            if not result.is_success():
                if once:
                    break  # every row from the guess, as without a working set
                return result, solution  # a failed re-plan fails within its run's iterations
            g = self._rows(solution)
            violated = ~rows & ~((g >= lower - slack_low) & (g <= upper + slack_high))  # NaN: violated
            if not violated.any():
                return result, solution
            if once:
                break
            rows, guess = rows | violated | self._binding(g), solution
        result = self.solver.Solve(self.prog, guess, options)
        return result, result.GetSolution(self.z)


class ProgramCache:
    """Programs by shape (variables, rows, linear rows, box, settings) for planners built again
    and again (a planner's re-plans, each a new planner of the same shape): building a program
    and its working set costs more than rebinding one (~0.2 ms of a 3 ms re-plan;
    docs/decisions.md). Its programs have no ``kept`` rows (the direct method's)."""

    SHAPES = 8
    """Shapes kept, the most recently used (refinements add nodes: a long flight meets many)."""

    def __init__(self):
        self._programs = {}

    def program(self, n, evaluate, lower, upper, settings: SolverSettings, linear=(), box=None) -> NonlinearProgram:
        """A program of this shape, rebound to ``evaluate`` and these bounds, or a new one."""
        key = (n, len(lower), tuple(np.shape(np.atleast_2d(A)) for A, _, _ in linear), box is not None, settings)
        program = self._programs.pop(key, None)
        if program is None:
            program = NonlinearProgram(n, evaluate, lower, upper, settings, linear, box)
        else:
            program.rebind(evaluate, lower, upper, linear, box)
        self._programs[key] = program  # the most recent last
        while len(self._programs) > self.SHAPES:
            del self._programs[next(iter(self._programs))]
        return program


def _magnitude(bound) -> np.ndarray:
    """``|bound|`` where it is finite, else 0 (an absent bound sets no scale)."""
    return np.where(np.isfinite(bound), np.abs(bound), 0.0)


WORKING_MARGIN = 0.25
"""A nonlinear row is in the working set when its value is within this fraction of its scale (the
larger of the value's and the bound's magnitudes) of a bound."""
COLD_MARGIN = 0.1
"""The margin of a planner's own first guess's working set (besides its ``kept`` rows): the zero
guess hovers at the start, where the thrust is 80 % of its limit (9.81 of 12.18 m/s²), within
:data:`WORKING_MARGIN` of it although 2.4 m/s² away, and hover is no solution's thrust (a
refinement's guess, the last solution, keeps the warm margin); a row the solution then violates
sends the guess to every row."""
KEPT_REACH = 0.5
"""A refinement's working set holds the ``kept`` rows (distances, m) within this of a bound at its
guess, the solution on the nodes before: the refinement moves the path by centimetres where it
cut a corner, and a row left out that the solution violates sends the guess to every row
(mission iii-b's refinements: 14 % faster, the same plan, against every shaft row)."""
WORKING_ROUNDS = 3
"""Working-set runs before one with every row."""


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
