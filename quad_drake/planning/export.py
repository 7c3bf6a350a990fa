"""The plan JSON contract (ARCHITECTURE.md) and a plan's figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quad_drake import plots


def plan_json(mission_id: str, method: str, result, samples: int = 501) -> dict:
    """``{"mission", "method", "basis", "solver", "success", "cost", "iterations", "solve_time_s",
    "t_final", "samples": {"t", "x", "u"}}`` plus the feasibility verdict; states and inputs come
    from the flat map, so ``x`` is what eq. 2.31 produces from ``u``."""
    if samples < 2:
        raise ValueError(f"--samples must be >= 2, got {samples}")
    t, x, u = result.reference.sample(samples)
    data = {
        "mission": mission_id,
        "method": method,
        "basis": getattr(result, "basis", "tau^k/max(1,k(k-1))"),
        "solver": getattr(result, "solver", "snopt"),
        "success": bool(result.success),
        "message": result.message,
        "cost": None if not np.isfinite(result.cost) else float(result.cost),
        "iterations": getattr(result, "iterations", None),
        "solve_time_s": result.solve_time_s,
        "t_final": float(result.reference.duration),
        "nodes": result.nodes,
        "samples": {"t": t.tolist(), "x": x.tolist(), "u": u.tolist()},
    }
    if method == "output-space":
        data.update({
            "worst_violation": None if not np.isfinite(result.worst_violation) else float(result.worst_violation),
            "worst_constraint": result.worst_constraint,
            "worst_time_s": float(result.worst_time_s),
            "refinements": result.refinements,
            "coefficients": result.coefficients.tolist(),
        })  # fmt: skip
    return data


def write_plan_figures(out: Path, mission_id: str, problem, result, samples: int = 501) -> list[Path]:
    """The 3-D path with obstacles and the states/inputs against their limits (Fig. 3.12–3.14)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t, x, u = result.reference.sample(samples)
    verdict = "feasible" if result.success else "FAILED"
    how = f"{result.basis} basis, {result.solver}" if hasattr(result, "basis") else "direct method"
    title = f"{mission_id}: {how}, cost {result.cost:.3f}, t_f {result.reference.duration:.2f} s ({verdict})"
    return [
        plots.plot_plan_3d(t, x, problem.obstacles, problem.goal, out / "path3d.png", title),
        plots.plot_plan_states(t, x, u, problem.vehicle.limits, out / "states.png", title),
    ]
