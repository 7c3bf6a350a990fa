"""A direct-method plan: path and speed polynomials of the normalised virtual argument, and the
reference they define in time (thesis eq. 5.3, 5.9, 5.12–5.18).

The planner works with ``s = τ/τ_f ∈ [0, 1]`` (τ the virtual argument of eq. 5.3): the
polynomials ``P(s)`` (flat outputs x, y, z, ψ) and ``V(s)`` (speed, m/s) are stored as monomial
coefficients in ``s``, so the nodes, quadrature points and basis matrices are the same for every
iterate. ``λ_s = ds/dt = V / |P_s|`` (eq. 5.15 with τ = τ_f s); at an end where the vehicle is at
rest both ``V`` and ``P_s`` have a double root, which is divided out exactly
(``Ṽ = V/D``, ``Q = P_s/D``, ``D = s^{2r_0} (1 − s)^{2r_f}``), so ``λ_s = Ṽ/|Q|`` is finite and
positive on the closed interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.polynomial import polynomial as npoly
from scipy.interpolate import PchipInterpolator

from quad_drake.flatness import flat_to_state_input
from quad_drake.jit import compiled
from quad_drake.planning.direct import jets

GL_X, GL_W = np.polynomial.legendre.leggauss(5)


def poly_derivatives(c, s, k):
    """Derivatives ``0..k`` of the monomial polynomial(s) ``c`` ((m,) or (m, J), low to high) at
    ``s`` → (k+1, N) or (k+1, N, J), by one power table and a matrix product per order."""
    c = np.asarray(c, dtype=float)
    s = np.atleast_1d(np.asarray(s, dtype=float))
    m = c.shape[0]
    powers = s[:, None] ** np.arange(m)
    out = np.zeros((k + 1, len(s)) + c.shape[1:])
    for d in range(min(k, m - 1) + 1):
        falling = np.array([math.perm(j, d) for j in range(d, m)], dtype=float)
        out[d] = powers[:, : m - d] @ (c[d:] * falling.reshape((-1,) + (1,) * (c.ndim - 1)))
    return out


def time_derivatives(p, lam):
    """Time derivatives 0..4 (5, ...) from τ-derivatives ``p`` (5, ...) and ``λ, λ′, λ″, λ‴``
    (4, ...) by eq. 5.16–5.18 and the 4th order (closed forms of ``d/dt = λ d/dτ``)."""
    l0, l1, l2, l3 = lam
    x0, x1, x2, x3, x4 = p
    return np.stack([
        x0,
        l0 * x1,  # eq. 5.16
        l0**2 * x2 + l0 * l1 * x1,  # eq. 5.17
        l0**3 * x3 + 3 * l0**2 * l1 * x2 + (l0**2 * l2 + l0 * l1**2) * x1,  # eq. 5.18
        (l0**4 * x4 + 6 * l0**3 * l1 * x3 + (7 * l0**2 * l1**2 + 4 * l0**3 * l2) * x2
         + l0 * (l1**3 + 4 * l0 * l1 * l2 + l0**2 * l3) * x1),
    ])


def gauss_between(a, b):
    """Gauss–Legendre points (I, 5) and half-widths (I,) on the intervals ``[a_i, b_i]``."""
    half = 0.5 * (b - a)
    return (0.5 * (a + b))[:, None] + half[:, None] * GL_X[None, :], half


def gauss_points(edges):
    """Gauss–Legendre points (I, 5) and half-widths (I,) on the intervals between ``edges``."""
    return gauss_between(edges[:-1], edges[1:])


@dataclass
class VirtualPlan:
    """Monomial coefficients in ``s``: ``P`` (M+1, 4), ``V``, ``Vt = V/D``, ``Q = P_s[:, :3]/D``."""

    P: np.ndarray
    V: np.ndarray
    Vt: np.ndarray
    Q: np.ndarray
    tau_f: float
    """τ_f of eq. 5.3 (τ = τ_f s), for reporting."""
    speed: str = "V"
    """"V": ``Vt`` is Ṽ and λ = Ṽ/|Q|; "lambda": ``Vt`` is λ_s itself (``V`` is then unused)."""

    def lam(self, s, k: int = 3):
        """``λ_s = ds/dt`` and its s-derivatives ``0..k`` at ``s`` → (k+1, N)."""
        if self.speed == "lambda":
            return poly_derivatives(self.Vt, s, k)
        vt = jets.to_series(poly_derivatives(self.Vt, s, k)[None], axis=1)
        q = jets.to_series(poly_derivatives(self.Q, s, k)[None], axis=1)  # (1, k+1, N, 3)
        norm2 = sum(jets.series_mul(q[..., j], q[..., j], k + 1) for j in range(3))
        return jets.from_series(jets.series_div(vt, jets.series_sqrt(norm2)), axis=1)[0]

    def flat(self, s):
        """Flat derivatives in time (5, 4, N) at ``s``."""
        return time_derivatives(poly_derivatives(self.P, s, 4), self.lam(s, 3)[..., None]).transpose(0, 2, 1)

    def inv_lam(self, s):
        """``dt/ds = |Q| / Ṽ`` (or ``1/λ_s``)."""
        if self.speed == "lambda":
            return 1.0 / npoly.polyval(s, self.Vt)
        qq = sum(npoly.polyval(s, self.Q[:, j]) ** 2 for j in range(3))
        return np.sqrt(qq) / npoly.polyval(s, self.Vt)

    def cumulative_time(self, s_nodes):
        """t at the sorted ``s_nodes`` (starting at 0), Gauss–Legendre per interval (eq. 5.12–5.14)."""
        pts, half = gauss_points(np.asarray(s_nodes, dtype=float))
        dt = half * (self.inv_lam(pts.ravel()).reshape(pts.shape) @ GL_W)
        return np.concatenate([[0.0], np.cumsum(dt)])

    def speed_at(self, s):
        """V (m/s) at ``s``: the speed polynomial, or ``λ_s |P_s|``."""
        if self.speed == "V":
            return npoly.polyval(s, self.V)
        d = npoly.polyder(self.P[:, :3], axis=0)
        return npoly.polyval(s, self.Vt) * np.sqrt(sum(npoly.polyval(s, d[:, j]) ** 2 for j in range(3)))

    def positions(self, s):
        return np.stack([npoly.polyval(s, self.P[:, j]) for j in range(3)], axis=1)

    def length(self, n: int = 64) -> float:
        pts, half = gauss_points(np.linspace(0.0, 1.0, n + 1))
        d = npoly.polyder(self.P[:, :3], axis=0)
        speed = np.sqrt(sum(npoly.polyval(pts, d[:, j]) ** 2 for j in range(3)))
        return float(np.sum(half * (speed @ GL_W)))

    def zero_speed(self):
        """``(s, what)`` of the first zero of V or of the path tangent inside (0, 1), else None."""
        qq_poly = sum(np.convolve(self.Q[:, j], self.Q[:, j]) for j in range(3))  # = npoly.polymul
        cand = [ZERO_SPEED_GRID]  # the exact roots and critical points are added below
        for c in (self.Vt, qq_poly[1:] * np.arange(1.0, len(qq_poly))):  # the second: d|Q|²/ds
            c = np.asarray(c, dtype=float)
            nonzero = np.flatnonzero(c)
            c = c[:nonzero[-1] + 1] if nonzero.size else c[:0]
            if len(c) > 1:
                r = npoly.polyroots(c)
                cand.append(r.real[(np.abs(r.imag) < 1e-9) & (r.real >= 0) & (r.real <= 1)])
        s = np.sort(np.concatenate(cand))
        i, speed = _first_zero_speed(s, np.asarray(self.Vt, dtype=float), qq_poly)
        if i < 0:
            return None
        return float(s[i]), ("speed V" if speed else "path tangent |P′|")


ZERO_SPEED_GRID = np.linspace(0.0, 1.0, 201)
"""Where :meth:`VirtualPlan.zero_speed` looks for a zero speed, besides the exact roots."""


def _first_zero_speed_kernel(s, vt_c, qq_c):
    """The first index of ``s`` where V (``vt_c``) or |Q|² (``qq_c``, monomial coefficients) is
    zero to 1e-10 / 1e-12 of its largest magnitude on ``s`` (Horner, as ``numpy.polynomial``),
    and whether it is V; (-1, False) when there is none."""
    n = s.shape[0]
    vt = np.empty(n)
    qq = np.empty(n)
    for k in range(n):
        x = s[k]
        v = vt_c[-1] + 0.0 * x
        for i in range(2, vt_c.shape[0] + 1):
            v = vt_c[-i] + v * x
        q = qq_c[-1] + 0.0 * x
        for i in range(2, qq_c.shape[0] + 1):
            q = qq_c[-i] + q * x
        vt[k], qq[k] = v, q
    v_scale = max(np.abs(vt).max(), 1e-300)
    q_scale = max(qq.max(), 1e-300)
    for k in range(n):
        bad_v = vt[k] <= 1e-10 * v_scale
        if bad_v or qq[k] <= 1e-12 * q_scale:
            return k, bad_v
    return -1, False


_first_zero_speed = compiled(_first_zero_speed_kernel)


@dataclass
class DirectReference:
    """A direct-method plan as a function of time: ``t(s) = ∫ ds/λ_s`` inverted monotonically.

    ``states_inputs(t)`` maps t → s with a PCHIP interpolant of s(t) on a dense table refined by
    two Newton steps (``ds/dt = λ_s``), then evaluates the flat outputs exactly at s. Before 0 it
    holds the start, after ``duration`` it hovers at the end (time derivatives zero).
    """

    plan: VirtualPlan
    n_table: int = 401
    duration: float = field(init=False)

    def __post_init__(self):
        self._s = np.linspace(0.0, 1.0, self.n_table)
        self._t = self.plan.cumulative_time(self._s)
        self.duration = float(self._t[-1])
        self._inverse = None  # built on first use: the planner's dense check needs only t(s)

    @property
    def _inv(self):
        if self._inverse is None:
            self._inverse = PchipInterpolator(self._t, self._s)
        return self._inverse

    def time_of(self, s):
        """t at virtual arguments ``s`` (interpolated in the dense time table)."""
        return np.interp(s, self._s, self._t)

    def virtual(self, t):
        """s ∈ [0, 1] at times ``t``."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        s = np.clip(self._inv(t), 0.0, 1.0)
        for _ in range(2):  # Newton on t(s) − t = 0, t(s) integrated from the nearest table node
            i = np.clip(np.searchsorted(self._s, s) - 1, 0, len(self._s) - 2)
            pts, half = gauss_between(self._s[i], s)
            ti = self._t[i] + half * (self.plan.inv_lam(pts.ravel()).reshape(pts.shape) @ GL_W)
            s = np.clip(s - (ti - t) / self.plan.inv_lam(s), 0.0, 1.0)
        return s

    def flat(self, t):
        """Flat derivatives (5, 4, N) at times ``t``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        sigma = self.plan.flat(self.virtual(t))
        # hover after the end; an instant within rounding of t_f (e.g. the optimiser's own node
        # time, summed by another quadrature) is the end itself
        sigma[1:, :, t > self.duration * (1.0 + 1e-12) + 1e-12] = 0.0
        return sigma

    def states_inputs(self, t):
        """States (N, 12) and inputs (N, 4) at times ``t`` (orders of docs/conventions.md)."""
        return flat_to_state_input(self.flat(t))

    def speed(self, t):
        """|v| at times ``t`` (m/s), the speed profile of Fig. 5.10–5.11, 5.18, 5.22."""
        return np.linalg.norm(self.flat(t)[1, :3], axis=0)

    def dense_parameters(self, min_points: int, max_spacing_s: float, max_points: int,
                         from_time: float = 0.0) -> np.ndarray:
        """A uniform grid in s over the plan after ``from_time`` for the dense check (no time
        inversion but the start's): at least ``min_points``, dense enough that no two are more
        than ``max_spacing_s`` apart in time (up to ``max_points``)."""
        start = float(self.virtual(from_time)[0]) if from_time > 0 else 0.0
        ahead = self._s >= start
        slowest = float(np.max(self.plan.inv_lam(self._s[ahead]))) if ahead.any() else 0.0  # dt/ds
        count = int(min(max(min_points, np.ceil(slowest * (1.0 - start) / max_spacing_s) + 1), max_points))
        return np.linspace(start, 1.0, count)

    def samples_at(self, s):
        """``(t, x, u)`` at virtual arguments ``s`` (this reference's parameter)."""
        s = np.asarray(s, dtype=float)
        x, u = flat_to_state_input(self.plan.flat(s))
        return self.time_of(s), x, u

    def sample(self, n: int = 501):
        """``(t, x, u)`` on a uniform grid of ``n`` points from 0 to ``duration``."""
        t = np.linspace(0.0, self.duration, n)
        x, u = self.states_inputs(t)
        return t, x, u
