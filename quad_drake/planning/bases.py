"""Polynomial bases for the flat outputs (thesis section 3.6, eq. 3.49–3.55).

Each flat output is ``f(t) = sum_{k=0}^{M} a_k Γ_k(τ)`` (eq. 3.49), ``M`` = the order, ``M + 1``
coefficients, with the bases

* ``monomial``  — ``Γ_k = τ^k`` (eq. 3.53);
* ``laguerre``  — ``Γ_0 = 1``, ``Γ_1 = 1 − τ``, ``(k+1) Γ_{k+1} = (2k+1−τ) Γ_k − k Γ_{k−1}`` (eq. 3.50);
* ``chebyshev`` — first kind ``Γ_k = T_k(s) = cos(k arccos s)`` with ``s = 2τ − 1 ∈ [−1, 1]`` (eq. 3.51);
* ``taylor``    — ``Γ_k = τ^k / k!`` (eq. 3.52).

Time scaling (a deliberate departure from the thesis)
-----------------------------------------------------
The thesis evaluates the bases at the raw time ``t`` in seconds. For a 25 s mission the monomial
columns then range from 1 to 25^5 ≈ 10^7 and the basis matrix has a condition number of order
10^9 (raw Chebyshev, evaluated far outside its natural interval [−1, 1], is worse still) — the
poor conditioning that section 3.6 and Fig. 3.5–3.9 discuss. Here the argument is by default the
normalised time ``τ = t / T`` on ``[0, 1]`` (``T`` = the trajectory's duration), so the conditioning
no longer depends on ``T``; ``Basis(..., scaled=False)`` keeps the thesis's raw ``τ = t`` (and
``s = t`` for Chebyshev, eq. 3.51 as printed) for the comparison study (:func:`conditioning`,
:func:`quad_drake.reports.chapter3.plot_conditioning`). Either way the span of the basis — polynomials of degree ``M`` in ``t``
— is the same; only the coordinates ``a`` (and how well the optimiser sees them) change.

Measured (M = 5, 201-point grid on [0, T], :func:`condition_table`): scaling makes every basis
independent of ``T`` and helps the monomial (2.2e7 → 3.8e3 at T = 25 s) and Chebyshev
(3.6e8 → 2.8) bases enormously. It does *not* help Laguerre or Taylor: on ``τ ∈ [0, 1]`` the
Laguerre polynomials are nearly collinear (cond 1.4e6, against 86 raw at T = 7 s — their natural
span is ``[0, ~9]`` for M = 5) and the ``1/k!`` weights shrink the high Taylor columns (1.3e5).
So the scaled Laguerre basis is evaluated at ``span · t / T`` with the best-conditioned span of
its order (:func:`laguerre_span`: 8.9 for M = 5, condition number 36).

Derivatives
-----------
:meth:`Basis.matrices` returns ``B[d, n, k] = d^d Γ_k(τ(t_n)) / dt^d`` — *time* derivatives,
including the chain-rule factor ``(1/T)^d`` (equivalently ``(2/T)^d`` on ``s`` for Chebyshev).
They come from the recurrences differentiated ``d`` times (Leibniz), which is exact to rounding:

* Laguerre:  ``(k+1) Γ_{k+1}^{(d)} = (2k+1−τ) Γ_k^{(d)} − d Γ_k^{(d−1)} − k Γ_{k−1}^{(d)}``;
* Chebyshev: ``T_{k+1}^{(d)} = 2 s T_k^{(d)} + 2 d T_k^{(d−1)} − T_{k−1}^{(d)}``;
* monomial / Taylor: closed form ``k!/(k−d)! τ^{k−d}`` and ``τ^{k−d}/(k−d)!``.

Change of basis and re-planning
-------------------------------
:func:`to_monomial` maps the coefficients to monomial coefficients in raw ``t`` (built with
``numpy.polynomial``, independently of the recurrences); :func:`refit` re-expresses the *same*
function of time restarted at ``t = shift`` with a new duration (``f_new(t') = f_old(t' + shift)``),
exactly, which the planners use to warm-start a re-plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev as _cheb
from numpy.polynomial import laguerre as _lag

from quad_drake.jit import compiled

BASES = ("monomial", "laguerre", "chebyshev", "taylor")


def _check_duration(duration) -> float:
    duration = float(duration)
    if not (np.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be a positive finite number of seconds, got {duration!r}")
    return duration


@dataclass(frozen=True)
class Basis:
    """A polynomial basis ``Γ_0 .. Γ_M`` of order ``M`` (``order``) for one flat output.

    ``scaled=True`` (default) evaluates it at ``τ = t / T``; ``scaled=False`` at the raw ``t`` (s),
    as in the thesis. Construct with :func:`make_basis` or directly (validated either way).
    """

    name: str
    order: int = 5
    scaled: bool = True

    def __post_init__(self):
        if self.name not in BASES:
            raise ValueError(f"unknown basis {self.name!r}; known bases: {', '.join(BASES)}")
        if isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer)) or self.order < 1:
            raise ValueError(f"basis order must be an integer >= 1, got {self.order!r}")
        object.__setattr__(self, "order", int(self.order))
        object.__setattr__(self, "scaled", bool(self.scaled))

    @property
    def n_coefficients(self) -> int:
        """``M + 1`` coefficients per flat output."""
        return self.order + 1

    def time_unit(self, duration) -> float:
        """The ``L`` of ``τ = t / L``: the duration when scaled (divided by the Laguerre span,
        see :func:`laguerre_span`), 1 s when raw."""
        if not self.scaled:
            return 1.0
        duration = _check_duration(duration)
        return duration / laguerre_span(self.order) if self.name == "laguerre" else duration

    def matrices(self, t, duration, max_derivative: int = 4) -> np.ndarray:
        """Basis values and time derivatives at times ``t``: shape ``(max_derivative+1, N, M+1)``.

        ``[d, n, k] = d^d Γ_k(τ(t_n)) / dt^d`` with ``τ = t / duration`` (scaled) or ``τ = t`` (raw;
        ``duration`` is then only validated). ``t`` is a scalar or a 1-D array (s).
        """
        arguments = self.kernel_arguments(t, duration, max_derivative)
        out = np.zeros((len(arguments[3]), arguments[2].size, self.order + 1))
        basis_columns(*arguments, out)
        return out

    def kernel_arguments(self, t, duration, max_derivative: int = 4) -> tuple:
        """``(kind, scaled, argument, factors)`` of :func:`basis_columns` for :meth:`matrices`."""
        max_derivative = int(max_derivative)
        if max_derivative < 0:
            raise ValueError(f"max_derivative must be >= 0, got {max_derivative}")
        t = np.asarray(t, dtype=float).reshape(-1)
        unit = self.time_unit(duration)
        if self.name == "chebyshev":
            scale = (2.0 / unit) if self.scaled else 1.0
        else:
            scale = 1.0 / unit
        return _KINDS.index(self.name), self.scaled, t / unit, scale ** np.arange(max_derivative + 1.0)

    def evaluate(self, t, duration, coefficients, max_derivative: int = 4) -> np.ndarray:
        """``f^{(d)}(t_n)`` for coefficients ``(M+1,)`` → ``(D+1, N)`` or ``(M+1, J)`` → ``(D+1, J, N)``.

        The second layout matches the flat-derivative convention of :mod:`quad_drake.flatness`.
        """
        a = np.asarray(coefficients, dtype=float)
        m = self.matrices(t, duration, max_derivative)
        if a.ndim == 1:
            return m @ a
        return (m @ a).transpose(0, 2, 1)

    @lru_cache(maxsize=None)  # noqa: B019 (bases are few and immutable)
    def argument_monomial(self) -> np.ndarray:
        """``C[j, k]``: coefficient of ``τ^j`` in ``Γ_k(τ)`` (upper triangular, from numpy.polynomial;
        read-only, computed once per basis: every re-plan's :func:`refit` needs it)."""
        n_k = self.order + 1
        c = np.zeros((n_k, n_k))
        for k in range(n_k):
            e = np.zeros(k + 1)
            e[k] = 1.0
            if self.name == "monomial":
                col = e
            elif self.name == "taylor":
                col = e / math.factorial(k)
            elif self.name == "laguerre":
                col = _lag.lag2poly(e)
            else:
                col = _cheb.cheb2poly(e)  # in s
                if self.scaled:  # s = 2τ − 1
                    col = _compose(col, -1.0, 2.0)
            c[: col.size, k] = col
        c.setflags(write=False)
        return c


def _basis_columns(kind, scaled, tau, factors, out):
    """``out[d, n, k]`` = the d-th derivative of ``Γ_k`` at ``tau[n]`` times ``factors[d]`` (the
    chain rule's ``(1/T)^d``), for the basis ``_KINDS[kind]``; ``out`` zeroed by the caller:
    :func:`_basis_by_column` laid out by derivative and point."""
    n_d, n_p, n_k = out.shape
    g = basis_by_column(kind, scaled, tau, factors, np.zeros((n_k, n_d, n_p)))
    for d in range(n_d):
        for n in range(n_p):
            for k in range(n_k):
                out[d, n, k] = g[k, d, n]
    return out


def _basis_by_column(kind, scaled, tau, factors, g):
    """``g[k, d, n]`` = the d-th derivative of ``Γ_k`` at ``tau[n]`` times ``factors[d]`` (the
    chain rule's ``(1/T)^d``), for the basis ``_KINDS[kind]``; ``g`` zeroed by the caller.
    Compiled (:func:`quad_drake.jit.compiled`): the closed forms of the monomial and Taylor
    bases, the recurrences of the module docstring for Laguerre and Chebyshev, each step over
    all the points at once (``g[k, d]`` contiguous in the points, so the loops vectorise: 2.6x
    faster than point by point on 1 441 points, the same numbers)."""
    n_k, n_d, n_p = g.shape  # derivatives w.r.t. the basis argument (τ or s), scaled at the end
    if kind <= 1:  # monomial, taylor: k!/(k-d)! τ^(k-d), τ^(k-d)/(k-d)!
        power = np.empty(n_p)
        for d in range(n_d):
            power[:] = 1.0
            for k in range(d, n_k):
                factor = 1.0
                if kind == 0:
                    for i in range(k - d + 1, k + 1):
                        factor *= i
                else:
                    for i in range(2, k - d + 1):
                        factor *= i
                    factor = 1.0 / factor
                for n in range(n_p):
                    g[k, d, n] = factor * power[n]
                    power[n] = power[n] * tau[n]
    else:  # laguerre; chebyshev (first kind) of s = 2τ − 1 (scaled) or τ
        s = 2.0 * tau - 1.0 if kind == 3 and scaled else tau
        g[0, 0, :] = 1.0
        g[1, 0, :] = 1.0 - s if kind == 2 else s
        if n_d > 1:
            g[1, 1, :] = -1.0 if kind == 2 else 1.0
        for k in range(1, n_k - 1):
            for d in range(n_d):
                here, before, lower, after = g[k, d], g[k - 1, d], g[k, d - 1], g[k + 1, d]
                if kind == 2:
                    for n in range(n_p):
                        v = (2 * k + 1 - s[n]) * here[n] - k * before[n]
                        if d > 0:
                            v -= d * lower[n]
                        after[n] = v / (k + 1)
                else:
                    for n in range(n_p):
                        v = 2.0 * s[n] * here[n] - before[n]
                        if d > 0:
                            v += 2.0 * d * lower[n]
                        after[n] = v
    for k in range(n_k):
        for d in range(1, n_d):
            column = g[k, d]
            for n in range(n_p):
                column[n] = column[n] * factors[d]
    return g


basis_by_column = compiled(_basis_by_column)
basis_columns = compiled(_basis_columns)
_KINDS = ("monomial", "taylor", "laguerre", "chebyshev")


@lru_cache(maxsize=None)
def laguerre_span(order: int) -> float:
    """The argument range ``[0, span]`` over which the scaled Laguerre basis of this order is best
    conditioned (searched once on a grid): on ``[0, 1]`` the polynomials are nearly collinear
    (condition number 1.4e6 for M = 5), on ``[0, 8.9]`` it is 36."""
    grid = np.linspace(0.0, 1.0, 201)
    spans = np.linspace(1.0, 6.0 * order, 241)
    conds = [np.linalg.cond(_lag.lagvander(span * grid, order)) for span in spans]
    return float(spans[int(np.argmin(conds))])


def make_basis(name: str, order: int = 5, scaled: bool = True) -> Basis:
    """The basis ``name`` (one of :data:`BASES`) of order ``order`` (>= 1); default 5th-order."""
    return Basis(str(name).lower() if isinstance(name, str) else name, order, scaled)


def _compose(c, beta: float, alpha: float) -> np.ndarray:
    """Monomial coefficients of ``p(beta + alpha x)`` where ``p`` has coefficients ``c``."""
    return _substitution_matrix(len(c), beta, alpha) @ np.asarray(c, dtype=float)


def _substitution_matrix(n: int, beta: float, alpha: float) -> np.ndarray:
    """``S[i, j]`` = coefficient of ``x^i`` in ``(beta + alpha x)^j`` = ``C(j, i) alpha^i beta^(j-i)``."""
    return np.array([[math.comb(j, i) * alpha**i * beta ** (j - i) if i <= j else 0.0 for j in range(n)]
                     for i in range(n)])


def to_monomial(basis: Basis, duration) -> np.ndarray:
    """``P`` ((M+1)×(M+1)) with ``c = P a``: ``f(t) = sum_j c_j t^j`` in raw ``t`` (s)."""
    unit = basis.time_unit(duration)
    c = basis.argument_monomial()
    return c / (unit ** np.arange(basis.order + 1))[:, None]


def refit(basis: Basis, coefficients, old_duration, shift, new_duration) -> np.ndarray:
    """Coefficients (same basis) of the same function of time restarted at ``t = shift``.

    ``f_new(t') = f_old(t' + shift)`` for all ``t'``, where ``f_old`` uses ``old_duration`` and
    ``f_new`` uses ``new_duration`` for the time scaling. Exact: with ``τ = t / L`` the old argument
    is ``τ_old = (L_new τ' + shift) / L_old``, a linear substitution of a polynomial of degree M.
    ``coefficients`` is ``(M+1,)`` or ``(M+1, n_outputs)``; the result has the same shape.
    """
    a = np.asarray(coefficients, dtype=float)
    if a.shape[:1] != (basis.n_coefficients,) or a.ndim > 2:
        raise ValueError(f"coefficients must have shape ({basis.n_coefficients},) or "
                         f"({basis.n_coefficients}, n_outputs), got {a.shape}")
    shift = float(shift)
    if not math.isfinite(shift):
        raise ValueError(f"shift must be finite, got {shift!r}")
    l_old, l_new = basis.time_unit(old_duration), basis.time_unit(new_duration)
    c = basis.argument_monomial()
    s = _substitution_matrix(basis.n_coefficients, shift / l_old, l_new / l_old)
    # c is upper triangular with a nonzero diagonal: a_new = C^{-1} S C a
    return np.linalg.solve(c, s @ (c @ a))


@dataclass(frozen=True)
class Conditioning:
    """Sensitivity and conditioning of one basis (section 3.6.3, Fig. 3.5–3.9).

    ``sensitivities[i, k] = |∂f/∂a_k| = |Γ_k(t_values[i])|``; ``condition_number`` is the 2-norm
    condition number of the ``(n_points × (M+1))`` basis matrix on a uniform grid over
    ``[0, duration]``.
    """

    basis: Basis
    t_values: np.ndarray
    sensitivities: np.ndarray
    duration: float
    condition_number: float


def conditioning(basis_name: str, order: int = 5, t_values=(1, 2, 3, 4, 5), scaled: bool = False,
                 duration: float = 25.0, n_points: int = 201) -> Conditioning:
    """Sensitivities ``|Γ_k(t)|`` at ``t_values`` (s) and the basis-matrix condition number.

    ``scaled=False`` (default) reproduces the thesis's raw-time study; with ``scaled=True`` the
    sensitivities are those of the scaled basis at ``τ = t / duration``.
    """
    basis = make_basis(basis_name, order, scaled)
    duration = _check_duration(duration)
    t_values = np.asarray(t_values, dtype=float).reshape(-1)
    sens = np.abs(basis.matrices(t_values, duration, 0)[0])
    grid = np.linspace(0.0, duration, int(n_points))
    cond = float(np.linalg.cond(basis.matrices(grid, duration, 0)[0]))
    return Conditioning(basis, t_values, sens, duration, cond)


def condition_table(order: int = 5, durations=(7.0, 15.0, 25.0), n_points: int = 201) -> dict:
    """``{(basis_name, duration, scaled): condition number}`` for all :data:`BASES`."""
    return {(name, float(T), sc): conditioning(name, order, (), sc, T, n_points).condition_number
            for name in BASES for T in durations for sc in (False, True)}
