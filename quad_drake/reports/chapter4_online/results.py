"""The chapter 4 on-line report's typed results: a :class:`FlightRow` per (mission, controller)
with what the flight measured (:class:`Flown`), the missions and the outer loop flown, and
:class:`Chapter4Report`, which renders the document (the table, the headline counted from the
rows, the figures)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_drake import missions
from quad_drake.online.config import CONTROLLERS, OnlineConfig
from quad_drake.reports import Record, flat

NAME = "reproduction-ch4-online"
"""File name of the markdown and JSON, and of the figures' folder beside them."""
MBPC_MISSIONS = ("i-a", "ii-a", "iii-a")
"""Section 4.1.5: MBPC's climb, sphere and mineshaft, in their steady winds."""
COMBINED_MISSIONS = ("iv", "v", "vi")
"""Section 4.3.2: a sphere appears (iv), the target moves (v), the shaft is elsewhere (vi)."""
LABELS = {"lqr": "LQR only", "mbpc": "MBPC", "combined": "combined"}
AIRBORNE_AFTER_S = 0.5
"""The clearance "after take-off" counts from this time (s)."""


def _n(value, fmt: str = ".3f") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return format(value, fmt)


def _yes(value) -> str:
    return "—" if value is None else ("**yes**" if value else "no")


@dataclass(frozen=True)
class Flown(Record):
    """What a flown flight measured (the metrics above); ``solves``: ``[t_s, solve_time_s,
    success, reason]`` of each in-flight solve."""

    weights: str
    delay_s: float
    method: str
    reached_goal: bool
    collided: bool
    min_clearance_m: float | None
    airborne_clearance_m: float | None
    distance_flown_m: float
    final_position_error_m: float
    control_effort: float
    first_plan_s: float
    replan_computation_s: float
    computation_s: float
    max_solve_s: float
    replans: int
    replan_attempts: int
    replan_failures: int
    outcome: str
    sim_time_s: float
    solves: list

    @property
    def verdict(self) -> str:
        if self.collided:
            return "collided"
        return "reached the goal" if self.reached_goal else f"missed the goal by {self.final_position_error_m:.2f} m"

    @property
    def reasons(self) -> str:
        """Why the flight re-planned: ``every tick`` (MBPC), else the switch's reasons counted."""
        reasons = [s[3] for s in self.solves]
        if not reasons:
            return ""
        if set(reasons) == {"periodic"}:
            return " (every tick)"
        counts = {r: reasons.count(r) for r in dict.fromkeys(reasons)}
        return " (" + ", ".join(f"{r} ×{n}" for r, n in counts.items()) + ")"


@dataclass(frozen=True)
class FlightRow(Record):
    """One (mission, controller) row of the table: ``status`` ``"flown"`` with what it measured,
    or why it could not be flown (``flown`` None)."""

    mission: str
    controller: str
    model: str
    status: str
    wall_s: float
    flown: Flown | None = flat(None)

    def get(self, metric: str):
        """A metric of :class:`Flown` (None if not flown)."""
        return None if self.flown is None else getattr(self.flown, metric)

    def markdown(self) -> str:
        label = LABELS[self.controller]
        r = self.flown
        if r is None:
            return f"| {self.mission} | {label} | — | — | — | — | — | — | — | — | — | not flown: {self.status.replace('|', '/')} |"
        reached = "yes" if r.reached_goal else "**no**"
        clearance = "—" if r.min_clearance_m is None else f"{_n(r.min_clearance_m)} / {_n(r.airborne_clearance_m)}"
        return (f"| {self.mission} | {label} | {reached} | {_yes(r.collided)} | {clearance} | "
                f"{_n(r.final_position_error_m)} | {_n(r.distance_flown_m, '.1f')} | {_n(r.control_effort, '.2f')} | "
                f"{_n(r.computation_s, '.2f')} | {_n(1e3 * r.max_solve_s, '.0f')} | "
                f"{r.replans} / {r.replan_attempts}{r.reasons} | {r.outcome.replace('|', '/')} |")


@dataclass
class Flight:
    """One (mission, controller) flight: its table row, and the log (None if it failed)."""

    mission: object
    controller: str
    row: FlightRow
    log: object = None
    summary: dict | None = None


def table(rows: list[FlightRow]) -> str:
    """The markdown table: one row per (mission, controller)."""
    lines = [f"| mission | controller | reached goal | collided | min clearance (m): whole flight / after {AIRBORNE_AFTER_S:g} s | "
             "arrival error (m) | distance flown (m) | effort E | computation (s) | largest solve (ms) | "
             "re-plans flown / attempted | outcome |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    return "\n".join(lines + [r.markdown() for r in rows])


def headline(rows: list[FlightRow], period_s: float | None = None) -> list[str]:
    """Sentences counted from the rows: collisions, arrivals and computation per controller."""
    flown = [r for r in rows if r.flown]
    out = []
    for controller in CONTROLLERS:
        mine = [r for r in flown if r.controller == controller]
        if not mine:
            continue
        collided = [r.mission for r in mine if r.flown.collided]
        missed = [r.mission for r in mine if not r.flown.reached_goal]
        total = sum(r.flown.computation_s for r in mine)
        in_flight = sum(r.flown.replan_computation_s for r in mine)
        attempts = sum(r.flown.replan_attempts for r in mine)
        out.append(f"- **{LABELS[controller]}** ({len(mine)} flights): collided on "
                   f"{', '.join(collided) if collided else 'none'}; missed the goal on "
                   f"{', '.join(missed) if missed else 'none'}; {total:.2f} s of computation in all "
                   f"({in_flight:.2f} s in flight, {attempts} in-flight solve{'' if attempts == 1 else 's'}).")
    pairs = []
    for m in dict.fromkeys(r.mission for r in flown):
        by = {r.controller: r.flown for r in flown if r.mission == m}
        if "mbpc" in by and "combined" in by and by["combined"].computation_s > 0:
            pairs.append((m, by["mbpc"].computation_s / by["combined"].computation_s))
    if pairs:
        out.append("- MBPC's computation over the combined controller's, per mission: "
                   + ", ".join(f"{m} {ratio:.0f}×" for m, ratio in pairs) + ".")
    ticks = [s[1] for r in flown if r.controller == "mbpc" for s in r.flown.solves]
    if ticks:
        period = period_s if period_s is not None else OnlineConfig().mbpc_period_s
        late = int(np.sum(np.array(ticks) > period))
        share = f" ({100 * late / len(ticks):.1f} %)" if late else ""
        verdict = ("on this machine it could not have kept its period every time" if late
                   else "it kept its period on this machine")
        out.append(f"- {late} of MBPC's {len(ticks)} solves{share} took longer than its {1e3 * period:.0f} ms period "
                   f"(median {1e3 * np.median(ticks):.0f} ms, largest {1e3 * np.max(ticks):.0f} ms): {verdict}.")
        others = [(r.mission, s[0], s[1]) for r in flown if r.controller == "combined" for s in r.flown.solves]
        slow = [o for o in others if o[2] > period]
        if slow:
            out.append(f"- The combined controller's in-flight solves longer than {1e3 * period:.0f} ms: "
                       + ", ".join(f"{m} at {t:.2f} s ({1e3 * w:.0f} ms)" for m, t, w in slow) + ".")
    detours = []
    for r in flown:
        lqr = next((q for q in flown if q.mission == r.mission and q.controller == "lqr"), None)
        if r.controller != "lqr" and lqr is not None and r.flown.distance_flown_m > 1.5 * lqr.flown.distance_flown_m:
            detours.append(f"{r.mission} {LABELS[r.controller]} ({r.flown.distance_flown_m:.1f} m against "
                           f"{lqr.flown.distance_flown_m:.1f} m)")
    if detours:
        out.append("- Flights more than 1.5 times as long as the LQR-only flight of their mission (its first plan): "
                   + "; ".join(detours) + " — see the paths figure.")
    spread = []
    for m in dict.fromkeys(r.mission for r in flown):
        firsts = [r.flown.first_plan_s for r in flown if r.mission == m]
        if len(firsts) > 1 and min(firsts) > 0:
            spread.append(max(firsts) / min(firsts))
    if spread:
        out.append(f"- Timing noise: each mission's first plan is the same planning problem under all three "
                   f"controllers, and its measured solve time differed by up to {max(spread):.1f}× between them "
                   "in this run (a shared machine); read the computation column to that precision.")
    return out


def _join(words) -> str:
    return " / ".join(words) if words else "—"


def _models(names) -> str:
    text = {"control": "the control model (eq. 2.31)", "full": "the full model (Appendix A: powerplant, mixer, saturation)"}
    return " and ".join(text.get(n, n) for n in names)


def _captions(names) -> dict:
    """Each figure's caption, by file name."""
    fixed = {"metrics.png": "Clearance, arrival error, effort and computation per mission and controller",
             "paths.png": "Flown paths, top and side views",
             "computation.png": "Each solve's time during the flights"}
    return {name: fixed.get(name) or f"Mission {name[len('replans-'):-len('.png')]}, combined: the references flown "
            "and abandoned (Fig. 4.18–4.22)" for name in names}


@dataclass(frozen=True)
class MissionInfo(Record):
    """A mission of the report: its thesis section, duration, steady wind and description."""

    id: str
    section: str
    duration_s: float
    wind: tuple[float, ...]
    description: str

    @classmethod
    def of(cls, mission_id: str) -> MissionInfo:
        mission = missions.load(mission_id)
        section = ("4.1.5 (MBPC)" if mission_id in MBPC_MISSIONS
                   else "4.3.2 (combined)" if mission_id in COMBINED_MISSIONS else "—")  # fmt: skip
        return cls(mission_id, section, mission.duration_s, tuple(mission.wind.constant), mission.description)

    def markdown(self) -> str:
        return f"| {self.id} | {self.section} | {self.duration_s:g} s | {self.wind} | {self.description} |"


@dataclass(frozen=True)
class SwitchSettings(Record):
    """The combined controller's update switch (:class:`~quad_drake.online.config.OnlineConfig`)."""

    margin_m: float
    drift_m: float
    threat_horizon_s: float
    retry_s: float


@dataclass(frozen=True)
class OnlineSettings(Record):
    """The outer loop the report flew (:class:`~quad_drake.online.config.OnlineConfig`)."""

    mbpc_period_s: float
    tick_iterations: int
    min_horizon_s: float
    latency_s: float
    rti: bool
    switch: SwitchSettings

    @classmethod
    def of(cls, online: OnlineConfig) -> OnlineSettings:
        w = online.switch
        return cls(online.mbpc_period_s, online.tick_iterations, online.min_horizon_s, online.latency_s, online.rti,
                   SwitchSettings(w.margin_m, w.drift_m, w.threat_horizon_s, w.retry_s))


@dataclass(frozen=True)
class Chapter4Report(Record):
    """Every flight of the report and what it was flown with; ``left_out`` by ``mission|controller``."""

    mode: str
    models: tuple[str, ...]
    missions: tuple[str, ...]
    controllers: tuple[str, ...]
    runtime_s: float
    online: OnlineSettings
    mission_info: tuple[MissionInfo, ...]
    left_out: dict[str, str]
    rows: tuple[FlightRow, ...]
    figures: tuple[str, ...]

    def markdown(self) -> str:
        """The document, the figures embedded."""
        rows, online = self.rows, self.online
        weights = _join(sorted({r.flown.weights for r in rows if r.flown}))
        delays = _join([f"{d:g} s" for d in sorted({r.flown.delay_s for r in rows if r.flown})])
        L = ["# Chapter 4 on-line control: LQR only, MBPC and the combined controller "
             "(generated by `quad-drake report --chapter 4`)", "",
             ("The thesis's case for the combined controller (sections 4.1–4.3) in numbers: the same missions, "
              "winds and seed flown three ways — **LQR only** (one plan before take-off, tracked; Fig. 1.5), "
              f"**MBPC** (the plan re-solved every {1e3 * online.mbpc_period_s:.0f} ms from the measured state; "
              "section 4.1, Fig. 1.6) and the **combined** controller (LQR tracking, re-planned when the update "
              "switch asks; section 4.3, Fig. 4.17)."), "",
             "| mission | thesis | duration | steady wind (m/s) | what it asks |", "|---|---|---|---|---|",
             *[m.markdown() for m in self.mission_info], "",
             (f"Setup: {_models(self.models)} for every flight, seed 0, "
              f"{weights} LQR weights, {delays} measurement delay, output-space plans (`flight.FLIGHT_PLAN`). "
              + ("MBPC: each tick a real-time iteration (up to 3 QP steps by DAQP from the last plan, dense-checked; "
                 "a failed tick flies the last feasible reference), "
                 if online.rti else
                 f"MBPC: each tick a SNOPT solve of at most {online.tick_iterations} major iterations, ")
              + f"warm-started, the last reference flown in the last {online.min_horizon_s:g} s (section 4.1.3). "
              "Combined: re-plans " + ("by real-time iteration, SNOPT as its fallback; " if online.rti else "by SNOPT; ")
              + f"the update switch's defaults "
              f"(clearance margin {online.switch.margin_m:g} m, drift {online.switch.drift_m:g} m). "
              "Solves are instantaneous in simulated time (no modelled latency); their wall times are measured on "
              f"this machine and counted as computation. {self.mode.capitalize()} mode: {len(rows)} flights, "
              f"{self.runtime_s / 60:.1f} min in all."
              + (" It flies missions i-a and iv only, on the control model, with MBPC at "
                 f"{1 / online.mbpc_period_s:g} Hz instead of 10 Hz; `quad-drake report --chapter 4` without it "
                 "flies all six at 10 Hz." if self.mode == "quick" else "")), "",
             "## Metrics", "",
             "- **collided**, **min clearance**: the exact signed distance to every obstacle where it really is "
             "(every event applied), smallest over the whole flight; touching (a start on the ground) is not a collision. "
             f"*After {AIRBORNE_AFTER_S:g} s*: the same from then on (the mineshaft missions start on the ground, so "
             "their whole-flight minimum is 0; a vehicle still near the ground then reads about 0 there too).",
             "- **distance flown**: length of the flown path.",
             "- **arrival error**: distance of the final position from the goal where it finally is; "
             "*reached goal* = inside its ±0.25 m box.",
             "- **effort E** = ∫ |u − u_hover|² dt over the flight, u = [u1, φ̈, θ̈, ψ̈] the commanded inputs "
             "(eq. 2.31; m/s² and rad/s²), u_hover = [g, 0, 0, 0], each 20 Hz sample held for its control period.",
             "- **computation**: the first plan's solve time plus the wall time of every in-flight solve, "
             "flown or not; *largest solve*: the longest of them (MBPC must finish each within its period to be "
             "real-time).",
             "- **re-plans**: in-flight solves whose reference was flown / all in-flight solves (MBPC: one per tick; "
             "a failed tick keeps the last reference).", "",
             "## The table", "", table(list(rows)), "",
             "## Headline", ""]
        L += headline(list(rows), online.mbpc_period_s)
        if self.left_out:
            L += ["", "## Rows left out", "",
                  *[f"- {m} under {LABELS[c]}: {reason}" for (m, c), reason in
                    ((tuple(k.split("|")), v) for k, v in self.left_out.items())]]
        failed = [r for r in rows if not r.flown]
        if failed:
            L += ["", "Flights that could not be flown are rows of their own, above: "
                  + "; ".join(f"{r.mission} {LABELS[r.controller]} ({r.status})" for r in failed) + "."]
        L += ["", "## Figures", ""]
        for name, caption in _captions(self.figures).items():
            L += [f"**{caption}**", "", f"![{caption}]({NAME}/{name})", ""]
        L += ["Every number above is in `reproduction-ch4-online.json` beside this file, with each in-flight "
              "solve's time.", ""]
        return "\n".join(L)
