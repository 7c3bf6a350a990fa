"""Seeded noise from Drake's own ``RandomSource`` (docs/decisions.md, Random streams).

pydrake does not bind ``RandomSource::set_fixed_seed``, so each :class:`SeededNoise` keeps its
seed and :func:`seed_noise` draws its random state from it in a context before a flight
(``LqrDiagram.set_initial_state`` does this). Sample k of a source is then the same however often
or in whatever order simulations run, and streams of one seed stay apart by their tag.
"""

from __future__ import annotations

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.primitives import RandomSource

GUST, SENSOR_NORMAL, SENSOR_UNIFORM = 1, 2, 3
"""Stream tags: the gusts, the sensors' normal draws and the ranger's uniform draw."""
MOCAP_NORMAL, MOCAP_DROPOUT, WALL_UNIFORM, WALL_DROPOUT = 4, 5, 6, 7
"""Stream tags of the position sensors (:mod:`quad_drake.systems.position_sensors`): motion
capture's noise and dropouts, the wall rangers' errors and missed echoes."""


def stream_seed(seed: int, tag: int) -> int:
    """The 32-bit seed of stream ``tag`` of the flight seed ``seed`` (NumPy's ``SeedSequence``)."""
    return int(np.random.SeedSequence([int(seed), int(tag)]).generate_state(1, np.uint32)[0])


class SeededNoise(RandomSource):
    """Drake's ``RandomSource`` (output ``size`` independent samples, redrawn every ``period_s``
    from t = 0) with its own seed; see the module doc."""

    def __init__(self, distribution: RandomDistribution, size: int, period_s: float, seed: int, tag: int):
        super().__init__(distribution, size, period_s)
        self.seed = stream_seed(seed, tag)

    def seed_context(self, root_context) -> None:
        """Draw this source's random state from its seed in ``root_context``."""
        self.SetRandomContext(self.GetMyMutableContextFromRoot(root_context), RandomGenerator(self.seed))


def seed_noise(system, root_context) -> None:
    """Seed every :class:`SeededNoise` inside ``system`` (a Diagram, at any depth) in ``root_context``."""
    if isinstance(system, SeededNoise):
        system.seed_context(root_context)
    for child in getattr(system, "GetSystems", lambda: [])():
        seed_noise(child, root_context)
