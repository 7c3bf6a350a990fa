"""The chapter 4 on-line report's figures: the flown paths, the metrics per mission and
controller, each solve's time in flight, and each re-planning combined flight's references."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from quad_drake import flight, plots
from quad_drake.online.config import CONTROLLERS, OnlineConfig
from quad_drake.online.world import true_world
from quad_drake.planning.constraints import obstacle_constraint
from quad_drake.plots import plt, save_figure
from quad_drake.reports.chapter4_online.results import AIRBORNE_AFTER_S, LABELS, Flight, FlightRow

COLOURS = {"lqr": "C0", "mbpc": "C1", "combined": "C2"}


def _by_mission(flights):
    out = {}
    for f in flights:
        out.setdefault(f.mission.id, []).append(f)
    return out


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
