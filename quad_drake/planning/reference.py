"""A planned reference: flat outputs as basis polynomials in time → states and inputs at any time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quad_drake.flatness import flat_to_state_input


@dataclass(frozen=True)
class Reference:
    """Flat outputs ``(x, y, z, psi)`` = ``basis(t) @ coefficients`` on ``[0, duration]``.

    ``coefficients`` has shape ``(M+1, 4)``. Before 0 the reference is its start; after
    ``duration`` it hovers at its end position and yaw (all derivatives zero).
    States and inputs come from the flat map (section 3.3), so they are mutually consistent:
    integrating eq. 2.31 from ``states(0)`` with ``inputs(t)`` reproduces ``states(t)``.
    """

    basis: object
    coefficients: np.ndarray
    duration: float

    def flat(self, t) -> np.ndarray:
        """Flat derivatives (5, 4, N) at times ``t`` (s, within or outside ``[0, duration]``)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        inside = np.clip(t, 0.0, self.duration)
        matrices = self.basis.matrices(inside, self.duration, 4)  # (5, N, M+1)
        sigma = (matrices @ self.coefficients).transpose(0, 2, 1)  # a matmul: einsum is 10x slower here
        after = t > self.duration
        if after.any():
            sigma[1:, :, after] = 0.0
        return sigma

    def states_inputs(self, t) -> tuple[np.ndarray, np.ndarray]:
        """States (N, 12) and inputs (N, 4) at times ``t`` (orders of docs/conventions.md)."""
        return flat_to_state_input(self.flat(t))

    def dense_parameters(self, min_points: int, max_spacing_s: float, max_points: int,
                         from_time: float = 0.0) -> np.ndarray:
        """A uniform time grid for the dense check over ``[from_time, duration]``: at least
        ``min_points``, at most ``max_spacing_s`` apart (up to ``max_points``)."""
        start = min(max(float(from_time), 0.0), self.duration)
        count = min(max(min_points, int(np.ceil((self.duration - start) / max_spacing_s)) + 1), max_points)
        return np.linspace(start, self.duration, count)

    def samples_at(self, t):
        """``(t, x, u)`` at times ``t`` (this reference's parameter is time)."""
        t = np.asarray(t, dtype=float)
        return (t, *self.states_inputs(t))

    def sample(self, n: int = 501) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t, x, u)`` on a uniform grid of ``n`` points from 0 to ``duration``."""
        t = np.linspace(0.0, self.duration, n)
        x, u = self.states_inputs(t)
        return t, x, u
