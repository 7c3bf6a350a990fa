"""Flying a mission: mission file → diagram → simulation → summary, log and figures.

The flight output contract is ARCHITECTURE.md's: ``summary.json``, ``log.npz`` and PNG figures
in one directory, each written atomically (a temporary file renamed into place).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from quad_drake import plots
from quad_drake.diagrams.regulation import RegulationConfig, build_regulation_diagram
from quad_drake.dynamics.control_model import STATE_NAMES
from quad_drake.simulation import FlightLog, simulate
from quad_drake.vehicle import get_vehicle

FLYABLE_KINDS = ("hover", "regulation")
"""Mission kinds the regulation diagram flies; trajectory missions need a planner (chapter 3)."""


class UnsupportedMissionError(ValueError):
    """The mission needs a capability that this command does not provide."""


def hover_state(mission) -> np.ndarray:
    """The SPEC §1 state of hovering at the mission's goal (or start, if it has no goal)."""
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


def regulation_config(mission, model: str | None = None, seed: int = 0) -> RegulationConfig:
    """The regulation diagram's configuration for a hover or regulation mission."""
    if mission.kind not in FLYABLE_KINDS:
        raise UnsupportedMissionError(
            f"mission {mission.id!r} is a {mission.kind} mission; 'fly' flies "
            f"{' and '.join(FLYABLE_KINDS)} missions so far (trajectory missions need the planner)"
        )
    return RegulationConfig(
        vehicle=get_vehicle(mission.vehicle),
        model=model or mission.control.model,
        weights=mission.control.weights,
        setpoints=setpoint_schedule(mission),
        wind=mission.wind_config(),
        seed=seed,
        delay_s=mission.control.delay_s,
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


def summarise(mission, config: RegulationConfig, log: FlightLog, seed: int) -> dict:
    """The summary.json of a flight (ARCHITECTURE.md's flight output contract)."""
    position = log["x"][:, :3]
    tracking = np.linalg.norm(position - log["x_ref"][:, :3], axis=1)
    goal = log["x_ref"][-1, :3]  # the goal, or a regulation mission's last set-point
    tolerance = mission.goal.tolerance_m if mission.goal is not None else 0.25
    final_error = float(np.linalg.norm(position[-1] - goal))
    in_box = bool(np.all(np.abs(position[-1] - goal) <= tolerance))
    summary = {
        "mission": mission.id,
        "controller": "lqr",
        "model": config.model,
        "vehicle": config.vehicle.name,
        "weights": config.weights,
        "seed": seed,
        "reached_goal": in_box if mission.goal is not None else None,
        "goal_in_box": in_box,
        "final_position_error_m": final_error,
        "min_clearance_m": None,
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


def _write_atomic(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_flight(out: Path, summary: dict, log: FlightLog, config: RegulationConfig) -> list[Path]:
    """Write summary.json, log.npz and the figures into ``out``; returns the figure paths."""
    out.mkdir(parents=True, exist_ok=True)

    def write_json(tmp):
        with open(tmp, "w") as f:
            json.dump(summary, f, indent=2)

    def write_npz(tmp):
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **log.to_npz_dict())

    _write_atomic(out / "summary.json", write_json)
    _write_atomic(out / "log.npz", write_npz)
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
    return figures


def fly(mission, model: str | None = None, seed: int = 0, out: Path | None = None):
    """Fly a hover or regulation mission under LQR; returns ``(summary, log)``."""
    config = regulation_config(mission, model=model, seed=seed)
    built = build_regulation_diagram(config)
    log = simulate(built, mission.start.state(), mission.duration_s)
    summary = summarise(mission, config, log, seed)
    if out is not None:
        write_flight(Path(out), summary, log, config)
    return summary, log
