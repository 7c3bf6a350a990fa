"""The chapter 5 report's studies: each plans its runs with Taranenko's direct method, computes
its typed result (:mod:`~quad_drake.reports.chapter5.results`) and draws its figures into
``out`` (:mod:`~quad_drake.reports.chapter5.figures`). Runs that do not converge are kept."""

from __future__ import annotations

import time
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from quad_drake import missions
from quad_drake.planning.constraints import min_clearance
from quad_drake.planning.direct.planner import DirectMethodPlanner, DirectOptions, DirectResult
from quad_drake.reports.chapter5 import figures
from quad_drake.reports.chapter5.analytic import SAMPLES, THESIS, bang_bang, eq549_optimum, plan_costs
from quad_drake.reports.chapter5.results import (
    ArrivalRow,
    ArrivalStudy,
    Axis,
    DirectFlight,
    FlightsStudy,
    MinTimeRow,
    MinTimeStudy,
    PlanRow,
    RadialRow,
    RadialStudy,
    SweepRow,
    Table51Row,
    Table51Study,
    TopologyGrid,
    TopologyStudy,
    WSweepStudy,
)
from quad_drake.vehicle import DRAGANFLYER_V, G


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


def plan_numbers(run: Run) -> dict:
    """The fields of a run's :class:`PlanRow` (a study's kind of row adds its own)."""
    r, p = run.result, run.planner
    cost = p.options.cost if isinstance(p.options.cost, str) else "callable"
    row = {"label": run.label, "mission": run.mission.id, "cost_function": cost, "w": p.w, "arrival_s": p.arrival,
           "solver": r.solver, "success": bool(r.success), "status": r.status, "message": r.message,
           "t_final_s": r.t_final, "t_final_eq513_s": r.t_final_eq513, "cost": r.cost,
           "evaluations": r.evaluations, "solve_time_s": r.solve_time_s, "wall_s": run.wall_s,
           "worst_constraint": r.worst_constraint, "worst_violation": r.worst_violation}
    if run.sampled:
        speed = np.linalg.norm(run.x[:, 3:6], axis=1)
        row.update({"max_u1": float(run.u[:, 0].max()), "min_u1": float(run.u[:, 0].min()),
                    "max_abs_u1": float(np.abs(run.u[:, 0]).max()), "max_speed": float(speed.max())})
        row.update(plan_costs(run.t, run.x, run.u))
        if run.mission.obstacles:
            row["min_clearance_m"] = min_clearance(run.mission.obstacles, run.x[:, :3])
    return row


def study_min_time(out: Path, quick: bool) -> MinTimeStudy:
    """Minimum time (w = 1, T = 0) 5 m climb against bang-bang (Fig. 5.7–5.8, eq. 5.51–5.52 corrected)."""
    run = run_plan("i-min-time", "min time", w=1.0, arrival=0.0)
    limits = DRAGANFLYER_V.limits
    distance = float(np.linalg.norm(run.planner.end.flat[0, :3] - run.planner.start.flat[0, :3]))
    bb = bang_bang(distance, limits.u1_max, limits.u1_min)
    row = MinTimeRow(**plan_numbers(run), ratio_to_bang_bang=run.result.t_final / bb["t_final_s"])
    drawn = [figures.plot_min_time(out / "min_time.png", run, bb, limits).name] if run.sampled else []
    return MinTimeStudy(run=row, bang_bang=bb, thesis={
        "t_final_s": THESIS["min_time_s"], "ratio_to_our_bang_bang": THESIS["min_time_s"] / bb["t_final_s"],
        "ratio_to_spec_bang_bang": THESIS["min_time_s"] / THESIS["bang_bang_spec_s"],
        "ratio_text": THESIS["min_time_ratio_text"]}, figures=tuple(drawn))  # fmt: skip


ARRIVAL_RUNS = (  # (key, mission, w, T) of Fig. 5.9–5.12
    ("i-t5", "i-t5", 1.0, 5.0),
    ("i-t10", "i-t10", 1.0, 10.0),
    ("i-w075", "i-w075", 0.75, 5.0),
    ("i-w075-T10", "i-w075", 0.75, 10.0),
)


def study_arrival(out: Path, quick: bool) -> ArrivalStudy:
    """Fixed arrival T with w = 1 and w = 0.75: speed and thrust profiles (Fig. 5.9–5.12)."""
    rows, runs = [], []
    for key, mission_id, w, T in ARRIVAL_RUNS:
        run = run_plan(mission_id, key, w=w, arrival=T)
        numbers = plan_numbers(run)
        length = numbers.get("path_length_m", float("nan"))
        optimum = eq549_optimum(w, T, length) if np.isfinite(length) else float("nan")
        rows.append(ArrivalRow(**numbers, key=key, thesis_t_final_s=THESIS["arrival_s"][key], eq549_optimum_s=optimum))
        runs.append(run)
    return ArrivalStudy(rows=tuple(rows), figures=(figures.plot_arrival(out / "arrival_speed.png", runs, rows).name,))


def study_w_sweep(out: Path, quick: bool) -> WSweepStudy:
    """Eq. 5.49's weight w from 0.05 to 1 at T = 5 s (Fig. 5.13–5.16)."""
    ws = (0.05, 0.25, 0.5, 0.75, 1.0) if quick else (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    T = 5.0
    rows, runs = [], []
    for w in ws:
        run = run_plan("i-w075", f"w = {w:g}", w=w, arrival=T)
        numbers = plan_numbers(run)
        optimum = eq549_optimum(w, T, numbers["path_length_m"]) if run.sampled else float("nan")
        rows.append(SweepRow(**numbers, eq549_optimum_s=optimum))
        runs.append(run)
    return WSweepStudy(arrival_s=T, rows=tuple(rows), figures=tuple(figures.plot_w_sweep(out, runs, rows, T, quick)))


def study_table_5_1(out: Path, quick: bool) -> Table51Study:
    """Table 5.1 and Fig. 5.3: mission ii-c for minimum fuel (eq. 5.50) and minimum distance
    (eq. 5.49, w = 0), both costs evaluated on both plans."""
    runs = {"min_fuel": run_plan("ii-c", "min fuel", cost="fuel", w=0.0),
            "min_distance": run_plan("ii-c", "min distance", cost="distance", w=0.0)}
    rows = {}
    for key, run in runs.items():
        extra = {"thesis": THESIS["table_5_1"][key]}
        if run.sampled:  # rest to rest: ∫u1² dt = g² t_f + ∫|a|² dt exactly (u1 = |a − g e_z|, ∫a_z dt = 0)
            acc = run.result.reference.flat(run.t)[2, :3]
            extra |= {"accel_squared_integral": float(np.trapezoid(np.sum(acc**2, axis=0), run.t)),
                      "hover_part": G**2 * run.result.t_final,
                      "max_depth_below_start_m": float(run.x[:, 2].max() - run.x[0, 2]),
                      "max_lateral_m": float(np.abs(run.x[:, 1]).max())}  # fmt: skip
        rows[key] = Table51Row(**plan_numbers(run), **extra)
    drawn = figures.plot_table_5_1(out / "table_5_1_paths.png", runs, rows)
    both = all(r.success for r in rows.values())
    checks = {}
    if both:
        checks = {"min_fuel_has_lower_fuel_cost": rows["min_fuel"].fuel_cost < rows["min_distance"].fuel_cost,
                  "min_distance_has_lower_distance_cost":
                      rows["min_distance"].distance_cost < rows["min_fuel"].distance_cost}  # fmt: skip
    length = rows["min_distance"].path_length_m
    needed = (float("nan") if length is None else length) / THESIS["table_5_1"]["min_distance"]["distance_cost"]
    return Table51Study(rows=rows, both_converged=both, checks=checks, budget_s=float(runs["min_fuel"].mission.duration_s),
                        thesis_min_distance_needs_t_final_s=needed, figures=(drawn.name,))  # fmt: skip


def study_radial(out: Path, quick: bool) -> RadialStudy:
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
        near_sphere = {}
        if run.sampled:
            clear = min_clearance(run.mission.obstacles, run.x[:, :3])
            sphere = run.mission.obstacles[0]
            d = np.linalg.norm(run.x[:, :3] - np.asarray(sphere.centre), axis=1) - sphere.radius
            k = int(np.argmin(d))
            near = d < 0.5 + clear  # within half a metre of the closest approach's clearance
            near_sphere = {"min_clearance_m": clear, "speed_at_closest_m_s": float(np.linalg.norm(run.x[k, 3:6])),
                           "mean_speed_near_sphere_m_s": float(np.mean(np.linalg.norm(run.x[near, 3:6], axis=1)))}
        rows.append(RadialRow(**(plan_numbers(run) | near_sphere)))
    return RadialStudy(rows=tuple(rows), quick_no_escalation=bool(extra),
                       figures=(figures.plot_radial(out / "radial.png", runs, rows).name,))


def _topology_pairs(p: DirectMethodPlanner):
    """(name, index) of the free variables spanned, in pairs (cf. the thesis's λ1, λ2, λ7)."""
    j0, jf, sp = p.i_j0.start, p.i_jf.start, p.i_speed.start
    speed = "speed coefficient λ₀ (1/s)" if p.options.speed == "lambda" else "speed coefficient V (m/s)"
    return (
        (("start jerk y‴(0)", j0 + 1), ("end jerk y‴(1)", jf + 1)),
        (("start jerk x‴(0)", j0), ("end jerk x‴(1)", jf)),
        (("start jerk y‴(0)", j0 + 1), (speed, sp)),
    )


def _argmin_offset(cost, da, db):
    if np.isnan(cost).all():
        return None
    r, c = np.unravel_index(np.nanargmin(cost), cost.shape)
    return (float(da[r]), float(db[c]))


def study_topology(out: Path, quick: bool) -> TopologyStudy:
    """Fig. 5.4–5.6: cost, max node speed and min node clearance over pairs of free variables
    around mission ii-b's minimum-distance optimum (w = 0); singular points are masked."""
    points = 7 if quick else 21
    run = run_plan("ii-b", "ii-b min distance", cost="distance", w=0.0, escalation=())
    p, z_star = run.planner, np.asarray(run.result.variables, dtype=float)
    if len(z_star) != p.n_var:
        raise RuntimeError(f"topology: the solution has {len(z_star)} variables, the planner {p.n_var}")
    obstacles = run.mission.obstacles
    grids = []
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
        grids.append(TopologyGrid(
            a=Axis(name_a, ia, float(z_star[ia] * p.scale[ia]), tuple((da * p.scale[ia]).tolist())),
            b=Axis(name_b, ib, float(z_star[ib] * p.scale[ib]), tuple((db * p.scale[ib]).tolist())),
            cost=cost.tolist(), max_speed=vmax.tolist(), min_clearance=clear.tolist(), singular_points=singular,
            cost_range=(float(np.nanmin(cost)), float(np.nanmax(cost))) if singular < cost.size else None,
            argmin_offset=_argmin_offset(cost, da * p.scale[ia], db * p.scale[ib])))  # fmt: skip
    drawn = figures.plot_topology(out, grids, DRAGANFLYER_V.limits.speed_max)
    return TopologyStudy(run=PlanRow(**plan_numbers(run)), points=points, grids=tuple(grids),
                         singular_points=sum(g.singular_points for g in grids), figures=tuple(drawn))


FLIGHTS = (("i-d", "no wind"), ("i-c", "constant wind 0.1 m/s on x, y, z"),
           ("i-e", "wind 0.1 m/s on x, y, z and gusts of variance 0.01"))


def study_flights(out: Path, quick: bool) -> FlightsStudy:
    """Missions i-d, i-c, i-e planned by the direct method and flown with LQR on the full model in
    their wind (Fig. 5.17–5.20); each flight's figures, speed profile included, in its folder.
    ``quick`` flies i-d only."""
    from quad_drake.flight import fly  # the flight layer sits above the planners

    rows = []
    flights = FLIGHTS[:1] if quick else FLIGHTS
    for mission_id, wind in flights:
        summary, _ = fly(missions.load(mission_id), model="full", seed=0, out=out / f"flight-{mission_id}",
                         method="direct")
        rows.append(DirectFlight(mission=mission_id, wind=wind, reached_goal=summary["reached_goal"],
                                 max_tracking_error_m=summary["max_tracking_error_m"],
                                 final_position_error_m=summary["final_position_error_m"],
                                 plan_t_final_s=summary["plan"]["t_final"],
                                 plan_solve_ms=1e3 * summary["plan"]["solve_time_s"]))
    return FlightsStudy(rows=tuple(rows), figures=tuple(f"flight-{m}/speed.png" for m, _ in flights))
