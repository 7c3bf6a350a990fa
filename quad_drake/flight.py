"""Flying a mission: mission file → diagram → simulation → summary, log and figures.

The flight output contract is docs/architecture.md's (Contracts): ``summary.json``, ``log.npz`` and PNG figures
in one directory, each written atomically (a temporary file renamed into place).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from quad_drake import plots
from quad_drake.atomic import write_atomic, write_json_atomic
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.dynamics.control_model import STATE_NAMES
from quad_drake.missions import load as load_mission
from quad_drake.planning.constraints import clear_goal, obstacle_constraint
from quad_drake.planning.direct.planner import DirectMethodPlanner, DirectOptions
from quad_drake.planning.output_space import OutputSpacePlanner, PlannerOptions
from quad_drake.planning.problem import PlanningProblem
from quad_drake.simulation import FlightLog, simulate
from quad_drake.vehicle import get_vehicle

SETPOINT_KINDS = ("hover", "regulation")
"""Mission kinds flown to set-points (section 4.2.3)."""
TRAJECTORY_KINDS = ("trajectory", "retarget")
"""Mission kinds flown along a plan (section 4.2.3's missions i–iii; later events are ignored)."""


class UnsupportedMissionError(ValueError):
    """The mission needs a capability that this command does not provide."""


class PlanFailedError(RuntimeError):
    """No feasible reference could be planned, so there is nothing to fly."""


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
    """Measurement delay instead of the mission's."""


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


FLIGHT_PLAN = PlannerOptions(order=9, terminal_rest=True, obstacle_margin=0.25)
"""Plans made to be flown arrive hovering (order 9: 5th order leaves no freedom once
start and end states are fixed) and keep 25 cm from obstacles, since the tracking loop lags its
reference by about the 0.1 s delay (the thesis's "factor of safety", section 4.2.3)."""
FLIGHT_GOAL_FRACTION = 0.4
"""Plans made to be flown aim at this fraction of the goal box (the flight is judged on all of
it): a minimum-distance plan ends on the box's edge, where any tracking error falls outside."""

FLIGHT_DIRECT_PLAN = DirectOptions(obstacle_margin=0.25)
"""Direct-method plans made to be flown (chapter 5): eq. 5.49's ``w`` and ``T`` from the mission
(``w = 1`` and ``T = duration_s`` for an output-space mission file), rest-to-rest to the goal
itself, 25 cm from obstacles for the same reason as :data:`FLIGHT_PLAN`."""
PLAN_METHODS = ("output-space", "direct")


def plan_reference(mission, options: PlannerOptions | DirectOptions | None = None, method: str | None = None):
    """The mission's reference, planned from its nominal start.

    ``method`` is ``"output-space"`` (chapter 3) or ``"direct"`` (Taranenko's direct method,
    chapter 5); None means the mission file's ``[planner] method``. ``options`` are the chosen
    planner's (default :data:`FLIGHT_PLAN` / :data:`FLIGHT_DIRECT_PLAN`); options of the other
    planner are ignored. Raises :class:`PlanFailedError` when no feasible plan is found.
    """
    method = mission.planner.method if method is None else method
    if method not in PLAN_METHODS:
        raise UnsupportedMissionError(f"unknown planning method {method!r}; known: {', '.join(PLAN_METHODS)}")
    if method == "direct":
        return _plan_direct(mission, options if isinstance(options, DirectOptions) else FLIGHT_DIRECT_PLAN)
    if not isinstance(options, PlannerOptions):
        options = FLIGHT_PLAN
    problem = PlanningProblem.from_mission(mission)
    problem = replace(problem, tolerance=problem.tolerance * FLIGHT_GOAL_FRACTION,
                      goal=clear_goal(problem.goal, problem.obstacles, problem.tolerance / 2))
    planner = OutputSpacePlanner(problem, options)
    result = planner.solve()
    # Multi-start: also through 1 m above each shaft's mouth; keep the cheapest feasible plan.
    for shaft in (o for o in problem.obstacles if hasattr(o, "bottom_z")):
        above = np.array(shaft.top) - (0.0, 0.0, 1.0)
        other = OutputSpacePlanner(problem, options).solve(planner.guess_through([above]))
        if other.success and (not result.success or other.cost < result.cost):
            result = other
    if not result.success:
        raise PlanFailedError(f"mission {mission.id}: no feasible plan: {result.message}")
    return result


def _plan_direct(mission, options: DirectOptions):
    """Chapter 5's plan: rest at the start to hover at the goal (the direct method's ends are
    exact, so no goal-box shrinking); eq. 5.49's weights from ``options`` or the mission. A plan
    feasible on the dense grid is flown even if the solver stopped before proving it optimal
    (the summary's ``plan.success`` then says false)."""
    result = DirectMethodPlanner(mission, options).solve()
    if not result.feasible:
        raise PlanFailedError(f"mission {mission.id}: no feasible direct-method plan: {result.message}")
    return result


def plan_summary(plan, method: str) -> dict:
    """The summary.json ``plan`` entry of either planner's result."""
    entry = {"method": method, "success": bool(plan.success), "feasible": bool(plan.feasible),
             "cost": float(plan.cost), "solve_time_s": float(plan.solve_time_s), "solver": plan.solver,
             "t_final": float(plan.t_final), "refinements": int(plan.refinements), "nodes": int(plan.nodes),
             "evaluations": int(plan.evaluations), "message": plan.message, "basis": plan.basis}
    if method == "direct":
        entry["tau_f"] = float(plan.tau_f)
    return entry


def lqr_config(mission, model: str | None = None, seed: int = 0, reference=None,
               overrides: FlightOverrides = FlightOverrides()) -> LqrConfig:
    """The LQR diagram's configuration for a mission (set-points, or ``reference`` to track)."""
    vehicle = get_vehicle(mission.vehicle)
    wind = mission.wind_config()
    if overrides.wind_constant is not None or overrides.gust_variance is not None:
        wind = replace(
            wind,
            constant=tuple(overrides.wind_constant) if overrides.wind_constant is not None else wind.constant,
            gust_variance=tuple(overrides.gust_variance) if overrides.gust_variance is not None else wind.gust_variance,
        )
    plant_vehicle = None
    if overrides.plant_mass_kg is not None:
        plant_vehicle = replace(vehicle, name=f"{vehicle.name} ({overrides.plant_mass_kg:g} kg)",
                                mass=float(overrides.plant_mass_kg))
    return LqrConfig(
        vehicle=vehicle,
        plant_vehicle=plant_vehicle,
        model=model or mission.control.model,
        weights=overrides.weights or mission.control.weights,
        setpoints=setpoint_schedule(mission),
        reference=reference,
        wind=wind,
        seed=seed,
        delay_s=mission.control.delay_s if overrides.delay_s is None else overrides.delay_s,
        link=mission.control.link,
    )


def settling_time(t, error, tolerance) -> float | None:
    """First time after which ``error`` stays within ``tolerance`` (None if it never does)."""
    outside = np.flatnonzero(error > tolerance)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return None
    return float(t[outside[-1] + 1])


def obstacle_clearances(mission, positions) -> dict:
    """Smallest exact clearance (m) to each of the mission's obstacles over a flight."""
    return {o.name: float(obstacle_constraint(o).clearance(positions).min()) for o in mission.obstacles}


def summarise(mission, config: LqrConfig, log: FlightLog, seed: int) -> dict:
    """The summary.json of a flight (docs/architecture.md, Contracts)."""
    position = log["x"][:, :3]
    clearances = obstacle_clearances(mission, position)
    tracking = np.linalg.norm(position - log["x_ref"][:, :3], axis=1)
    # The goal, or a regulation mission's last set-point.
    goal = np.array(mission.goal.position) if mission.goal is not None else log["x_ref"][-1, :3]
    tolerance = mission.goal.tolerance_m if mission.goal is not None else 0.25
    final_error = float(np.linalg.norm(position[-1] - goal))
    in_box = bool(np.all(np.abs(position[-1] - goal) <= tolerance))
    summary = {
        "mission": mission.id,
        "controller": "lqr",
        "model": config.model,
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
    return summary


def write_flight(out: Path, summary: dict, log: FlightLog, config: LqrConfig, mission=None) -> list[Path]:
    """Write summary.json, log.npz and the figures into ``out``; returns the figure paths."""
    out.mkdir(parents=True, exist_ok=True)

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
    return figures


def reference_speed(reference, log: FlightLog):
    """``(t, |v_ref|)`` of a tracked reference: its own ``speed(t)`` (a direct-method plan) on the
    log's times, else the logged ``x_ref`` velocity."""
    if hasattr(reference, "speed"):
        return log.t, np.asarray(reference.speed(log.t), dtype=float)
    return log.t, np.linalg.norm(log["x_ref"][:, 3:6], axis=1)


def fly(mission, model: str | None = None, seed: int = 0, out: Path | None = None,
        overrides: FlightOverrides = FlightOverrides(), plan_options: PlannerOptions | DirectOptions | None = None,
        method: str | None = None):
    """Fly a mission under LQR (Fig. 1.5): to its set-points, or along a plan made first.

    ``method`` chooses the planner (:func:`plan_reference`; None: the mission file's).
    Returns ``(summary, log)``; raises :class:`PlanFailedError` when no plan is feasible.
    """
    plan = None
    method = mission.planner.method if method is None else method
    if mission.kind in TRAJECTORY_KINDS:
        plan = plan_reference(mission, plan_options, method=method)
    elif mission.kind not in SETPOINT_KINDS:
        raise UnsupportedMissionError(f"mission {mission.id!r} is a {mission.kind} mission; 'fly' flies "
                                      f"{', '.join(SETPOINT_KINDS + TRAJECTORY_KINDS)} missions")
    config = lqr_config(mission, model=model, seed=seed, reference=plan.reference if plan else None,
                        overrides=overrides)
    built = build_lqr_diagram(config)
    start = mission.start.state() + np.asarray(overrides.start_offset, dtype=float)
    log = simulate(built, start, mission.duration_s)
    summary = summarise(mission, config, log, seed)
    if plan is not None:
        summary["plan"] = plan_summary(plan, method)
    if out is not None:
        write_flight(Path(out), summary, log, config, mission)
    return summary, log


@lru_cache(maxsize=32)
def _mission_and_plan(mission_id: str):
    """A mission and, for trajectory missions, its flight plan (planned once per process)."""
    mission = load_mission(mission_id)
    plan = plan_reference(mission) if mission.kind in TRAJECTORY_KINDS else None
    return mission, plan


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
    scalar metrics; the plan is made once per process and reused.
    """
    mission_obj, plan = _mission_and_plan(mission)
    wind = list(mission_obj.wind.constant)
    for axis, value in enumerate((wind_x, wind_y, wind_z)):
        if value is not None:
            wind[axis] = float(value)
    offset = np.zeros(12)
    offset[:6] = (dx, dy, dz, dvx, dvy, dvz)
    offset[6:8] = np.radians([droll_deg, dpitch_deg])
    overrides = FlightOverrides(
        wind_constant=tuple(wind),
        gust_variance=None if gust_variance is None else (float(gust_variance),) * 3,
        start_offset=tuple(offset), plant_mass_kg=mass_kg, weights=weights, delay_s=delay_s,
    )  # fmt: skip
    config = lqr_config(mission_obj, model=model, seed=seed, reference=plan.reference if plan else None,
                        overrides=overrides)
    log = simulate(build_lqr_diagram(config), mission_obj.start.state() + offset, mission_obj.duration_s)
    summary = summarise(mission_obj, config, log, seed)
    keys = ("reached_goal", "final_position_error_m", "min_clearance_m", "collided", "max_tracking_error_m",
            "max_tilt_deg", "saturation_fraction", "wall_time_s")
    return {key: summary.get(key) for key in keys}
