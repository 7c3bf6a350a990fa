"""The world as the vehicle knows it at time t (thesis section 4.3's time-varying constraints C(k)).

A mission's events (``missions/*.toml``: ``obstacle-appears``, ``target-moves``, ``shaft-moves``)
change what is known during the flight. :func:`world_at` is the pure rule; :class:`Environment`
is the Drake system that outputs it.

Rules (docs/decisions.md, "On-line control"):

* an obstacle exists from its ``appears_at_s``; with a sensing range it is known only once the
  vehicle has come within that range of it (exact clearance), and stays known;
* ``target-moves`` replaces the goal from its time on;
* ``shaft-moves`` moves the named mineshaft's top (and the goal, when the event gives one): the
  first information was wrong, and the truth is known from the event on.

Flights are judged against the *true* world (:func:`true_world`): every obstacle, every move.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from quad_drake.leaf_systems import WithoutContinuousState
from quad_drake.planning.constraints import flight_constraints, obstacle_constraint


@dataclass(frozen=True)
class World:
    """What is known at one instant: the obstacles (mission dataclasses) and the goal (None for
    a mission without one, e.g. a regulation step).

    ``version`` counts the changes since t = 0, so two worlds of one flight with the same version
    are the same; ``changes`` describes them ``((t_s, text), ...)``. Immutable (shared, never
    copied, inside Drake's abstract state).
    """

    obstacles: tuple
    goal: tuple[float, float, float] | None
    tolerance_m: float
    version: int = 0
    changes: tuple = ()
    _constraints: dict = field(default_factory=dict, compare=False, repr=False)

    def __deepcopy__(self, memo):
        return self

    def constraints(self, limits, stability_disk: bool = False) -> tuple:
        """The planners' constraints in this world (:func:`flight_constraints`), built once."""
        key = (id(limits), stability_disk)
        if key not in self._constraints:
            self._constraints[key] = tuple(flight_constraints(self.obstacles, limits, stability_disk))
        return self._constraints[key]

    def obstacle_constraints(self) -> tuple:
        """The known obstacles' constraints (exact ``clearance``), built once."""
        if "obstacles" not in self._constraints:
            self._constraints["obstacles"] = tuple(obstacle_constraint(o) for o in self.obstacles)
        return self._constraints["obstacles"]


def _moved(obstacle, top):
    return replace(obstacle, top=tuple(float(v) for v in top))


def world_at(mission, t: float, discovered: frozenset = frozenset(), sensing_range_m: float | None = None) -> World:
    """The world known at ``t`` s of ``mission``; ``discovered`` names the obstacles already seen
    (with a ``sensing_range_m``: only those are known)."""
    goal = tuple(mission.goal.position) if mission.goal is not None else None
    moved_tops, changes = {}, []
    for event in mission.events:
        if event.t_s > t:
            break
        if event.kind == "target-moves":
            goal = tuple(event.position)
            changes.append((event.t_s, f"target moves to {_vec(goal)}"))
        elif event.kind == "shaft-moves":
            moved_tops[event.obstacle] = event.top
            if event.position is not None:
                goal = tuple(event.position)
            changes.append((event.t_s, f"{event.obstacle} found at {_vec(event.top)}"))
    obstacles = []
    for obstacle in mission.obstacles:
        if obstacle.appears_at_s > t:
            continue
        if sensing_range_m is not None and obstacle.name not in discovered:
            continue
        if obstacle.name in moved_tops:
            obstacle = _moved(obstacle, moved_tops[obstacle.name])
        obstacles.append(obstacle)
        if obstacle.appears_at_s > 0 or sensing_range_m is not None:
            seen = obstacle.appears_at_s if sensing_range_m is None else None
            changes.append((seen, f"{obstacle.name} detected"))
    changes = tuple(sorted(changes, key=lambda c: (c[0] is None, c[0] or 0.0)))
    tolerance = mission.goal.tolerance_m if mission.goal is not None else 0.0
    return World(tuple(obstacles), goal, tolerance, version=len(changes), changes=changes)


def true_world(mission) -> World:
    """Every obstacle where it really is and the final goal: what a flight is judged against."""
    return world_at(mission, np.inf)


def _vec(v) -> str:
    return "(" + ", ".join(f"{float(c):g}" for c in v) + ")"


class Environment(WithoutContinuousState, LeafSystem):
    """The world known at time t as an abstract output ``world`` (a :class:`World`).

    Input ``position`` (3, the measured position; used only with a sensing range). The world is
    held in abstract state and updated every ``period_s`` (the control period), so an event at
    ``t_s`` is known from the first update at or after ``t_s``; obstacles discovered within
    ``sensing_range_m`` stay known.
    """

    def __init__(self, mission, period_s: float = 0.05, sensing_range_m: float | None = None):
        super().__init__()
        if mission.goal is None:
            raise ValueError(f"mission {mission.id!r} has no goal: nothing to plan towards")
        if sensing_range_m is not None and not sensing_range_m > 0:
            raise ValueError(f"sensing range must be > 0 m, got {sensing_range_m!r}")
        self.mission = mission
        self.sensing_range_m = sensing_range_m
        self._all = {o.name: obstacle_constraint(o) for o in mission.obstacles}
        self._position = self.DeclareVectorInputPort("position", 3)
        initial = world_at(mission, 0.0, frozenset(), sensing_range_m)
        self._state = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.DeclareStateOutputPort("world", self._state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)

    def initial_world(self, position=None) -> World:
        """The world at t = 0 (with a sensing range: what is in range of ``position``)."""
        return world_at(self.mission, 0.0, self._discovered(frozenset(), position), self.sensing_range_m)

    def _discovered(self, known: frozenset, position) -> frozenset:
        if self.sensing_range_m is None or position is None:
            return known
        p = np.asarray(position, dtype=float)[None, :]
        near = {name for name, c in self._all.items() if float(c.clearance(p)[0]) <= self.sensing_range_m}
        return known | frozenset(near)

    def _update(self, context, state):
        old = context.get_abstract_state(self._state).get_value()
        position = self._position.Eval(context) if self.sensing_range_m is not None else None
        known = frozenset(o.name for o in old.obstacles)
        discovered = self._discovered(known, position)
        new = world_at(self.mission, context.get_time(), discovered, self.sensing_range_m)
        if new.version != old.version or [o.name for o in new.obstacles] != [o.name for o in old.obstacles]:
            if self.sensing_range_m is not None:
                new = _stamp(new, old, context.get_time())
            state.get_mutable_abstract_state(self._state).set_value(new)


def _stamp(new: World, old: World, t: float) -> World:
    """``new`` with the time of each newly sensed obstacle's detection filled in."""
    times = {text: time for time, text in old.changes}
    changes = tuple((times.get(text, time if time is not None else t), text) for time, text in new.changes)
    return replace(new, changes=changes)
