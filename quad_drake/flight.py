"""Flying a mission: mission file → diagram → simulation → summary, log and figures.

The flight output contract is docs/architecture.md's (Contracts): ``summary.json``, ``log.npz`` and PNG figures
in one directory, written as a set: into a temporary directory that then replaces the old one
(:func:`quad_drake.atomic.replaced_directory`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from quad_drake import plots
from quad_drake.atomic import (
    SET,
    check_writable,
    replaced_directory,
    write_atomic,
    write_json_atomic,
)
from quad_drake.diagrams.combined import build_combined_diagram
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.diagrams.mbpc import build_mbpc_diagram
from quad_drake.dynamics.ground_effect import GroundEffect
from quad_drake.limits import VEHICLE_CONSTANT
from quad_drake.missions import Mineshaft
from quad_drake.names import FEEDBACKS, FORMS, POSITION_SENSORS, STATE_NAMES
from quad_drake.online.config import CONTROLLERS, OnlineConfig
from quad_drake.online.planners import (  # noqa: F401  (the flight API)
    FLIGHT_DIRECT_PLAN,
    FLIGHT_GOAL_FRACTION,
    FLIGHT_PLAN,
    PLAN_METHODS,
    FlightPlanner,
    PlanFailedError,
    UnsupportedMissionError,
    mbpc_planner,
    plan_reference,
)
from quad_drake.online.world import Environment, true_world
from quad_drake.planning.constraints import obstacle_constraint
from quad_drake.planning.direct.planner import DirectOptions
from quad_drake.planning.output_space import PlannerOptions
from quad_drake.replay import write_replay
from quad_drake.schema import number
from quad_drake.simulation import FlightLog, simulate
from quad_drake.systems.estimator import group_errors
from quad_drake.systems.position_sensors import DEFAULT_ROOM, Mocap, WallRangers
from quad_drake.systems.sensors import SensorConfig
from quad_drake.vehicle import get_vehicle

SETPOINT_KINDS = ("hover", "regulation")
"""Mission kinds flown to set-points (section 4.2.3)."""
TRAJECTORY_KINDS = ("trajectory", "retarget")
"""Mission kinds flown along a plan (section 4.2.3's missions i–iii; later events are ignored)."""


@dataclass(frozen=True)
class FlightOverrides:
    """Departures from a mission file for one flight (section 4.2.4's robustness studies)."""

    wind_constant: tuple[float, float, float] | None = None
    """Steady wind (m/s) instead of the mission's."""
    gust_variance: tuple[float, float, float] | None = None
    """Gust variance ((m/s)^2) instead of the mission's."""
    start_offset: tuple[float, ...] = (0.0,) * 12
    """Added to the mission's start state for the *vehicle* (the plan starts from the nominal
    start: the state has moved while the plan was computed, Fig. 4.15)."""
    plant_mass_kg: float | None = None
    """The flown vehicle's true mass; the controller keeps the nominal model (Fig. 4.16)."""
    weights: str | None = None
    """LQR weight set instead of the mission's."""
    delay_s: float | None = None
    """Measurement-to-control delay: truth-fed, the true state's instead of the mission's;
    sensors-fed, the estimate's (:attr:`~quad_drake.diagrams.lqr_tracking.LqrConfig.estimate_delay_s`, default 0)."""
    form: str = FORMS[0]
    """The loop's form: Drake-compiled (the default) or the readable Python systems (:data:`~quad_drake.names.FORMS`)."""
    feedback: str = FEEDBACKS[0]
    """What the controller sees: the true state, or the estimate from the sensors (:data:`~quad_drake.names.FEEDBACKS`)."""
    position: str = POSITION_SENSORS[0]
    """The position sensor of a sensors-fed flight (:data:`~quad_drake.names.POSITION_SENSORS`)."""
    ground_effect: bool = False
    """Fly the full model in ground effect over the mission's ground (:func:`mission_ground`)."""


def hover_state(mission) -> np.ndarray:
    """The state (docs/conventions.md) of hovering at the mission's goal (or start, if it has no goal)."""
    x = np.zeros(12)
    if mission.goal is not None:
        x[:3] = mission.goal.position
        x[8] = mission.goal.yaw
    else:
        x[:3] = mission.start.state()[:3]
    return x


def setpoint_schedule(mission) -> tuple:
    """Piecewise-constant reference ``((t_s, x_ref), ...)``: hover, then each set-point step."""
    current = hover_state(mission)
    schedule = [(0.0, tuple(current))]
    for step in mission.setpoint_steps:
        current = current.copy()
        current[STATE_NAMES.index(step.state)] = step.value
        schedule.append((float(step.t_s), tuple(current)))
    return tuple(schedule)


def plan_summary(plan, method: str) -> dict:
    """The summary.json ``plan`` entry of either planner's result."""
    entry = {"method": method, "success": bool(plan.success), "feasible": bool(plan.feasible),
             "cost": float(plan.cost), "solve_time_s": float(plan.solve_time_s), "solver": plan.solver,
             "t_final": float(plan.t_final), "refinements": int(plan.refinements), "nodes": int(plan.nodes),
             "evaluations": int(plan.evaluations), "message": plan.message, "basis": plan.basis}
    if method == "direct":
        entry["tau_f"] = float(plan.tau_f)
    return entry


def position_sensing(mission, position: str) -> tuple:
    """``(position sensor, onboard sensors)`` of a sensors-fed flight of ``mission``: motion capture
    (:class:`~quad_drake.systems.position_sensors.Mocap`) with the default instruments, or wall
    rangers in :data:`~quad_drake.systems.position_sensors.DEFAULT_ROOM`, whose floor is the
    ground the downward ranger sees; a ``ValueError`` (one line) when the room does not contain
    the mission's start or goal."""
    if position not in POSITION_SENSORS:
        raise ValueError(f"unknown position sensor {position!r}; known: {', '.join(POSITION_SENSORS)}")
    if position == "mocap":
        return Mocap(), SensorConfig()
    DEFAULT_ROOM.require_contains(mission.start.state(), "start")
    DEFAULT_ROOM.require_contains(hover_state(mission), "goal")
    sensors = SensorConfig(ground_z=DEFAULT_ROOM.high[2])
    return WallRangers(DEFAULT_ROOM, sensors=sensors), sensors


def mission_ground(mission) -> GroundEffect:
    """The ground under ``mission`` for ground effect (section 7.3): ground level and the floor of
    its mineshaft where the shaft really is (every event applied, :func:`~quad_drake.online.world.true_world`);
    a ``ValueError`` (one line) for a mission without a mineshaft, whose flights have no ground."""
    shafts = [o for o in true_world(mission).obstacles if isinstance(o, Mineshaft)]
    if not shafts:
        raise ValueError(f"mission {mission.id} has no ground (no mineshaft): ground effect needs one "
                         f"(missions iii-*, vi and iii-retarget start on it)")
    shaft = shafts[0]
    return GroundEffect(ground_z=shaft.top[2], shaft=(shaft.top[0], shaft.top[1], shaft.radius,
                                                      shaft.top[2] + shaft.depth))


def lqr_config(mission, model: str | None = None, seed: int = 0, reference=None,
               overrides: FlightOverrides = FlightOverrides()) -> LqrConfig:
    """The LQR diagram's configuration for a mission (set-points, or ``reference`` to track); a
    ``ValueError`` (one line) for overrides it cannot fly."""
    vehicle = get_vehicle(mission.vehicle)
    sensing = {}
    on_sensors = overrides.feedback == "sensors"
    if on_sensors:
        position, sensors = position_sensing(mission, overrides.position)
        sensing = {"position": position, "sensors": sensors}
    wind = mission.wind_config()
    if overrides.wind_constant is not None or overrides.gust_variance is not None:
        wind = replace(
            wind,
            constant=tuple(overrides.wind_constant) if overrides.wind_constant is not None else wind.constant,
            gust_variance=tuple(overrides.gust_variance) if overrides.gust_variance is not None else wind.gust_variance,
        )
    return LqrConfig(
        vehicle=vehicle,
        plant_vehicle=None if overrides.plant_mass_kg is None else plant_vehicle(vehicle, overrides.plant_mass_kg),
        model=model or mission.control.model,
        weights=overrides.weights or mission.control.weights,
        setpoints=setpoint_schedule(mission),
        reference=reference,
        wind=wind,
        seed=seed,
        delay_s=mission.control.delay_s if overrides.delay_s is None or on_sensors else overrides.delay_s,
        estimate_delay_s=(overrides.delay_s or 0.0) if on_sensors else 0.0,
        link=mission.control.link,
        form=overrides.form,
        feedback=overrides.feedback,
        ground_effect=mission_ground(mission) if overrides.ground_effect else None,
        **sensing,
    )


def plant_vehicle(vehicle, mass_kg):
    """``vehicle`` with the true mass ``mass_kg`` (Fig. 4.16), named so (a ``ValueError`` naming
    ``mass`` unless it is a positive number)."""
    mass = number(mass_kg, "mass", VEHICLE_CONSTANT)
    return replace(vehicle, name=f"{vehicle.name} ({mass:g} kg)", mass=mass)


def settling_time(t, error, tolerance) -> float | None:
    """First time after which ``error`` stays within ``tolerance`` (None if it never does)."""
    outside = np.flatnonzero(error > tolerance)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1])


def obstacle_clearances(mission, positions) -> dict:
    """Smallest exact clearance (m) to each of the mission's obstacles, where they really are
    (every event applied: :func:`~quad_drake.online.world.true_world`), over a flight."""
    return {o.name: float(obstacle_constraint(o).clearance(positions).min()) for o in true_world(mission).obstacles}


def summarise(mission, config: LqrConfig, log: FlightLog, seed: int, controller: str = "lqr") -> dict:
    """The summary.json of a flight (docs/architecture.md, Contracts), judged against the true
    world: every obstacle, and the goal where it finally is."""
    position = log["x"][:, :3]
    clearances = obstacle_clearances(mission, position)
    tracking = np.linalg.norm(position - log["x_ref"][:, :3], axis=1)
    # The goal, or a regulation mission's last set-point.
    goal = np.array(true_world(mission).goal) if mission.goal is not None else log["x_ref"][-1, :3]
    tolerance = mission.goal.tolerance_m if mission.goal is not None else 0.25
    final_error = float(np.linalg.norm(position[-1] - goal))
    in_box = bool(np.all(np.abs(position[-1] - goal) <= tolerance))
    summary = {
        "mission": mission.id,
        "controller": controller,
        "model": config.model,
        "form": config.form,
        "vehicle": (config.plant_vehicle or config.vehicle).name,
        "weights": config.weights,
        "seed": seed,
        "reached_goal": in_box if mission.goal is not None else None,
        "goal_in_box": in_box,
        "final_position_error_m": final_error,
        "min_clearance_m": min(clearances.values()) if clearances else None,
        "obstacle_clearance_m": clearances,
        "collided": any(c < -1e-9 for c in clearances.values()),  # touching (start on the ground) is not
        "max_tracking_error_m": float(tracking.max()),
        "settling_time_s": settling_time(log.t, np.linalg.norm(position - goal, axis=1), tolerance),
        "max_tilt_deg": float(np.degrees(np.abs(log["x"][:, 6:8]).max())),
        "replans": 0,
        "sim_time_s": float(log.t[-1]),
        "wall_time_s": log.wall_time_s,
        "realtime_factor": float(log.t[-1] / log.wall_time_s) if log.wall_time_s > 0 else None,
    }
    if "saturated" in log.signals:
        summary["saturation_fraction"] = float(np.mean(log["saturated"].any(axis=1)))
    summary["feedback"] = config.feedback
    if config.feedback == "truth":
        summary["delay_s"] = config.delay_s
    if config.ground_effect is not None:
        summary["ground_effect"] = True
    if config.feedback == "sensors":
        summary["position_sensor"] = POSITION_SENSORS[not isinstance(config.position, Mocap)]
        summary["estimate_delay_s"] = config.estimate_delay_s
        summary["estimation_error"] = group_errors(log["x_hat"] - log["x_hat_truth"])
    return summary


FLIGHT = "a flight"
"""A flight's output set, by the name its refusals give it (:func:`quad_drake.atomic.output_target`)."""


def check_flight_dir(out, inputs=()) -> Path:
    """``out`` if a flight can be written there: writable, and new, empty or a previous flight's
    set (:data:`quad_drake.atomic.MARKER`), since :func:`write_flight` replaces it as a whole;
    ``inputs`` (the mission file) may not lie inside it."""
    return check_writable(out, SET, inputs, FLIGHT)


def write_flight(out: Path, summary: dict, log: FlightLog, config: LqrConfig, mission=None,
                 html: bool = False) -> list[Path]:
    """Write summary.json, log.npz and the figures (with ``html``, also ``replay.html``, a 3-D
    replay) into a temporary directory that then replaces ``out`` (:func:`check_flight_dir`);
    returns the figure paths."""
    out = check_flight_dir(out)
    with replaced_directory(out, FLIGHT) as tmp:
        figures = _write_flight_files(tmp, summary, log, config, mission, html)
    return [out / path.name for path in figures]


def _write_flight_files(out: Path, summary: dict, log: FlightLog, config: LqrConfig, mission,
                        html: bool) -> list[Path]:
    def write_npz(tmp):
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **log.to_npz_dict())

    write_json_atomic(out / "summary.json", summary, indent=2)
    write_atomic(out / "log.npz", write_npz)
    title = f"{summary['mission']} ({config.vehicle.name}, {config.model} model, LQR {config.weights})"
    figures = [
        plots.plot_position(log, out / "position.png", title),
        plots.plot_attitude(log, out / "attitude.png", title),
        plots.plot_inputs(log, out / "inputs.png", config.vehicle.limits, title),
    ]
    if "voltages" in log.signals:
        figures.append(plots.plot_voltages(log, out / "voltages.png", config.vehicle.max_voltage, title))
    if "gyro" in log.signals:
        figures.append(plots.plot_sensors(log, out / "sensors.png", title))
    if mission is not None and mission.kind in TRAJECTORY_KINDS:
        obstacles = [obstacle_constraint(o) for o in mission.obstacles]
        figures.append(plots.plot_plan_3d(log.t, log["x"], obstacles, np.array(mission.goal.position),
                                          out / "path3d.png", title, reference=log["x_ref"]))
    if config.reference is not None:  # Fig. 5.18, 5.20(d), 5.22
        figures.append(plots.plot_speed_profile(log.t, np.linalg.norm(log["x"][:, 3:6], axis=1),
                                                *reference_speed(config.reference, log), out / "speed.png", title))
    if log.history is not None:  # Fig. 4.18–4.22, 5.23–5.24
        world = true_world(mission)
        figures.append(plots.plot_replans(
            log.t, log["x"], flown_references(log), [(t, text) for t, text in world.changes],
            [obstacle_constraint(o) for o in world.obstacles], goal_positions(mission),
            out / "replans.png", title))
    if html:
        figures.append(write_flight_replay(out / "replay.html", log, mission, title))
    return figures


def flown_references(log: FlightLog, samples: int = 400) -> list:
    """``(label, t, x_ref, active_from_s, active_until_s)`` of each reference an on-line flight
    flew (mission time; a hover hold is a point)."""
    flown = list(log.history.flown)
    out = []
    for k, active in enumerate(flown):
        until = flown[k + 1].took_over if k + 1 < len(flown) else float(log.t[-1])
        if active.plan is None:
            t = np.array([active.start_time, until])
        else:
            t = active.start_time + np.linspace(0.0, active.plan.reference.duration, samples)
        x = np.tile(active.hover, (2, 1)) if active.plan is None else \
            active.plan.reference.states_inputs(t - active.start_time)[0]
        label = "first plan" if k == 0 else ("hover hold" if active.plan is None else f"re-plan at {active.start_time:.2f} s")
        out.append((label, t, x, active.took_over, until))
    return out


def goal_positions(mission) -> list:
    """The goal and every position it moves to, in order."""
    goals = [tuple(mission.goal.position)]
    goals += [tuple(e.position) for e in mission.events if e.position is not None]
    return goals


def write_flight_replay(path: Path, log: FlightLog, mission, title: str) -> Path:
    """``replay.html`` of a flight: the vehicle, the obstacles as they became known, the goal as it
    moved, every reference and the events (:func:`quad_drake.replay.write_replay`)."""
    world = true_world(mission)
    obstacles = [(o, o.appears_at_s, None) for o in world.obstacles]
    goal_spans = []
    if mission.goal is not None:
        times = [0.0] + [e.t_s for e in mission.events if e.position is not None]
        goal_spans = list(zip(goal_positions(mission), times, times[1:] + [None]))
    if log.history is not None:
        references = [(label, t, x, start) for label, t, x, start, _ in flown_references(log)]
    else:
        references = [("reference", log.t, log["x_ref"], 0.0)]
    return write_replay(path, log.t, log["x"], obstacles, goal_spans, references, world.changes, title)


def reference_speed(reference, log: FlightLog):
    """``(t, |v_ref|)`` of a tracked reference: its own ``speed(t)`` (a direct-method plan) on the
    log's times, else the logged ``x_ref`` velocity."""
    if hasattr(reference, "speed"):
        return log.t, np.asarray(reference.speed(log.t), dtype=float)
    return log.t, np.linalg.norm(log["x_ref"][:, 3:6], axis=1)


def default_controller(mission) -> str:
    """``combined`` for a mission whose world changes in flight, else ``lqr``."""
    return "combined" if mission.events else "lqr"


def fly(mission, model: str | None = None, seed: int = 0, out: Path | None = None,
        overrides: FlightOverrides = FlightOverrides(), plan_options: PlannerOptions | DirectOptions | None = None,
        method: str | None = None, controller: str | None = None, online: OnlineConfig = OnlineConfig(),
        html: bool = False, progress=None):
    """Fly a mission: under LQR to its set-points or along one plan made first (Fig. 1.5), or
    re-planning in flight: ``controller="mbpc"`` (Fig. 1.6, section 4.1) or ``"combined"``
    (Fig. 4.17, section 4.3; the default for a mission with events, :func:`default_controller`).

    ``method`` chooses the planner (None: the mission file's); ``online`` configures the outer
    loop; ``html`` also writes ``replay.html`` (a 3-D replay) into ``out``; ``progress(t_s,
    duration_s)`` is called as the simulation advances (an MBPC flight costs about half a second
    of wall time per simulated second: docs/mission-files.md). Returns ``(summary, log)``; raises :class:`PlanFailedError` when no first plan is
    feasible, and :class:`~quad_drake.atomic.OutputPathError` before any work when ``out``
    cannot take a flight (:func:`check_flight_dir`). A re-plan that fails in flight is not an
    error: the summary's ``outcome`` says what the vehicle did.
    """
    if out is not None:
        check_flight_dir(out)
    controller = default_controller(mission) if controller is None else controller
    if controller not in CONTROLLERS:
        raise UnsupportedMissionError(f"unknown controller {controller!r}; known: {', '.join(CONTROLLERS)}")
    method = mission.planner.method if method is None else method
    if controller != "lqr":
        return _fly_online(mission, controller, model, seed, out, overrides, plan_options, method, online, html,
                           progress)
    plan = None
    if mission.kind in TRAJECTORY_KINDS:
        plan = plan_reference(mission, plan_options, method=method)
    elif mission.kind not in SETPOINT_KINDS:
        raise UnsupportedMissionError(f"mission {mission.id!r} is a {mission.kind} mission; 'fly' flies "
                                      f"{', '.join(SETPOINT_KINDS + TRAJECTORY_KINDS)} missions")
    config = lqr_config(mission, model=model, seed=seed, reference=plan.reference if plan else None,
                        overrides=overrides)
    built = build_lqr_diagram(config)
    start = mission.start.state() + np.asarray(overrides.start_offset, dtype=float)
    log = simulate(built, start, mission.duration_s, progress=progress)
    summary = summarise(mission, config, log, seed)
    if plan is not None:
        summary["plan"] = plan_summary(plan, method)
    if out is not None:
        write_flight(Path(out), summary, log, config, mission, html)
    return summary, log


def _fly_online(mission, controller, model, seed, out, overrides, plan_options, method, online: OnlineConfig,
                html: bool, progress):
    if mission.kind not in TRAJECTORY_KINDS:
        raise UnsupportedMissionError(f"mission {mission.id!r} is a {mission.kind} mission; the {controller} "
                                      f"controller flies {', '.join(TRAJECTORY_KINDS)} missions")
    if controller == "mbpc":
        planner = mbpc_planner(mission, method, plan_options, online.tick_iterations, online.rti, online.arrival_reserve)
    else:
        planner = FlightPlanner(mission, method, plan_options, rti=online.rti)
    start = mission.start.state() + np.asarray(overrides.start_offset, dtype=float)
    world = Environment(mission, sensing_range_m=online.sensing_range_m).initial_world(start[:3])
    first = planner.plan(world)
    if not first.feasible:
        raise PlanFailedError(f"mission {mission.id}: no feasible first plan: {first.message}")
    config = lqr_config(mission, model=model, seed=seed, reference=first.reference, overrides=overrides)
    build = build_mbpc_diagram if controller == "mbpc" else build_combined_diagram
    built = build(config, mission, planner, first, world, online)
    log = simulate(built, start, mission.duration_s, progress=progress)
    summary = summarise(mission, config, log, seed, controller)
    summary["plan"] = plan_summary(first, planner.method)
    summary.update(online_summary(log.history, summary))
    if out is not None:
        write_flight(Path(out), summary, log, config, mission, html)
    return summary, log


def online_summary(history, summary: dict) -> dict:
    """What the outer loop did: every re-plan (time, reason, outcome, solve time, success), the
    totals, and the flight's outcome in one sentence."""
    records = history.records
    failed = [r for r in records if not r.success]
    hovered = [r for r in records if r.outcome.startswith("hover")]
    if summary.get("collided"):
        outcome = "collided"
    elif summary["reached_goal"]:
        outcome = f"reached the goal ({sum(r.success for r in records)} re-plans flown)"
    elif hovered:
        outcome = f"held a hover from t = {hovered[0].t_s:.2f} s: no safe re-plan ({failed[-1].message})"
    elif failed:
        outcome = f"kept its last reference: re-planning failed ({failed[-1].message})"
    else:
        outcome = "did not reach the goal"
    solve = np.array([r.solve_time_s for r in records]) if records else np.zeros(1)
    return {
        "replans": sum(r.success for r in records),
        "replan_attempts": len(records),
        "replan_failures": len(failed),
        "computation_s": float(solve.sum()),
        "max_solve_time_s": float(solve.max()),
        "replan_log": [r.to_dict() for r in records],
        "outcome": outcome,
    }
