"""LQR trajectory follower (section 4.2.1): ``u = u_ref − K (x − x_ref)``, eq. 4.7."""

from __future__ import annotations

import numpy as np
from pydrake.systems.controllers import LinearQuadraticRegulator
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from quad_drake.dynamics.linear import hover_linearization
from quad_drake.leaf_systems import WithoutContinuousState
from quad_drake.names import DEFAULT_WEIGHTS, WEIGHT_SETS
from quad_drake.schema import show_value
from quad_drake.vehicle import DRAGANFLYER_V, Vehicle

THESIS_Q = np.diag([1e-5, 1e-5, 1e-4, 1e-5, 1e-5, 1e-4, 1e-3, 1e-3, 1e-3, 1e-5, 1e-5, 1e-5])
"""State weight of eq. 4.8–4.9."""
THESIS_R = np.diag([1e-5, 1e8, 1e8, 1e8])
"""Input weight of eq. 4.10."""

WEIGHTS = {
    "thesis": (THESIS_Q, THESIS_R),
    "identity": (np.eye(12), np.eye(4)),
}
"""Named LQR weight sets ``(Q, R)`` on the control model's own states and inputs (docs/decisions.md,
LQR); their names are :data:`quad_drake.names.WEIGHT_SETS`."""
assert tuple(WEIGHTS) == WEIGHT_SETS


def check_gain(K) -> np.ndarray:
    """``K`` as a 4×12 array of finite numbers, else a one-line ``ValueError`` naming ``K``."""
    try:
        gain = np.array(K, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"K must be a 4×12 matrix of numbers, got {show_value(K)}") from None
    if gain.shape != (4, 12) or not np.all(np.isfinite(gain)):
        raise ValueError(f"K must be a 4×12 matrix of finite numbers, got shape {gain.shape}")
    return gain


def weight_matrices(weights: str) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, R)`` of a named weight set; raises ``ValueError`` naming the known sets."""
    try:
        return WEIGHTS[weights]
    except KeyError:
        raise ValueError(f"unknown LQR weights {weights!r}; known: {', '.join(WEIGHTS)}") from None


def lqr_gain(vehicle: Vehicle = DRAGANFLYER_V, weights: str = DEFAULT_WEIGHTS) -> np.ndarray:
    """K (4×12) from Drake's ``LinearQuadraticRegulator`` on the hover linearisation (eq. 4.3–4.4);
    the weights default as everywhere (:data:`~quad_drake.names.DEFAULT_WEIGHTS`)."""
    Q, R = weight_matrices(weights)
    lin = hover_linearization(vehicle)
    K, _ = LinearQuadraticRegulator(lin.A, lin.B, Q, R)
    return np.asarray(K)


@TemplateSystem.define("LqrTracker_")
def LqrTracker_(T):
    class Impl(LeafSystem_[T]):
        """``u = u_ref − K (x − x_ref)`` (eq. 4.7) with a fixed gain K (4×12).

        Inputs ``x`` (12, measured state), ``x_ref`` (12), ``u_ref`` (4); output ``u`` (4).
        Reference ports are inputs so a trajectory generator can drive them; for regulation feed
        constants (see :func:`quad_drake.diagrams.lqr_tracking.build_lqr_diagram`).
        """

        def _construct(self, K, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.K = check_gain(K)
            self._x = self.DeclareVectorInputPort("x", 12)
            self._x_ref = self.DeclareVectorInputPort("x_ref", 12)
            self._u_ref = self.DeclareVectorInputPort("u_ref", 4)
            # u changes only with the inputs: between samples a held reference and measurement
            # leave it cached through the integrator's stages.
            self.DeclareVectorOutputPort("u", 4, self._calc_u, prerequisites_of_calc={self.all_input_ports_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.K, converter=converter)

        DoCalcTimeDerivatives = WithoutContinuousState.DoCalcTimeDerivatives  # no state: see the mixin

        def _calc_u(self, context, output):
            x = self._x.Eval(context)
            x_ref = self._x_ref.Eval(context)
            u_ref = self._u_ref.Eval(context)
            with np.errstate(invalid="ignore"):  # Drake's symbolic sparsity probe, not a NaN
                output.SetFromVector(u_ref - self.K @ (x - x_ref))

    return Impl


LqrTracker = LqrTracker_[None]
"""Default (double) instantiation of :func:`LqrTracker_`."""
