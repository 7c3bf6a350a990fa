"""Chapter 4's argument in numbers: LQR alone, MBPC and the combined controller on the same flights.

Chapter 4 of the thesis argues a trade-off in words (sections 4.1, 4.2, 4.3):

* **LQR tracking one plan** (Fig. 1.5, section 4.2) costs one solve before take-off and nothing in
  flight, but cannot react when the world changes;
* **MBPC** (Fig. 1.6, section 4.1) re-solves the plan at 10 Hz from the measured state (section
  4.1.5's missions i–iii), so it reacts to everything, at the price of a solve every 100 ms;
* **the combined controller** (Fig. 4.17, section 4.3) tracks with the LQR and re-plans only when
  the update switch asks (section 4.3.2's missions iv–vi): MBPC's reaction at close to LQR's cost.

``quad-drake report --chapter 4`` flies every controller on section 4.1.5's MBPC missions
(i-a, ii-a, iii-a) and section 4.3.2's combined missions (iv, v, vi), same model, wind and seed,
and writes ``reproduction-ch4-online.md`` (the table and the figures), ``reproduction-ch4-online.json``
(every number) and the PNGs in ``reproduction-ch4-online/`` beside them; without ``--out`` the
full report goes to the repository's ``docs/`` (``docs/reproduction-ch4-online.md``).
``--quick`` flies i-a and iv only, on the control model, with MBPC at 5 Hz (:data:`QUICK_ONLINE`).

Every number is measured by the run that writes the document. The metrics (docs/decisions.md,
"On-line comparison report"):

* **collided / min clearance**: the flight summary's exact signed distance to every obstacle
  where it really is (every event applied), over the whole flight, and after the first 0.5 s
  (:func:`airborne_clearance`);
* **arrival error**: distance of the final position from the goal where it finally is; the goal
  is reached inside its ±0.25 m box;
* **control effort** :func:`control_effort`: ``E = ∫ |u − u_hover|² dt`` of the commanded inputs
  (eq. 2.31's ``u = [u1, φ̈, θ̈, ψ̈]``, ``u_hover = [g, 0, 0, 0]``), each 20 Hz sample held for its
  control period;
* **computation**: solve time of the first plan plus every in-flight solve (flown or not);
* **re-plans**: in-flight solves whose result was flown, and all attempted.

A flight that cannot be flown (no feasible first plan, a diverged simulation) is a row saying so.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from quad_drake import flight, missions, plots
from quad_drake.online.config import CONTROLLERS, OnlineConfig
from quad_drake.online.world import true_world
from quad_drake.planning.constraints import obstacle_constraint
from quad_drake.plots import plt, save_figure
from quad_drake.reports import Record, flat, write_report_files
from quad_drake.simulation import FlightDivergedError
from quad_drake.vehicle import G

NAME = "reproduction-ch4-online"
"""File name of the markdown and JSON, and of the figures' folder beside them."""

MBPC_MISSIONS = ("i-a", "ii-a", "iii-a")
"""Section 4.1.5: MBPC's climb, sphere and mineshaft, in their steady winds."""
COMBINED_MISSIONS = ("iv", "v", "vi")
"""Section 4.3.2: a sphere appears (iv), the target moves (v), the shaft is elsewhere (vi)."""
MISSIONS = MBPC_MISSIONS + COMBINED_MISSIONS
QUICK_MISSIONS = ("i-a", "iv")
MODEL = None
"""The full report's plant: each mission's own (the full model, Appendix A, for all six)."""
QUICK_MODEL = "control"
"""The quick report's plant: the control model, eq. 2.31."""
QUICK_ONLINE = OnlineConfig(mbpc_period_s=0.2)
"""The quick report's outer loop: MBPC re-solves at 5 Hz (half the solves of section 4.1.5's 10 Hz)."""
LEFT_OUT: dict = {}
"""``{(mission, controller): reason}`` of flights the full report does not fly (none)."""
LABELS = {"lqr": "LQR only", "mbpc": "MBPC", "combined": "combined"}
COLOURS = {"lqr": "C0", "mbpc": "C1", "combined": "C2"}
U_HOVER = np.array([G, 0.0, 0.0, 0.0])
AIRBORNE_AFTER_S = 0.5
"""The clearance "after take-off" counts from this time (s)."""


def control_effort(t, u) -> float:
    """``E = Σ_k |u_k − u_hover|² (t_{k+1} − t_k)``: ``∫ |u − u_hover|² dt`` of the commanded
    inputs ``u`` (N × 4, eq. 2.31's order) logged at times ``t``, each sample held until the next
    (the controller's zero-order hold); units (m/s²)² s for ``u1``, (rad/s²)² s for the rest."""
    t, u = np.asarray(t, dtype=float), np.asarray(u, dtype=float)
    squared = np.sum((u[:-1] - U_HOVER) ** 2, axis=1)
    return float(np.sum(squared * np.diff(t)))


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


def fly_one(mission_id: str, controller: str, model: str | None = MODEL, online: OnlineConfig = OnlineConfig()) -> Flight:
    """Fly ``mission_id`` under ``controller`` on ``model`` (None: the mission's) and measure it;
    a flight that fails is a row saying why (``status``), not an exception."""
    mission = missions.load(mission_id)
    model = model or mission.control.model
    start = time.perf_counter()
    try:
        summary, log = flight.fly(mission, model=model, controller=controller, online=online)
    except (flight.PlanFailedError, FlightDivergedError) as err:
        row = FlightRow(mission_id, controller, model, f"{type(err).__name__}: {err}", time.perf_counter() - start)
        return Flight(mission, controller, row)
    wall = time.perf_counter() - start
    first = float(summary["plan"]["solve_time_s"])
    in_flight = float(summary.get("computation_s", 0.0))
    records = summary.get("replan_log", [])
    flown = Flown(
        weights=summary["weights"], delay_s=mission.control.delay_s, method=summary["plan"]["method"],
        reached_goal=bool(summary["reached_goal"]),
        collided=bool(summary["collided"]),
        min_clearance_m=summary["min_clearance_m"],
        airborne_clearance_m=airborne_clearance(mission, log),
        distance_flown_m=float(np.sum(np.linalg.norm(np.diff(log["x"][:, :3], axis=0), axis=1))),
        final_position_error_m=summary["final_position_error_m"],
        control_effort=control_effort(log.t, log["u"]),
        first_plan_s=first,
        replan_computation_s=in_flight,
        computation_s=first + in_flight,
        max_solve_s=max([first] + [r["solve_time_s"] for r in records]),
        replans=int(summary["replans"]),
        replan_attempts=int(summary.get("replan_attempts", 0)),
        replan_failures=int(summary.get("replan_failures", 0)),
        outcome=summary.get("outcome") or _lqr_outcome(summary),
        sim_time_s=summary["sim_time_s"],
        solves=[[r["t_s"], r["solve_time_s"], bool(r["success"]), r["reason"]] for r in records],
    )  # fmt: skip
    return Flight(mission, controller, FlightRow(mission_id, controller, model, "flown", wall, flown), log, summary)


def airborne_clearance(mission, log, after_s: float = AIRBORNE_AFTER_S) -> float | None:
    """Smallest clearance (m) to the true world's obstacles after ``after_s`` s of flight (a
    mineshaft mission starts on the ground: the whole flight's minimum is then 0); None without
    obstacles."""
    clearances = flight.obstacle_clearances(mission, log["x"][log.t >= after_s, :3])
    return min(clearances.values()) if clearances else None


def _lqr_outcome(summary) -> str:
    if summary["collided"]:
        return "collided"
    return "reached the goal" if summary["reached_goal"] else "did not reach the goal"


def run_flights(mission_ids=MISSIONS, controllers=CONTROLLERS, model: str | None = MODEL, left_out: dict = LEFT_OUT,
                online: OnlineConfig = OnlineConfig(), progress: bool = True) -> list[Flight]:
    """Every (mission, controller) flight not in ``left_out``, with a progress bar."""
    pairs = [(m, c) for m in mission_ids for c in controllers if (m, c) not in left_out]
    flights = []
    bar = tqdm(pairs, desc="chapter 4 on-line report", unit="flight", disable=not progress)
    for mission_id, controller in bar:
        bar.set_postfix_str(f"{mission_id} {controller}")
        flights.append(fly_one(mission_id, controller, model, online))
    bar.close()
    return flights


# -- figures -----------------------------------------------------------------------------------------
def _draw_obstacles(ax, mission, top: bool):
    """The mission's obstacles where they really are: top view (north, east) or side (north, altitude)."""
    for o in true_world(mission).obstacles:
        if hasattr(o, "centre"):  # sphere
            c = o.centre
            ax.add_patch(plt.Circle((c[0], c[1] if top else -c[2]), o.radius, color="grey", alpha=0.35, lw=0))
        elif hasattr(o, "depth"):  # mineshaft: its mouth from above, its walls from the side
            x0, y0, z0 = o.top
            if top:
                ax.add_patch(plt.Circle((x0, y0), o.radius, fill=False, color="saddlebrown", lw=1.2))
            else:
                ax.plot([x0 - o.radius - 3, x0 - o.radius, x0 - o.radius, x0 + o.radius, x0 + o.radius, x0 + o.radius + 2],
                        [-z0, -z0, -z0 - o.depth, -z0 - o.depth, -z0, -z0], color="saddlebrown", lw=1.2)


def plot_paths(flights: list[Flight], path: Path) -> Path:
    """Top and side views of every flown path, one row per mission, the three controllers overlaid."""
    by_mission = _by_mission(flights)
    fig, axes = plt.subplots(len(by_mission), 2, figsize=(12, 3.6 * len(by_mission)), squeeze=False,
                             layout="constrained")
    for (mission_id, group), row in zip(by_mission.items(), axes):
        mission = group[0].mission
        for ax, top in zip(row, (True, False)):
            _draw_obstacles(ax, mission, top)
            for f in group:
                if f.log is None:
                    continue
                x = f.log["x"]
                ax.plot(x[:, 0], x[:, 1] if top else -x[:, 2], color=COLOURS[f.controller], lw=1.4,
                        label=f"{LABELS[f.controller]}: {f.row.flown.verdict}, {f.row.flown.replans} re-plans flown")
            for k, goal in enumerate(flight.goal_positions(mission)):
                ax.plot(goal[0], goal[1] if top else -goal[2], "x", color="r", ms=9, mew=2,
                        label=("goal" if k == 0 else None))
            ax.set_xlabel("north x (m)")
            ax.set_ylabel("east y (m)" if top else "altitude −z (m)")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True, alpha=0.3)
            ax.set_title(f"mission {mission_id}: {'top' if top else 'side'} view", fontsize=9)
        row[1].legend(fontsize=7, loc="best")
    models = " and ".join(sorted({f.row.model for f in flights}))
    fig.suptitle(f"Flown paths ({models} model; obstacles and goals where they really are)")
    return save_figure(fig, path)


def plot_metrics(rows: list[FlightRow], path: Path) -> Path:
    """Grouped bars per mission: min clearance, arrival error, control effort, computation."""
    mission_ids = list(dict.fromkeys(r.mission for r in rows))
    controllers = [c for c in CONTROLLERS if any(r.controller == c for r in rows)]
    panels = (("airborne_clearance_m", f"min clearance after {AIRBORNE_AFTER_S:g} s (m)", False),
              ("final_position_error_m", "arrival error (m)", False),
              ("control_effort", "effort ∫|u − u_hover|² dt", True), ("computation_s", "computation (s)", True))
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    width = 0.8 / max(len(controllers), 1)
    x0 = np.arange(len(mission_ids))
    for ax, (key, label, log_scale) in zip(axes.ravel(), panels):
        for j, controller in enumerate(controllers):
            values, missing = [], []
            for m in mission_ids:
                row = next((r for r in rows if r.mission == m and r.controller == controller), None)
                value = None if row is None else row.get(key)
                values.append(np.nan if value is None else value)
                missing.append(value is None)
            xs = x0 + (j - (len(controllers) - 1) / 2) * width
            ax.bar(xs, values, width, color=COLOURS[controller], label=LABELS[controller])
            for xi, gone, m in zip(xs, missing, mission_ids):
                flown = any(r.mission == m and r.controller == controller and r.flown for r in rows)
                if gone and not flown:
                    ax.annotate("not flown", (xi, 0), ha="center", va="bottom", fontsize=7, rotation=90,
                                xycoords=("data", "axes fraction"))
        if key == "airborne_clearance_m":
            for xi, m in zip(x0, mission_ids):
                if all(r.get(key) is None for r in rows if r.mission == m and r.flown):
                    ax.annotate("no obstacles", (xi, 0.5), ha="center", fontsize=8, xycoords=("data", "axes fraction"))
        ax.set_xlim(-0.5, len(mission_ids) - 0.5)
        if key == "airborne_clearance_m":
            ax.axhline(0.0, color="r", lw=1.0, label="contact")
        if key == "final_position_error_m":
            ax.axhline(0.25, color="r", lw=1.0, ls="--", label="goal box (±0.25 m)")
        if log_scale:
            ax.set_yscale("log")
        ax.set_xticks(x0, mission_ids)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=8, loc="best")
    axes[0, 1].legend(fontsize=8, loc="best")
    fig.suptitle("LQR only, MBPC and the combined controller on the same flights")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_computation(flights: list[Flight], path: Path, period_s: float = OnlineConfig().mbpc_period_s) -> Path:
    """Each in-flight solve's time against mission time (MBPC dots, combined stars, first plans
    at t = 0 as squares), beside MBPC's period."""
    by_mission = _by_mission(flights)
    columns = min(3, len(by_mission))
    rows = math.ceil(len(by_mission) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.6 * columns, 3.6 * rows), squeeze=False)
    for ax, (mission_id, group) in zip(axes.ravel(), by_mission.items()):
        for f in group:
            if f.log is None:
                continue
            colour = COLOURS[f.controller]
            r = f.row.flown
            ax.plot([0.0], [1e3 * r.first_plan_s], "s", color=colour, ms=5)
            solves = np.array([s[:2] for s in r.solves], dtype=float).reshape(-1, 2)
            ok = np.array([s[2] for s in r.solves], dtype=bool)
            if len(solves):
                marker = "*" if f.controller == "combined" else "."
                ax.plot(solves[ok, 0], 1e3 * solves[ok, 1], marker, color=colour, ls="none", ms=9 if marker == "*" else 4,
                        label=f"{LABELS[f.controller]}: {r.replans}/{r.replan_attempts} flown, "
                              f"Σ {r.replan_computation_s:.1f} s")
                if (~ok).any():
                    ax.plot(solves[~ok, 0], 1e3 * solves[~ok, 1], "x", color=colour, ls="none", ms=5)
        ax.axhline(1e3 * period_s, color="r", lw=1.0, ls="--", label=f"MBPC period {1e3 * period_s:.0f} ms")
        ax.set_yscale("log")
        ax.set_xlabel("mission time (s)")
        ax.set_ylabel("solve time (ms)")
        ax.set_title(f"mission {mission_id}", fontsize=9)
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="best")
    for ax in axes.ravel()[len(by_mission):]:
        ax.set_visible(False)
    fig.suptitle("Computation in flight (squares: first plan; x: a solve not flown)")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_flight_replans(f: Flight, path: Path) -> Path:
    """A combined flight's references, old and new, and its events (:func:`quad_drake.plots.plot_replans`)."""
    world = true_world(f.mission)
    return plots.plot_replans(f.log.t, f.log["x"], flight.flown_references(f.log), list(world.changes),
                              [obstacle_constraint(o) for o in world.obstacles], flight.goal_positions(f.mission),
                              path, f"mission {f.mission.id}, {LABELS[f.controller]}: {f.row.flown.outcome}")


def _by_mission(flights):
    out = {}
    for f in flights:
        out.setdefault(f.mission.id, []).append(f)
    return out


# -- the document ------------------------------------------------------------------------------------
def _n(value, fmt: str = ".3f") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return format(value, fmt)


def _yes(value) -> str:
    return "—" if value is None else ("**yes**" if value else "no")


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
        late = np.mean(np.array(ticks) > period)
        verdict = "could not have run in real time" if late > 0 else "it kept its period on this machine"
        out.append(f"- {100 * late:.0f} % of MBPC's {len(ticks)} solves took longer than its {1e3 * period:.0f} ms period "
                   f"(median {1e3 * np.median(ticks):.0f} ms, largest {1e3 * np.max(ticks):.0f} ms): "
                   + (f"on this machine it {verdict}." if late > 0 else f"{verdict}."))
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


def write_report(out: Path, quick: bool = False, progress: bool = True) -> Path:
    """Fly every (mission, controller) pair and write ``reproduction-ch4-online.md``, its
    ``.json`` and the figures (in ``reproduction-ch4-online/``) into ``out`` (the repository's copy:
    ``--out docs``). ``quick``: missions i-a and iv only."""
    out = Path(out)
    figures_dir = out / NAME
    online = QUICK_ONLINE if quick else OnlineConfig()
    model = QUICK_MODEL if quick else MODEL
    start = time.perf_counter()
    mission_ids = QUICK_MISSIONS if quick else MISSIONS
    left_out = {} if quick else LEFT_OUT
    flights = run_flights(mission_ids, CONTROLLERS, model, left_out, online, progress)
    rows = [f.row for f in flights]
    figures = ["metrics.png", "paths.png", "computation.png"]
    plot_metrics(rows, figures_dir / "metrics.png")
    plot_paths(flights, figures_dir / "paths.png")
    plot_computation(flights, figures_dir / "computation.png", online.mbpc_period_s)
    for f in flights:
        if f.controller == "combined" and f.log is not None and f.row.flown.replans > 0:
            name = f"replans-{f.mission.id}.png"
            plot_flight_replans(f, figures_dir / name)
            figures.append(name)
    report = Chapter4Report(
        mode="quick" if quick else "full", models=tuple(sorted({r.model for r in rows})), missions=tuple(mission_ids),
        controllers=tuple(CONTROLLERS), runtime_s=time.perf_counter() - start, online=OnlineSettings.of(online),
        mission_info=tuple(MissionInfo.of(m) for m in mission_ids),
        left_out={f"{m}|{c}": reason for (m, c), reason in left_out.items()}, rows=tuple(rows), figures=tuple(figures),
    )  # fmt: skip
    return write_report_files(out, NAME, report, figures)
