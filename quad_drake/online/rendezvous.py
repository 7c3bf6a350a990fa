"""One vehicle's on-line layer in a rendezvous (thesis section 6.4, Fig. 6.7): it senses the
others within its visibility range, takes the circumcentre law's next position at each step,
plans there by Taranenko's direct method and gives way while another vehicle is on its path.

* :func:`in_range`: the vehicle's range sensor, the others' true positions relative to it gated
  at the visibility radius (a closed ball): no communication;
* :class:`MissionPlanner`: every step time, the target of the next step
  (:meth:`~quad_drake.rendezvous.law.CircumcenterLaw.move`) as the goal of a :class:`World`
  whose version is the step number;
* :class:`StepPlanner`: the direct method from where the vehicle is to that goal, rest to rest,
  arriving within the step (eq. 6.1–6.2);
* :class:`RendezvousSwitch`: the update switch with the direct consequence measurement
  (section 6.4.1) — the distance from each vehicle in range to the reference path still ahead;
* :class:`RendezvousGenerator`: the trajectory generator, which hovers where the vehicle is when
  the switch says give way, and plans again once the path is clear.

The rules the thesis leaves open are in docs/decisions.md, "Rendezvous (chapter 6)".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from quad_drake.leaf_systems import WithoutContinuousState
from quad_drake.online.generator import (
    Active,
    GeneratorState,
    Replan,
    TrajectoryGenerator,
    hover_at,
)
from quad_drake.online.switch import KEEP, Decision, SwitchConfig, UpdateSwitch
from quad_drake.online.world import World
from quad_drake.planning.constraints import flight_constraints
from quad_drake.planning.direct.planner import Boundary, DirectMethodPlanner
from quad_drake.planning.feasibility import dense_samples
from quad_drake.planning.problem import PlanFailedError, PlanningProblem
from quad_drake.planning.program import ProgramCache
from quad_drake.rendezvous.law import CircumcenterLaw, in_sight
from quad_drake.systems.abstract_ports import eval_typed
from quad_drake.vehicle import G

GIVE_WAY = "give way"
"""The switch's reason when another vehicle is on the path (section 6.4.1): hover, do not plan."""
ARRIVED_M = 0.05
"""A target this close (m) to where the vehicle rests is reached: it hovers there, unplanned (a
rest-to-rest flight of (near) zero length has no speed profile)."""
BANG_BANG_SNAP = 384.0
"""A rest-to-rest move of D m needs at least ``(BANG_BANG_SNAP D / s)^(1/4)`` s when the snap is
bounded by ``s``: the constant is that of a bang-bang snap profile. With ``s = √2 g α_max`` (both
tilts at their acceleration limit, a diagonal move) the bound refuses only moves no plan could
make in time."""
COASTING = "coasting"
"""The switch's reason when a hovering vehicle's way is clear but it still moves towards another
(its measured velocity, held over the threat horizon, comes within the separation): hover again
where it is now, without planning (a plan starts from that velocity, and the flying check would
give way on it at the next decision)."""
RESUME_M = 1.0
"""A vehicle hovering for another resumes once the first metre of the straight way to its goal
is clear (the flying check then looks the threat horizon ahead along the new reference)."""


@dataclass(frozen=True)
class Neighbours:
    """What a vehicle senses: its own position and the positions of those in range."""

    own: np.ndarray
    others: tuple[int, ...]
    """The 0-based numbers of the vehicles in range (for the record; the law does not use them)."""
    positions: np.ndarray
    """(k, 3): their positions."""
    distances: np.ndarray
    """(k,): their distances from the vehicle (m)."""

    def __deepcopy__(self, memo):
        return self


def in_range(positions, index: int, visibility_m: float) -> Neighbours:
    """What vehicle ``index`` senses of the swarm's true ``positions`` (N, 3, or stacked 3 N): the
    others relative to it, gated at ``visibility_m`` (a closed ball, as the law's). Each reader
    gates the stacked positions itself, O(N) a look (a 3 N × 3 N gain per vehicle made the swarm's
    sensing O(N²) a vehicle: docs/decisions.md, Swarms that scale)."""
    stacked = np.asarray(positions, dtype=float).reshape(-1, 3)
    own = stacked[index].copy()
    relative = stacked - own
    distance = np.sqrt(np.einsum("ij,ij->i", relative, relative))
    seen = in_sight(distance, visibility_m)
    seen[index] = False
    numbers = np.flatnonzero(seen)
    return Neighbours(own, tuple(numbers.tolist()), own + relative[numbers], distance[numbers])


def step_world(goal, step: int, t_s: float) -> World:
    """The world of step ``step`` (from ``t_s``): no obstacles, the law's target as the goal."""
    goal = tuple(float(v) for v in goal)
    text = f"step {step}: target ({', '.join(f'{v:.2f}' for v in goal)})"
    return World((), goal, 0.0, version=int(step), changes=((float(t_s), text),))


class MissionPlanner(WithoutContinuousState, LeafSystem):
    """Fig. 6.7's mission planner of vehicle ``index`` of ``vehicles``. Input ``swarm_positions``
    (3 N, every vehicle's true position, sensed by :func:`in_range`); output ``world`` (a
    :class:`World`). Every ``law.step_s`` from the first step on it sets the goal to ``law.move``
    of what is in range; ``first`` is the world of step 0 (made from the start positions). Its
    state holds every step's world (:meth:`worlds`)."""

    def __init__(self, law: CircumcenterLaw, first: World, steps: int, index: int, vehicles: int):
        super().__init__()
        self.law, self.steps, self.index, self.first = law, int(steps), int(index), first
        self._positions = self.DeclareVectorInputPort("swarm_positions", 3 * vehicles)
        self._state = self.DeclareAbstractState(AbstractValue.Make((first,)))
        self.DeclareAbstractOutputPort(
            "world", lambda: AbstractValue.Make(first),
            lambda c, o: o.set_value(c.get_abstract_state(self._state).get_value()[-1]),
            prerequisites_of_calc={self.abstract_state_ticket(self._state)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(law.step_s, law.step_s, self._update)

    def worlds(self, context) -> tuple[World, ...]:
        """Every step's world so far, in this system's ``context``."""
        return context.get_abstract_state(self._state).get_value()

    def _update(self, context, state):
        step = int(round(context.get_time() / self.law.step_s))
        worlds = self.worlds(context)
        if step >= self.steps or step < len(worlds):
            return
        seen = in_range(self._positions.Eval(context), self.index, self.law.visibility_m)
        world = step_world(self.law.move(seen.own, seen.positions), step, context.get_time())
        state.get_mutable_abstract_state(self._state).set_value(worlds + (world,))


class StepPlanner:
    """Plans one step's flight by the direct method (chapter 5, section 6.4): rest to rest from
    where the vehicle is to the world's goal, arriving ``arrival_s`` after the step began.
    Implements what :class:`~quad_drake.online.generator.TrajectoryGenerator` asks of a planner."""

    def __init__(self, vehicle, options, step_s: float, arrival_s: float, w: float):
        self.vehicle, self.options = vehicle, options
        self.step_s, self.arrival_s, self.w = float(step_s), float(arrival_s), float(w)
        self._constraints = tuple(flight_constraints((), vehicle.limits))
        self._programs = ProgramCache()  # every step's plans share their programs (planning/program.py)

    def plan(self, world: World, position):
        """The first step's plan from rest at ``position``."""
        return self._solve(Boundary.rest(position), world, 0.0)

    def replan(self, world: World, t_now: float, previous=None, measured=None, warm: bool = True):
        """The step's plan from ``t_now``: from the ``measured`` state if given (a hover), else
        from the plan being flown, continuous to the jerk (at rest at its end)."""
        if measured is not None:
            start = Boundary.from_state(measured, rest_speed=self.options.rest_speed)
        else:
            local = [float(t_now) - previous.start_time]
            start = Boundary.from_flat(previous.reference.flat(local)[:, :, 0], rest_speed=self.options.rest_speed)
        return self._solve(start, world, t_now)

    def _solve(self, start: Boundary, world: World, t_now: float):
        left = world.version * self.step_s + self.arrival_s - float(t_now)
        distance = float(np.linalg.norm(np.array(world.goal) - start.flat[0, :3]))
        needed = (BANG_BANG_SNAP * distance / (np.sqrt(2.0) * G * self.vehicle.limits.angular_accel_max)) ** 0.25
        if left < needed:
            raise PlanFailedError(f"{left:.2f} s left in step {world.version}, {needed:.2f} s needed for {distance:.2f} m")
        state = np.zeros(12)
        state[:3] = start.flat[0, :3]
        problem = PlanningProblem(start=state, goal=np.array(world.goal), duration=left, constraints=self._constraints,
                                  tolerance=0.0, vehicle=self.vehicle, name=f"step {world.version}", w=self.w,
                                  arrival=left)
        result = DirectMethodPlanner(problem, self.options, start=start, end=Boundary.rest(world.goal),
                                     programs=self._programs).solve()
        result.start_time = float(t_now)
        return result


@dataclass(frozen=True)
class GiveWay(Decision):
    """Vehicle ``other`` is ``distance_m`` from the path ahead (the direct consequence measurement)."""

    other: int = -1
    distance_m: float = float("nan")


@dataclass(frozen=True)
class GiveWayRecord(Replan):
    """A hover for another vehicle: who it was and how close to the path."""

    other: int = -1
    distance_m: float = float("nan")


def dense_path(active: Active) -> tuple[np.ndarray, np.ndarray]:
    """``(t, positions)``: the reference on the dense grid, on the mission clock (a hover: its point)."""
    if active.hover is not None:
        return np.array([active.start_time]), active.hover[None, :3]
    _, t, x, _ = dense_samples(active.plan.reference)
    return active.start_time + t, x[:, :3]


def direct_consequence(path: np.ndarray, neighbours: Neighbours, separation_m: float):
    """``(other, distance)`` of the vehicle in range closest to ``path`` (k, 3, the stretch
    ahead) if it lies closer than ``separation_m`` to it and the stretch comes closer to it than
    where it starts (a path leading away from a neighbour already near is not blocked), else None."""
    reach = float(np.max(np.abs(path - neighbours.own))) * np.sqrt(3.0)  # >= the stretch's furthest point
    near = neighbours.distances < separation_m + reach
    if not near.any():
        return None
    offsets = path[:, None, :] - neighbours.positions[None, near, :]
    gaps = np.full(len(neighbours.others), np.inf)
    gaps[near] = np.sqrt(np.einsum("ijk,ijk->ij", offsets, offsets).min(axis=0))
    now = np.linalg.norm(neighbours.positions - path[0], axis=1)  # from where the stretch starts
    blocked = (gaps < separation_m) & (gaps < now - 1e-9)
    if not blocked.any():
        return None
    k = int(np.argmin(np.where(blocked, gaps, np.inf)))
    return neighbours.others[k], float(gaps[k])


class RendezvousSwitch(UpdateSwitch):
    """The update switch of Fig. 6.7: section 4.3.1's checks plus the direct consequence
    measurement against the vehicles in range of vehicle ``index`` (input ``swarm_positions``,
    3 N, sensed by :func:`in_range` at ``visibility_m``), at ``separation_m``
    (None: no collision avoidance, Table 6.7 A). While hovering it plans again once the straight
    way to the goal is clear and the vehicle no longer coasts towards another (its measured
    velocity held over the threat horizon: else ``"coasting"``, a hover again where it is), and
    never while hovering at the goal itself."""

    def __init__(self, separation_m: float | None, index: int, vehicles: int, visibility_m: float,
                 config: SwitchConfig = SwitchConfig()):
        super().__init__(config)
        self.separation_m, self.index, self.visibility_m = separation_m, int(index), float(visibility_m)
        self._positions = self.DeclareVectorInputPort("swarm_positions", 3 * vehicles)

    def _decide(self, context, output):
        output.set_value(self.decide_with(context.get_time(), self._x.Eval(context), self._x_ref.Eval(context),
                                          eval_typed(self._world, context), eval_typed(self._active, context),
                                          in_range(self._positions.Eval(context), self.index, self.visibility_m)))

    def decide_with(self, t, x, x_ref, world, active, neighbours) -> Decision:
        """The decision at ``t`` (as :meth:`UpdateSwitch.decide`) with the vehicles in range."""
        if active.hover is not None:
            if _rests_at(active, world.goal, t):
                return KEEP
            way = np.array(world.goal) - x[:3]
            reach = min(RESUME_M / max(float(np.linalg.norm(way)), 1e-9), 1.0)
            if self._blocked(x[:3] + np.linspace(0.0, reach, 20)[:, None] * way, neighbours) is not None:
                return KEEP
            coasting = self._blocked(x[:3] + self.config.threat_horizon_s * np.linspace(0.0, 1.0, 20)[:, None] * x[3:6],
                                     neighbours)
            if coasting is not None:
                other, distance = coasting
                return GiveWay(COASTING, f"coasting {distance:.2f} m past vehicle {other + 1}", threat=True,
                               other=other, distance_m=distance)
            return super().decide(t, x, x_ref, world, active)
        moving = t < active.ends_at
        if self.separation_m is not None and moving and tuple(world.goal) == tuple(active.world.goal):
            blocked = self._blocked(self._path_ahead(active, t), neighbours)
            if blocked is not None:
                other, distance = blocked
                return GiveWay(GIVE_WAY, f"vehicle {other + 1} is {distance:.2f} m from the path", threat=True,
                               other=other, distance_m=distance)
        return super().decide(t, x, x_ref, world, active)

    def _blocked(self, path, neighbours):
        if self.separation_m is None:
            return None
        return direct_consequence(path, neighbours, self.separation_m)

    def _path_ahead(self, active: Active, t: float) -> np.ndarray:
        """(k, 3): the reference's positions over the threat horizon from ``t`` (the direct
        consequence of flying on; the dense path is computed once per reference)."""
        times, positions = active.memo("dense path", lambda: dense_path(active))
        first = max(int(np.searchsorted(times, t)) - 1, 0)
        last = int(np.searchsorted(times, t + self.config.threat_horizon_s, side="right"))
        return positions[first:max(last, first + 1)]


class RendezvousGenerator(TrajectoryGenerator):
    """The trajectory generator of Fig. 6.7: as section 4.3's, except that it hovers at once,
    without planning, when the switch says give way, and hovers at a new target it already rests
    at (both recorded as re-plans with outcome ``"hover"``)."""

    def _replan(self, context, t, old: GeneratorState, decision: Decision) -> GeneratorState:
        world = eval_typed(self._world, context)
        if decision.reason in (GIVE_WAY, COASTING):  # where it is measured now (flying: as _hover)
            x = np.array(self._x.Eval(context))
            active = hover_at(x[:3], t, world, yaw=x[8])
            record = GiveWayRecord(t_s=t, reason=decision.reason, detail=decision.detail, outcome="hover",
                                   success=False, solve_time_s=0.0, evaluations=0, message="", ready_s=t,
                                   other=decision.other, distance_m=decision.distance_m)
            return GeneratorState(active, None, old.records + (record,), old.flown + (active,))
        if decision.reason in ("goal moved", "holding") and _rests_at(old.active, world.goal, t):
            active = hover_at(world.goal, t, world)
            record = Replan(t_s=t, reason=decision.reason, detail="the target is where the vehicle rests",
                            outcome="hover", success=True, solve_time_s=0.0, evaluations=0, message="", ready_s=t)
            return GeneratorState(active, None, old.records + (record,), old.flown + (active,))
        return super()._replan(context, t, old, decision)


def _rests_at(active: Active, goal, t: float) -> bool:
    """Whether ``active`` has the vehicle resting within :data:`ARRIVED_M` of ``goal`` at ``t``
    (a hover there, or a plan that ended there)."""
    return t >= active.ends_at and float(np.linalg.norm(active.end_position - np.asarray(goal))) <= ARRIVED_M
