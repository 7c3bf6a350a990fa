"""A rendezvous mission flown end to end (thesis section 6.5): the swarm diagram of Fig. 6.7,
simulated by Drake, read back as a :class:`~quad_drake.rendezvous.run.RendezvousRun`."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from quad_drake.diagrams.swarm import build_swarm_diagram
from quad_drake.flight import FlightOverrides, lqr_config
from quad_drake.limits import MAX_FLOWN_VEHICLE_SECONDS, MAX_FLOWN_VEHICLES
from quad_drake.online.planners import FLIGHT_DIRECT_PLAN, UnsupportedMissionError
from quad_drake.online.rendezvous import GIVE_WAY
from quad_drake.rendezvous.law import CircumcenterLaw
from quad_drake.rendezvous.run import HoverEvent, RendezvousRun
from quad_drake.simulation import (
    DIVERGENCE_LIMIT,
    FlightDivergedError,
    flight_simulator,
    frozen_heap,
)

CHUNK_S = 1.0
"""The simulation advances this much (s) between progress reports."""


def rendezvous_law(mission, centre: str = "exact", law: str = "ando") -> CircumcenterLaw:
    """The circumcentre law of a rendezvous ``mission`` (its visibility and step time)."""
    spec = mission.rendezvous
    if spec is None:
        raise UnsupportedMissionError(f"mission {mission.id!r} is of kind {mission.kind!r}, not a rendezvous")
    return CircumcenterLaw(spec.visibility_m, spec.step_s, centre, law)


def check_flown_size(vehicles: int, duration_s: float, name: str) -> None:
    """Refuse (:class:`UnsupportedMissionError`, one line) a flown rendezvous of more than
    :data:`~quad_drake.limits.MAX_FLOWN_VEHICLES` vehicles or
    :data:`~quad_drake.limits.MAX_FLOWN_VEHICLE_SECONDS`, before anything is built."""
    if vehicles > MAX_FLOWN_VEHICLES:
        raise UnsupportedMissionError(f"{name}: {vehicles} vehicles; a flown rendezvous takes at most "
                                      f"{MAX_FLOWN_VEHICLES} (each is a whole controller and plant; "
                                      "--kinematic takes the law alone)")
    if vehicles * duration_s > MAX_FLOWN_VEHICLE_SECONDS:
        raise UnsupportedMissionError(f"{name}: {vehicles} vehicles x {duration_s:g} s = {vehicles * duration_s:g} "
                                      f"vehicle-seconds; a flown rendezvous takes at most "
                                      f"{MAX_FLOWN_VEHICLE_SECONDS:g} (fewer steps, or --kinematic)")


def fly_rendezvous(mission, *, centre: str = "exact", law: str = "ando", steps: int | None = None, seed: int = 0,
                   model: str | None = None, collision_avoidance: bool = True, progress=None,
                   form: str = "compiled", feedback: str = "truth") -> RendezvousRun:
    """Fly ``mission``'s rendezvous: every vehicle the combined controller of Fig. 6.7 around its
    own plant (``model``: the mission's, full by default), ``steps`` steps of the law (None: the
    mission's), each planned by the direct method; ``collision_avoidance`` turns the direct
    consequence measurement on (Table 6.7 B) or off (A). ``progress(t_s, total_s)`` is called as
    the simulation advances. ``feedback``: each vehicle flies on the true state or on its own
    EKF's estimate (chapter 7's sensors, motion capture; its ``extra`` then gives each vehicle's
    position estimation error, RMS and worst). Refuses steps beyond the mission's duration and a swarm too large to
    fly (:func:`check_flown_size`). Raises :class:`~quad_drake.planning.problem.PlanFailedError` when
    a first step cannot be planned, :class:`FlightDivergedError` when a vehicle diverges."""
    rules = rendezvous_law(mission, centre, law)
    spec = mission.rendezvous
    steps = mission.rendezvous_steps(steps)
    check_flown_size(len(spec.positions), steps * spec.step_s, mission.id)
    config = replace(lqr_config(mission, model, seed, overrides=FlightOverrides(feedback=feedback)), form=form)
    separation = spec.min_separation_m if collision_avoidance else None
    started = time.perf_counter()
    swarm = build_swarm_diagram(config, rules, np.array(spec.positions), steps, FLIGHT_DIRECT_PLAN,
                                mission.planner.arrival_s, mission.planner.w, separation)
    simulator = flight_simulator(swarm, None)
    context = simulator.get_mutable_context()
    total = steps * rules.step_s
    try:
        with frozen_heap():
            simulator.Initialize()
            for t in np.append(np.arange(CHUNK_S, total, CHUNK_S), total):
                simulator.AdvanceTo(float(t))
                if progress is not None:
                    progress(float(t), total)
    except RuntimeError as err:
        raise FlightDivergedError(f"rendezvous simulation failed at t = {context.get_time():.3f} s: {err}") from None
    wall = time.perf_counter() - started
    return _read_run(swarm, context, rules, steps, seed, separation,
                     {"model": config.model, "form": form, "collision_avoidance": collision_avoidance,
                      "feedback": feedback, "wall_time_s": wall, "sim_time_s": total,
                      **_estimation_errors(swarm, context)})


def _read_run(swarm, context, law, steps, seed, separation_m, extra) -> RendezvousRun:
    logs = [vehicle.loggers["x"].FindLog(context) for vehicle in swarm.vehicles]
    times = logs[0].sample_times().copy()
    positions = np.stack([log.data()[:3].T for log in logs], axis=1)
    if not np.all(np.isfinite(positions)) or np.max(np.abs(positions)) > DIVERGENCE_LIMIT:
        raise FlightDivergedError("rendezvous diverged: a vehicle's position is out of range")
    step_times = law.times(steps)
    at = [int(np.argmin(np.abs(times - t))) for t in step_times]
    targets, hovers, replans = [], [], []
    for i, vehicle in enumerate(swarm.vehicles):
        planner = vehicle.parts["mission_planner"]
        targets.append([world.goal for world in planner.worlds(planner.GetMyContextFromRoot(context))])
        history = vehicle.history(context)
        hovers.extend(_hover_events(i, history))
        replans.append(len(history.records))
    return RendezvousRun(law, False, step_times, positions[at], np.transpose(np.array(targets, dtype=float), (1, 0, 2)), times,
                         positions, tuple(sorted(hovers, key=lambda e: (e.t_s, e.vehicle))), seed, separation_m,
                         {**extra, "replans": replans})


def _estimation_errors(swarm, context) -> dict:
    """Each vehicle's position estimation error (m: RMS and worst over its EKF's updates) when
    the swarm flies on its sensors, else nothing."""
    if swarm.config.feedback != "sensors":
        return {}
    rms, worst = [], []
    for vehicle in swarm.vehicles:
        estimate, truth = (vehicle.loggers[name].FindLog(context).data()[:3].T for name in ("x_hat", "x_hat_truth"))
        error = np.linalg.norm(estimate - truth, axis=1)
        rms.append(float(np.sqrt(np.mean(error**2))))
        worst.append(float(error.max()))
    return {"position_estimate_rms_m": rms, "position_estimate_worst_m": worst}


def _hover_events(vehicle: int, history) -> list[HoverEvent]:
    """Each give-way hover of ``vehicle``, ending when its next reference took over."""
    events = []
    records = history.records
    for k, record in enumerate(records):
        if record.reason != GIVE_WAY:
            continue
        later = [r.ready_s for r in records[k + 1:] if r.success]
        events.append(HoverEvent(vehicle, record.t_s, later[0] if later else None, record.other,
                                 record.distance_m))
    return events
