"""The one bridge from a planner to Drake's ``MathematicalProgram`` and SNOPT/IPOPT.

A planner hands over one function of its decision variables ``z`` that returns the cost, its
gradient, the nonlinear constraint rows and their Jacobian together (one flat-map pass per
point). The bridge makes that one vectorised cost and one vectorised constraint (values read
with ``ExtractValue``, returned with ``InitializeAutoDiff`` in one call, the Jacobian's sparsity
declared), puts rows that are linear in ``z`` into ``AddLinearConstraint`` (SNOPT keeps them in
its constant matrix), caches the evaluation per point, and calls the solver's ``Solve``
directly. The program is built once per node set; bounds and linear rows are updated in place.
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
    distinct point. ``sparsity``: the (row, column) pairs of the Jacobian that can be non-zero
    (None: dense). ``linear``: ``[(A, lower, upper)]``; ``box``: ``(lower (n,), upper (n,))``.
    """

    def __init__(self, n, evaluate, lower, upper, settings: SolverSettings, linear=(), box=None,
                 sparsity=None, name="z"):
        start = time.perf_counter()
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
        if sparsity is not None:
            self.constraint.evaluator().SetGradientSparsityPattern(list(sparsity))
        self.prog = prog
        self.solver = SnoptSolver() if settings.solver == "snopt" else IpoptSolver()
        self._options = settings.options()
        self.setup_s = time.perf_counter() - start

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

    def set_bounds(self, lower, upper) -> None:
        """New bounds of the nonlinear rows (same count), in place."""
        self.constraint.evaluator().UpdateLowerBound(np.asarray(lower, float))
        self.constraint.evaluator().UpdateUpperBound(np.asarray(upper, float))

    def solve(self, guess) -> SolveStats:
        """Run the solver from ``guess``; the statistics cover this run only."""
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
            result = self.solver.Solve(self.prog, guess, options)
            elapsed = time.perf_counter() - start
            iterations = _read_iterations(print_path) if print_path else None
        finally:
            if print_path and os.path.exists(print_path):
                os.unlink(print_path)
        return SolveStats(
            solution=result.GetSolution(self.z), converged=result.is_success(),
            status=_status(result, self.settings.solver),
            iteration_limit=result.get_solution_result() == SolutionResult.kIterationLimit,
            cost=float(result.get_optimal_cost()),
            evaluations=self.evaluations, solver_s=elapsed, evaluations_s=self.evaluations_s,
            iterations=iterations,
        )  # fmt: skip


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
