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
    out = a[:1] * b  # value a·b and gradient a ∇b ...
    out[1:] += a[1:] * b[:1]  # ... + b ∇a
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


def time_derivatives(p, lam):
    """Jets of the time derivatives 0..4 (1+n, 5, ...) from plain τ-derivative jets ``p``
    (1+n, 5, ...) and ``λ, λ′, λ″, λ‴`` (1+n, 4, ...) by the closed forms of eq. 5.16–5.18 and
    the 4th order (the tests derive them independently by applying ``d/dt = λ d/dτ`` to
    truncated Taylor series)."""
    l0, l1, l2, l3 = (lam[:, k] for k in range(4))
    x1, x2, x3, x4 = (p[:, k] for k in range(1, 5))
    a, b = mul(l0, l0), mul(l0, l1)  # λ², λλ′
    c, d, e, f = mul(a, l0), mul(a, l1), mul(a, l2), mul(b, l1)  # λ³, λ²λ′, λ²λ″, λλ′²
    g, h, i, j = mul(a, a), mul(c, l1), mul(b, b), mul(c, l2)  # λ⁴, λ³λ′, λ²λ′², λ³λ″
    k, m, q = mul(f, l1), mul(d, l2), mul(c, l3)  # λλ′³, λ²λ′λ″, λ³λ‴
    return np.stack([
        p[:, 0],
        mul(l0, x1),
        mul(a, x2) + mul(b, x1),
        mul(c, x3) + 3.0 * mul(d, x2) + mul(e + f, x1),
        mul(g, x4) + 6.0 * mul(h, x3) + mul(7.0 * i + 4.0 * j, x2) + mul(k + 4.0 * m + q, x1),
    ], axis=1)
