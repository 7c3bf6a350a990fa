"""One rendezvous, kinematic or flown, as data (thesis section 6.5's tables and figures).

:class:`RendezvousRun` holds what a run produced: the positions at each step (Tables 6.2, 6.4,
6.5, 6.7), the targets the law gave, the positions over time (Fig. 6.8's paths, a kinematic run
has only the steps), the hover events of the direct consequence measurement (section 6.4.1), and
the figures derived from them — D_t (eq. 6.3, Fig. 6.9), links lost, the minimum separation.
:func:`kinematic_run` is the law alone: every vehicle jumps to its target each step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quad_drake.limits import RENDEZVOUS_STEPS
from quad_drake.rendezvous.ball import as_points, minimum_enclosing_ball
from quad_drake.rendezvous.law import CircumcenterLaw, visibility_groups


GAPS_AT_ONCE = 1 << 20
"""Pair distances :meth:`RendezvousRun.min_separation` holds at once (8 MB, 24 MB in passing)."""


@dataclass(frozen=True)
class HoverEvent:
    """Vehicle ``vehicle`` (0-based) hovered from ``t_s`` to ``until_s`` (None: to the end of the
    run) because vehicle ``other`` was ``distance_m`` from its reference path (section 6.4.1)."""

    vehicle: int
    t_s: float
    until_s: float | None
    other: int
    distance_m: float

    def to_dict(self) -> dict:
        return {"vehicle": self.vehicle, "t_s": self.t_s, "until_s": self.until_s, "other": self.other,
                "distance_m": self.distance_m}


@dataclass(frozen=True)
class RendezvousRun:
    """A rendezvous of N vehicles over S steps of the circumcentre ``law``.

    Arrays: ``step_times`` (S + 1,), ``step_positions`` (S + 1, N, 3) at each step's start (the
    last row: the end), ``targets`` (S, N, 3) the law's target of each step, ``times`` (K,) and
    ``positions`` (K, N, 3) the paths (kinematic: the steps themselves).
    """

    law: CircumcenterLaw
    kinematic: bool
    step_times: np.ndarray
    step_positions: np.ndarray
    targets: np.ndarray
    times: np.ndarray
    positions: np.ndarray
    hover_events: tuple[HoverEvent, ...] = ()
    seed: int | None = None
    """The flown run's seed (wind, sensors); None for a kinematic run."""
    min_separation_m: float | None = None
    """The direct consequence distance the run flew with (section 6.4.1); None: no collision
    avoidance (a kinematic run, or Table 6.7 A)."""
    extra: dict = field(default_factory=dict)
    """Anything else a flown run reports (model, wall time, re-plans), copied into the summary."""

    @property
    def vehicles(self) -> int:
        return self.step_positions.shape[1]

    @property
    def steps(self) -> int:
        return len(self.targets)

    def total_distance(self) -> np.ndarray:
        """(K,): D_t (eq. 6.3) along ``times``."""
        return np.array([CircumcenterLaw.total_distance(p) for p in self.positions])

    def links(self, step: int) -> set[tuple[int, int]]:
        """The visible pairs (i, j), i < j, at the start of ``step`` (``steps``: the end)."""
        return self.law.links(self.step_positions[step])

    def links_lost(self) -> list[tuple[int, int, int]]:
        """``(step, i, j)``: the link i–j, present at the start of ``step``, is gone at its end."""
        return [(s, i, j) for s in range(self.steps)
                for i, j in sorted(self.links(s) - self.links(s + 1))]

    def groups(self, step: int) -> list[list[int]]:
        """The vehicles in groups that see each other, directly or through others, at the start of
        ``step`` (``steps``: the end): the connected parts of the visibility graph, each sorted."""
        return visibility_groups(self.law.visible(self.step_positions[step]))

    def split(self) -> bool:
        """The vehicles end in more groups than they started in: links were lost and each group now
        gathers on its own (the law moves no vehicle towards one it cannot see)."""
        return len(self.groups(self.steps)) > len(self.groups(0))

    def total_distance_floor(self, separation_m: float) -> float:
        """The least D_t could be with every pair ``separation_m`` apart (section 6.5.1: 2 n (n − 1)
        = 40 m for five vehicles 2 m apart; n (n − 1) ordered pairs)."""
        return self.vehicles * (self.vehicles - 1) * float(separation_m)

    def min_separation(self) -> tuple[float, float, int, int]:
        """``(distance_m, t_s, i, j)``: the closest two vehicles came, over ``times`` (a few
        instants at a time: memory bounded by :data:`GAPS_AT_ONCE`, not times × N × N)."""
        n = self.vehicles
        chunk = max(1, GAPS_AT_ONCE // (n * n))
        best = (np.inf, 0, 0, 1)
        for start in range(0, len(self.times), chunk):
            p = self.positions[start:start + chunk]
            gaps = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=3)
            gaps[:, np.arange(n), np.arange(n)] = np.inf
            k, i, j = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
            if gaps[k, i, j] < best[0]:
                best = (float(gaps[k, i, j]), start + k, min(i, j), max(i, j))
        distance, k, i, j = best
        return distance, float(self.times[k]), int(i), int(j)

    def final_radius(self) -> float:
        """The radius of the smallest ball holding every vehicle at the end (m)."""
        return minimum_enclosing_ball(self.step_positions[-1]).radius

    def to_summary(self) -> dict:
        """The ``summary.json`` of ``quad-drake rendezvous``: plain JSON types only."""
        distance, t, i, j = self.min_separation()
        d_t = self.total_distance()
        return {
            "kinematic": self.kinematic,
            "centre": self.law.centre,
            "law": self.law.constraint,
            "visibility_m": self.law.visibility_m,
            "step_s": self.law.step_s,
            "collision_avoidance_m": self.min_separation_m,
            "seed": self.seed,
            "vehicles": self.vehicles,
            "steps": self.steps,
            "step_times_s": self.step_times.tolist(),
            "positions": self.step_positions.tolist(),
            "targets": self.targets.tolist(),
            "total_distance": {"t_s": self.times.tolist(), "d_t_m": d_t.tolist()},
            "total_distance_at_steps_m": [CircumcenterLaw.total_distance(p) for p in self.step_positions],
            "min_separation_m": distance,
            "min_separation_at": {"t_s": t, "vehicles": [i, j]},
            "hover_events": [event.to_dict() for event in self.hover_events],
            "links_lost": [{"step": s, "vehicles": [a, b]} for s, a, b in self.links_lost()],
            "final_radius_m": self.final_radius(),
            "groups_at_end": self.groups(self.steps),
            "split": self.split(),
            **self.extra,
        }


def kinematic_run(law: CircumcenterLaw, positions, steps: int) -> RendezvousRun:
    """The law alone from ``positions`` (N, 3): each step every vehicle jumps to where the law
    moves it (``law.step``), as Table 6.6's analytic solution does."""
    RENDEZVOUS_STEPS.require(steps, "steps")
    history, targets = [as_points(positions)], []
    for _ in range(int(steps)):
        moved, aimed = law.advance(history[-1])
        history.append(moved)
        targets.append(aimed)
    history, targets, times = np.array(history), np.array(targets), law.times(steps)
    return RendezvousRun(law, True, times, history, targets, times, history)
