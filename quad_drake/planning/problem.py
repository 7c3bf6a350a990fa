"""What to plan, the same for every planner: :class:`PlanningProblem` (thesis eq. 3.28, 5.49)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace

import numpy as np

from quad_drake.planning.constraints import (
    ObstacleConstraint,
    StabilityDisk,
    mission_constraints,
)
from quad_drake.schema import fmt, fmt_vector
from quad_drake.vehicle import DRAGANFLYER_V, Vehicle, get_vehicle


class PlanningError(ValueError):
    """A planning problem or option that cannot be posed (bad input, not infeasibility)."""


START_INSIDE_M = 1e-6
"""How deep inside an obstacle a start must be to block a plan (a start on the ground touches it)."""


class PlanFailedError(RuntimeError):
    """No feasible reference could be planned, so there is nothing to fly."""


def _checked_start(start) -> np.ndarray:
    """``start`` as 12 floats, or a :class:`PlanningError` unless it is 12 finite numbers."""
    checked = np.asarray(start, dtype=float)
    if checked.shape != (12,) or not np.all(np.isfinite(checked)):
        raise PlanningError(f"start must be 12 finite numbers, got {start!r}")
    return checked


def _checked_duration(duration) -> float:
    """``duration`` (s) as a float, or a :class:`PlanningError` unless it is finite and > 0."""
    if not (np.isfinite(duration) and duration > 0):
        raise PlanningError(f"duration must be > 0 s, got {duration!r}")
    return float(duration)


@dataclass(frozen=True)
class PlanningProblem:
    """From ``start`` (any 12-element state, docs/conventions.md) into the goal box in at most
    ``duration`` s, under ``constraints``.

    ``w`` and ``arrival`` are eq. 5.49's weight and arrival time T (the direct method's
    distance cost; ``w = 1, arrival = 0`` is minimum time). ``arrival`` None means ``duration``,
    exactly as a mission file without ``[planner] arrival_s``: a problem built by hand and one
    built from a mission mean the same. The output-space planner (chapter 3) flies in exactly
    ``duration`` and ignores ``w`` and ``arrival``.
    """

    start: np.ndarray
    goal: np.ndarray
    duration: float
    constraints: tuple
    tolerance: float = 0.25
    goal_yaw: float = 0.0
    vehicle: Vehicle = DRAGANFLYER_V
    name: str = "plan"
    w: float = 1.0
    arrival: float | None = None
    obstacles: tuple = field(init=False, repr=False)
    """The constraints that are obstacles (exact ``clearance``), derived from ``constraints``."""

    def __post_init__(self):
        start = _checked_start(self.start)
        goal = np.asarray(self.goal, dtype=float)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise PlanningError(f"goal must be 3 finite numbers, got {self.goal!r}")
        duration = _checked_duration(self.duration)
        if not self.tolerance >= 0:
            raise PlanningError(f"goal tolerance must be >= 0, got {self.tolerance!r}")
        if not 0.0 <= self.w <= 1.0:
            raise PlanningError(f"w must be in [0, 1], got {self.w!r}")
        arrival = self.duration if self.arrival is None else float(self.arrival)
        if not (np.isfinite(arrival) and arrival >= 0):
            raise PlanningError(f"arrival T must be >= 0 s, got {self.arrival!r}")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "goal", goal)
        object.__setattr__(self, "duration", duration)
        object.__setattr__(self, "w", float(self.w))
        object.__setattr__(self, "arrival", arrival)
        object.__setattr__(self, "constraints", tuple(self.constraints))
        object.__setattr__(self, "obstacles",
                           tuple(c for c in self.constraints if isinstance(c, ObstacleConstraint)))

    def restarted(self, start, duration: float) -> PlanningProblem:
        """This problem from ``start`` with ``duration`` s, as ``replace(self, start=start,
        duration=duration)`` gives it, checking only those two (a re-plan's: ``replace`` checks
        every field again, 0.1 ms of an MBPC tick)."""
        problem = copy.copy(self)
        object.__setattr__(problem, "start", _checked_start(start))
        object.__setattr__(problem, "duration", _checked_duration(duration))
        return problem

    def blocked(self) -> str | None:
        """Why no plan can exist whatever the solver does, else None: the start inside an
        obstacle (touching one, as on the ground, is not), or the goal box entirely inside one."""
        for obstacle in self.obstacles:
            if float(obstacle.clearance(self.start[None, :3])[0]) < -START_INSIDE_M:
                return f"the start {fmt_vector(self.start[:3])} lies inside {obstacle.name}"
        half_diagonal = self.tolerance * np.sqrt(3.0)
        for obstacle in self.obstacles:
            if float(obstacle.clearance(self.goal[None, :])[0]) < -half_diagonal:
                return f"goal {fmt_vector(self.goal)} ± {fmt(self.tolerance)} m lies inside {obstacle.name}"
        return None

    @classmethod
    def from_mission(cls, mission, stability_disk: bool = False, start=None, duration=None) -> PlanningProblem:
        """The planning problem of a mission (obstacles known at t = 0, its ``[planner]`` w and
        arrival time); ``start``/``duration`` replace the mission's."""
        if mission.goal is None:
            raise PlanningError(f"mission {mission.id!r} has no goal to plan to")
        vehicle = get_vehicle(mission.vehicle)
        return cls(
            start=mission.start.state() if start is None else start,
            goal=np.array(mission.goal.position),
            duration=mission.duration_s if duration is None else duration,
            constraints=tuple(mission_constraints(mission, vehicle.limits, stability_disk=stability_disk)),
            tolerance=mission.goal.tolerance_m,
            goal_yaw=mission.goal.yaw,
            vehicle=vehicle,
            name=mission.id,
            w=mission.planner.w,
            arrival=mission.planner.arrival_s,
        )

    def with_stability_disk(self) -> PlanningProblem:
        """This problem with eq. 4.13's disk ``θ² + φ² ≤ r_s²`` added (once)."""
        if any(isinstance(c, StabilityDisk) for c in self.constraints):
            return self
        return replace(self, constraints=self.constraints + (StabilityDisk(self.vehicle.limits),))
