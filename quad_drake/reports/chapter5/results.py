"""The chapter 5 report's typed results: a row per planner run (:class:`PlanRow` and its
study-specific kinds), a result per study, each rendering its own section of the report, and
:class:`Chapter5Report`, whose markdown is the studies' sections in order."""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass, fields

from quad_drake.reports import Record, optional
from quad_drake.reports.chapter5.analytic import SAMPLES, THESIS, equivalent_w
from quad_drake.vehicle import G


def num(value, fmt: str = ".3f") -> str:
    """``value`` formatted, or "—" for None or a non-finite number."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:{fmt}}"


def _ok(row: PlanRow) -> str:
    return "yes" if row.success else f"**no** ({row.message})"


def _figure(name: str, caption: str) -> str:
    return f"![{caption}]({name})"


# -- rows ----------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class PlanRow(Record):
    """One planner run: its settings and the solver's answer, and, when it returned a reference
    (sampled on :data:`~quad_drake.reports.chapter5.analytic.SAMPLES` points), the thrust and speed
    extremes, Table 5.1's costs and, with obstacles, the exact clearance."""

    label: str
    mission: str
    cost_function: str
    w: float
    arrival_s: float
    solver: str
    success: bool
    status: object
    message: str
    t_final_s: float | None
    t_final_eq513_s: float | None
    cost: float | None
    evaluations: int
    solve_time_s: float
    wall_s: float
    worst_constraint: str | None
    worst_violation: float | None
    max_u1: float | None = optional()
    min_u1: float | None = optional()
    max_abs_u1: float | None = optional()
    max_speed: float | None = optional()
    fuel_cost: float | None = optional()
    mean_u1_squared: float | None = optional()
    path_length_m: float | None = optional()
    distance_cost: float | None = optional()
    min_clearance_m: float | None = optional()

    @property
    def failure(self) -> str:
        """The line of the report's list of runs that did not converge."""
        return (f"{self.mission} — {self.label} (cost {self.cost_function}, w = {self.w:g}, T = {self.arrival_s:g} s): "
                f"{self.message}")


@dataclass(frozen=True, kw_only=True)
class MinTimeRow(PlanRow):
    ratio_to_bang_bang: float | None


@dataclass(frozen=True, kw_only=True)
class ArrivalRow(PlanRow):
    key: str
    thesis_t_final_s: float
    eq549_optimum_s: float | None
    """Eq. 5.49's optimum for the plan's own path length (thrust limits ignored)."""


@dataclass(frozen=True, kw_only=True)
class SweepRow(PlanRow):
    eq549_optimum_s: float | None


@dataclass(frozen=True, kw_only=True)
class Table51Row(PlanRow):
    """A plan of Table 5.1 with the thesis's costs and, sampled, ``Φu = hover_part +
    accel_squared_integral`` (g² t_f and ∫|a|² dt) and how far the path leaves the start's level."""

    thesis: dict[str, float]
    accel_squared_integral: float | None = optional()
    hover_part: float | None = optional()
    max_depth_below_start_m: float | None = optional()
    max_lateral_m: float | None = optional()


@dataclass(frozen=True, kw_only=True)
class RadialRow(PlanRow):
    speed_at_closest_m_s: float | None = optional()
    mean_speed_near_sphere_m_s: float | None = optional()


# -- studies ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Study(Record):
    """A section of the report: ``markdown()`` its lines, ``plans()`` its planner runs."""

    def plans(self) -> tuple[PlanRow, ...]:
        return ()

    def markdown(self) -> list[str]:
        raise NotImplementedError


@dataclass(frozen=True)
class MinTimeStudy(Study):
    """Section 1: the minimum-time climb beside bang-bang (Fig. 5.7–5.8, eq. 5.51–5.52 corrected)."""

    run: MinTimeRow
    bang_bang: dict[str, float]
    thesis: dict[str, float]
    figures: tuple[str, ...]

    def plans(self) -> tuple[PlanRow, ...]:
        return (self.run,)

    def markdown(self) -> list[str]:
        r, bb, th = self.run, self.bang_bang, self.thesis
        return ["## 1. Minimum-time 5 m climb against bang-bang (Fig. 5.7–5.8)", "",
                (f"Bang-bang for {bb['u1_min']:g} ≤ u1 ≤ {bb['u1_max']:g} m/s²: accelerate at a1 = u1_max − g = {bb['a1']:.3f} m/s² "
                 f"until {bb['t_switch_s']:.3f} s (peak climb rate {bb['v_peak']:.3f} m/s), decelerate at a2 = g − u1_min = "
                 f"{bb['a2']:.3f} m/s²; t_f = {bb['t_final_s']:.3f} s."), "",
                "| | ours | thesis |", "|---|---|---|",
                f"| t_f, direct method (w = 1, T = 0) | {num(r.t_final_s)} s | {th['t_final_s']} s |",
                f"| t_f by eq. 5.12–5.14 (trapezoid on chords) | {num(r.t_final_eq513_s)} s | — |",
                f"| bang-bang t_f | {bb['t_final_s']:.3f} s | 1.8 s printed (eq. 5.51–5.52, not the optimum: docs/conventions.md, Corrected equations); ≈ {THESIS['bang_bang_spec_s']} s for u1 ≤ 12.28 m/s² |",
                (f"| ratio t_f / bang-bang | {num(r.ratio_to_bang_bang)} | {th['ratio_to_our_bang_bang']:.3f} (3.26 s / our bang-bang); "
                 f"{th['ratio_to_spec_bang_bang']:.2f} (3.26 / 2.25); text: \"{th['ratio_text']} times\" |"),
                f"| max u1 | {num(r.max_u1)} m/s² | — |",
                f"| converged | {_ok(r)} | — |",
                f"| solve time | {num(1e3 * r.solve_time_s, '.0f')} ms ({r.evaluations} evaluations) | \"real time\" |", "",
                ] + [_figure(f, "altitude and u1, direct method beside bang-bang (Fig. 5.7–5.8)") for f in self.figures] + [""]  # fmt: skip


@dataclass(frozen=True)
class ArrivalStudy(Study):
    """Section 2: fixed arrival T with w = 1 and w = 0.75 (Fig. 5.9–5.12)."""

    rows: tuple[ArrivalRow, ...]
    figures: tuple[str, ...]

    def plans(self) -> tuple[PlanRow, ...]:
        return self.rows

    def markdown(self) -> list[str]:
        L = ["## 2. Fixed arrival time (Fig. 5.9–5.12)", "",
             ("Eq. 5.49's optimum for a straight climb of length L solves 2w(t − T)t² = (1 − w)L; the last column "
              "is that root for the plan's own L (thrust limits ignored) — a check that the optimiser found eq. 5.49's minimum."), "",
             "| run | w | T | ours t_f | thesis t_f | eq. 5.49 optimum (L of the plan) | max u1 (m/s²) | converged |",
             "|---|---|---|---|---|---|---|---|"]
        for row in self.rows:
            L.append(f"| {row.key} | {row.w:g} | {row.arrival_s:g} s | {num(row.t_final_s)} s | {row.thesis_t_final_s:g} s "
                     f"| {num(row.eq549_optimum_s)} s | {num(row.max_u1)} | {_ok(row)} |")
        L += [""]
        for row in self.rows:
            if row.w < 1 and row.success and row.path_length_m is not None:
                w_eq = equivalent_w(row.thesis_t_final_s, row.arrival_s, row.path_length_m)
                L.append(f"- {row.key} (w = {row.w:g}, T = {row.arrival_s:g} s): ours {row.t_final_s:.3f} s, eq. 5.49's "
                         f"minimum {num(row.eq549_optimum_s)} s; the thesis's {row.thesis_t_final_s:g} s would be eq. 5.49's "
                         f"minimum only for w = {num(w_eq)}.")
        L += ["", ("With eq. 5.49 as printed (P1 = P2 = P3 = 1) the distance term (1 − w)L/t_f of a 5 m climb is weak "
              "against w(t_f − T)², so t_f stays close to T; the thesis's w = 0.75 flight times correspond to different "
              "weights for T = 5 s and T = 10 s, i.e. not to the printed cost (reported, not tuned to)."), ""]
        return L + [_figure(f, "speed (top) and u1 (bottom) of the fixed-arrival plans (Fig. 5.10–5.12)")
                    for f in self.figures] + [""]


@dataclass(frozen=True)
class WSweepStudy(Study):
    """Section 3: eq. 5.49's weight w swept at T = ``arrival_s`` (Fig. 5.13–5.16)."""

    arrival_s: float
    rows: tuple[SweepRow, ...]
    figures: tuple[str, ...]

    def plans(self) -> tuple[PlanRow, ...]:
        return self.rows

    def markdown(self) -> list[str]:
        ok = [row for row in self.rows if row.success]
        L = [f"## 3. Sweep of w at T = {self.arrival_s:g} s (Fig. 5.13–5.16)", "",
             (f"{len(ok)} of {len(self.rows)} values of w converged. (The thesis's Fig. 5.13 uses T = 10 s; the sweep here "
              "uses T = 5 s, mission i-w075's.)"), "",
             "| w | t_f | eq. 5.49 optimum | max \\|u1\\| (m/s²) | min u1 (m/s²) | path length | converged |",
             "|---|---|---|---|---|---|---|"]
        for row in self.rows:
            L.append(f"| {row.w:g} | {num(row.t_final_s)} s | {num(row.eq549_optimum_s)} s | {num(row.max_abs_u1)} "
                     f"| {num(row.min_u1)} | {num(row.path_length_m)} m | {_ok(row)} |")
        if ok:
            L += ["", (f"Over the converged points t_f runs from {min(r.t_final_s for r in ok):.3f} s to "
                  f"{max(r.t_final_s for r in ok):.3f} s and max |u1| from {min(r.max_abs_u1 for r in ok):.3f} to "
                  f"{max(r.max_abs_u1 for r in ok):.3f} m/s²: decreasing w lengthens the flight and flattens the thrust, "
                  "the trend of Fig. 5.14–5.16 (the thesis gives these only as plots). Largest |t_f − eq. 5.49 minimum| "
                  f"over them: {max(abs(r.t_final_s - r.eq549_optimum_s) for r in ok if r.eq549_optimum_s is not None):.2g} s.")]
        return L + [""] + [_figure(f, c) for f, c in zip(self.figures, (
            "altitude and u1 for several w (Fig. 5.13)", "max |u1| against w (Fig. 5.14)", "t_f against w (Fig. 5.15)",
            "Pareto frontier max |u1| against t_f (Fig. 5.16)"))] + [""]


@dataclass(frozen=True)
class Table51Study(Study):
    """Section 4: Table 5.1, mission ii-c for minimum fuel (eq. 5.50) and minimum distance
    (eq. 5.49, w = 0), both costs on both plans (Fig. 5.3)."""

    rows: dict[str, Table51Row]
    both_converged: bool
    checks: dict[str, bool]
    budget_s: float
    thesis_min_distance_needs_t_final_s: float | None
    """The flight time the thesis's min-distance Φ needs for our plan's path length."""
    figures: tuple[str, ...]

    def plans(self) -> tuple[PlanRow, ...]:
        return tuple(self.rows.values())

    def markdown(self) -> list[str]:
        L = ["## 4. Table 5.1: minimum fuel against minimum distance (mission ii-c's geometry)", "",
             ("Sphere r = 1 m at (3, 0, 0), goal (6, 0, 0), at most "
              f"{self.budget_s:g} s. *Min fuel*: eq. 5.50 as implemented, Φu = ∫ u1² dt; *min distance*: eq. 5.49 with w = 0, "
              "Φ = L / t_f (minimum mean speed). Both costs evaluated on both plans."), "",
             "| objective | ours Φu = ∫u1² dt | ours (1/t_f)∫u1² dt | ours Φ = L/t_f | thesis Φu | thesis Φ | t_f | L | min clearance | converged |",
             "|---|---|---|---|---|---|---|---|---|---|"]
        for key, name in (("min_fuel", "Min Fuel"), ("min_distance", "Min Distance")):
            row = self.rows[key]
            L.append(f"| {name} | {num(row.fuel_cost, '.4f')} | {num(row.mean_u1_squared, '.4f')} | "
                     f"{num(row.distance_cost, '.4f')} | {row.thesis['fuel_cost']} | {row.thesis['distance_cost']} | "
                     f"{num(row.t_final_s)} s | {num(row.path_length_m)} m | {num(row.min_clearance_m)} m | {_ok(row)} |")
        if self.both_converged:
            c = self.checks
            L += ["", (f"Each plan is best at its own cost: min fuel has the lower Φu ({'yes' if c['min_fuel_has_lower_fuel_cost'] else '**no**'}), "
                  f"min distance the lower Φ ({'yes' if c['min_distance_has_lower_distance_cost'] else '**no**'}).")]
        else:
            L += ["", "**Not both plans converged: the cross-comparison is not meaningful.**"]
        mf, mdist = self.rows["min_fuel"], self.rows["min_distance"]
        L += ["", ("The thesis's printed normalisation cannot be reproduced. Eq. 5.50 is printed as (1/t_f) u1 P1 u1′; "
              "for any rest-to-rest flight ∫ z̈ dt = 0, so the mean of u1 cos φ cos θ is g and (1/t_f)∫u1² dt ≥ g² "
              f"= {G**2:.1f} (m/s²)² and ∫u1² dt ≥ g² t_f — neither can be 33.37 or 36.85 for a flight of several seconds. "
              "Ours is ∫u1² dt (planner docstring); under the 1/t_f normalisation the slow min-distance plan would be the "
              f"cheaper ({num(mdist.mean_u1_squared, '.2f')} against "
              f"{num(mf.mean_u1_squared, '.2f')}). Because hovering costs g² per second, minimum fuel in this sense "
              "is a *fast* flight (the thesis's own min-fuel plan also has the higher mean speed, Φ = 2.88 against 0.28 m/s). "
              f"The thesis's min-distance Φ = 0.2797 m/s would need t_f ≈ L/Φ = {num(self.thesis_min_distance_needs_t_final_s, '.1f')} s "
              f"for our plan's L, beyond the {self.budget_s:g} s budget."), ""]
        if mf.accel_squared_integral is not None and mdist.accel_squared_integral is not None:
            L += [("For a rest-to-rest flight u1 = |a − g e_z| and ∫ a_z dt = 0, so Φu = g² t_f + ∫|a|² dt exactly: "
                  f"min fuel {mf.hover_part:.2f} + {mf.accel_squared_integral:.2f}, min distance "
                  f"{mdist.hover_part:.2f} + {mdist.accel_squared_integral:.2f} (m/s²)² s. The hover term dominates, and "
                  "the cost is unchanged by rolling the detour about the start–goal line: the min-fuel optimum is not unique, "
                  f"and ours passes the sphere diagonally, {mf.max_depth_below_start_m:.2f} m below the start altitude and "
                  f"{mf.max_lateral_m:.2f} m sideways (mission ii has no ground), while the min-distance plan stays level "
                  f"({mdist.max_depth_below_start_m:.2f} m, {mdist.max_lateral_m:.2f} m sideways)."), ""]
        return L + [_figure(f, "top and side views of both paths and their u1 profiles (Fig. 5.3); grey: the sphere's projection, which a path may cross in one view while passing beside the sphere in 3-D") for f in self.figures] + [""]  # fmt: skip


@dataclass(frozen=True)
class RadialStudy(Study):
    """Section 5: mission ii-c with the radial-speed cost eq. 5.53 beside eq. 5.49 (Fig. 5.21–5.22)."""

    rows: tuple[RadialRow, ...]
    quick_no_escalation: bool
    figures: tuple[str, ...]

    def plans(self) -> tuple[PlanRow, ...]:
        return self.rows

    def markdown(self) -> list[str]:
        L = ["## 5. Radial-speed cost eq. 5.53 against eq. 5.49 on mission ii-c (Fig. 5.21–5.22)", "",
             ("w = 0.1, P1 = P2 = P3 = Pγ = 1; T = 0 is the thesis's setting, T = 15 s (the mission's arrival) a second pair. "
              "Clearance is the exact distance to the sphere's surface; the planner keeps 0.05 m (`obstacle_margin`)."), "",
             "| cost | T | converged | t_f | min clearance | speed at closest approach | mean speed near the sphere | max speed | solve time |",
             "|---|---|---|---|---|---|---|---|---|"]
        for row in self.rows:
            L.append(f"| {row.label.split(',')[0]} | {row.arrival_s:g} s | {_ok(row)} | {num(row.t_final_s)} s | "
                     f"{num(row.min_clearance_m)} m | {num(row.speed_at_closest_m_s)} m/s | "
                     f"{num(row.mean_speed_near_sphere_m_s)} m/s | {num(row.max_speed)} m/s | {num(row.solve_time_s, '.1f')} s |")
        if self.quick_no_escalation:
            L += ["", "Quick mode: one speed parametrisation per run (no `escalation`), so failures here may converge in full mode."]
        L += ["", ("Thesis (qualitative): with eq. 5.53 the path moves slightly further from the obstacle and the speed "
              "drops near it.")]
        for T in (0.0, 15.0):
            pair = {row.cost_function: row for row in self.rows if row.arrival_s == T}
            rad, dis = pair.get("radial"), pair.get("distance")
            if rad and dis and rad.success and dis.success:
                further = rad.min_clearance_m > dis.min_clearance_m
                slower = rad.speed_at_closest_m_s < dis.speed_at_closest_m_s
                L.append(f"Ours, T = {T:g} s: clearance {rad.min_clearance_m:.3f} m against {dis.min_clearance_m:.3f} m "
                         f"({'further' if further else 'not further'}), speed at closest approach {rad.speed_at_closest_m_s:.3f} "
                         f"against {dis.speed_at_closest_m_s:.3f} m/s ({'lower' if slower else '**not lower**'}).")
            else:
                L.append(f"Ours, T = {T:g} s: no comparison, not both plans converged.")
        L += [""]
        return L + [_figure(f, "top and side views of the paths over the sphere's projection, and speed profiles, T = 0 (left) and T = 15 s (right) (Fig. 5.21–5.22)")
                    for f in self.figures] + [""]  # fmt: skip


@dataclass(frozen=True)
class Axis(Record):
    """A free variable spanned by a topology grid: its name, index in z, value at z* and the
    grid's offsets (physical units)."""

    name: str
    index: int
    value: float
    offsets: tuple[float, ...]


@dataclass(frozen=True)
class TopologyGrid(Record):
    """One pair of free variables (rows ``a``, columns ``b``): the cost, max node speed and min
    node clearance over the grid (None where singular), the cost's range and where its minimum is."""

    a: Axis
    b: Axis
    cost: list
    max_speed: list
    min_clearance: list
    singular_points: int
    cost_range: tuple[float, float] | None
    argmin_offset: tuple[float, float] | None


@dataclass(frozen=True)
class TopologyStudy(Study):
    """Section 6: cost and constraints over pairs of free variables around mission ii-b's
    minimum-distance optimum (Fig. 5.4–5.6)."""

    run: PlanRow
    points: int
    grids: tuple[TopologyGrid, ...]
    singular_points: int
    figures: tuple[str, ...]

    def plans(self) -> tuple[PlanRow, ...]:
        return (self.run,)

    def markdown(self) -> list[str]:
        L = ["## 6. Topology of cost and constraints (Fig. 5.4–5.6)", "",
             (f"Mission ii-b, minimum distance (w = 0), optimum z* ({_ok(self.run)}, cost {num(self.run.cost, '.4f')} m/s). "
              f"{self.points}×{self.points} grids over three pairs of free variables (physical units; the jerks are "
              "d³/ds³ of the path in s = τ/τ_f, in m), of the cost `objective(z)`, the maximum speed over the nodes and the minimum "
              "clearance of the node positions. Points where the speed or the path tangent vanishes inside the flight "
              f"(time undefined, section 8.4) or the flat map is singular are masked: {self.singular_points} in all."), "",
             "| pair (rows × columns) | value at z* | cost range (m/s) | grid minimum at Δ | singular points |", "|---|---|---|---|---|"]
        for g in self.grids:
            rng, arg = g.cost_range, g.argmin_offset
            L.append(f"| {g.a.name} × {g.b.name} | {g.a.value:.3f}, {g.b.value:.4g} | "
                     f"{num(rng[0] if rng else None, '.4f')} – {num(rng[1] if rng else None, '.4f')} | "
                     f"{'—' if arg is None else f'({arg[0]:.3g}, {arg[1]:.3g})'} | {g.singular_points} |")
        L += ["", ("The cost is unconstrained here: the grid minimum need not sit at z*, which is held by the clearance "
              "(red zero contour in the clearance plot) and the time budget."), ""]
        return L + [_figure(f, c) for f, c in zip(self.figures, (
            "cost over the three pairs (Fig. 5.4)", "maximum node speed (Fig. 5.5)", "minimum node clearance (Fig. 5.6)"))] + [""]


@dataclass(frozen=True)
class DirectFlight(Record):
    """A mission planned by the direct method and flown with LQR on the full model in its wind."""

    mission: str
    wind: str
    reached_goal: bool
    max_tracking_error_m: float
    final_position_error_m: float
    plan_t_final_s: float
    plan_solve_ms: float

    def markdown(self) -> str:
        return (f"| {self.mission} | {self.wind} | {'yes' if self.reached_goal else '**no**'} | "
                f"{num(self.max_tracking_error_m)} m | {num(self.final_position_error_m)} m | "
                f"{num(self.plan_t_final_s)} s | {num(self.plan_solve_ms, '.1f')} ms |")


@dataclass(frozen=True)
class FlightsStudy(Study):
    """Section 7: the direct method's references flown with LQR (Fig. 5.17–5.20); its rows are
    flights, not planner runs."""

    rows: tuple[DirectFlight, ...]
    figures: tuple[str, ...]

    def markdown(self) -> list[str]:
        L = ["## 7. Direct-method references flown with LQR (Fig. 5.17–5.20)", "",
             ("Missions i-d, i-c, i-e (5 m climb in 7 s: w = 1, T = 7 s) planned by the direct method and flown by "
              "`quad-drake fly MISSION --method direct` on the full model (powerplant, mixer, 0.1 s measurement "
              "delay, identity LQR weights), seed 0."), "",
             "| mission | wind | reached goal | max tracking error | final error | plan t_f | plan solve |",
             "|---|---|---|---|---|---|---|", *[r.markdown() for r in self.rows]]
        L += ["", ("The thesis reports close tracking with a small constant x/y offset in wind; here the wind is a "
                   "kinematic drift that the velocity feedback removes (docs/decisions.md), so no offset remains, and "
                   "the largest error is in altitude, the vehicle running ahead of a reference it sees 0.1 s late."), ""]
        return L + [_figure(f, f"speed profile, flown against reference, {f.split('/')[0][7:]} (Fig. 5.18, 5.20)")
                    for f in self.figures] + [""]


# -- the report ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Chapter5Report(Record):
    """Every study, in the report's order, with the wall time of each (``study_time_s``) and in
    all; its JSON adds ``failed_runs``, the planner runs that did not converge."""

    mode: str
    study_time_s: dict[str, float]
    min_time: MinTimeStudy
    arrival: ArrivalStudy
    w_sweep: WSweepStudy
    table_5_1: Table51Study
    radial: RadialStudy
    topology: TopologyStudy
    flights: FlightsStudy
    runtime_s: float

    @classmethod
    def studies(cls) -> dict[str, type[Study]]:
        """The studies' names and kinds, in order."""
        hints = typing.get_type_hints(cls)
        return {f.name: hints[f.name] for f in fields(cls)
                if isinstance(hints[f.name], type) and issubclass(hints[f.name], Study)}  # fmt: skip

    @property
    def failed_runs(self) -> list[str]:
        return [p.failure for name in self.studies() for p in getattr(self, name).plans() if not p.success]

    def to_json(self) -> dict:
        return super().to_json() | {"failed_runs": self.failed_runs}

    def markdown(self) -> str:
        """The report, the PNGs embedded."""
        L = ["# Chapter 5 reproduction (generated by `quad-drake report --chapter 5`)", "",
             (f"Taranenko's direct method (`quad_drake.planning.direct`), SNOPT unless stated; {self.mode} mode, "
              f"{self.runtime_s:.0f} s in all. Every number below comes from this run; plans that did not converge are "
              "kept and flagged in the *converged* column (their curves are dotted in the figures). Costs of Table 5.1, "
              f"path lengths and clearances are evaluated on a {SAMPLES}-point time grid of each reference."), ""]
        for name in self.studies():
            L += getattr(self, name).markdown()
        failed = self.failed_runs
        L += ["## Runs that did not converge", ""]
        L += [f"- {f}" for f in failed] if failed else ["None."]
        L += ["", "## Runtime", "", "| study | wall time |", "|---|---|"]
        L += [f"| {name} | {sec:.1f} s |" for name, sec in self.study_time_s.items()]
        L += [f"| total | {self.runtime_s:.1f} s |", ""]
        return "\n".join(L)
