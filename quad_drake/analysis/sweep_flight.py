"""The flight of section 4.2.4's robustness sweeps: :func:`sweep_flight`, a mission flown under
LQR from flat, picklable parameters (the default registered sweep function,
``quad_drake.analysis.sweep_flight:sweep_flight``), each bounded as the mission-file field it
replaces (:class:`SweepFlightParameters`).

Analysis, not flight: it flies :mod:`quad_drake.flight`'s loop and keeps per-process caches for a
sweep's many runs: the mission and its plan (made once per process) and the built diagram for
every setting but the seed, the start offsets and the true mass, which are set on each flight's
Context (docs/decisions.md, "Sweeps on one diagram"). A built diagram keeps nothing a flight
changes (state lives in the Context, docs/architecture.md), so the cached one is reused as is.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from quad_drake.diagrams.lqr_tracking import build_lqr_diagram
from quad_drake.flight import (
    SETPOINT_KINDS,
    TRAJECTORY_KINDS,
    FlightOverrides,
    lqr_config,
    plan_reference,
    plant_vehicle,
    summarise,
)
from quad_drake.limits import PLANT_MASS, SEED
from quad_drake.missions import ControlSpec, MissionError, StartState
from quad_drake.missions import load as load_mission
from quad_drake.schema import Document, Table, setting, setting_like, settings
from quad_drake.simulation import simulate
from quad_drake.systems.noise import randomize
from quad_drake.systems.wind_spec import WindSpec


@lru_cache(maxsize=4)
def _sweep_diagram(mission: str, model: str, wind_x, wind_y, wind_z, gust_variance, weights, delay_s):
    """The configuration and diagram of :func:`sweep_flight`'s flights for every parameter but the
    seed, the start offset and the true mass, which are set on each flight's Context: built once
    per process for a sweep over those."""
    mission_obj, plan = _mission_and_plan(mission)
    wind = list(mission_obj.wind.constant)
    for axis, value in enumerate((wind_x, wind_y, wind_z)):
        if value is not None:
            wind[axis] = float(value)
    overrides = FlightOverrides(
        wind_constant=tuple(wind), gust_variance=None if gust_variance is None else (float(gust_variance),) * 3,
        weights=weights, delay_s=delay_s,
    )  # fmt: skip
    config = lqr_config(mission_obj, model=model, reference=plan.reference if plan else None, overrides=overrides)
    return config, build_lqr_diagram(config)


@lru_cache(maxsize=32)
def _mission_and_plan(mission_id: str):
    """A mission and, for trajectory missions, its flight plan (planned once per process)."""
    mission = _mission(mission_id)
    plan = plan_reference(mission) if mission.kind in TRAJECTORY_KINDS else None
    return mission, plan


@dataclass(frozen=True)
class SweepFlightParameters:
    """The parameters of :func:`sweep_flight`, each bounded as the mission-file field it replaces
    (:func:`~quad_drake.schema.setting_like`: one definition of each bound), so a sweep spec is
    refused exactly as a mission file would be (:mod:`quad_drake.analysis.sweep_spec` reads its values
    with these settings, and :meth:`check` names what the settings cannot say)."""

    mission: str = setting(kind="line", doc="a mission id or file flown under LQR: "
                                            "hover, regulation, trajectory or retarget")
    model: str = setting_like(ControlSpec, "model", "full", doc="plant")
    seed: int = setting(0, kind="integer", range=SEED, doc="the flight's seed (wind, sensors)")
    wind_x: float | None = setting_like(WindSpec, "constant", None, kind="number", doc="steady wind north (m/s)")
    wind_y: float | None = setting_like(WindSpec, "constant", None, kind="number", doc="steady wind east (m/s)")
    wind_z: float | None = setting_like(WindSpec, "constant", None, kind="number", doc="steady wind down (m/s)")
    gust_variance: float | None = setting_like(WindSpec, "gust_variance", None, kind="number",
                                               doc="gust variance on every axis ((m/s)^2)")
    dx: float = setting_like(StartState, "position", 0.0, kind="number", doc="start offset north (m)")
    dy: float = setting_like(StartState, "position", 0.0, kind="number", doc="start offset east (m)")
    dz: float = setting_like(StartState, "position", 0.0, kind="number", doc="start offset down (m)")
    dvx: float = setting_like(StartState, "velocity", 0.0, kind="number", doc="start velocity offset (m/s)")
    dvy: float = setting_like(StartState, "velocity", 0.0, kind="number", doc="start velocity offset (m/s)")
    dvz: float = setting_like(StartState, "velocity", 0.0, kind="number", doc="start velocity offset (m/s)")
    droll_deg: float = setting_like(StartState, "attitude", 0.0, kind="number", doc="start roll offset (deg)")
    dpitch_deg: float = setting_like(StartState, "attitude", 0.0, kind="number", doc="start pitch offset (deg)")
    mass_kg: float | None = setting(None, kind="number", range=PLANT_MASS, doc="the flown vehicle's true mass")
    weights: str | None = setting_like(ControlSpec, "weights", None, doc="LQR weight set")
    delay_s: float | None = setting_like(ControlSpec, "delay_s", None, doc="measurement delay")

    @staticmethod
    def check(name: str, value) -> str | None:
        """Why ``value`` cannot be parameter ``name`` beyond its setting's bounds, or None: the
        mission must load and be flown by LQR (a rendezvous was once flown silently as a hover)."""
        if name != "mission":
            return None
        try:
            kind = _mission(value).kind
        except MissionError as err:
            return str(err)
        if kind not in SETPOINT_KINDS + TRAJECTORY_KINDS:
            return (f"mission {value!r} is a {kind} mission; sweep_flight flies "
                    f"{', '.join(SETPOINT_KINDS + TRAJECTORY_KINDS)} missions")
        return None


def check_sweep_parameters(values: dict) -> None:
    """Refuse values of :func:`sweep_flight`'s parameters outside :class:`SweepFlightParameters`
    (a ``ValueError`` naming the parameter)."""
    table = Table(Document("", lambda field, problem, line: ValueError(f"{field}: {problem}")), values)
    for f, s in settings(SweepFlightParameters):
        if values.get(f.name) is not None:
            s.read(table, f.name)
            problem = SweepFlightParameters.check(f.name, values[f.name])
            if problem:
                table.fail(f.name, problem)


@lru_cache(maxsize=32)
def _mission(mission_id: str):
    """A mission, loaded once per process."""
    return load_mission(mission_id)


def sweep_flight(mission: str, model: str = "full", seed: int = 0, wind_x: float | None = None,
                 wind_y: float | None = None, wind_z: float | None = None,
                 gust_variance: float | None = None, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0,
                 dvx: float = 0.0, dvy: float = 0.0, dvz: float = 0.0, droll_deg: float = 0.0,
                 dpitch_deg: float = 0.0, mass_kg: float | None = None, weights: str | None = None,
                 delay_s: float | None = None) -> dict:
    """One flight of a robustness sweep (section 4.2.4) from flat, picklable parameters.

    ``wind_*`` replace the mission's steady wind components (m/s), ``gust_variance`` its gust
    variance on every axis ((m/s)^2), ``d*`` offset the vehicle's start from the plan's,
    ``mass_kg`` is the true mass (the controller keeps the nominal model). Returns the flight's
    scalar metrics. The plan is made once per process, and the diagram once for every setting
    but the start offsets and the mass: those are set on each flight's Context (the mass as the
    plant's vehicle parameter), so a mass or initial-error sweep re-runs one diagram. Every
    parameter is bounded by :class:`SweepFlightParameters` (a ``ValueError`` naming it).
    """
    check_sweep_parameters(dict(locals()))
    mission_obj, _ = _mission_and_plan(mission)
    config, built = _sweep_diagram(mission, model, wind_x, wind_y, wind_z, gust_variance, weights, delay_s)
    config = replace(config, seed=seed)
    context = built.diagram.CreateDefaultContext()
    randomize(built.diagram, context, seed)  # first: drawing a realisation resets the parameters
    if mass_kg is not None:  # the parameter path: the same diagram, another vehicle on its Context
        config = replace(config, plant_vehicle=plant_vehicle(config.vehicle, mass_kg))
        built.set_plant_vehicle(context, config.plant_vehicle)
    offset = np.zeros(12)
    offset[:6] = (dx, dy, dz, dvx, dvy, dvz)
    offset[6:8] = np.radians([droll_deg, dpitch_deg])
    log = simulate(built, mission_obj.start.state() + offset, mission_obj.duration_s, context=context)
    summary = summarise(mission_obj, config, log, seed)
    keys = ("reached_goal", "final_position_error_m", "min_clearance_m", "collided", "max_tracking_error_m",
            "max_tilt_deg", "saturation_fraction", "wall_time_s")
    return {key: summary.get(key) for key in keys}


sweep_flight.parameters = SweepFlightParameters
"""What a sweep reads each of its parameters as (:mod:`quad_drake.analysis.sweep_spec`)."""
