"""Direct method (chapter 5) against the output-space planner (chapter 3): convergence and
dependence on the initial guess (the thesis's claim for the direct method, chapter 5).

For each mission both planners are solved

* from their **default** guess — the direct method's own (:meth:`DirectMethodPlanner.solve`
  with ``initial_guess=None``: jerks along the flight, a cruise speed profile, detour waypoints
  round obstacles) and the output-space planner's thesis guess (all-zero coefficients,
  :meth:`OutputSpacePlanner.zero_guess`);
* from ``poor_guesses`` deliberately **poor** guesses, seeded:

  - direct: the default scaled variables with every free jerk component (and free path
    coefficient, order > 7) multiplied by an independent factor in [−2, 3] plus a lateral
    perturbation uniform in ±½ of the jerk's norm (so components that are zero in the default —
    y and z of a flight along x — move too), every free speed coefficient multiplied by a factor
    in [0.2, 5] and, for a moving end, τ_f by a factor in [0.5, 2];
  - output space: random coefficients, uniform in ±1.5 × the RMS of the x, y, z coefficients of
    the planner's own zero-guess solution (yaw zero), i.e. of the solution's magnitude but with
    no knowledge of its shape.

Both planners, as shipped, recover from a failed solve: the direct method retries from its
fallback guesses (the straight line, then a slower cruise) and then escalates to other speed
parametrisations from their default guesses (``DirectOptions.escalation``, where present); the
output-space planner retries from zeros, then a straight line. That hides guess dependence, so
every row reports both ``success`` (the planner's answer, all recoveries allowed) and
``from_guess`` (success *without* any of them: the solver converged from the guess given, node
refinements allowed). Recoveries are detected by wrapping the planners' fallback methods
(and, for the direct method, its inner solve, so escalated attempts are seen too) while the
comparison runs; nothing else is changed.

Times are wall-clock medians of ``solve()`` whole (fresh planner per run, construction not
timed) over ``repeats`` consecutive runs per guess, all in one process. ``evaluations`` counts the
distinct function evaluations (direct: ``iterations`` summed over every attempt, escalations
included; output space: ``evaluations``), all solver calls of the solve included.

The costs of the two planners are different objectives (direct: eq. 5.49 with the mission's
``w, T``; output space: eq. 3.48, mean speed over a fixed duration): compare costs within a
planner only.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quad_drake import missions as _missions
from quad_drake.planning.direct.planner import DirectMethodPlanner, DirectOptions
from quad_drake.planning.output_space import OutputSpacePlanner, PlannerOptions
from quad_drake.planning.problem import PlanningProblem
from quad_drake.reports import Record, write_report_files

__all__ = ["DEFAULT_MISSIONS", "PlannerComparison", "compare_planners", "markdown_table", "summarise",
           "write_comparison"]

DEFAULT_MISSIONS = ("i-min-time", "ii-b", "iii-b")
JERK_FACTOR = (-2.0, 3.0)
SPEED_FACTOR = (0.2, 5.0)
TAU_FACTOR = (0.5, 2.0)
COEF_SCALE = 1.5
FIELDS = ("mission", "planner", "guess", "kind", "success", "from_guess", "evaluations", "cost",
          "t_final", "refinements", "median_solve_s", "message")


# -- guesses -------------------------------------------------------------------------------------
def direct_default_guess(planner: DirectMethodPlanner) -> np.ndarray:
    """The guess :meth:`DirectMethodPlanner.solve` builds for ``initial_guess=None``."""
    waypoints = planner.detour_waypoints()
    return planner.guess_through(waypoints) if waypoints else planner.initial_guess()


def direct_poor_guess(planner: DirectMethodPlanner, rng: np.random.Generator) -> np.ndarray:
    """A seeded poor guess of the direct method's scaled variables (see the module docstring)."""
    z = direct_default_guess(planner).copy()
    for sl in (planner.i_j0, planner.i_jf):
        if sl is not None:
            j = z[sl]
            norm = float(np.linalg.norm(j))
            z[sl] = j * rng.uniform(*JERK_FACTOR, size=j.shape) + rng.uniform(-0.5, 0.5, size=j.shape) * norm
    if planner.i_path.stop > planner.i_path.start:
        p = z[planner.i_path]
        z[planner.i_path] = p * rng.uniform(*JERK_FACTOR, size=p.shape)
    z[planner.i_speed] *= rng.uniform(*SPEED_FACTOR, size=z[planner.i_speed].shape)
    if planner.i_tau is not None:
        z[planner.i_tau] *= rng.uniform(*TAU_FACTOR)
    return z


def output_space_poor_guess(solution: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Random coefficients (M+1, 4) of the magnitude of ``solution``'s x, y, z coefficients."""
    solution = np.asarray(solution, dtype=float)
    scale = float(np.sqrt(np.mean(solution[:, :3] ** 2)))
    guess = np.zeros_like(solution)
    guess[:, :3] = rng.uniform(-COEF_SCALE, COEF_SCALE, size=solution[:, :3].shape) * scale
    return guess


# -- runs ----------------------------------------------------------------------------------------
def _fell_back(result) -> bool:
    """Whether the plan needed more than its first guess: the first solver run did not converge,
    or a fallback guess or another speed parametrisation was tried (the solve loop's attempts)."""
    first = result.attempts[0] if result.attempts else None
    return first is None or not first.converged or any(a.guess not in (first.guess, "refined") for a in result.attempts)


def _run(make_planner, guess, repeats):
    """``repeats`` fresh solves from ``guess`` (None: the default) → (result, times, fell back,
    evaluations of every attempt)."""
    times, fell_back, result = [], False, None
    for _ in range(repeats):
        planner = make_planner()
        start = time.perf_counter()
        result = planner.solve(guess)
        times.append(time.perf_counter() - start)
        fell_back = fell_back or _fell_back(result)
    return result, times, fell_back, result.evaluations


def _run_direct(mission, options, guess, repeats):
    return _run(lambda: DirectMethodPlanner(mission, options), guess, repeats)


def _run_output_space(problem, options, guess, repeats):
    return _run(lambda: OutputSpacePlanner(problem, options), guess, repeats)


def _row(mission, planner, guess, kind, result, times, fell_back, evaluations):
    t_final = float(result.t_final)
    return {
        "mission": mission, "planner": planner, "guess": guess, "kind": kind,
        "success": bool(result.success), "from_guess": bool(result.success and not fell_back),
        "evaluations": int(evaluations), "cost": float(result.cost), "t_final": t_final,
        "refinements": int(result.refinements), "median_solve_s": float(statistics.median(times)),
        "message": str(result.message),
    }  # fmt: skip


# -- the comparison ------------------------------------------------------------------------------
def compare_planners(missions=DEFAULT_MISSIONS, repeats: int = 3, poor_guesses: int = 3, seed: int = 0,
                     direct_options: DirectOptions | None = None,
                     output_options: PlannerOptions | None = None, warmup: bool = True) -> list[dict]:
    """Rows (dicts with :data:`FIELDS`) for both planners on each mission, from the default guess
    (``guess`` = ``"default"`` / ``"zero"``, ``kind`` = ``"default"``) and ``poor_guesses`` seeded
    poor guesses (``guess`` = ``"poor-1"`` …, ``kind`` = ``"poor"``). Options default to
    ``DirectOptions()`` and ``PlannerOptions(count_iterations=False)``; ``warmup`` solves each
    planner once from its default guess, untimed, before a mission's rows (first-call caches)."""
    direct_options = DirectOptions() if direct_options is None else direct_options
    output_options = PlannerOptions(count_iterations=False) if output_options is None else output_options
    if repeats < 1 or poor_guesses < 0:
        raise ValueError(f"repeats must be >= 1 and poor_guesses >= 0, got {repeats}, {poor_guesses}")
    rows = []
    for index, name in enumerate(missions):
        mission = _missions.load(name)
        problem = PlanningProblem.from_mission(mission)
        rng = np.random.default_rng([seed, index])
        if warmup:
            DirectMethodPlanner(mission, direct_options).solve()
            OutputSpacePlanner(problem, output_options).solve()

        # direct method
        result, times, fell, evals = _run_direct(mission, direct_options, None, repeats)
        rows.append(_row(name, "direct", "default", "default", result, times, fell, evals))
        reference_planner = DirectMethodPlanner(mission, direct_options)
        for k in range(poor_guesses):
            z = direct_poor_guess(reference_planner, rng)
            result, times, fell, evals = _run_direct(mission, direct_options, z, repeats)
            rows.append(_row(name, "direct", f"poor-{k + 1}", "poor", result, times, fell, evals))

        # output-space planner
        zero = OutputSpacePlanner(problem, output_options).zero_guess()
        result, times, fell, evals = _run_output_space(problem, output_options, zero, repeats)
        rows.append(_row(name, "output-space", "zero", "default", result, times, fell, evals))
        solution = result.coefficients
        for k in range(poor_guesses):
            guess = output_space_poor_guess(solution, rng).ravel()
            result, times, fell, evals = _run_output_space(problem, output_options, guess, repeats)
            rows.append(_row(name, "output-space", f"poor-{k + 1}", "poor", result, times, fell, evals))
    return rows


def summarise(rows) -> dict:
    """Per mission and planner: poor-guess success rates, evaluations and time relative to the
    default guess, cost spread; and whether the thesis's claim holds on these rows."""
    out = {}
    for (mission, planner) in dict.fromkeys((r["mission"], r["planner"]) for r in rows):
        mine = [r for r in rows if r["mission"] == mission and r["planner"] == planner]
        default = next(r for r in mine if r["kind"] == "default")
        poor = [r for r in mine if r["kind"] == "poor"]
        ok = [r for r in poor if r["success"]]
        scale = max(abs(default["cost"]), 1e-3)  # relative; absolute for a cost ≈ 0 (a met arrival T)
        out[f"{mission}/{planner}"] = {
            "mission": mission, "planner": planner,
            "default_success": default["success"], "default_evaluations": default["evaluations"],
            "default_median_s": default["median_solve_s"],
            "poor": len(poor),
            "poor_success_rate": len(ok) / len(poor) if poor else math.nan,
            "poor_from_guess_rate": sum(r["from_guess"] for r in poor) / len(poor) if poor else math.nan,
            "poor_median_evaluations": statistics.median(r["evaluations"] for r in poor) if poor else math.nan,
            "poor_median_s": statistics.median(r["median_solve_s"] for r in poor) if poor else math.nan,
            "poor_time_ratio": (statistics.median(r["median_solve_s"] for r in poor) / default["median_solve_s"]
                                if poor else math.nan),
            "poor_max_cost_gap": (max(abs(r["cost"] - default["cost"]) / scale for r in ok) if ok else math.nan),
        }  # fmt: skip
    verdict = {}
    for mission in dict.fromkeys(r["mission"] for r in rows):
        d, o = out.get(f"{mission}/direct"), out.get(f"{mission}/output-space")
        if d is None or o is None or not d["poor"]:
            continue
        verdict[mission] = {
            # better convergence: converges from at least as many poor guesses (without fallbacks)
            "direct_converges_more_often": d["poor_from_guess_rate"] >= o["poor_from_guess_rate"],
            # less guess dependence: a poor guess costs it relatively less extra time
            "direct_less_slowdown": d["poor_time_ratio"] <= o["poor_time_ratio"],
        }
    holds = [v["direct_converges_more_often"] and v["direct_less_slowdown"] for v in verdict.values()]
    return {"per_planner": out, "per_mission": verdict,
            "claim_holds": bool(holds) and all(holds), "claim_holds_on": sum(holds), "missions": len(holds)}


def _share(value) -> str:
    """A rate as a percentage; ``—`` where there is none (no poor guesses, a failed solve: NaN,
    or None in JSON)."""
    return "—" if value is None or not math.isfinite(value) else f"{value:.0%}"


def _number(value, fmt: str, scale: float = 1.0) -> str:
    """``scale × value`` in ``fmt``; ``—`` where there is none (NaN, or None in JSON)."""
    return "—" if value is None or not math.isfinite(value) else format(scale * value, fmt)


def markdown_table(rows, summary: dict | None = None) -> str:
    """The rows (and the summary, if given) as markdown."""
    lines = [("| mission | planner | guess | success | from guess | evaluations | refinements | cost | t_f (s) "
              "| median solve (ms) |"), "|---|---|---|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['mission']} | {r['planner']} | {r['guess']} | {'yes' if r['success'] else 'NO'} "
                     f"| {'yes' if r['from_guess'] else 'no'} | {r['evaluations']} | {r['refinements']} "
                     f"| {_number(r['cost'], '.4g')} | {_number(r['t_final'], '.3f')} "
                     f"| {_number(r['median_solve_s'], '.1f', 1e3)} |")
    if summary is not None:
        lines += ["", ("| mission | planner | poor: success | poor: from guess | evals default → poor (median) "
                       "| time poor / default | max cost gap (rel.) |"), "|---|---|---:|---:|---:|---:|---:|"]
        for s in summary["per_planner"].values():
            lines.append(f"| {s['mission']} | {s['planner']} | {_share(s['poor_success_rate'])} "
                         f"| {_share(s['poor_from_guess_rate'])} | {s['default_evaluations']} → "
                         f"{_number(s['poor_median_evaluations'], 'g')} | {_number(s['poor_time_ratio'], '.2f')} "
                         f"| {_number(s['poor_max_cost_gap'], '.3g')} |")
        lines += ["", (f"Thesis claim (direct method converges better and depends less on the guess) holds on "
                       f"{summary['claim_holds_on']} of {summary['missions']} missions: "
                       f"{'yes' if summary['claim_holds'] else 'NO'}.")]
        for mission, v in summary["per_mission"].items():
            lines.append(f"- {mission}: converges from poor guesses at least as often: "
                         f"{'yes' if v['direct_converges_more_often'] else 'no'}; smaller slowdown from a poor "
                         f"guess: {'yes' if v['direct_less_slowdown'] else 'no'}")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class PlannerComparison(Record):
    """The comparison as written: the settings it ran with, its rows (:func:`compare_planners`)
    and their :func:`summarise`."""

    settings: dict
    rows: tuple[dict, ...]
    summary: dict

    def markdown(self) -> str:
        return "# Direct method vs output-space planner\n\n" + markdown_table(self.rows, self.summary)


def write_comparison(out: Path, rows: list[dict] | None = None, **kwargs) -> tuple[Path, Path]:
    """Write the comparison as ``<out>.md`` (markdown tables and the verdict) and ``<out>.json``
    (settings, rows, summary) through :func:`~quad_drake.reports.write_report_files` — ``out`` a
    file name, any suffix dropped, or a directory (then ``direct_vs_output_space.{md,json}`` in
    it). ``rows``: from an earlier :func:`compare_planners`, else it runs with ``kwargs``.
    Returns the two paths."""
    out = Path(out)
    if out.suffix in (".md", ".json"):
        stem = out.with_suffix("")
    elif out.is_dir() or not out.suffix:
        stem = out / "direct_vs_output_space"
    else:
        stem = out.with_suffix("")
    if rows is None:
        rows = compare_planners(**kwargs)
    settings = {k: (list(v) if isinstance(v, tuple) else v) for k, v in kwargs.items()
                if isinstance(v, (int, float, str, tuple, list))}
    report = PlannerComparison(settings, tuple(rows), summarise(rows))
    md = write_report_files(stem.parent, stem.name, report)
    return md, stem.with_suffix(".json")
