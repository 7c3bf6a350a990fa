"""Chapter 5 reproduction report: Taranenko's direct method beside the thesis (section 5.4–5.5).

``quad-drake report --chapter 5 [--out DIR] [--quick]`` runs seven studies and writes
``report.md`` (ours beside the thesis's), ``report.json`` (every number) and the PNG figures:

1. minimum-time 5 m climb against the analytic bang-bang optimum (Fig. 5.7–5.8, eq. 5.51–5.52 corrected);
2. fixed arrival T = 5 / 10 s with w = 1 and w = 0.75 (Fig. 5.9–5.12);
3. a sweep of eq. 5.49's weight w at T = 5 s (Fig. 5.13–5.16, the Pareto frontier);
4. Table 5.1: mission ii planned for minimum fuel (eq. 5.50) and minimum distance (eq. 5.49,
   w = 0), both costs evaluated on both plans (Fig. 5.3);
5. the radial-speed cost eq. 5.53 against eq. 5.49 on mission ii-c (Fig. 5.21–5.22);
6. topology of the cost, the maximum speed and the obstacle clearance over pairs of free
   variables around mission ii-b's optimum (Fig. 5.4–5.6).
7. missions i-d, i-c and i-e planned by the direct method and flown with LQR on the full model
   in their wind (Fig. 5.17–5.20).

Every number comes from a run made by :func:`write_report`; runs that do not converge are kept
and flagged (never dropped). Costs of Table 5.1 are evaluated here on a dense time grid of the
reference, independently of the planner's node quadrature.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
from tqdm import tqdm

from quad_drake import missions
from quad_drake.atomic import json_safe
from quad_drake.planning.constraints import min_clearance
from quad_drake.planning.direct.planner import (
    DirectMethodPlanner,
    DirectOptions,
    DirectResult,
)
from quad_drake.plots import plt, save_figure
from quad_drake.reports import write_report_files
from quad_drake.vehicle import DRAGANFLYER_V, G

THESIS = {
    "min_time_s": 3.26,  # section 5.5, Fig. 5.7
    "min_time_ratio_text": 1.5,  # "1.5 times greater than the optimal one"
    "bang_bang_spec_s": 2.25,  # docs/conventions.md, Corrected equations (u1 <= 12.28 m/s^2)
    "arrival_s": {"i-t5": 5.0, "i-t10": 10.0, "i-w075": 6.2, "i-w075-T10": 10.2},  # Fig. 5.9-5.12
    "table_5_1": {  # Table 5.1: (fuel cost Φu, distance cost Φ)
        "min_fuel": {"fuel_cost": 33.3732, "distance_cost": 2.8791},
        "min_distance": {"fuel_cost": 36.848, "distance_cost": 0.2797},
    },
}
SAMPLES = 1001
"""Points of the dense time grid every plan is evaluated on."""


# ---------------------------------------------------------------------------------------------
def bang_bang(distance: float, u1_max: float, u1_min: float, g: float = G) -> dict:
    """Minimum-time rest-to-rest vertical climb of ``distance`` m with ``u1_min <= u1 <= u1_max``
    (thrust/mass, m/s²): accelerate at ``a1 = u1_max − g``, then decelerate at ``a2 = g − u1_min``.
    ``v = sqrt(2 d / (1/a1 + 1/a2))`` is the peak climb rate; returns the switch and final times."""
    a1, a2 = u1_max - g, g - u1_min
    if a1 <= 0 or a2 <= 0:
        raise ValueError(f"bang-bang needs u1_min < g < u1_max, got {u1_min}, {g}, {u1_max}")
    s = 1.0 / a1 + 1.0 / a2
    v = math.sqrt(2.0 * distance / s)
    return {"distance_m": distance, "u1_max": u1_max, "u1_min": u1_min, "a1": a1, "a2": a2,
            "v_peak": v, "t_switch_s": v / a1, "t_final_s": v * s}


def bang_bang_profile(bb: dict, t) -> tuple[np.ndarray, np.ndarray]:
    """Altitude (m, up) and u1 of the bang-bang climb ``bb`` at times ``t`` (held after t_f)."""
    t = np.clip(np.asarray(t, dtype=float), 0.0, bb["t_final_s"])
    up = t <= bb["t_switch_s"]
    h = np.where(up, 0.5 * bb["a1"] * t**2, bb["distance_m"] - 0.5 * bb["a2"] * (bb["t_final_s"] - t) ** 2)
    return h, np.where(up, bb["u1_max"], bb["u1_min"])


def eq549_optimum(w: float, T: float, length: float) -> float:
    """Flight time minimising eq. 5.49 ``(1 − w) L/t + w (t − T)²`` for a fixed path length L
    (a straight climb): the positive root of ``2 w (t − T) t² = (1 − w) L``; NaN for w = 0."""
    if w <= 0:
        return float("nan")
    roots = np.roots([2.0 * w, -2.0 * w * T, 0.0, -(1.0 - w) * length])
    real = roots.real[(abs(roots.imag) < 1e-9) & (roots.real > 0)]
    return float(real.max()) if len(real) else float(T)


def equivalent_w(t_final: float, T: float, length: float) -> float:
    """The w for which ``t_final`` minimises eq. 5.49 with path length L (inverse of
    :func:`eq549_optimum`): ``w = L / (2 (t − T) t² + L)``."""
    return float(length / (2.0 * (t_final - T) * t_final**2 + length))


def plan_costs(t, x, u) -> dict:
    """Table 5.1's costs of a sampled plan: fuel ``Φu = ∫ u1² dt`` (eq. 5.50 as implemented),
    its mean ``(1/t_f) ∫ u1² dt`` (the printed 1/t_f normalisation), the path length
    ``L = ∫ |v| dt`` and the distance cost ``Φ = L / t_f`` (eq. 5.49 with w = 0)."""
    t = np.asarray(t, dtype=float)
    length = float(np.trapezoid(np.linalg.norm(x[:, 3:6], axis=1), t))
    fuel = float(np.trapezoid(u[:, 0] ** 2, t))
    tf = float(t[-1])
    return {"fuel_cost": fuel, "mean_u1_squared": fuel / tf, "path_length_m": length, "distance_cost": length / tf}


# ---------------------------------------------------------------------------------------------
@dataclass
class Run:
    """One planner run and its reference sampled on :data:`SAMPLES` points (None if rejected)."""

    label: str
    mission: object
    planner: DirectMethodPlanner
    result: DirectResult
    wall_s: float
    t: np.ndarray | None = None
    x: np.ndarray | None = None
    u: np.ndarray | None = None

    @property
    def sampled(self) -> bool:
        return self.t is not None


def _options(**kwargs) -> DirectOptions:
    """DirectOptions from the keys it knows (``escalation`` only if this planner has it)."""
    known = {f.name for f in fields(DirectOptions)}
    return DirectOptions(**{k: v for k, v in kwargs.items() if k in known})


def run_plan(mission_id: str, label: str = "", **options) -> Run:
    """Plan ``mission_id`` with ``DirectOptions(**options)`` and sample its reference."""
    mission = missions.load(mission_id)
    planner = DirectMethodPlanner(mission, _options(**options))
    start = time.perf_counter()
    result = planner.solve()
    run = Run(label or mission_id, mission, planner, result, time.perf_counter() - start)
    if result.reference is not None:
        run.t, run.x, run.u = result.reference.sample(SAMPLES)
    return run


def summary(run: Run) -> dict:
    """The numbers of a run for the JSON and the tables."""
    r, p = run.result, run.planner
    cost = p.options.cost if isinstance(p.options.cost, str) else "callable"
    out = {"label": run.label, "mission": run.mission.id, "cost_function": cost, "w": p.w, "arrival_s": p.arrival,
           "solver": r.solver, "success": bool(r.success), "status": r.status, "message": r.message,
           "t_final_s": r.t_final, "t_final_eq513_s": r.t_final_eq513, "cost": r.cost,
           "evaluations": r.evaluations, "solve_time_s": r.solve_time_s, "wall_s": run.wall_s,
           "worst_constraint": r.worst_constraint, "worst_violation": r.worst_violation}
    if run.sampled:
        speed = np.linalg.norm(run.x[:, 3:6], axis=1)
        out.update({"max_u1": float(run.u[:, 0].max()), "min_u1": float(run.u[:, 0].min()),
                    "max_abs_u1": float(np.abs(run.u[:, 0]).max()), "max_speed": float(speed.max())})
        out.update(plan_costs(run.t, run.x, run.u))
        if run.mission.obstacles:
            out["min_clearance_m"] = min_clearance(run.mission.obstacles, run.x[:, :3])
    return out


def _label(run: Run, text: str) -> str:
    return text if run.result.success else f"{text} (NOT converged)"


def _style(run: Run) -> dict:
    return {} if run.result.success else {"ls": ":", "alpha": 0.8}


# ---------------------------------------------------------------------------------------------
def study_min_time(out: Path, quick: bool) -> dict:
    """Minimum time (w = 1, T = 0) 5 m climb against bang-bang (Fig. 5.7–5.8, eq. 5.51–5.52 corrected)."""
    run = run_plan("i-min-time", "min time", w=1.0, arrival=0.0)
    limits = DRAGANFLYER_V.limits
    distance = float(np.linalg.norm(run.planner.end.flat[0, :3] - run.planner.start.flat[0, :3]))
    bb = bang_bang(distance, limits.u1_max, limits.u1_min)
    row = summary(run)
    row["ratio_to_bang_bang"] = run.result.t_final / bb["t_final_s"]
    figures = []
    if run.sampled:
        t_end = max(run.result.t_final, bb["t_final_s"]) * 1.05
        tb = np.linspace(0.0, t_end, 600)
        hb, ub = bang_bang_profile(bb, tb)
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
        axes[0].plot(run.t, -run.x[:, 2], label=_label(run, f"direct method, t_f = {run.result.t_final:.3f} s"), **_style(run))
        axes[0].plot(tb, hb, "--", label=f"bang-bang, t_f = {bb['t_final_s']:.3f} s")
        axes[0].set_ylabel("altitude −z (m)")
        axes[0].set_title("Minimum-time 5 m climb (Fig. 5.7–5.8)")
        axes[1].plot(run.t, run.u[:, 0], label="direct method", **_style(run))
        axes[1].step(tb, ub, "--", where="post", label="bang-bang")
        for v in (limits.u1_min, limits.u1_max):
            axes[1].axhline(v, color="r", ls=":", lw=0.8)
        axes[1].set_ylabel("u1 (m/s²)")
        axes[1].set_xlabel("time (s)")
        for ax in axes:
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        figures.append(save_figure(fig, out / "min_time.png").name)
    return {"run": row, "bang_bang": bb, "thesis": {"t_final_s": THESIS["min_time_s"],
            "ratio_to_our_bang_bang": THESIS["min_time_s"] / bb["t_final_s"],
            "ratio_to_spec_bang_bang": THESIS["min_time_s"] / THESIS["bang_bang_spec_s"],
            "ratio_text": THESIS["min_time_ratio_text"]}, "figures": figures}  # fmt: skip


ARRIVAL_RUNS = (  # (key, mission, w, T) of Fig. 5.9–5.12
    ("i-t5", "i-t5", 1.0, 5.0),
    ("i-t10", "i-t10", 1.0, 10.0),
    ("i-w075", "i-w075", 0.75, 5.0),
    ("i-w075-T10", "i-w075", 0.75, 10.0),
)


def study_arrival(out: Path, quick: bool) -> dict:
    """Fixed arrival T with w = 1 and w = 0.75: speed and thrust profiles (Fig. 5.9–5.12)."""
    rows, runs = [], []
    for key, mission_id, w, T in ARRIVAL_RUNS:
        run = run_plan(mission_id, key, w=w, arrival=T)
        row = summary(run)
        row["key"] = key
        row["thesis_t_final_s"] = THESIS["arrival_s"][key]
        length = row.get("path_length_m", float("nan"))
        row["eq549_optimum_s"] = eq549_optimum(w, T, length) if np.isfinite(length) else float("nan")
        rows.append(row)
        runs.append(run)
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for run, row in zip(runs, rows):
        if not run.sampled:
            continue
        text = _label(run, f"{row['key']}: w = {row['w']:g}, T = {row['arrival_s']:g} s, t_f = {row['t_final_s']:.2f} s")
        axes[0].plot(run.t, np.linalg.norm(run.x[:, 3:6], axis=1), label=text, **_style(run))
        axes[1].plot(run.t, run.u[:, 0], **_style(run))
    axes[0].set_ylabel("speed (m/s)")
    axes[0].set_title("Vertical 5 m climb, fixed arrival (Fig. 5.10–5.12)")
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_ylabel("u1 (m/s²)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return {"rows": rows, "figures": [save_figure(fig, out / "arrival_speed.png").name]}


def study_w_sweep(out: Path, quick: bool) -> dict:
    """Eq. 5.49's weight w from 0.05 to 1 at T = 5 s (Fig. 5.13–5.16)."""
    ws = (0.05, 0.25, 0.5, 0.75, 1.0) if quick else (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    T = 5.0
    rows, runs = [], []
    for w in ws:
        run = run_plan("i-w075", f"w = {w:g}", w=w, arrival=T)
        row = summary(run)
        row["eq549_optimum_s"] = eq549_optimum(w, T, row["path_length_m"]) if run.sampled else float("nan")
        rows.append(row)
        runs.append(run)
    figures = []
    # Fig. 5.13: altitude and thrust for several w
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    shown = runs if quick else runs[::2]
    for run in shown:
        if run.sampled:
            axes[0].plot(run.t, -run.x[:, 2], label=_label(run, run.label), **_style(run))
            axes[1].plot(run.t, run.u[:, 0], **_style(run))
    axes[0].set_ylabel("altitude −z (m)")
    axes[0].set_title(f"5 m climb, T = {T:g} s, varying w (Fig. 5.13)")
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_ylabel("u1 (m/s²)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    figures.append(save_figure(fig, out / "w_profiles.png").name)
    w = np.array([r["w"] for r in rows])
    ok = np.array([r["success"] for r in rows])
    umax = np.array([r.get("max_abs_u1", np.nan) for r in rows])
    tf = np.array([r["t_final_s"] for r in rows])
    t_opt = np.array([r["eq549_optimum_s"] for r in rows])

    def scatter(ax, xs, ys):
        ax.plot(xs[ok], ys[ok], "o-", label="converged")
        if (~ok).any():
            ax.plot(xs[~ok], ys[~ok], "rx", ms=9, mew=2, label="NOT converged")

    for name, ys, ylabel, title in (("w_max_u1.png", umax, "max |u1| (m/s²)", "Fig. 5.14: max |u1| against w"),
                                     ("w_t_final.png", tf, "t_f (s)", "Fig. 5.15: t_f against w")):
        fig, ax = plt.subplots(figsize=(6, 4))
        scatter(ax, w, ys)
        if name == "w_t_final.png":
            ax.plot(w, t_opt, "k--", lw=0.8, label="eq. 5.49 optimum for the plan's L (no limits)")
        ax.set_xlabel("w")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        figures.append(save_figure(fig, out / name).name)
    fig, ax = plt.subplots(figsize=(6, 4))
    scatter(ax, tf, umax)
    for wi, ti, ui in zip(w, tf, umax):
        if np.isfinite(ti) and np.isfinite(ui):
            ax.annotate(f"{wi:g}", (ti, ui), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel("t_f (s)")
    ax.set_ylabel("max |u1| (m/s²)")
    ax.set_title("Fig. 5.16: Pareto frontier (labels: w)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    figures.append(save_figure(fig, out / "pareto.png").name)
    return {"arrival_s": T, "rows": rows, "figures": figures}


def _sphere_disc(ax, mission, plane: str):
    """The sphere's projection on the x-y or x-altitude plane (a disc of its radius)."""
    for obstacle in mission.obstacles:
        if hasattr(obstacle, "radius") and len(getattr(obstacle, "centre", ())) == 3:  # a sphere
            a = np.linspace(0.0, 2 * np.pi, 200)
            c, r = obstacle.centre, obstacle.radius
            v = c[1] if plane == "xy" else -c[2]
            ax.fill(c[0] + r * np.cos(a), v + r * np.sin(a), color="grey", alpha=0.35, lw=0)


def _plot_paths(ax_xy, ax_xz, runs, labels, mission, title: str):
    """Paths of ``runs`` projected on x-y and x-altitude, over the sphere's projection."""
    for ax, plane in ((ax_xy, "xy"), (ax_xz, "xz")):
        _sphere_disc(ax, mission, plane)
        for run, text in zip(runs, labels):
            if run.sampled:
                v = run.x[:, 1] if plane == "xy" else -run.x[:, 2]
                ax.plot(run.x[:, 0], v, label=_label(run, text), **_style(run))
        ax.set_aspect("equal")
        ax.set_xlabel("north x (m)")
        ax.set_ylabel("east y (m)" if plane == "xy" else "altitude −z (m)")
        ax.set_title(f"{title}: {'top view' if plane == 'xy' else 'side view'}", fontsize=9)


def study_table_5_1(out: Path, quick: bool) -> dict:
    """Table 5.1 and Fig. 5.3: mission ii-c for minimum fuel (eq. 5.50) and minimum distance
    (eq. 5.49, w = 0), both costs evaluated on both plans."""
    runs = {"min_fuel": run_plan("ii-c", "min fuel", cost="fuel", w=0.0),
            "min_distance": run_plan("ii-c", "min distance", cost="distance", w=0.0)}
    rows = {}
    for key, run in runs.items():
        row = summary(run)
        row["thesis"] = THESIS["table_5_1"][key]
        if run.sampled:  # rest to rest: ∫u1² dt = g² t_f + ∫|a|² dt exactly (u1 = |a − g e_z|, ∫a_z dt = 0)
            acc = run.result.reference.flat(run.t)[2, :3]
            row["accel_squared_integral"] = float(np.trapezoid(np.sum(acc**2, axis=0), run.t))
            row["hover_part"] = G**2 * run.result.t_final
            row["max_depth_below_start_m"] = float(run.x[:, 2].max() - run.x[0, 2])
            row["max_lateral_m"] = float(np.abs(run.x[:, 1]).max())
        rows[key] = row
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    keys = list(runs)
    _plot_paths(axes[0], axes[1], [runs[k] for k in keys],
                [f"{runs[k].label}: t_f = {runs[k].result.t_final:.2f} s, L = {_n(rows[k].get('path_length_m'))} m" for k in keys],
                runs["min_fuel"].mission, "(a) reference flight path (Fig. 5.3)")
    for key, run in runs.items():
        if run.sampled:
            axes[2].plot(run.t, run.u[:, 0], label=run.label, **_style(run))
    axes[2].set_xlabel("time (s)")
    axes[2].set_ylabel("u1 (m/s²)")
    axes[2].set_title("(b) control profile", fontsize=9)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    both = all(r["success"] for r in rows.values())
    checks = {}
    if both:
        checks = {"min_fuel_has_lower_fuel_cost": rows["min_fuel"]["fuel_cost"] < rows["min_distance"]["fuel_cost"],
                  "min_distance_has_lower_distance_cost":
                      rows["min_distance"]["distance_cost"] < rows["min_fuel"]["distance_cost"]}  # fmt: skip
    md = rows["min_distance"]
    needed = md.get("path_length_m", float("nan")) / THESIS["table_5_1"]["min_distance"]["distance_cost"]
    return {"rows": rows, "both_converged": both, "checks": checks, "budget_s": float(runs["min_fuel"].mission.duration_s),
            "thesis_min_distance_needs_t_final_s": needed,
            "figures": [save_figure(fig, out / "table_5_1_paths.png").name]}  # fmt: skip


def study_radial(out: Path, quick: bool) -> dict:
    """Mission ii-c with the radial-speed cost eq. 5.53 beside eq. 5.49 (Fig. 5.21–5.22): the
    thesis's T = 0, w = 0.1, and T = 15 s (the mission's arrival) as a second pair."""
    extra = {"escalation": ()} if quick else {}  # quick: one speed parametrisation per run
    runs = []
    for T in (0.0, 15.0):
        for cost in ("radial", "distance"):
            runs.append(run_plan("ii-c", f"{'eq. 5.53 radial' if cost == 'radial' else 'eq. 5.49'}, T = {T:g} s",
                                 cost=cost, w=0.1, arrival=T, **extra))
    rows = []
    for run in runs:
        row = summary(run)
        if run.sampled:
            clear = min_clearance(run.mission.obstacles, run.x[:, :3])
            sphere = run.mission.obstacles[0]
            d = np.linalg.norm(run.x[:, :3] - np.asarray(sphere.centre), axis=1) - sphere.radius
            k = int(np.argmin(d))
            row["min_clearance_m"] = clear
            row["speed_at_closest_m_s"] = float(np.linalg.norm(run.x[k, 3:6]))
            near = d < 0.5 + clear  # within half a metre of the closest approach's clearance
            row["mean_speed_near_sphere_m_s"] = float(np.mean(np.linalg.norm(run.x[near, 3:6], axis=1)))
        rows.append(row)
    fig, axes = plt.subplots(3, 2, figsize=(12, 11))
    for col, T in enumerate((0.0, 15.0)):
        pair = [(run, row) for run, row in zip(runs, rows) if row["arrival_s"] == T]
        _plot_paths(axes[0, col], axes[1, col], [run for run, _ in pair],
                    [f"{run.label}: clearance {_n(row.get('min_clearance_m'))} m, t_f = {row['t_final_s']:.2f} s"
                     for run, row in pair], runs[0].mission, f"w = 0.1, T = {T:g} s (Fig. 5.21)")
        for run, row in pair:
            if run.sampled:
                axes[2, col].plot(run.t, np.linalg.norm(run.x[:, 3:6], axis=1), label=_label(run, run.label), **_style(run))
        axes[2, col].set_xlabel("time (s)")
        axes[2, col].set_ylabel("speed (m/s)")
        axes[2, col].set_title(f"speed profile, T = {T:g} s (Fig. 5.22)", fontsize=9)
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=7)
    return {"rows": rows, "quick_no_escalation": bool(extra),
            "figures": [save_figure(fig, out / "radial.png").name]}


def _topology_pairs(p: DirectMethodPlanner):
    """(name, index) of the free variables spanned, in pairs (cf. the thesis's λ1, λ2, λ7)."""
    j0, jf, sp = p.i_j0.start, p.i_jf.start, p.i_speed.start
    speed = "speed coefficient λ₀ (1/s)" if p.options.speed == "lambda" else "speed coefficient V (m/s)"
    return (
        (("start jerk y‴(0)", j0 + 1), ("end jerk y‴(1)", jf + 1)),
        (("start jerk x‴(0)", j0), ("end jerk x‴(1)", jf)),
        (("start jerk y‴(0)", j0 + 1), (speed, sp)),
    )


def study_topology(out: Path, quick: bool) -> dict:
    """Fig. 5.4–5.6: cost, max node speed and min node clearance over pairs of free variables
    around mission ii-b's minimum-distance optimum (w = 0); singular points are masked."""
    points = 7 if quick else 21
    run = run_plan("ii-b", "ii-b min distance", cost="distance", w=0.0, escalation=())
    p, z_star = run.planner, np.asarray(run.result.variables, dtype=float)
    if len(z_star) != p.n_var:
        raise RuntimeError(f"topology: the solution has {len(z_star)} variables, the planner {p.n_var}")
    obstacles = run.mission.obstacles
    speed_max = DRAGANFLYER_V.limits.speed_max
    grids, singular_total = [], 0
    for (name_a, ia), (name_b, ib) in _topology_pairs(p):
        half = [0.5 * max(abs(z_star[i]), 1.0) if i != p.i_speed.start else 1.25 * max(abs(z_star[i]), 1e-3)
                for i in (ia, ib)]
        da, db = (np.linspace(-h, h, points) for h in half)
        cost, vmax, clear = (np.full((points, points), np.nan) for _ in range(3))
        for r, a in enumerate(da):
            for c, b in enumerate(db):
                z = z_star.copy()
                z[ia] += a
                z[ib] += b
                if p.plan_of(z).zero_speed() is not None:  # λ = 0 inside: time undefined (section 8.4)
                    continue
                nodes = p.nodes_of(z)
                value = p.objective(z)
                if nodes is None or not np.isfinite(value):  # flat-map singularity
                    continue
                _, x, _ = nodes
                cost[r, c] = value
                vmax[r, c] = float(np.linalg.norm(x[:, 3:6], axis=1).max())
                clear[r, c] = min_clearance(obstacles, x[:, :3])
        singular = int(np.isnan(cost).sum())
        singular_total += singular
        grids.append({"a": {"name": name_a, "index": ia, "value": float(z_star[ia] * p.scale[ia]),
                            "offsets": (da * p.scale[ia]).tolist()},
                      "b": {"name": name_b, "index": ib, "value": float(z_star[ib] * p.scale[ib]),
                            "offsets": (db * p.scale[ib]).tolist()},
                      "cost": cost, "max_speed": vmax, "min_clearance": clear, "singular_points": singular,
                      "cost_range": [float(np.nanmin(cost)), float(np.nanmax(cost))] if singular < cost.size else None,
                      "argmin_offset": _argmin_offset(cost, da * p.scale[ia], db * p.scale[ib])})  # fmt: skip
    figures = []
    for key, title, fig_no, level in (("cost", "cost eq. 5.49 (w = 0, m/s)", "5.4", None),
                                      ("max_speed", "max node speed (m/s)", "5.5", speed_max),
                                      ("min_clearance", "min node clearance (m)", "5.6", 0.0)):
        fig, axes = plt.subplots(1, len(grids), figsize=(5 * len(grids), 4), layout="constrained")
        for ax, g in zip(np.atleast_1d(axes), grids):
            xa, yb = np.asarray(g["b"]["offsets"]), np.asarray(g["a"]["offsets"])
            values = np.ma.masked_invalid(g[key])
            if values.count() >= 4:
                contour = ax.contourf(xa, yb, values, levels=25, cmap="viridis")
                fig.colorbar(contour, ax=ax)
                if level is not None and values.min() < level < values.max():
                    ax.contour(xa, yb, values, levels=[level], colors="r", linewidths=1.2)
            bad = np.argwhere(values.mask) if np.ma.is_masked(values) else np.empty((0, 2), int)
            if len(bad):
                ax.plot(xa[bad[:, 1]], yb[bad[:, 0]], "x", color="grey", ms=4, label="singular (masked)")
                ax.legend(loc="upper right", fontsize=7)
            ax.plot(0, 0, "r+", ms=10)
            ax.set_xlabel(f"Δ {g['b']['name']}")
            ax.set_ylabel(f"Δ {g['a']['name']}")
        fig.suptitle(f"Fig. {fig_no}: mission ii-b {title} around the optimum"
                     + ("" if level is None else f" (red: limit {level:g})"))
        figures.append(save_figure(fig, out / f"topology_{key}.png").name)
    return {"run": summary(run), "points": points, "grids": grids, "singular_points": singular_total,
            "figures": figures}


def _argmin_offset(cost, da, db):
    if np.isnan(cost).all():
        return None
    r, c = np.unravel_index(np.nanargmin(cost), cost.shape)
    return [float(da[r]), float(db[c])]


FLIGHTS = (("i-d", "no wind"), ("i-c", "constant wind 0.1 m/s on x, y, z"),
           ("i-e", "wind 0.1 m/s on x, y, z and gusts of variance 0.01"))


def study_flights(out: Path, quick: bool) -> dict:
    """Missions i-d, i-c, i-e planned by the direct method and flown with LQR on the full model in
    their wind (Fig. 5.17–5.20); each flight's figures, speed profile included, in its folder.
    ``quick`` flies i-d only."""
    from quad_drake.flight import fly  # the flight layer sits above the planners

    rows = []
    flights = FLIGHTS[:1] if quick else FLIGHTS
    for mission_id, wind in flights:
        summary, _ = fly(missions.load(mission_id), model="full", seed=0, out=out / f"flight-{mission_id}",
                         method="direct")
        rows.append({"mission": mission_id, "wind": wind, "reached_goal": summary["reached_goal"],
                     "max_tracking_error_m": summary["max_tracking_error_m"],
                     "final_position_error_m": summary["final_position_error_m"],
                     "plan_t_final_s": summary["plan"]["t_final"], "plan_solve_ms": 1e3 * summary["plan"]["solve_time_s"]})
    return {"rows": rows, "figures": [f"flight-{m}/speed.png" for m, _ in flights]}




# ---------------------------------------------------------------------------------------------
def _n(value, fmt: str = ".3f", unit: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:{fmt}}{unit}"


def _ok(row) -> str:
    return "yes" if row["success"] else f"**no** ({row['message']})"


def _figure(name: str, caption: str) -> str:
    return f"![{caption}]({name})"


def _md_min_time(m: dict) -> list[str]:
    """Section 1: the minimum-time climb beside bang-bang."""
    L = []
    r, bb, th = m["run"], m["bang_bang"], m["thesis"]
    L += ["## 1. Minimum-time 5 m climb against bang-bang (Fig. 5.7–5.8)", "",
          (f"Bang-bang for {bb['u1_min']:g} ≤ u1 ≤ {bb['u1_max']:g} m/s²: accelerate at a1 = u1_max − g = {bb['a1']:.3f} m/s² "
          f"until {bb['t_switch_s']:.3f} s (peak climb rate {bb['v_peak']:.3f} m/s), decelerate at a2 = g − u1_min = "
          f"{bb['a2']:.3f} m/s²; t_f = {bb['t_final_s']:.3f} s."), "",
          "| | ours | thesis |", "|---|---|---|",
          f"| t_f, direct method (w = 1, T = 0) | {_n(r['t_final_s'])} s | {th['t_final_s']} s |",
          f"| t_f by eq. 5.12–5.14 (trapezoid on chords) | {_n(r['t_final_eq513_s'])} s | — |",
          f"| bang-bang t_f | {bb['t_final_s']:.3f} s | 1.8 s printed (eq. 5.51–5.52, not the optimum: docs/conventions.md, Corrected equations); ≈ {THESIS['bang_bang_spec_s']} s for u1 ≤ 12.28 m/s² |",
          (f"| ratio t_f / bang-bang | {_n(r['ratio_to_bang_bang'])} | {th['ratio_to_our_bang_bang']:.3f} (3.26 s / our bang-bang); "
          f"{th['ratio_to_spec_bang_bang']:.2f} (3.26 / 2.25); text: \"{th['ratio_text']} times\" |"),
          f"| max u1 | {_n(r.get('max_u1'))} m/s² | — |",
          f"| converged | {_ok(r)} | — |",
          f"| solve time | {_n(1e3 * r['solve_time_s'], '.0f')} ms ({r['evaluations']} evaluations) | \"real time\" |", "",
          ] + [_figure(f, "altitude and u1, direct method beside bang-bang (Fig. 5.7–5.8)") for f in m["figures"]] + [""]
    return L


def _md_arrival(a: dict) -> list[str]:
    """Section 2: fixed arrival times."""
    L = []
    L += ["## 2. Fixed arrival time (Fig. 5.9–5.12)", "",
          ("Eq. 5.49's optimum for a straight climb of length L solves 2w(t − T)t² = (1 − w)L; the last column "
          "is that root for the plan's own L (thrust limits ignored) — a check that the optimiser found eq. 5.49's minimum."), "",
          "| run | w | T | ours t_f | thesis t_f | eq. 5.49 optimum (L of the plan) | max u1 (m/s²) | converged |",
          "|---|---|---|---|---|---|---|---|"]
    for row in a["rows"]:
        L.append(f"| {row['key']} | {row['w']:g} | {row['arrival_s']:g} s | {_n(row['t_final_s'])} s | {row['thesis_t_final_s']:g} s "
                 f"| {_n(row['eq549_optimum_s'])} s | {_n(row.get('max_u1'))} | {_ok(row)} |")
    L += [""]
    for row in a["rows"]:
        if row["w"] < 1 and row["success"] and row.get("path_length_m") is not None:
            w_eq = equivalent_w(row["thesis_t_final_s"], row["arrival_s"], row["path_length_m"])
            L.append(f"- {row['key']} (w = {row['w']:g}, T = {row['arrival_s']:g} s): ours {row['t_final_s']:.3f} s, eq. 5.49's "
                     f"minimum {_n(row['eq549_optimum_s'])} s; the thesis's {row['thesis_t_final_s']:g} s would be eq. 5.49's "
                     f"minimum only for w = {_n(w_eq)}.")
    L += ["", ("With eq. 5.49 as printed (P1 = P2 = P3 = 1) the distance term (1 − w)L/t_f of a 5 m climb is weak "
          "against w(t_f − T)², so t_f stays close to T; the thesis's w = 0.75 flight times correspond to different "
          "weights for T = 5 s and T = 10 s, i.e. not to the printed cost (reported, not tuned to)."), ""]
    L += [_figure(f, "speed (top) and u1 (bottom) of the fixed-arrival plans (Fig. 5.10–5.12)") for f in a["figures"]] + [""]
    return L


def _md_w_sweep(s: dict) -> list[str]:
    """Section 3: the sweep of w."""
    L = []
    ok = [row for row in s["rows"] if row["success"]]
    L += [f"## 3. Sweep of w at T = {s['arrival_s']:g} s (Fig. 5.13–5.16)", "",
          (f"{len(ok)} of {len(s['rows'])} values of w converged. (The thesis's Fig. 5.13 uses T = 10 s; the sweep here "
          "uses T = 5 s, mission i-w075's.)"), "",
          "| w | t_f | eq. 5.49 optimum | max \\|u1\\| (m/s²) | min u1 (m/s²) | path length | converged |",
          "|---|---|---|---|---|---|---|"]
    for row in s["rows"]:
        L.append(f"| {row['w']:g} | {_n(row['t_final_s'])} s | {_n(row['eq549_optimum_s'])} s | {_n(row.get('max_abs_u1'))} "
                 f"| {_n(row.get('min_u1'))} | {_n(row.get('path_length_m'))} m | {_ok(row)} |")
    if ok:
        L += ["", (f"Over the converged points t_f runs from {min(r['t_final_s'] for r in ok):.3f} s to "
              f"{max(r['t_final_s'] for r in ok):.3f} s and max |u1| from {min(r['max_abs_u1'] for r in ok):.3f} to "
              f"{max(r['max_abs_u1'] for r in ok):.3f} m/s²: decreasing w lengthens the flight and flattens the thrust, "
              "the trend of Fig. 5.14–5.16 (the thesis gives these only as plots). Largest |t_f − eq. 5.49 minimum| "
              f"over them: {max(abs(r['t_final_s'] - r['eq549_optimum_s']) for r in ok if r['eq549_optimum_s'] is not None):.2g} s.")]
    L += [""] + [_figure(f, c) for f, c in zip(s["figures"], (
        "altitude and u1 for several w (Fig. 5.13)", "max |u1| against w (Fig. 5.14)", "t_f against w (Fig. 5.15)",
        "Pareto frontier max |u1| against t_f (Fig. 5.16)"))] + [""]
    return L


def _md_table_5_1(t: dict) -> list[str]:
    """Section 4: Table 5.1."""
    L = []
    L += ["## 4. Table 5.1: minimum fuel against minimum distance (mission ii-c's geometry)", "",
          ("Sphere r = 1 m at (3, 0, 0), goal (6, 0, 0), at most "
          f"{t['budget_s']:g} s. *Min fuel*: eq. 5.50 as implemented, Φu = ∫ u1² dt; *min distance*: eq. 5.49 with w = 0, "
          "Φ = L / t_f (minimum mean speed). Both costs evaluated on both plans."), "",
          "| objective | ours Φu = ∫u1² dt | ours (1/t_f)∫u1² dt | ours Φ = L/t_f | thesis Φu | thesis Φ | t_f | L | min clearance | converged |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for key, name in (("min_fuel", "Min Fuel"), ("min_distance", "Min Distance")):
        row = t["rows"][key]
        L.append(f"| {name} | {_n(row.get('fuel_cost'), '.4f')} | {_n(row.get('mean_u1_squared'), '.4f')} | "
                 f"{_n(row.get('distance_cost'), '.4f')} | {row['thesis']['fuel_cost']} | {row['thesis']['distance_cost']} | "
                 f"{_n(row['t_final_s'])} s | {_n(row.get('path_length_m'))} m | {_n(row.get('min_clearance_m'))} m | {_ok(row)} |")
    if t["both_converged"]:
        c = t["checks"]
        L += ["", (f"Each plan is best at its own cost: min fuel has the lower Φu ({'yes' if c['min_fuel_has_lower_fuel_cost'] else '**no**'}), "
              f"min distance the lower Φ ({'yes' if c['min_distance_has_lower_distance_cost'] else '**no**'}).")]
    else:
        L += ["", "**Not both plans converged: the cross-comparison is not meaningful.**"]
    L += ["", ("The thesis's printed normalisation cannot be reproduced. Eq. 5.50 is printed as (1/t_f) u1 P1 u1′; "
          "for any rest-to-rest flight ∫ z̈ dt = 0, so the mean of u1 cos φ cos θ is g and (1/t_f)∫u1² dt ≥ g² "
          f"= {G**2:.1f} (m/s²)² and ∫u1² dt ≥ g² t_f — neither can be 33.37 or 36.85 for a flight of several seconds. "
          "Ours is ∫u1² dt (planner docstring); under the 1/t_f normalisation the slow min-distance plan would be the "
          f"cheaper ({_n(t['rows']['min_distance'].get('mean_u1_squared'), '.2f')} against "
          f"{_n(t['rows']['min_fuel'].get('mean_u1_squared'), '.2f')}). Because hovering costs g² per second, minimum fuel in this sense "
          "is a *fast* flight (the thesis's own min-fuel plan also has the higher mean speed, Φ = 2.88 against 0.28 m/s). "
          f"The thesis's min-distance Φ = 0.2797 m/s would need t_f ≈ L/Φ = {_n(t['thesis_min_distance_needs_t_final_s'], '.1f')} s "
          f"for our plan's L, beyond the {t['budget_s']:g} s budget."), ""]
    mf, mdist = t["rows"]["min_fuel"], t["rows"]["min_distance"]
    if "accel_squared_integral" in mf and "accel_squared_integral" in mdist:
        L += [("For a rest-to-rest flight u1 = |a − g e_z| and ∫ a_z dt = 0, so Φu = g² t_f + ∫|a|² dt exactly: "
              f"min fuel {mf['hover_part']:.2f} + {mf['accel_squared_integral']:.2f}, min distance "
              f"{mdist['hover_part']:.2f} + {mdist['accel_squared_integral']:.2f} (m/s²)² s. The hover term dominates, and "
              "the cost is unchanged by rolling the detour about the start–goal line: the min-fuel optimum is not unique, "
              f"and ours passes the sphere diagonally, {mf['max_depth_below_start_m']:.2f} m below the start altitude and "
              f"{mf['max_lateral_m']:.2f} m sideways (mission ii has no ground), while the min-distance plan stays level "
              f"({mdist['max_depth_below_start_m']:.2f} m, {mdist['max_lateral_m']:.2f} m sideways)."), ""]
    L += [_figure(f, "top and side views of both paths and their u1 profiles (Fig. 5.3); grey: the sphere's projection, which a path may cross in one view while passing beside the sphere in 3-D") for f in t["figures"]] + [""]
    return L


def _md_radial(r5: dict) -> list[str]:
    """Section 5: the radial-speed cost."""
    L = []
    L += ["## 5. Radial-speed cost eq. 5.53 against eq. 5.49 on mission ii-c (Fig. 5.21–5.22)", "",
          ("w = 0.1, P1 = P2 = P3 = Pγ = 1; T = 0 is the thesis's setting, T = 15 s (the mission's arrival) a second pair. "
          "Clearance is the exact distance to the sphere's surface; the planner keeps 0.05 m (`obstacle_margin`)."), "",
          "| cost | T | converged | t_f | min clearance | speed at closest approach | mean speed near the sphere | max speed | solve time |",
          "|---|---|---|---|---|---|---|---|---|"]
    for row in r5["rows"]:
        L.append(f"| {row['label'].split(',')[0]} | {row['arrival_s']:g} s | {_ok(row)} | {_n(row['t_final_s'])} s | "
                 f"{_n(row.get('min_clearance_m'))} m | {_n(row.get('speed_at_closest_m_s'))} m/s | "
                 f"{_n(row.get('mean_speed_near_sphere_m_s'))} m/s | {_n(row.get('max_speed'))} m/s | {_n(row['solve_time_s'], '.1f')} s |")
    if r5["quick_no_escalation"]:
        L += ["", "Quick mode: one speed parametrisation per run (no `escalation`), so failures here may converge in full mode."]
    L += ["", ("Thesis (qualitative): with eq. 5.53 the path moves slightly further from the obstacle and the speed "
          "drops near it.")]
    for T in (0.0, 15.0):
        pair = {row["cost_function"]: row for row in r5["rows"] if row["arrival_s"] == T}
        rad, dis = pair.get("radial"), pair.get("distance")
        if rad and dis and rad["success"] and dis["success"]:
            further = rad["min_clearance_m"] > dis["min_clearance_m"]
            slower = rad["speed_at_closest_m_s"] < dis["speed_at_closest_m_s"]
            L.append(f"Ours, T = {T:g} s: clearance {rad['min_clearance_m']:.3f} m against {dis['min_clearance_m']:.3f} m "
                     f"({'further' if further else 'not further'}), speed at closest approach {rad['speed_at_closest_m_s']:.3f} "
                     f"against {dis['speed_at_closest_m_s']:.3f} m/s ({'lower' if slower else '**not lower**'}).")
        else:
            L.append(f"Ours, T = {T:g} s: no comparison, not both plans converged.")
    L += [""]
    L += [_figure(f, "top and side views of the paths over the sphere's projection, and speed profiles, T = 0 (left) and T = 15 s (right) (Fig. 5.21–5.22)")
          for f in r5["figures"]] + [""]
    return L


def _md_topology(tp: dict) -> list[str]:
    """Section 6: topology of cost and constraints."""
    L = []
    L += ["## 6. Topology of cost and constraints (Fig. 5.4–5.6)", "",
          (f"Mission ii-b, minimum distance (w = 0), optimum z* ({_ok(tp['run'])}, cost {_n(tp['run']['cost'], '.4f')} m/s). "
          f"{tp['points']}×{tp['points']} grids over three pairs of free variables (physical units; the jerks are "
          "d³/ds³ of the path in s = τ/τ_f, in m), of the cost `objective(z)`, the maximum speed over the nodes and the minimum "
          "clearance of the node positions. Points where the speed or the path tangent vanishes inside the flight "
          f"(time undefined, section 8.4) or the flat map is singular are masked: {tp['singular_points']} in all."), "",
          "| pair (rows × columns) | value at z* | cost range (m/s) | grid minimum at Δ | singular points |", "|---|---|---|---|---|"]
    for g in tp["grids"]:
        rng = g["cost_range"]
        arg = g["argmin_offset"]
        L.append(f"| {g['a']['name']} × {g['b']['name']} | {g['a']['value']:.3f}, {g['b']['value']:.4g} | "
                 f"{_n(rng[0] if rng else None, '.4f')} – {_n(rng[1] if rng else None, '.4f')} | "
                 f"{'—' if arg is None else f'({arg[0]:.3g}, {arg[1]:.3g})'} | {g['singular_points']} |")
    L += ["", ("The cost is unconstrained here: the grid minimum need not sit at z*, which is held by the clearance "
          "(red zero contour in the clearance plot) and the time budget."), ""]
    L += [_figure(f, c) for f, c in zip(tp["figures"], (
        "cost over the three pairs (Fig. 5.4)", "maximum node speed (Fig. 5.5)", "minimum node clearance (Fig. 5.6)"))] + [""]
    return L


def _md_flights(fl: dict) -> list[str]:
    """Section 7: the references flown with LQR."""
    L = []
    L += ["## 7. Direct-method references flown with LQR (Fig. 5.17–5.20)", "",
          ("Missions i-d, i-c, i-e (5 m climb in 7 s: w = 1, T = 7 s) planned by the direct method and flown by "
           "`quad-drake fly MISSION --method direct` on the full model (powerplant, mixer, 0.1 s measurement "
           "delay, identity LQR weights), seed 0."), "",
          "| mission | wind | reached goal | max tracking error | final error | plan t_f | plan solve |",
          "|---|---|---|---|---|---|---|"]
    for r in fl["rows"]:
        L.append(f"| {r['mission']} | {r['wind']} | {'yes' if r['reached_goal'] else '**no**'} | "
                 f"{_n(r['max_tracking_error_m'])} m | {_n(r['final_position_error_m'])} m | "
                 f"{_n(r['plan_t_final_s'])} s | {_n(r['plan_solve_ms'], '.1f')} ms |")
    L += ["", ("The thesis reports close tracking with a small constant x/y offset in wind; here the wind is a "
               "kinematic drift that the velocity feedback removes (docs/decisions.md), so no offset remains, and "
               "the largest error is in altitude, the vehicle running ahead of a reference it sees 0.1 s late."), ""]
    L += [_figure(f, f"speed profile, flown against reference, {f.split('/')[0][7:]} (Fig. 5.18, 5.20)")
          for f in fl["figures"]] + [""]
    return L


@dataclass(frozen=True)
class Study:
    """One section of the report: ``run(out, quick)`` makes its JSON-clean result (figures into
    ``out``), ``render(result)`` its markdown lines, ``rows(result)`` its planner runs (each a
    :func:`summary`), which the report's list of runs that did not converge reads."""

    name: str
    run: Callable[[Path, bool], dict]
    render: Callable[[dict], list[str]]
    rows: Callable[[dict], Iterable[dict]]


STUDIES = (
    Study("min_time", study_min_time, _md_min_time, lambda r: [r["run"]]),
    Study("arrival", study_arrival, _md_arrival, lambda r: r["rows"]),
    Study("w_sweep", study_w_sweep, _md_w_sweep, lambda r: r["rows"]),
    Study("table_5_1", study_table_5_1, _md_table_5_1, lambda r: r["rows"].values()),
    Study("radial", study_radial, _md_radial, lambda r: r["rows"]),
    Study("topology", study_topology, _md_topology, lambda r: [r["run"]]),
    Study("flights", study_flights, _md_flights, lambda r: []),  # its rows are flights, not planner runs
)
"""The report's studies, in order: each runs, renders and lists its own rows."""


def _markdown(data: dict) -> str:
    """The report as markdown from the JSON-clean ``data``, the PNGs embedded."""
    L = ["# Chapter 5 reproduction (generated by `quad-drake report --chapter 5`)", "",
         (f"Taranenko's direct method (`quad_drake.planning.direct`), SNOPT unless stated; {data['mode']} mode, "
         f"{data['runtime_s']:.0f} s in all. Every number below comes from this run; plans that did not converge are "
         "kept and flagged in the *converged* column (their curves are dotted in the figures). Costs of Table 5.1, "
         f"path lengths and clearances are evaluated on a {SAMPLES}-point time grid of each reference."), ""]
    for study in STUDIES:
        L += study.render(data[study.name])
    failed = _failed_runs(data)
    L += ["## Runs that did not converge", ""]
    L += [f"- {f}" for f in failed] if failed else ["None."]
    L += ["", "## Runtime", "", "| study | wall time |", "|---|---|"]
    L += [f"| {name} | {sec:.1f} s |" for name, sec in data["study_time_s"].items()]
    L += [f"| total | {data['runtime_s']:.1f} s |", ""]
    return "\n".join(L)


def _all_rows(data):
    for study in STUDIES:
        yield from study.rows(data[study.name])


def _failed_runs(data) -> list[str]:
    return [f"{row['mission']} — {row['label']} (cost {row['cost_function']}, w = {row['w']:g}, T = {row['arrival_s']:g} s): "
            f"{row['message']}" for row in _all_rows(data) if not row["success"]]


def write_report(out: Path, quick: bool = False) -> Path:
    """Run every study and write ``report.md``, ``report.json`` and the figures into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = {"mode": "quick" if quick else "full", "study_time_s": {}}
    start = time.perf_counter()
    bar = tqdm(STUDIES, desc="chapter 5 report", unit="study")
    for study in bar:
        bar.set_postfix_str(study.name)
        t0 = time.perf_counter()
        data[study.name] = study.run(out, quick)
        data["study_time_s"][study.name] = time.perf_counter() - t0
    bar.close()
    data["runtime_s"] = time.perf_counter() - start
    data["failed_runs"] = None
    data = json_safe(data)
    data["failed_runs"] = _failed_runs(data)
    return write_report_files(out, "report", data, _markdown(data))
