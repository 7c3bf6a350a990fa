"""``snopt_floor``: what a solve shaped like our planners' costs on this machine.

The planners (chapter 3's output-space program, chapter 5's direct method) hand SNOPT a few dozen
variables and one vectorised Python row evaluator with an analytic Jacobian; the output-space
program of mission ii has 24 coefficients. This benchmark is a fixed program of that shape:

* 24 variables ``z``, cost ``|z - 1|^2`` (a C++ quadratic cost, no Python call);
* 112 smooth inequality rows in **one** Python constraint,
  ``g_k(z) = (a_k . z)^2 + sin(d_k . z) / 2 <= 1`` (polynomial and trigonometric features),
  with ``a_k``, ``d_k`` drawn once from ``N(0, 1/24)`` (``default_rng(0)``). Every row depends on
  every variable, as the planners' node rows depend on every coefficient, so the Jacobian is
  dense and no sparsity pattern is declared;
* start ``0.1 N(0, 1)`` (``default_rng(1)``): inside the feasible set, away from the optimum,
  where 13 rows are active.

The evaluator reads the values with ``ExtractValue`` and returns
``InitializeAutoDiff(value, jacobian @ ExtractGradient(z))`` in one call (pydrake 1.58 has no
float-only route for a Python constraint with a user gradient: SNOPT evaluates it in AutoDiffXd).
The program and solver are built once; the timed part is ``SnoptSolver().Solve(prog, x0,
options)`` with the planners' SNOPT options. The problem is well conditioned: it takes the same
path every run (9 evaluations with drake 1.58, also from other ``0.1 N(0, 1)`` starts), so its
time is that of the solver, pydrake's AutoDiff marshalling and the Python calls on this machine.
"""

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram, SnoptSolver, SolverOptions

from quad_drake.benchmarks import SNOPT_FLOOR, benchmark

VARIABLES, ROWS = 24, 112
_last = {}


class FloorProblem:
    """The fixed program, its start point and the solver (built once)."""

    def __init__(self):
        rng = np.random.default_rng(0)
        self.a = rng.normal(size=(ROWS, VARIABLES)) / np.sqrt(VARIABLES)
        self.d = rng.normal(size=(ROWS, VARIABLES)) / np.sqrt(VARIABLES)
        self.evaluations = 0
        prog = MathematicalProgram()
        self.z = prog.NewContinuousVariables(VARIABLES, "z")
        prog.AddQuadraticErrorCost(np.eye(VARIABLES), np.ones(VARIABLES), self.z)
        self.binding = prog.AddConstraint(self._evaluate, np.full(ROWS, -np.inf), np.ones(ROWS), self.z,
                                          "snopt floor rows")
        self.prog = prog
        self.x0 = 0.1 * np.random.default_rng(1).normal(size=VARIABLES)
        self.solver = SnoptSolver()
        self.options = SolverOptions()
        sid = self.solver.solver_id()
        for key, value in (("Major feasibility tolerance", 1e-7), ("Major optimality tolerance", 1e-4),
                           ("Major iterations limit", 500), ("Verify level", -1)):
            self.options.SetOption(sid, key, value)

    def rows(self, z):
        """The 112 row values and their Jacobian (112, 24)."""
        az, dz = self.a @ z, self.d @ z
        value = az ** 2 + 0.5 * np.sin(dz)
        jacobian = (2.0 * az)[:, None] * self.a + (0.5 * np.cos(dz))[:, None] * self.d
        return value, jacobian

    def _evaluate(self, z):
        self.evaluations += 1
        if z.dtype != object:
            return self.rows(z)[0]
        value, jacobian = self.rows(ExtractValue(z).ravel())
        return InitializeAutoDiff(value, jacobian @ ExtractGradient(z))[:, 0]

    def solve(self, x0=None):
        self.evaluations = 0
        return self.solver.Solve(self.prog, self.x0 if x0 is None else x0, self.options)


_problem = []


def floor_problem() -> FloorProblem:
    if not _problem:
        _problem.append(FloorProblem())
    return _problem[0]


def floor_check(results):
    problem, result = floor_problem(), _last["result"]
    z = result.GetSolution(problem.z)
    value, _ = problem.rows(z)
    evaluations = _last["evaluations"]
    extra = {
        "success": bool(result.is_success()),
        "evaluations": evaluations,
        "active_rows": int(np.sum(value > 1.0 - 1e-6)),
        "cost": float(result.get_optimal_cost()),
        "per_evaluation_ms": 1e3 * results[SNOPT_FLOOR]["median_s"] / max(evaluations, 1),
    }
    return extra, bool(result.is_success()) and bool(value.max() <= 1.0 + 1e-6)


@benchmark(SNOPT_FLOOR, setup=floor_problem, repeats=15, target="reported (planners: over_snopt_floor)",
           check=floor_check)
def _floor(problem):
    _last["result"] = problem.solve()
    _last["evaluations"] = problem.evaluations
