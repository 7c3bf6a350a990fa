"""A rendezvous run's output set (``quad-drake rendezvous --out DIR``, thesis section 6.5):
``summary.json``, the figures (``paths3d.png`` as Fig. 6.8, 6.10, 6.14–6.15; ``total_distance.png``
as Fig. 6.9, 6.12, 6.16) and, with ``html``, ``replay.html``. Written as one set, like a flight's
(:func:`quad_drake.atomic.replaced_directory`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quad_drake import plots
from quad_drake.atomic import (
    SET,
    check_writable,
    json_safe,
    replaced_directory,
    write_json_atomic,
)
from quad_drake.replay import write_rendezvous_replay

RENDEZVOUS = "a rendezvous run"
"""A rendezvous run's output set, by the name its refusals give it."""


def rendezvous_summary(mission, run) -> dict:
    """``summary.json``: the mission's id and description, :meth:`RendezvousRun.to_summary`, and
    D_t's floor for the mission's direct-consequence distance (section 6.5.1)."""
    floor = run.total_distance_floor(mission.rendezvous.min_separation_m)
    return json_safe({"mission": mission.id, "description": mission.description, **run.to_summary(),
                      "total_distance_floor_m": floor})


def run_title(mission_id: str, run) -> str:
    mode = "kinematic" if run.kinematic else "flown"
    return f"{mission_id}: {run.vehicles} vehicles, {mode}, {run.law.centre} centre, {run.law.constraint} law"


def check_rendezvous_dir(out, inputs=()) -> Path:
    """``out`` if a rendezvous can be written there: new, empty or a previous run's set
    (:data:`quad_drake.atomic.MARKER`), holding none of ``inputs``."""
    return check_writable(out, SET, inputs, RENDEZVOUS)


def write_rendezvous(out, mission, run, html: bool = False) -> tuple[dict, list[Path]]:
    """Write ``run``'s summary, figures and (``html``) replay into a temporary directory that then
    replaces ``out``; returns the summary and the figure paths."""
    out = check_rendezvous_dir(out)
    summary = rendezvous_summary(mission, run)
    with replaced_directory(out, RENDEZVOUS) as tmp:
        write_json_atomic(tmp / "summary.json", summary, indent=2)
        figures = write_rendezvous_figures(tmp, run, run_title(mission.id, run), mission.rendezvous.min_separation_m,
                                           html)
    return summary, [out / path.name for path in figures]


def _position(run, vehicle: int, t_s: float) -> np.ndarray:
    return np.array([np.interp(t_s, run.times, run.positions[:, vehicle, i]) for i in range(3)])


def write_rendezvous_figures(out: Path, run, title: str, separation_m: float, html: bool = False,
                             prefix: str = "") -> list[Path]:
    """``paths3d.png``, ``total_distance.png`` and (``html``) ``replay.html`` of ``run`` in ``out``,
    each name after ``prefix``; ``separation_m``: the mission's direct-consequence distance (D_t's
    floor, the replay's spheres), whether or not the run avoided collisions."""
    hovers = [(e.vehicle, _position(run, e.vehicle, e.t_s)) for e in run.hover_events]
    figures = [
        plots.plot_rendezvous_3d(run.positions, run.step_positions, out / f"{prefix}paths3d.png", title, hovers),
        plots.plot_total_distance(run.times, run.total_distance(), run.step_times, run.total_distance_floor(separation_m),
                                  out / f"{prefix}total_distance.png", title),
    ]
    if html:
        marks = [(e.vehicle, e.t_s, e.until_s, f"v{e.vehicle + 1} hovers: v{e.other + 1} {e.distance_m:.2f} m away")
                 for e in run.hover_events]
        figures.append(write_rendezvous_replay(out / f"{prefix}replay.html", run.times, run.positions, run.step_times,
                                               run.targets, marks, title, separation_m=separation_m))
    return figures
