"""The one solve loop of every planner, and the :class:`Planner` protocol the on-line systems hold.

guess → solve → dense check → node refinement → fallbacks (thesis sections 3.7, 5.4):

1. solve the planner's program from the guess;
2. if the solver stopped at its iteration limit, resume once from its last iterate (a fresh
   start resets SNOPT's quasi-Newton Hessian, which is what stalls: docs/decisions.md); if it
   still did not converge, try the next fallback guess (each node set has its own list);
3. check the plan on the dense grid (:func:`~quad_drake.planning.feasibility.dense_check`);
4. converged and feasible: done. Converged but violated between nodes: the planner inserts
   nodes around the violation and the loop re-solves warm from the last solution, at most
   ``max_refinements`` times.

Every solver run is recorded as an :class:`~quad_drake.planning.result.Attempt`.
"""

from __future__ import annotations

import time
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from quad_drake.flatness import FlatnessSingularityError
from quad_drake.planning.constraints import Violation
from quad_drake.planning.feasibility import dense_check, is_feasible
from quad_drake.planning.problem import PlanningError
from quad_drake.planning.result import Attempt, PlanResult


@runtime_checkable
class Planner(Protocol):
    """What a trajectory generator needs of a planner (both planners implement it).

    ``solve()`` plans the problem it was built with; ``replan(state, t_now, previous)`` plans
    again to the same goal under the same constraints from a measured 12-element ``state`` at
    time ``t_now`` on the reference ``previous`` (a :class:`PlanResult`, or None), with the
    time left before the arrival. Both return a :class:`PlanResult`.
    """

    def solve(self) -> PlanResult: ...

    def replan(self, state, t_now: float, previous: PlanResult | None = None) -> PlanResult: ...


def time_left(t_now, duration: float) -> float:
    """The time budget left at ``t_now`` s of a problem ``duration`` s long, for a re-plan;
    :class:`PlanningError` unless ``0 <= t_now < duration``."""
    t_now = float(t_now)
    if not 0.0 <= t_now < duration:
        raise PlanningError(f"a re-plan needs 0 <= t_now < {duration:g} s (the problem's duration), got {t_now:g}")
    return duration - t_now


class Transcription(Protocol):
    """What a planner gives the solve loop: its program for the current nodes and the maps from
    a solution to a reference."""

    nodes: int

    def program(self): ...

    def reference_of(self, z): ...

    def refine(self, reference, violation: Violation) -> None: ...


GUESS_KINDS = {"warm": "warm", "default": "cold", "refined": "refined"}
"""How the program solves a guess, by the guess's name
(:meth:`~quad_drake.planning.program.NonlinearProgram.solve`'s ``kind``; any other name: every
row). ``"warm"``, a re-plan's warm start (the plan being flown, restarted: near a solution of the
program it was made by), on its working set. ``"default"``, a planner's own first guess, and
``"refined"``, a refinement's (the last solution), on their working set plus the program's
``kept`` rows (every row for a program without them). The output-space planner keeps its obstacle
rows: the zero guess's distance to an obstacle says nothing about where the path will go (from
it, mission ii's sphere rows are far from their bound; without them the working set grew three
times, 80 evaluations against 16); a refinement's guess holds those within half a metre of their
bound. Every other guess (a caller's, the fallbacks) is solved on every row: a constructed guess
through mission iii-a's shaft once led its MBPC plan to a node set SNOPT could not solve."""


def solve_loop(transcription, constraints, guess, fallbacks: Callable[[], list], max_refinements: int,
               guess_name: str = "default", resume: bool = True) -> tuple[PlanResult, np.ndarray]:
    """Run the loop of the module docstring; returns the result and the last solution ``z``.

    ``fallbacks()`` gives a fresh list of ``(name, make_guess)`` for each node set; ``resume``
    false skips step 2's resumption.
    The result's ``message`` says why it stopped; a planner may add to it.
    """
    start = time.perf_counter()
    attempts, refinements = [], 0
    pending = fallbacks()
    timing = {"setup_s": 0.0, "solver_s": 0.0, "evaluations_s": 0.0, "dense_check_s": 0.0}
    reference = worst = None
    message = ""
    iterations = None
    while True:
        built = time.perf_counter()
        program = transcription.program()
        timing["setup_s"] += time.perf_counter() - built
        stats = program.solve(guess, kind=GUESS_KINDS.get(guess_name, "all"))
        timing["solver_s"] += stats.solver_s
        timing["evaluations_s"] += stats.evaluations_s
        if stats.iterations is not None:
            iterations = (iterations or 0) + stats.iterations
        attempts.append(Attempt(guess_name, transcription.nodes, stats.converged, stats.status,
                                stats.evaluations, stats.solver_s))
        if resume and stats.iteration_limit and not guess_name.startswith("resumed"):
            guess, guess_name = stats.solution, f"resumed {guess_name}"
            continue
        if not stats.converged and pending:  # a guess stalled in a local infeasibility
            guess_name, make = pending.pop(0)
            guess = make()
            continue
        z = stats.solution
        checked = time.perf_counter()
        try:
            reference = transcription.reference_of(z)
            worst = dense_check(reference, constraints)
        except (PlanningError, FlatnessSingularityError) as err:
            reference, worst = None, Violation(np.inf, None, None, None)
            message = f"solution rejected: {err}"
            break
        finally:
            timing["dense_check_s"] += time.perf_counter() - checked
        feasible = is_feasible(worst)
        if stats.converged and feasible:
            message = "feasible on the dense grid"
            break
        if not stats.converged:
            message = (f"{program.settings.solver} failed ({stats.status}); worst constraint "
                       f"{_describe(worst)}")
            if feasible:
                message += "; its last iterate is feasible on the dense grid (optimality not proven)"
            break
        if refinements >= max_refinements:
            message = f"violates {_describe(worst)} between nodes after {refinements} refinements"
            break
        transcription.refine(reference, worst)  # corner cut between nodes: more nodes, warm start
        refinements += 1
        guess, guess_name = z, "refined"
        pending = fallbacks()
    feasible = reference is not None and is_feasible(worst)
    result = PlanResult(
        success=bool(stats.converged and feasible), feasible=bool(feasible), reference=reference,
        cost=stats.cost if reference is not None else float("nan"),
        solve_time_s=time.perf_counter() - start, evaluations=sum(a.evaluations for a in attempts),
        message=message, worst=worst, solver=program.settings.solver, status=stats.status,
        nodes=transcription.nodes, refinements=refinements, attempts=attempts,
        iterations=iterations if iterations is not None else sum(a.evaluations for a in attempts),
        timing=timing,
    )  # fmt: skip
    return result, z


def _describe(worst: Violation) -> str:
    row = f": {worst.row}" if worst.row else ""
    at = f" at t = {worst.time:.2f} s" if worst.time is not None else ""
    return f"{worst.constraint}{row} = {worst.value:.3g}{at}"
