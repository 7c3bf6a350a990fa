"""A planned reference: flat outputs as basis polynomials in time → states and inputs at any time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quad_drake.flatness import flat_to_state_input
from quad_drake.jit import compiled
from quad_drake.planning.bases import basis_by_column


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

    def kernel_arguments(self, t) -> tuple:
        """The arguments of :func:`flat_outputs` but the output, at times ``t`` (N,) (outside
        ``[0, duration]``: at the nearer end)."""
        inside = np.clip(t, 0.0, self.duration)
        return (*self.basis.kernel_arguments(inside, self.duration, 4),
                np.ascontiguousarray(self.coefficients, dtype=float))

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


def _flat_outputs(kind, scaled, argument, factors, coefficients, sigma):
    """``sigma[d, j, n]`` (5, 4, N) = the d-th time derivative of flat output ``j`` at point
    ``n``: ``Σ_k Γ_k^(d) a[k, j]``, the basis columns (:func:`~quad_drake.planning.bases.basis_by_column`
    of ``(kind, scaled, argument, factors)``) times the coefficients ``a`` (M+1, 4) (one per flat
    output): :meth:`Reference.flat`'s product for the compiled dense check
    (:mod:`~quad_drake.planning.feasibility`), without the basis matrices, the product and its
    transposed copy; summed in ``k`` order by fused multiply-adds, as OpenBLAS does (the same
    numbers as numpy's ``@`` here but in its odd last rows, which differ by rounding: the dense
    check's samples are always these, whatever was sampled before)."""
    n_k, n_d, n_p = coefficients.shape[0], factors.size, argument.size
    columns = basis_by_column(kind, scaled, argument, factors, np.zeros((n_k, n_d, n_p)))
    for d in range(n_d):
        for j in range(coefficients.shape[1]):
            out = sigma[d, j]
            out[:] = 0.0
            for k in range(n_k):
                a, column = coefficients[k, j], columns[k, d]
                for n in range(n_p):  # over the points: contiguous, vectorised
                    out[n] += column[n] * a
    return sigma


flat_outputs = compiled(_flat_outputs, fused_multiply_add=True)
