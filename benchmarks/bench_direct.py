"""Speed targets of Taranenko's direct method (thesis chapter 5,
:mod:`quad_drake.planning.direct.planner`) beside the output-space planner (chapter 3).

* ``plan_direct_ii``: mission ii-b (round the sphere) with the mission's own arrival T = 15 s
  (eq. 5.49, w = 1): ≤ 10 ms, dense check passes.
* ``plan_direct_vertical_min_time``: mission i-min-time (5 m climb, w = 1, T = 0): ≤ 10 ms,
  t_f ≤ 1.25 × the analytic bang-bang optimum for u1 ∈ [u1_min, u1_max] of
  ``DRAGANFLYER_V.limits`` (accelerate at u1_max − g, brake at g − u1_min), dense check passes.
* ``plan_direct_iii``: mission iii-b (into the mine shaft, T = 25 s): ≤ 25 ms.
* ``replan_direct_moving``: a warm re-plan (:meth:`DirectMethodPlanner.replan`) from the moving
  state at t = 3 s of the **i-w075** plan (5 m climb, w = 0.75, T = 5 s; new T = 5 − 3 s), with
  position, velocity, acceleration and jerk continuous at the junction: ≤ 0.5× ``snopt_floor``
  (issue 21; :data:`~quad_drake.benchmarks.REPLAN_FLOOR_FACTOR`). i-w075 was
  picked because its cost is a genuine trade-off (fuel against arrival): on the fixed-arrival
  missions (i-t5, i-b, ii-b, iii-b at t = 3 s, w = 1, T > 0) the warm guess already arrives at
  T − t, the cost ``(t_f − T)²`` is zero at the first evaluation and the re-plan measures only
  the guess, SNOPT's set-up and the dense check (1 evaluation, ≈ 5–7 ms unloaded; iii-b ≈ 17 ms,
  its dense check of the shaft dominating); i-min-time (T = 0, flight over by t = 3 s) re-planned
  at t = 1 s converges too (15 evaluations, a node refinement, ≈ 40 ms).
* ``compare_direct_vs_output_space``: :func:`quad_drake.reports.planner_comparison.compare_planners`
  in quick form (one repeat per guess, 3 poor guesses, missions i-min-time, ii-b, iii-b):
  convergence and guess dependence of both planners; prints the table.

Setup (not timed) builds the planners (and, for the re-plan, the first plan and its state at
t = 3 s); the timed part is ``solve()`` / ``replan()`` whole: guess, every solver call, dense
check and node refinement. Each check reports success, evaluations, t_f and the ratio direct /
output space (> 1: the direct method is slower) of medians timed inside the check with the two
planners run alternately (7 each, same process, so the ratio holds on a loaded machine): the
output-space planner on the same mission (fresh planner per run, ``solve()`` whole; for the
re-plan its warm ``replan`` from its own plan's state at t = 3 s, ``shift`` = 3 s). The
``plan_*`` and ``replan_*`` benchmarks also report ``over_snopt_floor`` (median over the
``snopt_floor`` benchmark's, same run).
"""

import math
import statistics
import time

import numpy as np

from quad_drake import missions
from quad_drake.benchmarks import REPLAN_FLOOR_FACTOR, SNOPT_FLOOR, benchmark, ratio_to, relative_to, time_split
from quad_drake.planning.constraints import mission_constraints, worst_violation
from quad_drake.reports.planner_comparison import compare_planners, markdown_table, summarise
from quad_drake.planning.direct.planner import Boundary, DirectMethodPlanner, DirectOptions
from quad_drake.planning.output_space import OutputSpacePlanner, PlannerOptions
from quad_drake.planning.problem import PlanningProblem
from quad_drake.vehicle import DRAGANFLYER_V, G

TARGET_S = {"ii": 0.010, "vertical_min_time": 0.010, "iii": 0.025}
MISSION = {"ii": "ii-b", "vertical_min_time": "i-min-time", "iii": "iii-b"}
REPLAN_MISSION, REPLAN_AT_S = "i-w075", 3.0
BANG_BANG_FACTOR = 1.25
OUTPUT_SPACE_REPEATS = 7
_last = {}


def bang_bang_time(distance, u1_min, u1_max, g=G):
    """Rest-to-rest vertical minimum time (climb): accelerate at ``u1_max − g``, brake at
    ``g − u1_min``; peak speed v with v²/2 (1/a1 + 1/a2) = d, t = v (1/a1 + 1/a2)."""
    a1, a2 = u1_max - g, g - u1_min
    s = 1.0 / a1 + 1.0 / a2
    return math.sqrt(2.0 * distance / s) * s


def _interleaved(direct, output_space, repeats=OUTPUT_SPACE_REPEATS):
    """Median wall times of two workloads run alternately (each ``(setup, run)``; setup not timed,
    one warm-up run each) — a ratio that holds on a loaded machine — and the last results."""
    times = ([], [])
    results = [None, None]
    for setup, run in (direct, output_space):
        run(setup())
    for _ in range(repeats):
        for k, (setup, run) in enumerate((direct, output_space)):
            value = setup()
            start = time.perf_counter()
            results[k] = run(value)
            times[k].append(time.perf_counter() - start)
    return statistics.median(times[0]), statistics.median(times[1]), results[1]


def output_space_workload(name):
    problem = PlanningProblem.from_mission(missions.load(name))
    return (lambda: OutputSpacePlanner(problem, PlannerOptions(count_iterations=False)),
            lambda planner: planner.solve())


# -- plans from rest -------------------------------------------------------------------------------
def direct_setup(key):
    mission = missions.load(MISSION[key])
    return lambda: DirectMethodPlanner(mission, DirectOptions())


def direct_run(key):
    def run(planner):
        _last[key] = planner.solve()

    return run


def direct_check(key):
    name = f"plan_direct_{key}"

    def check(results):
        result, median = _last[key], results[name]["median_s"]
        mission = missions.load(MISSION[key])
        d_median, os_median, os_result = _interleaved(
            (direct_setup(key), lambda planner: planner.solve()), output_space_workload(MISSION[key]))
        extra = {
            "mission": MISSION[key],
            "success_dense_check": bool(result.success),
            "message": result.message,
            "evaluations": int(result.evaluations),
            "refinements": result.refinements,
            "nodes": result.nodes,
            **time_split(result),
            "t_final_s": result.t_final,
            "cost": result.cost,
            "worst_violation_dense": result.worst_violation,
            "output_space_success": bool(os_result.success),
            "output_space_evaluations": os_result.evaluations,
            "interleaved_direct_median_s": d_median,
            "interleaved_output_space_median_s": os_median,
            "direct_over_output_space": d_median / os_median,
        }
        met = bool(result.success) and median <= TARGET_S[key]
        if key == "vertical_min_time":
            lim = DRAGANFLYER_V.limits
            distance = float(np.linalg.norm(np.asarray(mission.goal.position) - mission.start.state()[:3]))
            t_bb = bang_bang_time(distance, lim.u1_min, lim.u1_max)
            ratio = result.t_final / t_bb
            # an independent dense check on the mission's own constraints and the vehicle's limits
            t, x, u = result.reference.sample(2001)
            worst = worst_violation(mission_constraints(mission, lim), t, x, u)
            extra.update({"bang_bang_s": t_bb, "t_final_over_bang_bang": ratio,
                          "independent_dense_worst": float(worst.value),
                          "u1_range": f"[{u[:, 0].min():.3f}, {u[:, 0].max():.3f}] of "
                                      f"[{lim.u1_min}, {lim.u1_max}]"})
            met = met and ratio <= BANG_BANG_FACTOR and worst.value <= 1e-6
        return extra, met

    return check


_TARGETS = {
    "ii": "≤ 10 ms, dense check passes",
    "vertical_min_time": "≤ 10 ms, t_f ≤ 1.25 t_bb, dense",
    "iii": "≤ 25 ms, dense check passes",
}
for _key in ("ii", "vertical_min_time", "iii"):
    benchmark(f"plan_direct_{_key}", setup=direct_setup(_key), repeats=9, target=_TARGETS[_key],
              check=relative_to(SNOPT_FLOOR, f"plan_direct_{_key}", direct_check(_key)))(direct_run(_key))


# -- warm re-plan from a moving state --------------------------------------------------------------
_replan_state = {}


def replan_setup():
    if "first" not in _replan_state:  # the first plan is the same every time: solve it once
        planner = DirectMethodPlanner(missions.load(REPLAN_MISSION), DirectOptions())
        first = planner.solve()
        flat = first.reference.flat([REPLAN_AT_S])[:, :, 0]
        _replan_state.update(planner=planner, first=first, flat=flat, start=Boundary.from_flat(flat))
    s = _replan_state
    return s["planner"], s["start"]


@benchmark("replan_direct_moving", setup=replan_setup, repeats=21,
           target=f"≤ {REPLAN_FLOOR_FACTOR}× snopt_floor, C³ junction",
           check=relative_to(SNOPT_FLOOR, "replan_direct_moving", lambda results: replan_check(results)))
def _replan(state):
    planner, start = state
    _last["replan"] = planner.replan(start, REPLAN_AT_S, previous=_replan_state["first"])


def output_space_replan_workload():
    problem = PlanningProblem.from_mission(missions.load(REPLAN_MISSION))
    options = PlannerOptions(count_iterations=False)
    first = OutputSpacePlanner(problem, options).solve()
    x, _ = first.reference.states_inputs([REPLAN_AT_S])
    return (lambda: OutputSpacePlanner(problem, options),
            lambda planner: planner.replan(x[0], REPLAN_AT_S, previous=first))


def replan_check(results):
    result = _last["replan"]
    s = _replan_state
    first = s["first"]
    junction = np.nan
    if result.reference is not None:
        new = result.reference.flat([0.0])[:4, :, 0]
        scale = np.maximum(np.abs(s["flat"][:4]), 1.0)
        junction = float(np.max(np.abs(new - s["flat"][:4]) / scale))
    d_median, os_median, os_result = _interleaved((replan_setup, lambda st: st[0].replan(
        st[1], REPLAN_AT_S, previous=first)), output_space_replan_workload())
    extra = {
        "mission": f"{REPLAN_MISSION}, moving state at t = {REPLAN_AT_S} s",
        "start_speed_m_per_s": float(np.linalg.norm(s["flat"][1, :3])),
        "success_dense_check": bool(result.success),
        "message": result.message,
        "evaluations": int(result.evaluations),
        "first_plan_t_final_s": first.t_final,
        "t_final_s": result.t_final,
        "arrival_total_s": REPLAN_AT_S + result.t_final,
        "junction_rel_error_p_v_a_j": junction,
        "output_space_replan_success": bool(os_result.success),
        "interleaved_direct_median_s": d_median,
        "interleaved_output_space_median_s": os_median,
        "direct_over_output_space": d_median / os_median,
    }
    extra.update(time_split(result))
    ratio = ratio_to(results, "replan_direct_moving", SNOPT_FLOOR)
    met = bool(result.success) and junction <= 1e-6 and ratio <= REPLAN_FLOOR_FACTOR
    return extra, met


# -- comparison ------------------------------------------------------------------------------------
QUICK = {"repeats": 1, "poor_guesses": 3, "seed": 0}


@benchmark("compare_direct_vs_output_space", repeats=1, warmup=False,
           target="reported (thesis claim checked)", check=lambda results: compare_check(results))
def _compare(_):
    _last["compare"] = compare_planners(**QUICK)


def compare_check(results):
    rows = _last["compare"]
    summary = summarise(rows)
    print(markdown_table(rows, summary), flush=True)
    extra = {"settings": ", ".join(f"{k}={v}" for k, v in QUICK.items()), "rows": len(rows),
             "thesis_claim_holds": summary["claim_holds"],
             "claim_holds_on_missions": f"{summary['claim_holds_on']} of {summary['missions']}"}
    for key, s in summary["per_planner"].items():
        extra[f"{key}: poor from-guess rate"] = s["poor_from_guess_rate"]
        extra[f"{key}: poor/default time"] = s["poor_time_ratio"]
    return extra, None
