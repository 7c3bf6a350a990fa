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

import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from quad_drake import flight, missions
from quad_drake.online.config import CONTROLLERS, OnlineConfig
from quad_drake.reports import write_report_files
from quad_drake.reports.chapter4_online import figures
from quad_drake.reports.chapter4_online.results import (
    AIRBORNE_AFTER_S,
    COMBINED_MISSIONS,
    MBPC_MISSIONS,
    NAME,
    Chapter4Report,
    Flight,
    FlightRow,
    Flown,
    MissionInfo,
    OnlineSettings,
)
from quad_drake.simulation import FlightDivergedError
from quad_drake.vehicle import G

__all__ = ["CONTROLLERS", "MISSIONS", "NAME", "QUICK_MISSIONS", "Chapter4Report", "Flight", "airborne_clearance",
           "control_effort", "fly_one", "run_flights", "write_report"]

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
U_HOVER = np.array([G, 0.0, 0.0, 0.0])


def control_effort(t, u) -> float:
    """``E = Σ_k |u_k − u_hover|² (t_{k+1} − t_k)``: ``∫ |u − u_hover|² dt`` of the commanded
    inputs ``u`` (N × 4, eq. 2.31's order) logged at times ``t``, each sample held until the next
    (the controller's zero-order hold); units (m/s²)² s for ``u1``, (rad/s²)² s for the rest."""
    t, u = np.asarray(t, dtype=float), np.asarray(u, dtype=float)
    squared = np.sum((u[:-1] - U_HOVER) ** 2, axis=1)
    return float(np.sum(squared * np.diff(t)))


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
    names = ["metrics.png", "paths.png", "computation.png"]
    figures.plot_metrics(rows, figures_dir / "metrics.png")
    figures.plot_paths(flights, figures_dir / "paths.png")
    figures.plot_computation(flights, figures_dir / "computation.png", online.mbpc_period_s)
    for f in flights:
        if f.controller == "combined" and f.log is not None and f.row.flown.replans > 0:
            name = f"replans-{f.mission.id}.png"
            figures.plot_flight_replans(f, figures_dir / name)
            names.append(name)
    report = Chapter4Report(
        mode="quick" if quick else "full", models=tuple(sorted({r.model for r in rows})), missions=tuple(mission_ids),
        controllers=tuple(CONTROLLERS), runtime_s=time.perf_counter() - start, online=OnlineSettings.of(online),
        mission_info=tuple(MissionInfo.of(m) for m in mission_ids),
        left_out={f"{m}|{c}": reason for (m, c), reason in left_out.items()}, rows=tuple(rows), figures=tuple(names),
    )  # fmt: skip
    return write_report_files(out, NAME, report, names)
