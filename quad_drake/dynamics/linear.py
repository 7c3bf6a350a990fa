"""Linear analysis of the control model (sections 2.2–2.3): Drake ``Linearize`` at any operating point.

The thesis's printed A and B (eq. 2.39, 2.42–2.43) have entries in the wrong columns and hover at
``u1 = mg``; here A and B come from Drake's AutoDiff linearisation of eq. 2.31, hover is
``u1 = g``, and C selects the flat outputs ``(x, y, z, psi)`` (eq. 2.41 corrected: column 9).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.primitives import FirstOrderTaylorApproximation

from quad_drake.dynamics.control_model import ControlModel
from quad_drake.vehicle import DRAGANFLYER_V, G, Vehicle

OUTPUT_MATRIX = np.zeros((4, 12))
OUTPUT_MATRIX[[0, 1, 2, 3], [0, 1, 2, 8]] = 1.0
"""C of eq. 2.40–2.41 (corrected): y = (x, y, z, psi)."""


@dataclass(frozen=True)
class Linearization:
    """A linearisation ``xdot = A x + B u``, ``y = C x + D u`` of the control model."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    u0: np.ndarray

    @property
    def statespace(self):
        """The same system as a python-control ``StateSpace``."""
        import control  # on first use: importing python-control costs seconds (scipy.signal)

        return control.ss(self.A, self.B, self.C, self.D)

    @property
    def controllability_rank(self) -> int:
        """Rank of ``[B, AB, …, A^11 B]`` (eq. 2.44)."""
        import control

        return int(np.linalg.matrix_rank(control.ctrb(self.A, self.B)))

    @property
    def eigenvalues(self) -> np.ndarray:
        """Open-loop eigenvalues of A (section 2.3.2: twelve at the origin at hover)."""
        return np.linalg.eigvals(self.A)


def linearize(x0, u0, vehicle: Vehicle = DRAGANFLYER_V) -> Linearization:
    """Linearise eq. 2.31 about state ``x0`` (12) and input ``u0`` (4).

    Uses Drake's ``FirstOrderTaylorApproximation`` (AutoDiff through the plant), which, unlike
    ``Linearize``, accepts points that are not equilibria (tilted attitudes, eq. 4.12).
    """
    plant = ControlModel(vehicle=vehicle)
    context = plant.CreateDefaultContext()
    context.SetContinuousState(np.asarray(x0, dtype=float))
    plant.GetInputPort("u").FixValue(context, np.asarray(u0, dtype=float))
    plant.GetInputPort("wind").FixValue(context, np.zeros(3))
    lin = FirstOrderTaylorApproximation(
        plant,
        context,
        input_port_index=plant.GetInputPort("u").get_index(),
        output_port_index=plant.GetOutputPort("x").get_index(),
    )
    A, B = np.array(lin.A()), np.array(lin.B())
    return Linearization(A, B, OUTPUT_MATRIX.copy(), np.zeros((4, 4)), np.array(x0, float), np.array(u0, float))


def hover_linearization(vehicle: Vehicle = DRAGANFLYER_V, u1: float = G) -> Linearization:
    """Linearisation about hover (level, ``u1 = g`` unless given), eq. 2.42–2.43 corrected."""
    return linearize(np.zeros(12), [u1, 0.0, 0.0, 0.0], vehicle)
