"""Issue 3's speed targets: output-space planning of missions i–iii, Drake's DirectCollocation on
mission ii (31 and 61 knots) in the same run, and the warm-started re-plan; each also reports
``over_snopt_floor``, its median over the ``snopt_floor`` benchmark's, timed in the same run.
Issue 21's: plans ii and iii at most 1× and 3× ``snopt_floor`` (:data:`FLOOR_FACTOR`), the warm
re-plan at most 0.5× (:data:`~quad_drake.benchmarks.REPLAN_FLOOR_FACTOR`).
Issue 20's ``fly_first_plan_ii_b``: the first plan of ``fly ii-b`` (and of ``plan ii-b``, the same
:func:`~quad_drake.online.planners.first_plan`), from the mission to the plan, at most
1.5 × ``plan_output_space_ii`` timed alongside it.

Each output-space run builds a fresh planner (not timed) and times ``solve()`` whole: every
solver call, dense feasibility check and node refinement. The thesis's times (Table 3.2, MATLAB
fmincon on a 3 GHz PC) are reported beside ours.
"""

import numpy as np

from quad_drake import missions
from quad_drake.benchmarks import REPLAN_FLOOR_FACTOR, SNOPT_FLOOR, benchmark, ratio_to, relative_to, time_split
from quad_drake.baselines.dircol import build_program, solve_program
from quad_drake.online.planners import first_plan
from quad_drake.planning.output_space import OutputSpacePlanner, PlannerOptions
from quad_drake.planning.problem import PlanningProblem

THESIS_S = {"i": 1.8, "ii": 2.0, "iii": 7.2}
FLOOR_FACTOR = {"ii": 1.0, "iii": 3.0}
"""Issue 21's targets for plans ii and iii: at most this many ``snopt_floor`` solves."""
TARGET_S = {"i": 0.020, "ii": 0.020, "iii": 0.050}
MISSION = {"i": "i-b", "ii": "ii-b", "iii": "iii-b"}
_last = {}


def planner_for(key):
    problem = PlanningProblem.from_mission(missions.load(MISSION[key]))
    return lambda: OutputSpacePlanner(problem, PlannerOptions(count_iterations=False))


def solve_and_keep(key):
    def run(planner):
        _last[key] = planner.solve()

    return run


def output_space_check(key):
    name = f"plan_output_space_{key}"

    def check(results):
        result, median = _last[key], results[name]["median_s"]
        extra = {
            "success_dense_check": bool(result.success),
            "cost_m_per_s": result.cost,
            "evaluations": result.evaluations,
            "refinements": result.refinements,
            **time_split(result),
            "thesis_s": THESIS_S[key],
            "speedup_vs_thesis": THESIS_S[key] / median,
        }
        ratio = ratio_to(results, name, SNOPT_FLOOR)
        return extra, bool(result.success) and median <= TARGET_S[key] and ratio <= FLOOR_FACTOR.get(key, float("inf"))

    return check


def _output_space_target(key):
    ratio = f", ≤ {FLOOR_FACTOR[key]:g}× snopt_floor" if key in FLOOR_FACTOR else ""
    return f"≤ {1e3 * TARGET_S[key]:.0f} ms{ratio}, dense check passes"


for _key in ("i", "ii", "iii"):
    _name = f"plan_output_space_{_key}"
    benchmark(_name, setup=planner_for(_key), repeats=7,
              target=_output_space_target(_key),
              check=relative_to(SNOPT_FLOOR, _name, output_space_check(_key)))(solve_and_keep(_key))


FIRST_PLAN_FACTOR = 1.5
"""``fly_first_plan_ii_b``'s target: at most this many ``plan_output_space_ii`` solves."""


def first_plan_check(results):
    result = _last["first"]
    ratio = ratio_to(results, "fly_first_plan_ii_b", "plan_output_space_ii")
    extra = {"success": bool(result.success), "evaluations": result.evaluations, "cost_m_per_s": result.cost,
             **time_split(result)}
    return extra, bool(result.success) and ratio <= FIRST_PLAN_FACTOR


@benchmark("fly_first_plan_ii_b", setup=lambda: missions.load("ii-b"), repeats=7,
           target=f"≤ {FIRST_PLAN_FACTOR}× plan_output_space_ii",
           check=relative_to("plan_output_space_ii", "fly_first_plan_ii_b",
                             relative_to(SNOPT_FLOOR, "fly_first_plan_ii_b", first_plan_check)))
def _first_plan(mission):
    _last["first"] = first_plan(mission)


def dircol(knots):
    mission = missions.load("ii-b")
    return lambda: build_program(mission, knots=knots)


def dircol_run(knots):
    def run(program):
        _last[f"dircol_{knots}"] = solve_program(program, record_iterations=False)

    return run


def dircol_check(knots):
    name = f"plan_dircol_ii_{knots}"

    def check(results):
        result = _last[f"dircol_{knots}"]
        ours = results["plan_output_space_ii"]["median_s"]
        extra = {
            "solver_success": result.solver_success,
            "cost_m_per_s": result.cost,
            "mean_speed_dense_m_per_s": result.mean_speed_dense,  # its knot cost understates this
            "min_clearance_knots_m": result.min_clearance_knots_m,
            "min_clearance_dense_m": result.min_clearance_dense_m,
            "ours_speedup": results[name]["median_s"] / ours,
        }
        return extra, (extra["ours_speedup"] >= 100.0) if knots == 31 else None

    check.needs = ("plan_output_space_ii",)
    return check


for _knots in (31, 61):
    _name = f"plan_dircol_ii_{_knots}"
    benchmark(_name, setup=dircol(_knots), repeats=3, target="ours ≥ 100× faster" if _knots == 31 else "reported",
              check=relative_to(SNOPT_FLOOR, _name, dircol_check(_knots)))(dircol_run(_knots))


def warm_setup():
    problem = PlanningProblem.from_mission(missions.load("ii-b"))
    planner = OutputSpacePlanner(problem, PlannerOptions(count_iterations=False))
    first = planner.solve()
    shifted, _ = first.reference.states_inputs([0.1])
    return planner, first, shifted[0]


def warm_check(results):
    result = _last["warm"]
    extra = {"success": bool(result.success), "evaluations": result.evaluations, **time_split(result)}
    ratio = ratio_to(results, "replan_warm_ii", SNOPT_FLOOR)
    return extra, bool(result.success) and ratio <= REPLAN_FLOOR_FACTOR


@benchmark("replan_warm_ii", setup=warm_setup, repeats=21, target=f"≤ {REPLAN_FLOOR_FACTOR}× snopt_floor",
           check=relative_to(SNOPT_FLOOR, "replan_warm_ii", warm_check))
def _warm(state):
    planner, first, start = state
    _last["warm"] = planner.replan(start, 0.1, previous=first)


del np
