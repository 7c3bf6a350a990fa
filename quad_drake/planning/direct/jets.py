"""Forward-mode derivatives ("jets") and truncated Taylor series for the direct method.

A *jet* is an array whose leading axis holds a value and its gradient: ``a[0]`` is the value,
``a[1:]`` the derivatives with respect to the ``n`` free variables (shape ``(1 + n, ...)``).
The direct method's chain ``free variables → polynomial coefficients → λ series → time
derivatives`` (eq. 5.15–5.18) is a few dozen such products per evaluation; carrying the gradient
alongside (vectorised over the nodes) gives the exact Jacobian at about twice the cost of the
value, where finite differences would cost ``n + 1`` evaluations.

A *series* is a stack of normalised Taylor coefficients ``f_k = f^(k)/k!`` along axis 1 of a jet:
shape ``(1 + n, K, ...)``.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np


def constant(value, n: int) -> np.ndarray:
    """A jet of ``value`` with a zero gradient in ``n`` variables."""
    value = np.asarray(value, dtype=float)
    out = np.zeros((1 + n,) + value.shape)
    out[0] = value
    return out


def mul(a, b):
    """Product of two jets (broadcasting over the trailing axes)."""
    out = a[:1] * b + a * b[:1]
    out[0] = a[0] * b[0]
    return out


def reciprocal(a):
    inv = 1.0 / a[0]
    out = -a * (inv * inv)
    out[0] = inv
    return out


def div(a, b):
    return mul(a, reciprocal(b))


def sqrt(a):
    root = np.sqrt(a[0])
    out = a * (0.5 / root)
    out[0] = root
    return out


def square(a):
    out = 2.0 * a[0] * a
    out[0] = a[0] * a[0]
    return out


def floor(a, minimum: float):
    """``max(a, minimum)`` keeping the gradient (keeps trial points of the optimiser finite)."""
    out = a.copy()
    out[0] = np.maximum(a[0], minimum)
    return out


# -- truncated series of jets ----------------------------------------------------------------
def to_series(derivatives, axis: int = 1):
    """τ-derivatives along ``axis`` → normalised Taylor coefficients ``f^(k)/k!``."""
    d = np.asarray(derivatives, dtype=float)
    shape = [1] * d.ndim
    shape[axis] = d.shape[axis]
    fact = np.array([math.factorial(k) for k in range(d.shape[axis])], dtype=float).reshape(shape)
    return d / fact


def from_series(series, axis: int = 1):
    s = np.asarray(series)
    shape = [1] * s.ndim
    shape[axis] = s.shape[axis]
    fact = np.array([math.factorial(k) for k in range(s.shape[axis])], dtype=float).reshape(shape)
    return s * fact


@lru_cache(maxsize=None)
def _pairs(order, na, nb):
    """Index pairs (i, k − i) of the Cauchy product, grouped by k, and each group's start."""
    i_idx, j_idx, starts = [], [], []
    for k in range(order):
        starts.append(len(i_idx))
        for i in range(k + 1):
            if i < na and k - i < nb:
                i_idx.append(i)
                j_idx.append(k - i)
    return np.array(i_idx), np.array(j_idx), np.array(starts)


def series_mul(a, b, order: int):
    """First ``order`` Taylor coefficients of the product of two jet series (one vectorised
    product over all index pairs of the Cauchy product)."""
    i_idx, j_idx, starts = _pairs(order, a.shape[1], b.shape[1])
    return np.add.reduceat(mul(a[:, i_idx], b[:, j_idx]), starts, axis=1)


def series_sqrt(s):
    order = s.shape[1]
    r = np.zeros_like(s)
    r[:, 0] = sqrt(s[:, 0])
    half_inv = reciprocal(2.0 * r[:, 0])
    for k in range(1, order):
        acc = s[:, k].copy()
        for i in range(1, k):
            acc -= mul(r[:, i], r[:, k - i])
        r[:, k] = mul(acc, half_inv)
    return r


def series_div(a, b):
    order = a.shape[1]
    shape = np.broadcast_shapes(a.shape, b.shape)
    q = np.zeros(shape)
    inv = reciprocal(b[:, 0])
    for k in range(order):
        acc = np.broadcast_to(a[:, k], shape[:1] + shape[2:]).copy()
        for i in range(1, k + 1):
            acc -= mul(b[:, i], q[:, k - i])
        q[:, k] = mul(acc, inv)
    return q


def series_derivative(f):
    k = np.arange(1, f.shape[1], dtype=float).reshape((1, -1) + (1,) * (f.ndim - 2))
    return f[:, 1:] * k


def time_series(p_series, lam_series, order: int = 4):
    """Time derivatives ``0..order`` from τ-series by ``d/dt = λ d/dτ`` (eq. 5.16–5.18).

    ``p_series`` (1+n, order+1, ...) and ``lam_series`` (1+n, order, ...) are jet series at the
    same points; returns the jets (1+n, order+1, ...) of ``P, Ṗ, P̈, …`` (plain derivatives,
    not normalised).
    """
    f = p_series
    out = [f[:, 0]]
    for _ in range(order):
        f = series_mul(lam_series, series_derivative(f), f.shape[1] - 1)
        out.append(f[:, 0])
    return np.stack(out, axis=1)
