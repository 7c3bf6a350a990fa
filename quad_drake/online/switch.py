"""The update switch of the combined controller (thesis section 4.3.1, Fig. 4.17).

At each control period it judges the reference being flown against the world known now:

1. **goal** — the reference must have been planned to the current goal (a moved target,
   missions v and iii-retarget; a planner may aim a little off a goal that lies on a surface);
2. **feasibility** — the remaining horizon must clear by ``margin_m`` every obstacle that is
   new or has moved since the reference was planned, by exact clearance on the planning core's
   dense grid (:func:`~quad_drake.planning.feasibility.dense_samples`; a new obstacle, iv and
   vii; a moved shaft, vi). The obstacles it was planned around, and the input, tilt and speed limits, do
   not change, so the reference keeps them;
3. **drift** — the measured position must stay within ``drift_m`` of the reference's.

It asks for a re-plan with its reason, and flags an **immediate threat** (the first violation
is less than ``threat_horizon_s`` ahead) on which the vehicle holds a hover until a safe
reference is ready. A reference is judged in a world once, on its whole dense grid (the
reference's :meth:`~quad_drake.online.generator.Active.memo`); at time t the verdict is that
table's stretch from t on, so it is a function of the reference, the world and t alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from quad_drake.leaf_systems import WithoutContinuousState
from quad_drake.online.world import World
from quad_drake.planning.feasibility import TOLERANCE, dense_samples, violations
from quad_drake.systems.abstract_ports import declare_typed_input, eval_typed


@dataclass(frozen=True)
class SwitchConfig:
    """Thresholds of the update switch (docs/decisions.md, "On-line control")."""

    margin_m: float = 0.1
    """Clearance (m) the remaining reference must keep from every known obstacle. Plans keep
    0.25 m, so a plan is never judged infeasible by the world it was planned in."""
    drift_m: float = 0.5
    """Largest distance (m) of the measured position from the reference's before a re-plan."""
    threat_horizon_s: float = 1.0
    """A violation less than this far ahead (s) is an immediate threat: hover."""
    retry_s: float = 0.5
    """After a failed re-plan the same reason is acted on again only after this long (s). The
    switch keeps no history (its decisions are functions of its inputs): the trajectory
    generator, which holds the re-plans in its state, applies it (``TrajectoryGenerator``'s
    ``retry_s``); it is configured here beside the thresholds whose decisions it spaces."""

    def __post_init__(self):
        for name in ("margin_m", "drift_m", "threat_horizon_s", "retry_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"update switch {name} must be >= 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Decision:
    """What the switch asks of the trajectory generator: ``reason`` None means keep flying."""

    reason: str | None = None
    """``"goal moved"``, ``"infeasible"``, ``"drift"``, ``"holding"`` or ``"periodic"`` (MBPC);
    in a swarm also ``"give way"`` and ``"coasting"`` (:mod:`~quad_drake.online.rendezvous`)."""
    detail: str = ""
    threat: bool = False
    """The reference runs into an obstacle within the threat horizon."""

    def __deepcopy__(self, memo):
        return self


KEEP = Decision()


class UpdateSwitch(WithoutContinuousState, LeafSystem):
    """Section 4.3.1's switch. Inputs ``x`` (12, measured state), ``x_ref`` (12, the
    generator's), ``world`` (a :class:`~quad_drake.online.world.World`) and ``active`` (the
    generator's :class:`~quad_drake.online.generator.Active`); output ``decision`` (a
    :class:`Decision`), evaluated whenever the generator updates."""

    def __init__(self, config: SwitchConfig = SwitchConfig()):
        super().__init__()
        self.config = config
        self._x = self.DeclareVectorInputPort("x", 12)
        self._x_ref = self.DeclareVectorInputPort("x_ref", 12)
        from quad_drake.online.generator import Active  # the generator imports Decision from here

        self._world = declare_typed_input(self, "world", World((), None, 0.0))
        self._active = declare_typed_input(self, "active", Active(None, 0.0))
        self.DeclareAbstractOutputPort("decision", lambda: AbstractValue.Make(KEEP), self._decide)

    def _decide(self, context, output):
        output.set_value(self.decide(context.get_time(), self._x.Eval(context), self._x_ref.Eval(context),
                                     eval_typed(self._world, context), eval_typed(self._active, context)))

    def decide(self, t: float, x, x_ref, world, active) -> Decision:
        """The decision at ``t`` for the measured state ``x`` and the reference's ``x_ref`` (12
        each) in ``world`` on ``active``."""
        if active.hover is not None:
            return Decision("holding", f"hovering at {_vec(active.hover[:3])}")
        if active.world is not None and tuple(world.goal) != tuple(active.world.goal):
            return Decision("goal moved", f"reference ends at {_vec(active.end_position)}, goal is {_vec(world.goal)}")
        feasible, first, text = self._verdict(t, world, active)
        if not feasible:
            return Decision("infeasible", text, threat=first - t <= self.config.threat_horizon_s)
        drift = float(np.linalg.norm(np.asarray(x)[:3] - x_ref[:3]))
        if drift > self.config.drift_m:
            return Decision("drift", f"{drift:.2f} m off the reference")
        return KEEP

    def _verdict(self, t, world, active):
        """``(feasible, first violation time, text)`` of the reference still ahead at ``t``
        against the obstacles of ``world`` it was not planned around, kept ``margin_m`` clear."""
        times, worst, names = active.memo(("new obstacles", world, self.config.margin_m),
                                          lambda: self._violations(world, active))
        ahead = times >= t - 1e-9
        bad = np.flatnonzero(ahead & (worst.max(axis=0, initial=-np.inf) > TOLERANCE))
        if not bad.size:
            return True, np.inf, ""
        row, k = np.unravel_index(np.argmax(np.where(ahead, worst, -np.inf)), worst.shape)
        text = (f"{names[row]}: {-worst[row, k] + self.config.margin_m:+.2f} m clearance "
                f"at t = {times[k]:.2f} s")
        return False, float(times[bad[0]]), text

    def _violations(self, world, active):
        """``(t (N,) on the mission clock, violation (obstacles, N), names)`` of ``active``'s
        dense grid against the obstacles of ``world`` it was not planned around."""
        planned = set(active.world.obstacles) if active.world is not None else set()
        obstacles = [c for o, c in zip(world.obstacles, world.obstacle_constraints()) if o not in planned]
        if not obstacles:
            return np.empty(0), np.empty((0, 0)), []
        _, times, x, u = dense_samples(active.plan.reference)
        worst = np.array([violations(c, x, u, self.config.margin_m).max(axis=1) for c in obstacles])
        return active.start_time + times, worst.reshape(len(obstacles), len(times)), [c.name for c in obstacles]


def _vec(v) -> str:
    return "(" + ", ".join(f"{float(c):.2f}" for c in v) + ")"
