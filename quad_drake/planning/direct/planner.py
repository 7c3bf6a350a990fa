"""Taranenko's direct method (thesis chapter 5, sections 5.2–5.4; SPEC §4, §9).

What is implemented
-------------------
**Path.** Each flat output ``(x, y, z, psi)`` is a polynomial ``P_j(τ)`` of the virtual argument
``τ ∈ [0, τ_f]`` (eq. 5.3) in the basis ``τ^k / max(1, k(k−1))`` (eq. 5.20–5.22), built by
:func:`~quad_drake.planning.direct.boundary.boundary_coefficients`, which meets value and τ-
derivatives 1–3 at both ends analytically (eq. 5.32–5.39 with the SPEC §9 corrections of 5.39).

**Rest-to-rest ends (eq. 5.30–5.31).** Start and goal are hovers: ``P′ = P″ = 0`` at both ends
(both in τ and in t), the jerks ``P‴(0)``, ``P‴(τ_f)`` of x, y, z are free variables
(:func:`~quad_drake.planning.direct.boundary.rest_state`); yaw goes from the start heading to
the goal heading with zero jerks. A start or goal that is *not* at rest (non-zero velocity or
acceleration) raises :class:`PlanningError` — eq. 5.24–5.29 for moving ends are not implemented.

**Speed.** ``V(τ)`` (m/s) is a separate polynomial (eq. 5.9, 5.48), built by
:func:`~quad_drake.planning.direct.boundary.speed_coefficients` with ``V = V′ = 0`` at both
ends and the free coefficients ``a_4, a_5, …`` (two for the thesis's 5th-order speed polynomial).

*Why V′ = 0 too (a decision):* near a rest end ``|P′| ≈ |P‴(0)| τ²/2``; with only ``V(0) = 0``
(``V ∝ τ``) the speed factor ``λ = V/|P′|`` (eq. 5.15, 5.7) would blow up like ``1/τ`` and the
acceleration like ``t^{-1/2}``. With ``V(0) = V′(0) = 0`` both ``V`` and every component of ``P′``
have a double root at ``τ = 0`` (and at ``τ_f``), so the polynomial ``D(τ) = τ²(τ_f − τ)²``
divides both exactly and

    λ(τ) = dτ/dt = V / |P′| = Ṽ(τ) / |Q(τ)|,     Ṽ = V / D,   Q = P′_xyz / D   (polynomials)

is a smooth, finite, positive function on the *closed* interval — the singularity of eq.
5.26–5.29 at ``V_0 = 0`` that the thesis removes with eq. 5.30–5.31 is removed here by exact
polynomial division. (The thesis writes "λ = 0 at the ends": what is zero there is ``V`` and
``|P′|``; their ratio is ``λ_0 = 2 Ṽ(0) τ_f² / |P‴(0)|`` after cancellation.)

**Zero speed in mid-flight** (section 8.4, left open by the thesis): ``V(τ) ≤ 0`` or
``P′(τ) = 0`` strictly inside ``(0, τ_f)`` makes ``λ`` zero/undefined; :meth:`DirectMethodPlanner.
reference_from` raises :class:`ZeroSpeedError` for such a request (never NaN), and the optimiser
keeps ``Ṽ > 0`` and ``|Q| > 0`` at every node (with the 5th-order speed polynomial ``Ṽ`` is linear
in τ, so positivity at the nodes is positivity everywhere).

**Time derivatives (eq. 5.16–5.18 and the 4th order).** ``d/dt = λ d/dτ``. Applying this
operator repeatedly to truncated Taylor series in τ (exact, no backward differences as in the
thesis) gives::

    ẋ = λ x′                                                            (5.16)
    ẍ = λ² x″ + λ λ′ x′                                                 (5.17)
    x⃛ = λ³ x‴ + 3 λ² λ′ x″ + (λ² λ″ + λ λ′²) x′                       (5.18)
    x⁗ = λ⁴ x⁗′ + 6 λ³ λ′ x‴ + (7 λ² λ′² + 4 λ³ λ″) x″
         + λ (λ′³ + 4 λ λ′ λ″ + λ² λ‴) x′                               (derived)

(``′`` = d/dτ; the tests check the series result against these closed forms). States and
inputs then follow from the flat map :func:`quad_drake.flatness.flat_to_state_input`.

**Time map (eq. 5.12–5.14).** The thesis approximates ``Δt_j = 2 s_j / (V_j + V_{j−1})`` with
``s_j`` the chord between nodes (eq. 5.12–5.13). That is the trapezoid rule for
``t(τ) = ∫ dτ/λ = ∫ ds / V``; here the same integral is evaluated by 5-point Gauss–Legendre
quadrature per node interval, so the times agree with the exact λ used for the derivatives (the
reference's velocities integrate to its positions). The thesis's eq. 5.13 estimate of ``t_f`` is
reported as ``DirectResult.t_final_eq513`` for comparison.

**Cost (eq. 5.49)** with ``P_1 = P_2 = P_3 = 1``::

    Φ = (1 − w) (1/t_f) ∫_0^{t_f} |v| dt + w (t_f − T)²  =  (1 − w) L / t_f + w (t_f − T)²

with ``L = ∫ |P′| dτ`` (path length, Gauss–Legendre). ``w = 1, T = 0``: minimum time (``Φ =
t_f²``); ``w = 1, T > 0``: fixed arrival time. ``w``, ``T`` come from the mission's
``planner.w`` / ``planner.arrival_s``.

**Free variables** (SPEC §4): ``τ_f``, the start and end jerks of x, y, z, the free speed
coefficients (``speed_order − 3``), and, for ``order > 7``, the free path coefficients
``a_8..a_M`` of x, y, z. (``τ_f`` and the jerks are partly redundant — scaling τ rescales the
jerks — which SNOPT tolerates; ``τ_f`` is bounded to ``[0.05, 20]`` × the distance.)

**Constraints at the N nodes (equidistant in τ, including both ends):** every constraint of
:func:`~quad_drake.planning.constraints.mission_constraints` (input limits, tilt, speed,
obstacles known at t = 0), tightened by ``margin`` (obstacles by ``obstacle_margin``);
``Ṽ ≥ ε``, ``|Q|² ≥ ε (d/τ_f³)²`` (V > 0 inside) on a grid 4× finer than the nodes; ``t_f ≤`` the mission's time budget. The terminal
position is met exactly by the boundary polynomial (inside the goal box).

**Gradients.** Central finite differences of the (vectorised, float) evaluation, one evaluation
per variable and direction; the problem has ~10 variables, so this is cheap and lets the planner
use :mod:`~quad_drake.planning.direct.boundary` unchanged (which is float-only).

**Success** = SNOPT/IPOPT converged AND every constraint holds (≤ ``dense_tolerance``) on a
dense τ grid (``dense_factor × nodes`` points) via :func:`worst_violation`; otherwise the plan is
re-solved, warm-started, with the node margin tightened by twice the dense violation
(``max_refinements`` times).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.polynomial import polynomial as npoly
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver, SolverOptions
from scipy.interpolate import PchipInterpolator

from quad_drake.planning.output_space import PlanningError
from quad_drake.flatness import FlatnessSingularityError, flat_to_state_input
from quad_drake.planning.constraints import ObstacleConstraint, mission_constraints, worst_violation
from quad_drake.planning.direct.boundary import (
    basis_weight,
    boundary_coefficients,
    rest_state,
    speed_coefficients,
)

__all__ = [
    "PlanningError",
    "ZeroSpeedError",
    "DirectProblem",
    "DirectReference",
    "DirectResult",
    "DirectMethodPlanner",
    "time_derivatives",
]

SOLVERS = ("snopt", "ipopt")
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_REST_TOL = 1e-9
_POS_FACTOR = 4


class ZeroSpeedError(PlanningError):
    """The speed (or the path tangent) vanishes strictly inside the flight: λ = dτ/dt = 0 there,
    time is undefined (thesis section 8.4)."""


# ---------------------------------------------------------------------------------------------
# truncated Taylor series (normalised coefficients f_k = f^(k)/k!), vectorised over trailing axes
def _series_mul(a, b, n):
    out = np.zeros((n,) + np.broadcast_shapes(a.shape[1:], b.shape[1:]))
    for k in range(n):
        for i in range(k + 1):
            if i < len(a) and k - i < len(b):
                out[k] = out[k] + a[i] * b[k - i]
    return out


def _series_sqrt(s):
    n = len(s)
    r = np.zeros_like(s)
    r[0] = np.sqrt(s[0])
    for k in range(1, n):
        acc = s[k] - sum(r[i] * r[k - i] for i in range(1, k))
        r[k] = acc / (2.0 * r[0])
    return r


def _series_div(a, b):
    n = len(a)
    q = np.zeros(np.broadcast_shapes(a.shape, b.shape))
    for k in range(n):
        q[k] = (a[k] - sum(b[i] * q[k - i] for i in range(1, k + 1))) / b[0]
    return q


def _series_deriv(f):
    k = np.arange(1, len(f)).reshape((-1,) + (1,) * (f.ndim - 1))
    return f[1:] * k


def _to_series(derivs):
    """(K, ...) τ-derivatives → normalised Taylor coefficients."""
    fact = np.array([math.factorial(k) for k in range(len(derivs))], dtype=float)
    return derivs / fact.reshape((-1,) + (1,) * (derivs.ndim - 1))


def time_derivatives(p_derivs, lam_derivs):
    """Time derivatives 0..4 from τ-derivatives, by ``d/dt = λ d/dτ`` applied to Taylor series.

    ``p_derivs`` (5, ...) = ``P, P′, …, P⁗`` at some τ; ``lam_derivs`` (4, ...) = ``λ, λ′, λ″, λ‴``
    (broadcast against ``p_derivs[0]``). Returns (5, ...) = ``P, Ṗ, P̈, P⃛, P⁗(t)``.
    """
    f = _to_series(np.asarray(p_derivs, dtype=float))
    lam = _to_series(np.asarray(lam_derivs, dtype=float))
    out = [f[0]]
    for _ in range(4):
        f = _series_mul(lam, _series_deriv(f), len(f) - 1)
        out.append(f[0])
    return np.stack(out)


# ---------------------------------------------------------------------------------------------
def _monomial(coeffs):
    """Boundary-basis coefficients (M+1, ...) → monomial coefficients (low to high)."""
    w = np.array([basis_weight(k) for k in range(coeffs.shape[0])])
    return coeffs * w.reshape((-1,) + (1,) * (coeffs.ndim - 1))


def _divide_rest(c, tau_f):
    """Exact quotient of the monomial polynomial ``c`` (1-D) by ``τ²(τ_f − τ)²`` (double roots at
    both ends required; the remainder is discarded)."""
    q = np.asarray(c, dtype=float)[2:]  # divide by τ²: c_0 = c_1 = 0
    for _ in range(2):  # synthetic division by (τ − τ_f)
        n = len(q) - 1
        out = np.zeros(n)
        acc = 0.0
        for k in range(n, 0, -1):
            acc = q[k] + acc * tau_f
            out[k - 1] = acc
        q = out
    return q  # (τ − τ_f)² = (τ_f − τ)²


def _poly_derivs(c, tau, k):
    """τ-derivatives 0..k of the monomial polynomial ``c`` (1-D) at ``tau`` → (k+1, N)."""
    out = []
    for _ in range(k + 1):
        out.append(npoly.polyval(tau, c) if len(c) else np.zeros_like(tau))
        c = npoly.polyder(c) if len(c) > 1 else np.zeros(1)
    return np.array(out)


@dataclass
class _Plan:
    """Polynomials of one parameter vector (monomial coefficients, low to high)."""

    tau_f: float
    P: np.ndarray  # (M+1, 4) flat outputs
    Vt: np.ndarray  # Ṽ = V / D
    Q: np.ndarray  # (K, 3) = P′_xyz / D
    V: np.ndarray  # V itself

    def lam(self, tau, k=3, floor=0.0):
        """λ and its τ-derivatives 0..k at ``tau`` (k+1, N) and the raw Ṽ, |Q|² values."""
        vt = _poly_derivs(self.Vt, tau, k)
        q = np.stack([_poly_derivs(self.Q[:, j], tau, k) for j in range(3)], axis=1)  # (k+1,3,N)
        vs, qs = _to_series(vt), _to_series(q)
        s = sum(_series_mul(qs[:, j], qs[:, j], k + 1) for j in range(3))
        raw = (vt[0].copy(), s[0].copy())
        if floor > 0.0:  # optimiser only: keep trial points finite
            vs[0] = np.maximum(vs[0], floor)
            s[0] = np.maximum(s[0], floor**2)
        lam = _series_div(vs, _series_sqrt(s))
        fact = np.array([math.factorial(i) for i in range(k + 1)], dtype=float)[:, None]
        return lam * fact, raw

    def flat(self, tau, floor=0.0):
        """Flat derivatives (5, 4, N) in time at ``tau`` plus the raw (Ṽ, |Q|²)."""
        lam, raw = self.lam(tau, 3, floor)
        pd = np.stack([_poly_derivs(self.P[:, j], tau, 4) for j in range(4)], axis=1)  # (5,4,N)
        return time_derivatives(pd, lam[:, None, :]), raw

    def inv_lam(self, tau, floor=0.0):
        vt = npoly.polyval(tau, self.Vt)
        qq = sum(npoly.polyval(tau, self.Q[:, j]) ** 2 for j in range(3))
        if floor > 0.0:
            vt = np.maximum(vt, floor)
        return np.sqrt(qq) / vt

    def speed_abs_path(self, tau):
        d = npoly.polyder(self.P[:, :3], axis=0)
        return np.sqrt(sum(npoly.polyval(tau, d[:, j]) ** 2 for j in range(3)))

    def cumulative_time(self, tau_nodes, floor=0.0):
        """t at ``tau_nodes`` (sorted, starting at 0) by Gauss–Legendre per interval."""
        a, b = tau_nodes[:-1], tau_nodes[1:]
        half = 0.5 * (b - a)
        pts = (0.5 * (a + b))[:, None] + half[:, None] * _GL_X[None, :]
        f = self.inv_lam(pts.ravel(), floor).reshape(pts.shape)
        dt = half * (f @ _GL_W)
        return np.concatenate([[0.0], np.cumsum(dt)])

    def length(self, n=64):
        edges = np.linspace(0.0, self.tau_f, n + 1)
        a, b = edges[:-1], edges[1:]
        half = 0.5 * (b - a)
        pts = (0.5 * (a + b))[:, None] + half[:, None] * _GL_X[None, :]
        f = self.speed_abs_path(pts.ravel()).reshape(pts.shape)
        return float(np.sum(half * (f @ _GL_W)))


# ---------------------------------------------------------------------------------------------
@dataclass
class DirectReference:
    """A direct-method plan as a function of time: ``t(τ) = ∫ dτ/λ`` inverted monotonically.

    ``states_inputs(t)`` maps t → τ with a PCHIP interpolant of τ(t) on a dense grid refined by
    two Newton steps (``dτ/dt = λ``), then evaluates the flat outputs exactly at τ. Before 0 it is
    the start, after ``duration`` it hovers at the end (time derivatives zero).
    """

    plan: _Plan
    n_table: int = 2001
    duration: float = field(init=False)

    def __post_init__(self):
        self._tau = np.linspace(0.0, self.plan.tau_f, self.n_table)
        self._t = self.plan.cumulative_time(self._tau)
        self.duration = float(self._t[-1])
        self._inv = PchipInterpolator(self._t, self._tau)

    def tau(self, t):
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        tau = np.clip(self._inv(t), 0.0, self.plan.tau_f)
        for _ in range(2):  # Newton on t(τ) − t = 0, t(τ) from the nearest table node
            i = np.clip(np.searchsorted(self._tau, tau) - 1, 0, len(self._tau) - 2)
            a = self._tau[i]
            half = 0.5 * (tau - a)
            pts = (0.5 * (a + tau))[:, None] + half[:, None] * _GL_X[None, :]
            f = self.plan.inv_lam(pts.ravel()).reshape(pts.shape)
            ti = self._t[i] + half * (f @ _GL_W)
            tau = np.clip(tau - (ti - t) / self.plan.inv_lam(tau), 0.0, self.plan.tau_f)
        return tau

    def flat(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        sigma, _ = self.plan.flat(self.tau(t))
        after = t >= self.duration
        sigma[1:, :, after] = 0.0
        before = t <= 0.0
        sigma[1:3, :, before] = 0.0
        return sigma

    def states_inputs(self, t):
        """States (N, 12) and inputs (N, 4) at times ``t`` (SPEC §1 orders)."""
        return flat_to_state_input(self.flat(t))

    def sample(self, n: int = 501):
        """``(t, x, u)`` on a uniform grid of ``n`` points from 0 to ``duration``."""
        t = np.linspace(0.0, self.duration, n)
        x, u = self.states_inputs(t)
        return t, x, u


@dataclass
class DirectResult:
    success: bool
    t_final: float
    cost: float
    solve_time_s: float
    message: str
    reference: DirectReference | None
    tau_f: float = float("nan")
    t_final_eq513: float = float("nan")
    """t_f by the thesis's eq. 5.12–5.14 on the nodes (trapezoid on chords), for comparison."""
    nodes: int = 0
    worst: object = None
    variables: np.ndarray | None = None


@dataclass
class DirectProblem:
    """Rest-to-rest problem: hover at ``start`` (12,) → hover at ``goal`` (3,) within ``budget`` s."""

    start: np.ndarray
    goal: np.ndarray
    budget: float
    constraints: tuple
    w: float = 1.0
    arrival: float = 0.0
    goal_yaw: float = 0.0
    tolerance: float = 0.25
    name: str = "direct"

    @classmethod
    def from_mission(cls, mission):
        if mission.goal is None:
            raise PlanningError(f"mission {mission.id!r} has no goal")
        planner = getattr(mission, "planner", None)
        return cls(
            start=np.asarray(mission.start.state(), dtype=float),
            goal=np.asarray(mission.goal.position, dtype=float),
            budget=float(mission.duration_s),
            constraints=tuple(mission_constraints(mission)),
            w=float(getattr(planner, "w", 1.0)),
            arrival=float(getattr(planner, "arrival_s", 0.0)),
            goal_yaw=float(mission.goal.yaw),
            tolerance=float(mission.goal.tolerance_m),
            name=mission.id,
        )


class DirectMethodPlanner:
    """Taranenko's direct method for a rest-to-rest mission (see the module docstring)."""

    def __init__(self, mission_or_problem, order: int = 7, nodes: int = 30, solver: str = "snopt",
                 speed_order: int = 5, margin: float = 1e-3, obstacle_margin: float = 0.05,
                 dense_factor: int = 20, dense_tolerance: float = 1e-6, max_refinements: int = 2):
        if isinstance(mission_or_problem, DirectProblem):
            self.problem = mission_or_problem
        else:
            self.problem = DirectProblem.from_mission(mission_or_problem)
        if solver not in SOLVERS:
            raise PlanningError(f"unknown solver {solver!r}; known: {', '.join(SOLVERS)}")
        if order < 7:
            raise PlanningError(f"order must be >= 7 (free jerks, eq. 5.32–5.39), got {order}")
        if speed_order < 4:
            raise PlanningError(f"speed_order must be >= 4, got {speed_order}")
        if nodes < 4:
            raise PlanningError(f"nodes must be >= 4, got {nodes}")
        self.order, self.nodes, self.solver = int(order), int(nodes), solver
        self.speed_order = int(speed_order)
        self.margin, self.obstacle_margin = margin, obstacle_margin
        self.dense_factor, self.dense_tolerance = dense_factor, dense_tolerance
        self.max_refinements = max_refinements
        p = self.problem
        s = p.start
        if np.any(np.abs(s[3:6]) > _REST_TOL) or np.any(np.abs(s[6:8]) > _REST_TOL) or np.any(
                np.abs(s[9:12]) > _REST_TOL):
            raise PlanningError(
                "the direct planner handles rest-to-rest flights only (eq. 5.30–5.31): the start "
                f"must be a level hover with zero velocity and rates, got {s.tolist()}")
        self.p0 = s[:3].copy()
        self.psi0 = float(s[8])
        self.distance = float(np.linalg.norm(p.goal - self.p0))
        if self.distance < 1e-6:
            raise ZeroSpeedError("start and goal coincide: a rest-to-rest flight of zero length has "
                                 "no speed profile (V = 0 throughout)")
        self.direction = (p.goal - self.p0) / self.distance
        self.n_path_free = self.order - 7
        self.n_speed_free = self.speed_order - 3
        self.n_var = 1 + 6 + self.n_speed_free + 3 * self.n_path_free
        self._cache_key = None

    # -- parameters ---------------------------------------------------------------------------
    def split(self, z):
        z = np.asarray(z, dtype=float)
        tau_f = z[0]
        j0, jf = z[1:4], z[4:7]
        k = 7 + self.n_speed_free
        speed_free = z[7:k]
        path_free = z[k:].reshape(self.n_path_free, 3)
        return tau_f, j0, jf, speed_free, path_free

    def initial_guess(self, peak_speed=None):
        """τ_f = distance, jerks along the flight direction, V = v̂·16 τ²(τ_f − τ)²/τ_f⁴."""
        d = self.distance
        tau_f = d
        j = 30.0 * d / tau_f**3 * self.direction
        if peak_speed is None:
            peak_speed = min(2.0, 0.5 * self.distance)
        k = 16.0 * peak_speed / tau_f**4
        speed_free = np.zeros(self.n_speed_free)
        speed_free[0] = 12.0 * k
        z = np.concatenate([[tau_f], j, j, speed_free, np.zeros(3 * self.n_path_free)])
        if self.problem.arrival > 0:  # scale the speed to the requested arrival time
            try:
                t = self.build(z).cumulative_time(np.array([0.0, tau_f]))[-1]
                z[7:7 + self.n_speed_free] *= t / self.problem.arrival
            except (PlanningError, FloatingPointError):
                pass
        return z

    def build(self, z) -> _Plan:
        tau_f, j0, jf, speed_free, path_free = self.split(z)
        if not (np.isfinite(tau_f) and tau_f > 0):
            raise PlanningError(f"tau_f must be > 0, got {tau_f}")
        p = self.problem
        start = np.column_stack([rest_state(self.p0, j0), rest_state(self.psi0)])
        end = np.column_stack([rest_state(p.goal, jf), rest_state(p.goal_yaw)])
        free = None
        if self.n_path_free:
            free = np.column_stack([path_free, np.zeros(self.n_path_free)])
        a = boundary_coefficients(start, end, tau_f, self.order, free)  # (M+1, 4)
        P = _monomial(a)
        v = speed_coefficients(0.0, 0.0, 0.0, 0.0, tau_f, speed_free)
        V = _monomial(v)
        dP = npoly.polyder(P[:, :3], axis=0)
        Q = np.column_stack([_divide_rest(dP[:, j], tau_f) for j in range(3)])
        return _Plan(float(tau_f), P, _divide_rest(V, tau_f), Q, V)

    def reference_from(self, z) -> DirectReference:
        """The reference of parameters ``z``; raises :class:`ZeroSpeedError` if V or |P′| vanishes
        (or V turns negative) anywhere strictly inside the flight or λ vanishes at an end."""
        plan = self.build(z)
        tau = np.linspace(0.0, plan.tau_f, 4001)
        _, (vt, qq) = plan.lam(tau, 0)
        # exact extrema: real roots of Ṽ and critical points of |Q|² (polynomials) inside (0, τ_f)
        qq_poly = sum(npoly.polymul(plan.Q[:, j], plan.Q[:, j]) for j in range(3))
        cand = []
        for c in (plan.Vt, npoly.polyder(qq_poly)):
            if len(c) > 1 and np.any(c[1:] != 0):
                r = npoly.polyroots(np.trim_zeros(c, "b"))
                r = r.real[(np.abs(r.imag) < 1e-9) & (r.real > 0) & (r.real < plan.tau_f)]
                cand.append(r)
        tau_c = np.concatenate([tau] + cand)
        vt = npoly.polyval(tau_c, plan.Vt)
        qq = npoly.polyval(tau_c, qq_poly)
        scale_v = max(np.abs(vt).max(), 1e-300)
        scale_q = max(qq.max(), 1e-300)
        bad = (vt <= 1e-10 * scale_v) | (qq <= 1e-12 * scale_q)
        if bad.any():
            i = int(np.argmax(bad))
            what = "speed V" if vt[i] <= 1e-10 * scale_v else "path tangent |P′|"
            raise ZeroSpeedError(
                f"{what} vanishes at τ = {tau_c[i]:.4g} of τ_f = {plan.tau_f:.4g}: zero speed during "
                "flight makes λ = dτ/dt = 0 and time undefined (thesis section 8.4); the direct "
                "method here plans only flights with V > 0 between rest ends")
        return DirectReference(plan)

    # -- evaluation ---------------------------------------------------------------------------
    def _taus(self, plan, nodes):
        return np.linspace(0.0, plan.tau_f, nodes)

    def _evaluate(self, z, nodes):
        """(cost, constraint values) as floats; never NaN for positive τ_f."""
        p = self.problem
        plan = self.build(z)
        tau = self._taus(plan, nodes)
        floor = 1e-9
        try:
            sigma, (vt, qq) = plan.flat(tau, floor)
            x, u = flat_to_state_input(sigma)
        except (FlatnessSingularityError, FloatingPointError):
            return None
        t = plan.cumulative_time(tau, floor)
        tf = t[-1]
        L = plan.length()
        cost = (1.0 - p.w) * L / tf + p.w * (tf - p.arrival) ** 2
        g = [c.evaluate(x, u).ravel() for c in p.constraints]
        g.append(np.array([tf - p.budget]))
        # V > 0 inside: Ṽ > 0 and |Q|² > 0 on a grid _POS_FACTOR× finer than the nodes (cheap,
        # polynomials only), |Q|² relative to its scale (d/τ_f³)²
        fine = np.linspace(0.0, plan.tau_f, _POS_FACTOR * (nodes - 1) + 1)
        g.append(-npoly.polyval(fine, plan.Vt))
        qs = (self.distance / plan.tau_f**3) ** 2
        g.append(-sum(npoly.polyval(fine, plan.Q[:, j]) ** 2 for j in range(3)) / qs)
        return np.array([cost]), np.concatenate(g)

    def _bounds(self, nodes, margin=None):
        p = self.problem
        margin = self.margin if margin is None else margin
        ub = []
        for c in p.constraints:
            m = self.obstacle_margin if isinstance(c, ObstacleConstraint) else margin
            rows = np.full((nodes, c.size), -m)
            if isinstance(c, ObstacleConstraint):
                rows[0] = 0.0  # the start may sit on an obstacle's boundary (ground)
            ub.append(rows.ravel())
        ub.append([0.0])
        nf = _POS_FACTOR * (nodes - 1) + 1
        ub.append(np.full(nf, -1e-8))
        ub.append(np.full(nf, -1e-6))
        ub = np.concatenate(ub)
        return np.full_like(ub, -np.inf), ub

    def _eval_fd(self, z, nodes):
        key = (nodes, np.asarray(z, dtype=float).tobytes())
        if key == self._cache_key:
            return self._cache
        z = np.asarray(z, dtype=float)
        base = self._evaluate(z, nodes)
        if base is None:
            ncon = len(self._bounds(nodes)[1])
            out = (np.array([1e6]), np.full(ncon, 1e3), np.zeros((1, z.size)), np.zeros((ncon, z.size)))
        else:
            jc, jg = np.zeros((1, z.size)), np.zeros((base[1].size, z.size))
            for i in range(z.size):
                h = 1e-6 * max(1.0, abs(z[i]))
                zp, zm = z.copy(), z.copy()
                zp[i] += h
                zm[i] -= h
                if i == 0:
                    zm[i] = max(zm[i], 0.5 * z[i])
                fp, fm = self._evaluate(zp, nodes), self._evaluate(zm, nodes)
                if fp is None or fm is None:
                    continue
                jc[:, i] = (fp[0] - fm[0]) / (zp[i] - zm[i])
                jg[:, i] = (fp[1] - fm[1]) / (zp[i] - zm[i])
            out = (base[0], base[1], jc, jg)
        self._cache_key, self._cache = key, out
        return out

    def _wrap(self, which, nodes, scalar=False):
        def f(z):
            if z.dtype != object:
                vals = self._eval_fd(z, nodes)
                v = vals[0] if which == 0 else vals[1]
                return v[0] if scalar else v
            zv = ExtractValue(z).ravel()
            vals = self._eval_fd(zv, nodes)
            v, jac = (vals[0], vals[2]) if which == 0 else (vals[1], vals[3])
            ad = InitializeAutoDiff(v, jac @ ExtractGradient(z))[:, 0]
            return ad[0] if scalar else ad

        return f

    def _options(self):
        options = SolverOptions()
        if self.solver == "snopt":
            sid = SnoptSolver().solver_id()
            options.SetOption(sid, "Major feasibility tolerance", 1e-7)
            options.SetOption(sid, "Major optimality tolerance", 1e-5)
            options.SetOption(sid, "Major iterations limit", 500)
            options.SetOption(sid, "Verify level", -1)
        else:
            sid = IpoptSolver().solver_id()
            options.SetOption(sid, "tol", 1e-7)
            options.SetOption(sid, "print_level", 0)
            options.SetOption(sid, "max_iter", 1000)
        return options

    def _solve_once(self, guess, nodes, margin):
        prog = MathematicalProgram()
        z = prog.NewContinuousVariables(self.n_var, "z")
        d = self.distance
        prog.AddBoundingBoxConstraint(0.05 * d, 20.0 * d, z[0])
        prog.AddCost(self._wrap(0, nodes, scalar=True), z)
        lb, ub = self._bounds(nodes, margin)
        prog.AddConstraint(self._wrap(1, nodes), lb, ub, z)
        solver = SnoptSolver() if self.solver == "snopt" else IpoptSolver()
        result = solver.Solve(prog, guess, self._options())
        return result, result.GetSolution(z)

    def dense_check(self, reference: DirectReference):
        n = self.dense_factor * self.nodes
        t, x, u = reference.sample(n)
        return worst_violation(self.problem.constraints, t, x, u)

    def solve(self, initial_guess=None) -> DirectResult:
        p = self.problem
        guess = self.initial_guess() if initial_guess is None else np.asarray(initial_guess, float)
        nodes = self.nodes
        margin = self.margin
        t0 = time.perf_counter()
        message, result_z, ref, worst, converged = "", guess, None, None, False
        for attempt in range(self.max_refinements + 1):
            result, zs = self._solve_once(guess, nodes, margin)
            converged = result.is_success()
            result_z = zs
            try:
                ref = self.reference_from(zs)
            except PlanningError as err:
                ref, message = None, f"solution rejected: {err}"
                break
            worst = self.dense_check(ref)
            if not converged:
                message = f"solver did not converge: {result.get_solution_result()}"
                break
            if worst.value <= self.dense_tolerance and ref.duration <= p.budget + 1e-9:
                message = f"converged; dense check passed (worst {worst.value:.3g})"
                break
            message = (f"dense check failed: {worst.constraint} / {worst.row} = {worst.value:.3g} "
                       f"at t = {worst.time:.3g} s with {nodes} nodes")
            # between-node overshoot: tighten the node margin by twice the dense violation and
            # re-solve warm-started with the same nodes (cheaper than doubling the nodes)
            margin += 2.0 * worst.value
            guess = zs
        elapsed = time.perf_counter() - t0
        ok = bool(converged and ref is not None and worst is not None
                  and worst.value <= self.dense_tolerance and ref.duration <= p.budget + 1e-9)
        tf = ref.duration if ref is not None else float("nan")
        cost = float("nan")
        tf513 = float("nan")
        if ref is not None:
            L = ref.plan.length()
            cost = (1.0 - p.w) * L / tf + p.w * (tf - p.arrival) ** 2
            tau = np.linspace(0.0, ref.plan.tau_f, nodes)
            pos = np.stack([npoly.polyval(tau, ref.plan.P[:, j]) for j in range(3)], axis=1)
            s = np.linalg.norm(np.diff(pos, axis=0), axis=1)
            V = npoly.polyval(tau, ref.plan.V)
            tf513 = float(np.sum(2.0 * s / (V[1:] + V[:-1])))
        return DirectResult(ok, tf, cost, elapsed, message, ref, tau_f=float(result_z[0]),
                            t_final_eq513=tf513, nodes=nodes, worst=worst, variables=result_z)
