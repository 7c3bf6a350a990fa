"""Wind as kinematic drift (section 3.1.1; docs/conventions.md): a constant vector plus seeded Gaussian gusts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from quad_drake.systems.wind_spec import WindSpec


@dataclass(frozen=True)
class CalmShaft:
    """Region without wind: inside a vertical shaft below ground (mission iii).

    Points with ``z > ground_z`` (below ground, z down) within ``radius`` of the shaft axis
    through ``(x, y)`` feel no wind.
    """

    x: float
    """Shaft axis north coordinate (m)."""
    y: float
    """Shaft axis east coordinate (m)."""
    radius: float
    """Shaft radius (m)."""
    ground_z: float = 0.0
    """Ground level (m, z down)."""

    def contains(self, position) -> bool:
        """Whether ``position`` (3, m) lies in the calm region."""
        dx, dy = position[0] - self.x, position[1] - self.y
        return position[2] > self.ground_z and dx * dx + dy * dy <= self.radius**2


@dataclass(frozen=True)
class WindConfig(WindSpec):
    """Wind of a flight: a :class:`~quad_drake.systems.wind_spec.WindSpec` (constant, gusts),
    optionally calm inside a region."""

    calm: CalmShaft | None = None
    """Optional region without wind."""


class WindSource(LeafSystem):
    """Wind velocity at the vehicle (docs/conventions.md, Wind).

    Input ``position`` (3, m); output ``wind`` (3, m/s). The gust is discrete state, redrawn every
    ``gust_period_s`` by a periodic event; sample k is drawn from ``default_rng([seed, k])`` so the
    same seed gives the same wind however often a simulation is rerun.
    """

    def __init__(self, config: WindConfig = WindConfig(), seed: int = 0):
        super().__init__()
        self.config = config
        self.seed = int(seed)
        self._constant = np.asarray(config.constant, dtype=float)
        self._std = np.sqrt(np.asarray(config.gust_variance, dtype=float))
        self._mean = np.asarray(config.gust_mean, dtype=float)
        self._gust = self.DeclareDiscreteState(3)
        self._position = self.DeclareVectorInputPort("position", 3)
        # Without a calm region the wind ignores position; saying so lets Drake cache it per step.
        needs = {self.all_sources_ticket()} if config.calm else {self.xd_ticket()}
        self.DeclareVectorOutputPort("wind", 3, self._calc_wind, prerequisites_of_calc=needs)
        if config.gusty:
            self.DeclareInitializationDiscreteUpdateEvent(self._draw)
            self.DeclarePeriodicDiscreteUpdateEvent(config.gust_period_s, 0.0, self._draw)

    def gust_sample(self, k: int) -> np.ndarray:
        """The k-th gust sample (m/s)."""
        return self._mean + self._std * np.random.default_rng([self.seed, k]).standard_normal(3)

    def _draw(self, context, discrete_state):
        k = int(round(context.get_time() / self.config.gust_period_s))
        discrete_state.set_value(self._gust, self.gust_sample(k))

    def _calc_wind(self, context, output):
        calm = self.config.calm
        if calm is not None and calm.contains(self._position.Eval(context)):
            output.SetFromVector(np.zeros(3))
            return
        output.SetFromVector(self._constant + context.get_discrete_state(self._gust).value())
