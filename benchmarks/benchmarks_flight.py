"""One 15 s regulation flight, for measuring a fresh process's peak memory."""

import numpy as np

from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.simulation import simulate
from quad_drake.systems.wind import WindConfig


def fly_once(model: str) -> None:
    wind = WindConfig(constant=(0.1, 0.1, 0.1), gust_variance=(0.01, 0.01, 0.01))
    built = build_lqr_diagram(LqrConfig(model=model, weights="identity", wind=wind, seed=1))
    simulate(built, np.array([1.0] + [0.0] * 11), 15.0)
