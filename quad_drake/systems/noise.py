"""Every random draw of a flight comes from a Drake ``RandomSource`` in its diagram
(docs/decisions.md, "Random streams"), so the draws are Context state:
``diagram.SetRandomContext(context, RandomGenerator(seed))`` (:func:`randomize`) gives a new,
reproducible realisation of one built diagram. Each source draws its own seed from the one
generator in the diagram's order, so sources (and the vehicles of a swarm) get independent streams.
"""

from __future__ import annotations

from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.primitives import RandomSource

ONCE_S = 1e30
"""The period of a source drawn once per realisation (Drake needs a finite period)."""


def noise_source(distribution: RandomDistribution, size: int, period_s: float) -> RandomSource:
    """``size`` independent samples of ``distribution``, redrawn every ``period_s`` from t = 0."""
    return RandomSource(distribution, size, period_s)


def once_source(size: int) -> RandomSource:
    """``size`` uniform draws in [0, 1), made once per realisation (a calibration error)."""
    return RandomSource(RandomDistribution.kUniform, size, ONCE_S)


def randomize(system, context, seed: int) -> None:
    """Draw realisation ``seed`` of every random source of ``system`` in its ``context``
    (Drake's ``SetRandomContext``: the rest of the state and the parameters to their defaults)."""
    system.SetRandomContext(context, RandomGenerator(int(seed)))
