"""The closed forms chapter 5's report sets its plans against: the thesis's printed values, the
bang-bang minimum-time climb (eq. 5.51–5.52 corrected), eq. 5.49's optimum for a straight climb
and Table 5.1's costs of a sampled plan (eq. 5.49–5.50)."""

from __future__ import annotations

import math

import numpy as np

from quad_drake.vehicle import G

THESIS = {
    "min_time_s": 3.26,  # section 5.5, Fig. 5.7
    "min_time_ratio_text": 1.5,  # "1.5 times greater than the optimal one"
    "bang_bang_spec_s": 2.25,  # docs/conventions.md, Corrected equations (u1 <= 12.28 m/s^2)
    "arrival_s": {"i-t5": 5.0, "i-t10": 10.0, "i-w075": 6.2, "i-w075-T10": 10.2},  # Fig. 5.9-5.12
    "table_5_1": {  # Table 5.1: (fuel cost Φu, distance cost Φ)
        "min_fuel": {"fuel_cost": 33.3732, "distance_cost": 2.8791},
        "min_distance": {"fuel_cost": 36.848, "distance_cost": 0.2797},
    },
}
SAMPLES = 1001
"""Points of the dense time grid every plan is evaluated on."""


def bang_bang(distance: float, u1_max: float, u1_min: float, g: float = G) -> dict:
    """Minimum-time rest-to-rest vertical climb of ``distance`` m with ``u1_min <= u1 <= u1_max``
    (thrust/mass, m/s²): accelerate at ``a1 = u1_max − g``, then decelerate at ``a2 = g − u1_min``.
    ``v = sqrt(2 d / (1/a1 + 1/a2))`` is the peak climb rate; returns the switch and final times."""
    a1, a2 = u1_max - g, g - u1_min
    if a1 <= 0 or a2 <= 0:
        raise ValueError(f"bang-bang needs u1_min < g < u1_max, got {u1_min}, {g}, {u1_max}")
    s = 1.0 / a1 + 1.0 / a2
    v = math.sqrt(2.0 * distance / s)
    return {"distance_m": distance, "u1_max": u1_max, "u1_min": u1_min, "a1": a1, "a2": a2,
            "v_peak": v, "t_switch_s": v / a1, "t_final_s": v * s}


def bang_bang_profile(bb: dict, t) -> tuple[np.ndarray, np.ndarray]:
    """Altitude (m, up) and u1 of the bang-bang climb ``bb`` at times ``t`` (held after t_f)."""
    t = np.clip(np.asarray(t, dtype=float), 0.0, bb["t_final_s"])
    up = t <= bb["t_switch_s"]
    h = np.where(up, 0.5 * bb["a1"] * t**2, bb["distance_m"] - 0.5 * bb["a2"] * (bb["t_final_s"] - t) ** 2)
    return h, np.where(up, bb["u1_max"], bb["u1_min"])


def eq549_optimum(w: float, T: float, length: float) -> float:
    """Flight time minimising eq. 5.49 ``(1 − w) L/t + w (t − T)²`` for a fixed path length L
    (a straight climb): the positive root of ``2 w (t − T) t² = (1 − w) L``; NaN for w = 0."""
    if w <= 0:
        return float("nan")
    roots = np.roots([2.0 * w, -2.0 * w * T, 0.0, -(1.0 - w) * length])
    real = roots.real[(abs(roots.imag) < 1e-9) & (roots.real > 0)]
    return float(real.max()) if len(real) else float(T)


def equivalent_w(t_final: float, T: float, length: float) -> float:
    """The w for which ``t_final`` minimises eq. 5.49 with path length L (inverse of
    :func:`eq549_optimum`): ``w = L / (2 (t − T) t² + L)``."""
    return float(length / (2.0 * (t_final - T) * t_final**2 + length))


def plan_costs(t, x, u) -> dict:
    """Table 5.1's costs of a sampled plan: fuel ``Φu = ∫ u1² dt`` (eq. 5.50 as implemented),
    its mean ``(1/t_f) ∫ u1² dt`` (the printed 1/t_f normalisation), the path length
    ``L = ∫ |v| dt`` and the distance cost ``Φ = L / t_f`` (eq. 5.49 with w = 0)."""
    t = np.asarray(t, dtype=float)
    length = float(np.trapezoid(np.linalg.norm(x[:, 3:6], axis=1), t))
    fuel = float(np.trapezoid(u[:, 0] ** 2, t))
    tf = float(t[-1])
    return {"fuel_cost": fuel, "mean_u1_squared": fuel / tf, "path_length_m": length, "distance_cost": length / tf}
