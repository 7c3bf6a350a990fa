"""Chapter 3 reproduction report: Tables 3.1–3.2, Fig. 3.5–3.11 and section 4.4's gradient study.

``quad-drake report [--out DIR] [--quick]`` writes ``report.md`` (ours beside the thesis's), a
``report.json`` with every figure and the PNGs into DIR.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quad_drake import missions
from quad_drake.planning import gradients
from quad_drake.planning.bases import BASES, condition_table, conditioning
from quad_drake.planning.output_space import OutputSpacePlanner, PlannerOptions
from quad_drake.planning.problem import PlanningProblem
from quad_drake.plots import plt, save_figure
from quad_drake.reports import Record, write_report_files

MISSIONS = {"i": "i-b", "ii": "ii-b", "iii": "iii-b"}
THESIS_ITERATIONS = {  # Table 3.1 (fmincon iterations): columns vertical (i), obstacle (ii), well (iii)
    "monomial": {"i": 85, "ii": 17, "iii": 30},
    "laguerre": {"i": 33, "ii": 18, "iii": 21},
    "chebyshev": {"i": 33, "ii": 17, "iii": 15},
    "taylor": {"i": 30, "ii": 20, "iii": 30},
}
THESIS_TIME_S = {"i": 1.8, "ii": 2.0, "iii": 7.2}  # Table 3.2, 5th-order Laguerre, fmincon, 3 GHz


def _problem(key):
    return PlanningProblem.from_mission(missions.load(MISSIONS[key]))


@dataclass(frozen=True)
class Iterations(Record):
    """Table 3.1, one basis on one mission: SNOPT's function evaluations, IPOPT's iterations,
    each solver's success and cost, and the thesis's fmincon iterations."""

    snopt_evaluations: int
    snopt_success: bool
    snopt_cost: float
    snopt_refinements: int
    ipopt_iterations: int
    ipopt_success: bool
    ipopt_cost: float
    thesis_iterations: int

    def markdown(self) -> str:
        flag = "" if self.snopt_success and self.ipopt_success else " (failed)"
        return f"{self.snopt_evaluations} / {self.ipopt_iterations} — thesis {self.thesis_iterations}{flag}"


def iterations_table(bases=BASES) -> dict[str, dict[str, Iterations]]:
    """Table 3.1: per basis and mission, SNOPT function evaluations, IPOPT iterations, success."""
    table = {}
    for basis in bases:
        table[basis] = {}
        for key in MISSIONS:
            problem = _problem(key)
            snopt = OutputSpacePlanner(problem, PlannerOptions(basis=basis)).solve()
            ipopt = OutputSpacePlanner(problem, PlannerOptions(basis=basis, solver="ipopt")).solve()
            table[basis][key] = Iterations(
                snopt_evaluations=snopt.evaluations, snopt_success=snopt.success,
                snopt_cost=snopt.cost, snopt_refinements=snopt.refinements,
                ipopt_iterations=ipopt.iterations, ipopt_success=ipopt.success,
                ipopt_cost=ipopt.cost, thesis_iterations=THESIS_ITERATIONS[basis][key],
            )  # fmt: skip
    return table


@dataclass(frozen=True)
class Timing(Record):
    """Table 3.2, one mission: median wall time of a whole solve, the thesis's, the speed-up."""

    median_s: float
    thesis_s: float
    speedup: float
    success: bool
    cost: float

    def markdown(self, key: str) -> str:
        return f"| {key} | {1e3 * self.median_s:.1f} ms | {self.thesis_s} s | {self.speedup:.0f}× | {self.cost:.4f} |"


def timing_table(repeats: int = 7) -> dict[str, Timing]:
    """Table 3.2: median wall time of a whole ``solve()`` (5th-order Laguerre, SNOPT)."""
    table = {}
    for key in MISSIONS:
        problem = _problem(key)
        samples, result = [], None
        for _ in range(repeats):
            planner = OutputSpacePlanner(problem, PlannerOptions(count_iterations=False))
            start = time.perf_counter()
            result = planner.solve()
            samples.append(time.perf_counter() - start)
        median = statistics.median(samples)
        table[key] = Timing(median_s=median, thesis_s=THESIS_TIME_S[key], speedup=THESIS_TIME_S[key] / median,
                            success=result.success, cost=result.cost)
    return table


def topology(basis: str, pairs=((0, 1), (2, 3), (4, 5)), half_width: float = 1.0, points: int = 41):
    """Cost (eq. 3.48) of mission ii over pairs of x-coefficients around the optimum (Fig. 3.10–3.11).

    Returns ``(optimum coefficients, {pair: (grid offsets, cost grid)})``.
    """
    problem = _problem("ii")
    planner = OutputSpacePlanner(problem, PlannerOptions(basis=basis))
    optimum = planner.solve().coefficients.ravel()
    offsets = np.linspace(-half_width, half_width, points)
    grids = {}
    for i, j in pairs:
        cost = np.empty((points, points))
        for r, di in enumerate(offsets):
            for c, dj in enumerate(offsets):
                a = optimum.copy()
                a[4 * i] += di  # coefficient i of the x output (layout a[k, j] -> 4k + j)
                a[4 * j] += dj
                cost[r, c] = planner._cost(a)[0][0]
        grids[(i, j)] = (offsets, cost)
    return optimum, grids


def plot_topology(path: Path, basis: str, **kwargs) -> Path:
    """Contours of the cost over three coefficient pairs (Fig. 3.10 Laguerre, 3.11 monomial)."""
    _, grids = topology(basis, **kwargs)
    fig, axes = plt.subplots(1, len(grids), figsize=(5 * len(grids), 4), layout="constrained")
    for ax, ((i, j), (offsets, cost)) in zip(np.atleast_1d(axes), grids.items()):
        contour = ax.contourf(offsets, offsets, cost, levels=25, cmap="viridis")
        fig.colorbar(contour, ax=ax)
        ax.plot(0, 0, "r+")
        ax.set_xlabel(f"Δ a{j} (x)")
        ax.set_ylabel(f"Δ a{i} (x)")
    fig.suptitle(f"Mission ii cost (eq. 3.48) around the optimum, {basis} basis")
    return save_figure(fig, path)


@dataclass(frozen=True)
class GradientStudy(Record):
    """Section 4.4: the three gradient routes at mission ii's optimum (:func:`gradients.study`),
    beside the thesis's times."""

    rows: int
    variables: int
    time_s: dict[str, float]
    max_difference_from_analytic: dict[str, float]
    value_check: float
    thesis_s: dict[str, float]

    def markdown(self) -> list[str]:
        t, d = self.time_s, self.max_difference_from_analytic
        return [f"## Section 4.4 — gradient of cost + {self.rows - 1} constraint rows w.r.t. {self.variables} coefficients", "",
                "| route | time per gradient | max |difference| from analytic |", "|---|---|---|",
                f"| analytic (chain rule, used by the planner) | {1e3 * t['analytic']:.3f} ms | — |",
                f"| Drake AutoDiffXd | {1e3 * t['autodiff']:.3f} ms | {d['autodiff']:.1e} |",
                f"| central finite differences | {1e3 * t['finite_difference']:.3f} ms | {d['finite_difference']:.1e} |",
                f"| thesis: analytic / MATLAB AD | {1e3 * self.thesis_s['analytic']:.1f} ms / "
                f"{1e3 * self.thesis_s['matlab_ad']:.1f} ms | — |"]  # fmt: skip


def gradient_study() -> GradientStudy:
    """Section 4.4: the three gradient routes at mission ii's optimum."""
    problem = _problem("ii")
    optimum = OutputSpacePlanner(problem).solve().coefficients.ravel()
    result = gradients.study(OutputSpacePlanner(problem), optimum)
    return GradientStudy(rows=result.rows, variables=result.variables, time_s=result.time_s,
                         max_difference_from_analytic=result.max_difference, value_check=result.value_check,
                         thesis_s={"analytic": gradients.THESIS_ANALYTIC_S, "matlab_ad": gradients.THESIS_AD_S})


@dataclass(frozen=True)
class Chapter3Report(Record):
    """Tables 3.1 (by basis and mission) and 3.2 (by mission), section 4.4's gradients and the
    condition numbers of Fig. 3.5–3.9 (by ``basis|T|raw`` or ``basis|T|scaled``)."""

    iterations: dict[str, dict[str, Iterations]]
    timing: dict[str, Timing]
    gradients: GradientStudy
    conditioning: dict[str, float]

    def markdown(self) -> str:
        lines = ["# Chapter 3 reproduction (generated by `quad-drake report`)", "",
                 "## Table 3.1 — iterations per basis (ours: SNOPT function evaluations / IPOPT iterations; thesis: fmincon iterations)", "",
                 "| basis | vertical (i) | obstacle (ii) | well (iii) |", "|---|---|---|---|"]
        lines += [f"| {basis} | " + " | ".join(row[key].markdown() for key in MISSIONS) + " |"
                  for basis, row in self.iterations.items()]
        lines += ["", "## Table 3.2 — solve time, 5th-order Laguerre (ours: median wall time of a whole solve incl. dense check)", "",
                  "| mission | ours | thesis | speed-up | cost (m/s) |", "|---|---|---|---|---|"]
        lines += [row.markdown(key) for key, row in self.timing.items()]
        lines += ["", *self.gradients.markdown(),
                  "", "## Conditioning (Fig. 3.5–3.9): condition number of the basis matrix on [0, T]", "",
                  "| basis | T | raw t | scaled |", "|---|---|---|---|"]
        cond = self.conditioning
        for basis in BASES:
            for T in (7.0, 25.0):
                lines.append(f"| {basis} | {T:g} s | {cond[f'{basis}|{T}|raw']:.3g} | {cond[f'{basis}|{T}|scaled']:.3g} |")
        lines += ["", "Figures: `conditioning.png`, `topology_laguerre.png` (Fig. 3.10), `topology_monomial.png` (Fig. 3.11).", ""]
        return "\n".join(lines)


def write_report(out: Path, quick: bool = False) -> Path:
    """Run every study and write report.md, report.json and the figures into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cond = condition_table(5, (7.0, 25.0))
    report = Chapter3Report(
        iterations=iterations_table(("laguerre", "monomial") if quick else BASES),
        timing=timing_table(repeats=2 if quick else 7),
        gradients=gradient_study(),
        conditioning={f"{name}|{T}|{'scaled' if scaled else 'raw'}": v for (name, T, scaled), v in cond.items()},
    )
    plot_conditioning(out / "conditioning.png")
    points = 11 if quick else 41
    plot_topology(out / "topology_laguerre.png", "laguerre", points=points)
    plot_topology(out / "topology_monomial.png", "monomial", points=points)
    return write_report_files(out, "report", report)


def plot_conditioning(path, order: int = 5, t_values=(1, 2, 3, 4, 5), durations=(7.0, 15.0, 25.0),
                      n_points: int = 201) -> Path:
    """PNG: monomial vs Taylor sensitivities ``|Γ_k(t)|`` at each ``t`` (as Fig. 3.5–3.9, raw time)
    and a bar chart of the basis-matrix condition numbers, raw vs scaled, per basis and duration."""
    path = Path(path)
    t_values = tuple(float(t) for t in t_values)
    mono = conditioning("monomial", order, t_values, False, max(durations), n_points)
    tayl = conditioning("taylor", order, t_values, False, max(durations), n_points)
    table = condition_table(order, durations, n_points)

    n_t = len(t_values)
    fig = plt.figure(figsize=(max(10.0, 2.4 * n_t), 7.5))
    grid = fig.add_gridspec(2, n_t, height_ratios=(1.0, 1.3))
    k = np.arange(order + 1)
    for i, t in enumerate(t_values):
        ax = fig.add_subplot(grid[0, i])
        ax.semilogy(k, np.maximum(mono.sensitivities[i], 1e-300), "o-", label="monomial $t^k$")
        ax.semilogy(k, np.maximum(tayl.sensitivities[i], 1e-300), "s--", label="Taylor $t^k/k!$")
        ax.set_title(f"t = {t:g} s")
        ax.set_xlabel("k")
        ax.grid(True, which="both", alpha=0.3)
        if i == 0:
            ax.set_ylabel(r"$|\partial f/\partial a_k|$")
            ax.legend(loc="lower left", fontsize=8)

    ax = fig.add_subplot(grid[1, :])
    n_dur = len(durations)
    width = 0.8 / (2 * n_dur)
    x0 = np.arange(len(BASES))
    for j, T in enumerate(durations):
        for m, sc in enumerate((False, True)):
            values = [table[(name, float(T), sc)] for name in BASES]
            offset = (2 * j + m - (2 * n_dur - 1) / 2) * width
            ax.bar(x0 + offset, values, width, label=f"T = {T:g} s, {'scaled τ=t/T' if sc else 'raw t'}",
                   color=plt.cm.tab20(2 * j + (1 - m)), edgecolor="k", linewidth=0.4)
    ax.set_yscale("log")
    ax.set_xticks(x0, BASES)
    ax.set_ylabel("cond(basis matrix)")
    ax.set_title(f"Condition number of the {n_points}×{order + 1} basis matrix on [0, T]")
    ax.grid(True, axis="y", which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=n_dur)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, path)
