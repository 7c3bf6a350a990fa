"""The plan JSON contract (docs/architecture.md, Contracts) and a plan's figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quad_drake import plots
from quad_drake.flatness import FlatnessSingularityError


def _number(value):
    return None if value is None or not np.isfinite(value) else float(value)


def _sampled(result, samples: int):
    """``(t, x, u)`` of the result's reference, or None: it has none, or it failed and its flat
    map is singular (e.g. a climb planned in a microsecond), so it has no states to show."""
    if result.reference is None:
        return None
    try:
        return result.reference.sample(samples)
    except FlatnessSingularityError:
        if result.success:
            raise
        return None


def plan_json(mission_id: str, method: str, result, samples: int = 501) -> dict:
    """``{"mission", "method", "basis", "solver", "success", "cost", "iterations", "solve_time_s",
    "t_final", "samples": {"t", "x", "u"}}`` plus the feasibility verdict; states and inputs come
    from the flat map, so ``x`` is what eq. 2.31 produces from ``u``. A direct-method solution
    rejected outright (zero speed in flight, a singular flat map) has no reference: ``t_final``
    is null and the samples are empty; a failed plan whose flat map is singular keeps its
    ``t_final`` and has empty samples."""
    if samples < 2:
        raise ValueError(f"--samples must be >= 2, got {samples}")
    reference = result.reference
    t, x, u = _sampled(result, samples) or (np.zeros(0),) * 3
    data = {
        "mission": mission_id,
        "method": method,
        "basis": result.basis,
        "solver": result.solver,
        "success": bool(result.success),
        "feasible": bool(result.feasible),
        "message": result.message,
        "cost": _number(result.cost),
        "iterations": result.iterations,
        "evaluations": result.evaluations,
        "solve_time_s": result.solve_time_s,
        "t_final": None if reference is None else float(reference.duration),
        "nodes": result.nodes,
        "worst_violation": _number(result.worst_violation),
        "worst_constraint": result.worst_constraint,
        "worst_time_s": _number(result.worst_time_s),
        "refinements": result.refinements,
        "samples": {"t": t.tolist(), "x": x.tolist(), "u": u.tolist()},
    }
    if method == "output-space":
        data["coefficients"] = result.coefficients.tolist()
    else:
        data.update({"speed_parametrisation": result.speed,
                     "tau_f": _number(result.tau_f), "t_final_eq513": _number(result.t_final_eq513),
                     "variables": np.asarray(result.variables).tolist()})
    return data


def write_plan_figures(out: Path, mission_id: str, problem, result, samples: int = 501,
                       method: str = "output-space") -> list[Path]:
    """The 3-D path with obstacles and the states/inputs against their limits (Fig. 3.12–3.14);
    for the direct method also the speed profile and the virtual argument (Fig. 5.10–5.11);
    none for a plan without states (:func:`plan_json`)."""
    sampled = _sampled(result, samples)
    if sampled is None:
        return []
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t, x, u = sampled
    verdict = "feasible" if result.success else "FAILED"
    how = "direct method" if method == "direct" else f"{result.basis} basis, {result.solver}"
    title = f"{mission_id}: {how}, cost {result.cost:.3f}, t_f {result.reference.duration:.2f} s ({verdict})"
    figures = [
        plots.plot_plan_3d(t, x, problem.obstacles, problem.goal, out / "path3d.png", title),
        plots.plot_plan_states(t, x, u, problem.vehicle.limits, out / "states.png", title),
    ]
    if method == "direct":
        figures.append(plots.plot_plan_speed(result.reference, problem.vehicle.limits, out / "speed.png", title))
    return figures
