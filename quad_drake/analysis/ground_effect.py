"""Ground effect at hover and in the take-offs (section 7.3, Fig. 7.3; issue 22 item 6).

Fig. 7.3 plots the normalised thrust commanded against the height the ranger measured in an
open-loop flight of the X-Pro near the floor: less thrust holds the vehicle the lower it is.
:func:`hover_curve` reproduces its shape on the full model in ground effect
(:mod:`quad_drake.dynamics.ground_effect`): the LQR hover loop (no integral action, eq. 4.7) is
set to hover at each height and settles where the commanded thrust times the factor carries the
weight, so the commanded thrust over ``m g`` against the settled height lies on
``1 - (R / 4h)^2`` (the inverse of Cheeseman–Bennett's factor; the clamp's 3/4 below ``R/2``).
:func:`takeoffs` flies the missions that start on the ground with and without it, on the true
state and on the estimate.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from quad_drake.analysis.estimation import feedback_flight
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.dynamics.ground_effect import GroundEffect, thrust_factor
from quad_drake.names import FEEDBACKS
from quad_drake.simulation import simulate
from quad_drake.vehicle import DRAGANFLYER_V, G

HEIGHTS_M = (-0.5, -0.4, -0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0)
"""Hover set-points of :func:`hover_curve` (rotor height above the ground, m). The cushion holds
a set-point at ground level 0.16 m up, so the lower ones lie below the floor (a landing command):
they settle from just above the clamp (``R/2`` = 0.07 m for the Draganflyer V) up."""
SETTLE_S = 10.0
"""Length of each hover flight (s); the last second is averaged."""
GROUND_MISSIONS = ("iii-a", "vi")
"""The missions that start on the ground (their mineshaft's ground level at z = 0, the start)."""


def normalised_hover_thrust(height_m, vehicle=DRAGANFLYER_V, ground_effect: GroundEffect = GroundEffect()):
    """Closed form: the thrust that holds a level hover at rotor height ``height_m`` (m, or an
    array of heights) over ``m g``."""
    factor = np.vectorize(lambda h: thrust_factor(vehicle.rotor_radius, h, ground_effect.min_height_ratio))
    return 1.0 / factor(np.asarray(height_m, dtype=float))


@dataclass(frozen=True)
class HoverPoint:
    """One settled hover in ground effect."""

    setpoint_m: float
    """Commanded rotor height above the ground (m)."""
    height_m: float
    """Settled rotor height, what the ranger would read (m)."""
    thrust: float
    """Commanded total thrust over ``m g`` (the voltages through eq. A.1)."""
    closed_form: float
    """:func:`normalised_hover_thrust` at ``height_m``."""

    def to_json(self) -> dict:
        return asdict(self)


def hover_curve(heights=HEIGHTS_M, vehicle=DRAGANFLYER_V, weights: str = "thesis") -> list[HoverPoint]:
    """Fig. 7.3 at hover: LQR hover flights of the full model in ground effect over flat ground at
    z = 0, one per height, each for :data:`SETTLE_S`."""
    ground = GroundEffect()
    points = []
    for h in heights:
        setpoint = np.zeros(12)
        setpoint[2] = ground.ground_z - h
        config = LqrConfig(vehicle=vehicle, model="full", weights=weights, setpoints=((0.0, tuple(setpoint)),),
                           sensors=None, ground_effect=ground)
        log = simulate(build_lqr_diagram(config), setpoint, SETTLE_S)
        last = log.t >= SETTLE_S - 1.0
        height = float(np.mean(ground.ground_z - log["x"][last, 2]))
        thrust = float(np.mean(vehicle.thrust_per_volt_sq * np.sum(log["voltages"][last] ** 2, axis=1))
                       / (vehicle.mass * G))
        points.append(HoverPoint(float(h), height, thrust, float(normalised_hover_thrust(height, vehicle, ground))))
    return points


def takeoffs(mission_ids=GROUND_MISSIONS, feedbacks=FEEDBACKS, seed: int = 0) -> list[dict]:
    """Each mission flown without and with ground effect, on each feedback: rows of
    :func:`~quad_drake.analysis.estimation.feedback_flight`'s metrics with ``mission``,
    ``feedback`` and ``ground_effect``."""
    return [{"mission": m, "feedback": f, "ground_effect": on, **feedback_flight(m, f, on, seed)}
            for m in mission_ids for on in (False, True) for f in feedbacks]
