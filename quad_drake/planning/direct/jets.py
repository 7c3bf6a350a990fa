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

from quad_drake.jit import compiled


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
    truncated Taylor series). The trailing axes broadcast; one compiled pass over them
    (:func:`_time_derivative_columns`)."""
    p, lam = np.asarray(p, dtype=float), np.asarray(lam, dtype=float)
    jet = max(p.shape[0], lam.shape[0])
    trailing = np.broadcast_shapes(p.shape[2:], lam.shape[2:])
    columns = [np.ascontiguousarray(np.broadcast_to(a, (jet, a.shape[1]) + trailing)).reshape(jet, a.shape[1], -1)
               for a in (p, lam)]
    out = np.empty((jet, 5, columns[0].shape[2]))
    _columns(*columns, out)
    return out.reshape((jet, 5) + trailing)


_LAMBDA_PRODUCTS = ((4, 0, 0), (5, 0, 1),  # λ², λλ′
                    (6, 4, 0), (7, 4, 1), (8, 4, 2), (9, 5, 1),  # λ³, λ²λ′, λ²λ″, λλ′²
                    (10, 4, 4), (11, 6, 1), (12, 5, 5), (13, 6, 2),  # λ⁴, λ³λ′, λ²λ′², λ³λ″
                    (14, 9, 1), (15, 7, 2), (16, 6, 3))  # λλ′³, λ²λ′λ″, λ³λ‴
"""``(row, left, right)``: row = left · right of the table of λ jets (rows 0–3: λ … λ‴)."""
_ORDER_PRODUCTS = ((0, 1), (4, 2), (5, 1), (6, 3), (7, 2), (17, 1), (10, 4), (11, 3), (18, 2), (19, 1))
"""``(row of the λ table, τ-derivative order)`` of the ten products the closed forms sum."""


def _time_derivative_columns(p, lam, out):
    """:func:`time_derivatives` column by column: ``p`` (1+n, 5, M), ``lam`` (1+n, 4, M) into
    ``out`` (1+n, 5, M), with the products of :func:`mul` (``a b`` and ``a ∇b + b ∇a``) and the
    sums in the order of the closed forms::

        x′ = λ x₁,   x″ = λ² x₂ + λλ′ x₁,   x‴ = λ³ x₃ + 3 λ²λ′ x₂ + (λ²λ″ + λλ′²) x₁,
        x⁗ = λ⁴ x₄ + 6 λ³λ′ x₃ + (7 λ²λ′² + 4 λ³λ″) x₂ + (λλ′³ + 4 λ²λ′λ″ + λ³λ‴) x₁
    """
    n, m = p.shape[0], p.shape[2]
    table = np.empty((20, n))
    t = np.empty((10, n))
    for col in range(m):
        for r in range(4):
            for v in range(n):
                table[r, v] = lam[v, r, col]
        for row, a, b in _LAMBDA_PRODUCTS:
            table[row, 0] = table[a, 0] * table[b, 0]
            for v in range(1, n):
                table[row, v] = table[a, 0] * table[b, v] + table[a, v] * table[b, 0]
        for v in range(n):
            table[17, v] = table[8, v] + table[9, v]
            table[18, v] = 7.0 * table[12, v] + 4.0 * table[13, v]
            table[19, v] = table[14, v] + 4.0 * table[15, v] + table[16, v]
        for r, (a, order) in enumerate(_ORDER_PRODUCTS):
            x0 = p[0, order, col]
            t[r, 0] = table[a, 0] * x0
            for v in range(1, n):
                t[r, v] = table[a, 0] * p[v, order, col] + table[a, v] * x0
        for v in range(n):
            out[v, 0, col] = p[v, 0, col]
            out[v, 1, col] = t[0, v]
            out[v, 2, col] = t[1, v] + t[2, v]
            out[v, 3, col] = t[3, v] + 3.0 * t[4, v] + t[5, v]
            out[v, 4, col] = t[6, v] + 6.0 * t[7, v] + t[8, v] + t[9, v]
    return out


_columns = compiled(_time_derivative_columns)
