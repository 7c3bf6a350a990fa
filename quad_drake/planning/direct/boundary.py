"""Analytic boundary conditions of Taranenko's direct method (thesis sections 5.2–5.3; docs/conventions.md).

Virtual argument and basis
--------------------------
Each flat output is a polynomial of the virtual argument ``τ ∈ [0, τ_f]`` (eq. 5.3), written in the
thesis's basis (eq. 5.20–5.22, 5.48)::

    P(τ) = Σ_{k=0}^{M} a_k φ_k(τ),        φ_k(τ) = τ^k / max(1, k(k−1))

i.e. ``φ = 1, τ, τ²/2, τ³/6, τ⁴/12, τ⁵/20, τ⁶/30, τ⁷/42, …``. Its ``d``-th τ-derivative is
``φ_k^{(d)}(τ) = k!/(k−d)! / max(1, k(k−1)) · τ^{k−d}`` (zero for ``d > k``). For ``k ≤ 3`` the basis
coincides with the Taylor basis ``τ^k/k!``, so ``φ_k^{(d)}(0) = δ_{kd}`` for ``d ≤ 3``, which is what
makes ``a_0..a_3`` equal the start value and its first three derivatives (eq. 5.32–5.35). The
closed forms of eq. 5.23 and 5.36–5.39 hold for this basis only (docs/conventions.md). Derivatives here
(``′``) are with respect to ``τ``; the time derivatives follow from the speed factor
``λ = dτ/dt`` (eq. 5.16–5.18), which a later step (the planner) handles.

Boundary conditions
-------------------
``start`` and ``end`` are ``(P, P′, P″, P‴)`` at ``τ = 0`` and ``τ = τ_f`` (arrays (4,) or
(4, n_outputs)). With ``D_d = P_f^{(d)} − Σ_{j≤3} a_j φ_j^{(d)}(τ_f)`` the residual the start
coefficients leave at the end, the remaining coefficients are, with ``h = τ_f``:

* order 7 (eq. 5.32–5.39 corrected, 8 conditions, value to jerk at both ends)::

      a_0..a_3 = P_0, P_0′, P_0″, P_0‴
      a_4 =    420 D_0/h⁴ −  180 D_1/h³ +  30 D_2/h² −  2 D_3/h
      a_5 = −1680 D_0/h⁵ +  780 D_1/h⁴ − 140 D_2/h³ + 10 D_3/h²
      a_6 =   2100 D_0/h⁶ − 1020 D_1/h⁵ + 195 D_2/h⁴ − 15 D_3/h³
      a_7 =  −840 D_0/h⁷ +  420 D_1/h⁶ −  84 D_2/h⁵ +  7 D_3/h⁴

  Expanding the ``D_d`` gives exactly the thesis's printed structure, e.g. eq. 5.39 as corrected in
  docs/conventions.md: ``a_7 = 7(P_f‴ + P_0‴)/h⁴ − 84(P_f″ − P_0″)/h⁵ + 420(P_f′ + P_0′)/h⁶
  − 840(P_f − P_0)/h⁷``.
* order 5 (eq. 5.23, the thesis's 5th-order case, 6 conditions: value, 1st, 2nd at both ends; the
  jerks are then *not* free — ``start[3]``/``end[3]``, if given, are ignored)::

      a_0..a_2 = P_0, P_0′, P_0″
      a_3 =   60 D_0/h³ − 24 D_1/h² +  3 D_2/h
      a_4 = −180 D_0/h⁴ + 84 D_1/h³ − 12 D_2/h²
      a_5 =  120 D_0/h⁵ − 60 D_1/h⁴ + 10 D_2/h³

  (here ``D_d`` uses ``j ≤ 2``).
* order > 7 (or order 6): the coefficients above the minimal order (``a_8..a_M``, or ``a_6``) are
  free parameters (``free``, default zeros). Their basis functions vanish at ``τ = 0`` up to the
  3rd derivative (the 5th for ``a_6``), so only the end residual changes (their contribution at
  ``τ_f`` is subtracted from ``end``) and all boundary conditions still hold.

The free variables of the method are then ``τ_f``, the unconstrained jerks ``P_0‴, P_f‴`` and any
free boundary values / higher coefficients (section 5.3).

:func:`boundary_system` builds the same conditions as a linear system ``M a = b`` numerically from
:func:`basis_matrices` — the independent route the tests compare against.

Rest-to-rest ends (eq. 5.30–5.31)
---------------------------------
A hovering vehicle at rest at ``t_0``/``t_f`` has ``V = 0`` there, so ``λ = V/|P′|`` is singular
in eq. 5.26–5.29. The thesis instead fixes ``P′ = P″ = 0`` at the ends in *both* domains
(``x′ = ẋ = 0``, ``x″ = ẍ = 0``), so ``λ_0 = λ_f = 0`` (``V = 0``) and its boundary values are
never needed; :func:`rest_state` builds such a boundary state (the jerk stays free). Between the
ends ``V`` and ``|P′|`` must be non-zero — a zero speed *during* flight (section 8.4) is for the
planner to detect and report.

Speed polynomial (eq. 5.9, 5.48)
--------------------------------
The speed is a separate polynomial of ``τ`` in the same basis, ``V(τ) = Σ a_k φ_k(τ)``.
:func:`speed_coefficients` meets ``V(0) = v0``, ``V(τ_f) = vf``, ``V′(0) = dv0``,
``V′(τ_f) = dvf`` (``′`` = d/dτ; from the time domain ``V′ = V̇ / λ``) analytically::

    a_0 = v0,  a_1 = dv0,  a_2 = 6 R_0/h² − 2 R_1/h,  a_3 = 6 R_1/h² − 12 R_0/h³

with ``R_0 = vf − v0 − dv0 h − Σ_{k≥4} f_k φ_k(h)``, ``R_1 = dvf − dv0 − Σ_{k≥4} f_k φ_k′(h)``
and ``a_4, a_5, … = free`` (``f_k``). Two free coefficients give the thesis's 5th-order speed
polynomial of eq. 5.48 (order ``M − 2`` of a 7th-order path, eq. 5.9). Rest-to-rest: ``v0 = vf = 0``.
Evaluate it with :func:`evaluate`.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

__all__ = [
    "basis_weight",
    "basis_matrices",
    "evaluate",
    "boundary_coefficients",
    "boundary_system",
    "speed_coefficients",
    "rest_state",
    "n_conditions",
]

# Closed-form inverses (exact rationals, derived for the basis τ^k / max(1, k(k−1))):
# a_{m+i} = Σ_d _INV[i][d] · D_d / h^{m+i−d}, m = number of start coefficients.
_INV7 = np.array(
    [
        [420.0, -180.0, 30.0, -2.0],
        [-1680.0, 780.0, -140.0, 10.0],
        [2100.0, -1020.0, 195.0, -15.0],
        [-840.0, 420.0, -84.0, 7.0],
    ]
)
_INV5 = np.array(
    [
        [60.0, -24.0, 3.0],
        [-180.0, 84.0, -12.0],
        [120.0, -60.0, 10.0],
    ]
)


def basis_weight(k: int) -> float:
    """``1 / max(1, k(k−1))``: the weight of ``τ^k`` in the thesis's basis function ``φ_k``."""
    return 1.0 / max(1, k * (k - 1))


def _check_order(order, minimum: int = 5) -> int:
    if isinstance(order, bool) or not isinstance(order, Integral):
        raise ValueError(f"order must be an integer, got {order!r}")
    order = int(order)
    if order < minimum:
        raise ValueError(f"order must be >= {minimum}, got {order}")
    return order


def _check_tau_f(tau_f) -> float:
    if isinstance(tau_f, bool) or not isinstance(tau_f, (Real, np.floating, np.integer)):
        arr = np.asarray(tau_f)
        if arr.ndim != 0 or not np.issubdtype(arr.dtype, np.number):
            raise ValueError(f"tau_f must be a real scalar, got {tau_f!r}")
        tau_f = arr.item()
    tau_f = float(tau_f)
    if not math.isfinite(tau_f) or tau_f <= 0.0:
        raise ValueError(f"tau_f must be finite and > 0, got {tau_f}")
    return tau_f


def _check_derivatives(derivatives) -> int:
    if isinstance(derivatives, bool) or not isinstance(derivatives, Integral) or derivatives < 0:
        raise ValueError(f"derivatives must be a non-negative integer, got {derivatives!r}")
    return int(derivatives)


def n_conditions(order: int) -> int:
    """Conditions per end met analytically: 4 (value to jerk) for order ≥ 7, else 3 (to 2nd)."""
    return 4 if _check_order(order) >= 7 else 3


def basis_matrices(tau, order: int, derivatives: int = 4) -> np.ndarray:
    """``B[d, i, k] = d^d φ_k / dτ^d`` at ``tau[i]``, shape ``(derivatives+1, N, order+1)``.

    ``φ_k = τ^k / max(1, k(k−1))``; ``tau`` may be a scalar (N = 1) or a 1-D array, any real values.
    """
    order = _check_order(order, minimum=0)
    derivatives = _check_derivatives(derivatives)
    t = np.asarray(tau, dtype=float)
    if t.ndim > 1:
        raise ValueError(f"tau must be a scalar or a 1-D array, got shape {t.shape}")
    t = np.atleast_1d(t)
    if not np.all(np.isfinite(t)):
        raise ValueError("tau must be finite")
    n = t.size
    B = np.zeros((derivatives + 1, n, order + 1))
    # powers τ^p for p = 0..order
    powers = np.ones((order + 1, n))
    for p in range(1, order + 1):
        powers[p] = powers[p - 1] * t
    for k in range(order + 1):
        w = basis_weight(k)
        for d in range(min(derivatives, k) + 1):
            B[d, :, k] = w * (math.factorial(k) / math.factorial(k - d)) * powers[k - d]
    return B


def _check_coefficients(coefficients) -> np.ndarray:
    c = np.asarray(coefficients, dtype=float)
    if c.ndim not in (1, 2) or c.shape[0] < 1:
        raise ValueError(
            f"coefficients must have shape (order+1,) or (order+1, n), got {np.shape(coefficients)}"
        )
    if not np.all(np.isfinite(c)):
        raise ValueError("coefficients must be finite")
    return c


def evaluate(coefficients, tau, derivatives: int = 4) -> np.ndarray:
    """τ-derivatives ``d^d P / dτ^d`` for ``d = 0..derivatives`` at ``tau``.

    ``coefficients``: (order+1,) or (order+1, n) in the basis ``φ_k``. Returns
    ``(derivatives+1, N)`` or ``(derivatives+1, N, n)`` (``N`` = number of ``tau`` values; a
    scalar ``tau`` gives ``N = 1``).
    """
    c = _check_coefficients(coefficients)
    B = basis_matrices(tau, c.shape[0] - 1, derivatives)
    return B @ c


def _check_state(name: str, x, rows: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim not in (1, 2) or a.shape[0] not in rows or (a.ndim == 2 and a.shape[1] < 1):
        want = " or ".join(f"({r},) / ({r}, n)" for r in rows)
        raise ValueError(f"{name} must have shape {want}, got {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


def _free_block(free, n_free: int, tail: tuple[int, ...]) -> np.ndarray:
    shape = (n_free,) + tail
    if free is None:
        return np.zeros(shape)
    f = np.asarray(free, dtype=float)
    if n_free == 0 and f.size == 0:
        return np.zeros(shape)
    if f.shape != shape:
        raise ValueError(f"free must have shape {shape} for this order, got {f.shape}")
    if not np.all(np.isfinite(f)):
        raise ValueError("free must be finite")
    return f


def boundary_coefficients(start, end, tau_f, order: int = 7, free=None) -> np.ndarray:
    """Coefficients ``a`` (basis ``φ_k``) meeting the boundary conditions analytically.

    ``start``/``end``: ``(P, P′, P″, P‴)`` at ``τ = 0`` / ``τ = τ_f``, shape (4,) or (4, n)
    (for order 5–6 also (3,) / (3, n); the jerks are then ignored). ``free``: coefficients above
    the minimal order (``a_8..a_M`` for order ≥ 8, ``a_6`` for order 6), shape (k,) or (k, n),
    default zeros. Returns (order+1,) or (order+1, n). See the module docstring for the formulas.
    """
    order = _check_order(order)
    h = _check_tau_f(tau_f)
    m = n_conditions(order)
    rows = (4,) if m == 4 else (3, 4)
    s = _check_state("start", start, rows)
    e = _check_state("end", end, rows)
    if s.shape != e.shape:
        raise ValueError(f"start and end must have the same shape, got {s.shape} and {e.shape}")
    s, e = s[:m], e[:m]
    tail = s.shape[1:]
    n_min = 2 * m - 1  # minimal order: 7 or 5
    f = _free_block(free, order - n_min, tail)

    a = np.zeros((order + 1,) + tail)
    a[:m] = s  # φ_k^{(d)}(0) = δ_kd for k, d ≤ 3
    a[n_min + 1 :] = f
    # residual D_d at τ_f left by the start coefficients and the free ones
    known = a.copy()
    Bf = basis_matrices(h, order, m - 1)[:, 0, :]  # (m, order+1)
    D = e - np.tensordot(Bf, known, axes=(1, 0))
    inv = _INV7 if m == 4 else _INV5
    for i in range(m):
        k = m + i
        a[k] = sum(inv[i, d] * D[d] / h ** (k - d) for d in range(m))
    return a


def boundary_system(tau_f, order: int = 7, start=None, end=None):
    """The boundary conditions as a linear system ``M a = b``, built numerically from the basis.

    ``M`` (2m, order+1): rows ``φ^{(d)}(0)`` for ``d < m`` then ``φ^{(d)}(τ_f)`` for ``d < m``
    (``m`` = :func:`n_conditions`: 4 for order ≥ 7, 3 otherwise); square (8×8) for order 7,
    6×6 for order 5 (eq. 5.23). ``b = [start[:m]; end[:m]]`` if both are given, else ``None``.
    Returns ``(M, b)``.
    """
    order = _check_order(order)
    h = _check_tau_f(tau_f)
    m = n_conditions(order)
    B = basis_matrices(np.array([0.0, h]), order, m - 1)  # (m, 2, order+1)
    M = np.vstack([B[:, 0, :], B[:, 1, :]])
    if start is None and end is None:
        return M, None
    if start is None or end is None:
        raise ValueError("give both start and end, or neither")
    rows = (4,) if m == 4 else (3, 4)
    s = _check_state("start", start, rows)
    e = _check_state("end", end, rows)
    if s.shape != e.shape:
        raise ValueError(f"start and end must have the same shape, got {s.shape} and {e.shape}")
    return M, np.concatenate([s[:m], e[:m]], axis=0)


def _check_scalar(name: str, x) -> float:
    if isinstance(x, bool):
        raise ValueError(f"{name} must be a real number, got {x!r}")
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {x!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def speed_coefficients(v0, vf, dv0, dvf, tau_f, free=()) -> np.ndarray:
    """Speed polynomial ``V(τ) = Σ a_k φ_k(τ)`` (eq. 5.9, 5.48) with ``V(0) = v0``, ``V(τ_f) = vf``,
    ``V′(0) = dv0``, ``V′(τ_f) = dvf`` (``′`` = d/dτ) and ``a_4, a_5, … = free``.

    Order = 3 + len(free); ``len(free) == 2`` is the thesis's 5th-order speed polynomial.
    Returns the coefficients (order+1,); evaluate with :func:`evaluate`.
    """
    h = _check_tau_f(tau_f)
    v0, vf, dv0, dvf = (_check_scalar(n, x) for n, x in zip(("v0", "vf", "dv0", "dvf"), (v0, vf, dv0, dvf)))
    f = np.asarray(free, dtype=float).reshape(-1) if np.ndim(free) <= 1 else None
    if f is None:
        raise ValueError(f"free must be a 1-D sequence, got shape {np.shape(free)}")
    if not np.all(np.isfinite(f)):
        raise ValueError("free must be finite")
    order = 3 + f.size
    a = np.zeros(order + 1)
    a[0], a[1] = v0, dv0
    a[4:] = f
    Bf = basis_matrices(h, order, 1)[:, 0, :]  # (2, order+1)
    R0 = vf - Bf[0] @ a
    R1 = dvf - Bf[1] @ a
    a[2] = 6.0 * R0 / h**2 - 2.0 * R1 / h
    a[3] = 6.0 * R1 / h**2 - 12.0 * R0 / h**3
    return a


def rest_state(value, jerk=0.0) -> np.ndarray:
    """Boundary state at rest (eq. 5.30–5.31): ``(value, 0, 0, jerk)`` — ``P′ = P″ = 0``, so
    ``λ = 0`` at that end and its boundary values are not needed; the jerk stays free.

    ``value`` scalar or (n,) → (4,) or (4, n); ``jerk`` broadcasts to ``value``'s shape.
    """
    v = np.asarray(value, dtype=float)
    if v.ndim > 1:
        raise ValueError(f"value must be a scalar or 1-D, got shape {v.shape}")
    try:
        j = np.broadcast_to(np.asarray(jerk, dtype=float), v.shape)
    except ValueError:
        raise ValueError(f"jerk shape {np.shape(jerk)} does not match value shape {v.shape}") from None
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(j))):
        raise ValueError("value and jerk must be finite")
    z = np.zeros_like(v)
    return np.stack([v, z, z, j.copy()])
