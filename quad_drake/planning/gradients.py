"""Gradient study (section 4.4): the planner's cost and constraint gradients three ways.

(a) **analytic** — the hand-derived chain rule the planner uses (flat-map Jacobian × basis
    derivatives, section 4.4.1);
(b) **AutoDiffXd** — Drake's forward-mode automatic differentiation pushed through the *same*
    value computations (basis, flat map, constraint rows), the counterpart of the thesis's MATLAB
    AD (section 4.4.2);
(c) **finite differences** — central differences of the values alone.

Drake's symbolic route (d) is not used by the planner and is not timed. Each route returns the
gradient of ``[cost, constraint rows]`` with respect to the 4(M+1) coefficients; the study reports
their agreement and the time per gradient evaluation beside the thesis's 0.0058 s (analytic) and
0.1618 s (MATLAB AD).
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from quad_drake.flatness import flat_to_state_input

THESIS_ANALYTIC_S = 0.0058
THESIS_AD_S = 0.1618


def values(planner, a) -> np.ndarray:
    """``[cost, node rows]`` of the planner's program at coefficients ``a`` (floats or AutoDiffXd),
    from the value formulas only (no hand-written derivatives)."""
    ev, opts = planner.evaluator, planner.options
    A = np.asarray(a).reshape(planner.n_coef, 4)
    v = (planner._quad_velocity / ev.duration) @ A[:, :3]  # (Q, 3)
    weights = np.asarray(opts.weights)
    speed = np.sqrt((v * v * weights).sum(axis=1) + opts.speed_smoothing**2)
    cost = planner._quad_weights @ speed
    x, u = flat_to_state_input((ev.B @ A).transpose(0, 2, 1), pitch_beyond_90=True)
    rows = [x[0, 9:11] - planner.problem.start[9:11]]
    rows += [(x if which == "x" else u)[:, index] for which, index, _, _ in planner._bounded]
    rows += [c.evaluate(x, u).ravel() for c in planner._general]
    if planner._obstacles:
        positions = np.zeros((len(planner._obstacle_B0), 12), dtype=A.dtype)
        positions[:, :3] = planner._obstacle_B0 @ A[:, :3]
        rows += [c.evaluate(positions, None).ravel() for c in planner._obstacles]
    return np.concatenate([[cost], *rows])


def analytic_gradient(planner, a) -> np.ndarray:
    """(a): the planner's own hand-derived Jacobian of ``[cost, rows]``."""
    planner.evaluator._key = None  # no cache: time a full evaluation
    _, cost_grad = planner._cost(a)
    _, jac = planner._node_constraints(a)
    return np.vstack([cost_grad, jac])


def autodiff_gradient(planner, a) -> np.ndarray:
    """(b): Drake AutoDiffXd through :func:`values`."""
    a_ad = InitializeAutoDiff(np.asarray(a, float), np.eye(len(a)))[:, 0]
    return ExtractGradient(values(planner, a_ad))


def finite_difference_gradient(planner, a, step=1e-6) -> np.ndarray:
    """(c): central differences of :func:`values`."""
    a = np.asarray(a, float)
    columns = []
    for i in range(len(a)):
        e = np.zeros_like(a)
        e[i] = step
        columns.append((values(planner, a + e) - values(planner, a - e)) / (2 * step))
    return np.column_stack(columns)


@dataclass
class GradientStudy:
    """Agreement (max abs difference from the analytic Jacobian) and median time per gradient."""

    rows: int
    variables: int
    time_s: dict
    max_difference: dict
    value_check: float


def study(planner, a, repeats: int = 20) -> GradientStudy:
    """Compare the three routes at coefficients ``a``; ``value_check`` compares :func:`values`
    with the planner's own values (they must be the same function)."""
    routes = {"analytic": analytic_gradient, "autodiff": autodiff_gradient,
              "finite_difference": finite_difference_gradient}
    jacobians, times = {}, {}
    for name, route in routes.items():
        samples = []
        for _ in range(repeats if name != "finite_difference" else max(3, repeats // 5)):
            start = time.perf_counter()
            jacobians[name] = route(planner, a)
            samples.append(time.perf_counter() - start)
        times[name] = statistics.median(samples)
    planner.evaluator._key = None
    own = np.concatenate([planner._cost(a)[0], planner._node_constraints(a)[0]])
    reference = jacobians["analytic"]
    differences = {name: float(np.abs(jac - reference).max()) for name, jac in jacobians.items() if name != "analytic"}
    return GradientStudy(rows=reference.shape[0], variables=reference.shape[1], time_s=times,
                         max_difference=differences,
                         value_check=float(np.abs(ExtractValue(values(planner, a)).ravel() - own).max()))
