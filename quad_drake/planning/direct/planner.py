"""Taranenko's direct method (thesis chapter 5, sections 5.2–5.4; corrections: docs/conventions.md).

Path and speed
--------------
Each flat output ``(x, y, z, ψ)`` is a polynomial of the virtual argument (eq. 5.3), written
here in ``s = τ/τ_f ∈ [0, 1]`` (:mod:`~quad_drake.planning.direct.plan`). Its coefficients come
from the analytic boundary solution eq. 5.32–5.39 (as corrected in docs/conventions.md;
:func:`~quad_drake.planning.direct.boundary.boundary_coefficients`, order 7 by default, 5 and
higher selectable), which meets value and derivatives 1–3 at both ends for any free variables.
The speed profile is a separate polynomial; ``λ = dτ/dt`` and its derivatives give the time
derivatives (eq. 5.16–5.18 and the 4th order), and the flat map
(:func:`quad_drake.flatness.flat_to_state_input`) the states and inputs. Two parametrisations
(``DirectOptions.speed``):

* ``"V"`` — the thesis's: the speed ``V`` (m/s) is the polynomial (eq. 5.9, 5.48) and
  ``λ = V/|P′|`` (eq. 5.15). Every input then depends on ``λ‴``, i.e. on third derivatives of a
  square root of a ratio of polynomials: SNOPT often crawls (tiny steps, "singular basis") when
  the angular-acceleration limits bind over long stretches (obstacle missions).
* ``"lambda"`` (default) — ``λ`` itself is the polynomial (``V = λ|P′|`` follows). The time
  derivatives become polynomials in the free variables; the same missions converge in a few to
  a few dozen iterations. At a rest end the thesis needs no λ condition ("the boundary conditions
  for λ are not required"), at a moving end ``λ = 1, λ′ = λ″ = 0`` (below).

After a solver failure the other parametrisations of ``DirectOptions.escalation`` are tried
(``λ`` with 4 free coefficients, then ``V``) — for a plan with a moving end, path order
``DirectOptions.moving_order`` (8) first, since a given start jerk leaves an order-7 path only
τ_f and the final jerk; the message names them.

Boundary states (eq. 5.24–5.31)
-------------------------------
An end is either **at rest** (speed below ``rest_speed``) or **moving**.

* *Moving* (a re-plan in flight, a tilted or accelerating vehicle): the thesis's eq. 5.24–5.25
  turn time derivatives into τ-derivatives once ``λ`` and its derivatives are chosen at the end.
  Here ``λ = 1, λ′ = λ″ = 0`` at that end (τ runs like time there), so ``P′, P″, P‴`` *equal*
  the measured velocity, acceleration and jerk and position to jerk are continuous across a
  re-plan. With the ``"V"`` parametrisation ``V`` has to agree with ``λ|P′|`` to second order:
  ``V = |v|``, ``V′ = v·a/|v|``, ``V″ = (|a|² + v·j)/|v| − (v·a)²/|v|³``. (The thesis's eq. 5.26–5.29
  choose ``λ_0 = V_0``, i.e. ``|P′| = 1``; any choice works because τ_f is free, and ours keeps
  the formulas free of ``1/λ``.) ``τ_f`` is a free variable.
* *At rest* (eq. 5.30–5.31): ``P′ = P″ = 0`` in both domains and ``V = V′ = 0``; the jerk ``P‴``
  of x, y, z is a free variable, yaw has zero derivatives. ``V`` and ``P′`` then have a double
  root at that end, divided out exactly, so ``λ`` stays finite and positive (see
  :mod:`~quad_drake.planning.direct.plan`): the singularity of eq. 5.26–5.29 at ``V = 0`` is
  removed by polynomial division, not by "λ = 0". For a rest-to-rest flight ``τ_f`` only scales
  the free jerks (``τ`` → ``cτ`` maps ``P‴`` to ``P‴/c³``): it is fixed at the straight-line
  distance and not a variable.

A measured state has no jerk component along the thrust (``u̇1``): :meth:`Boundary.from_state`
takes ``u1_dot`` (default 0) and ``u1`` (default: level flight, ``g/(cos φ cos θ)``).

Free variables (section 5.3): ``τ_f`` (when an end moves), the jerks of the rest ends, the free speed
coefficients (``speed_free``; 2 = the thesis's 5th-order V for rest-to-rest, or a linear λ) and,
for order > 7, the free path coefficients ``a_8..a_M`` of x, y, z.

Initial guess: the straight line (jerks along it, τ_f and the speed from a cruise estimate or
the arrival time T), or — when that line crosses an obstacle — the free path variables fitted
by least squares to a polyline round it (:meth:`DirectMethodPlanner.detour_waypoints`: beside a
sphere or building, above a shaft's mouth). A re-plan also fits the remainder of the plan being
flown (:meth:`DirectMethodPlanner.guess_from`) and starts from whichever of the two violates the
optimiser's rows less (obstacle rows first). The goal is moved off an obstacle's surface (a
shaft's floor) by twice ``obstacle_margin``, inside the goal box.

Costs (eq. 5.49, 5.50, 5.53, or yours)
--------------------------------------
* ``"distance"`` (eq. 5.49): ``(1 − w) L/t_f + w (t_f − T)²`` with ``L = ∫ √(P₁ẋ² + P₂ẏ² + P₃ż²) dt``
  (``speed_weights``); ``w = 1, T = 0`` minimum time, ``T > 0`` arrival at T, ``w = 0`` minimum
  mean speed ("minimum distance", Table 5.1).
* ``"fuel"`` (eq. 5.50): ``Φ_u = ∫ P₁ u₁² dt`` — see docs/decisions.md for why not ``1/t_f``.
* ``"radial"`` (eq. 5.53–5.55): eq. 5.49 with ``P_γ ∫ |V_γ| / D² dt`` added to the path term, ``V_γ``
  the radial velocity ``v·(p − c)/D`` towards each sphere obstacle's centre ``c``, ``D = |p − c|``
  (``|·|`` smoothed by 1 cm/s).
* a callable ``cost(t, x, u) -> float`` on the node times, states and inputs (gradient by
  finite differences of the free variables).

Constraints, gradients, success
-------------------------------
All of :func:`~quad_drake.planning.constraints.mission_constraints` at the N nodes (equidistant in
s, eq. 5.12), obstacles on an ``obstacle_factor``× finer grid (positions only: cheap), ``V > 0``
and ``|P′| > 0`` inside, and ``t_f ≤`` the time budget. Times between nodes are the exact
``∫ ds/λ`` by Gauss–Legendre (the thesis's eq. 5.12–5.14 trapezoid on chords is reported as
``t_final_eq513``). Gradients are exact, forward-mode (:mod:`~quad_drake.planning.direct.jets`)
chained with the flat map's and the constraints' analytic Jacobians. Success = solver converged
AND every constraint holds on a dense grid; otherwise nodes are inserted around the worst
violation and the plan re-solved warm (``max_refinements``).

Zero speed in mid-flight (section 8.4)
--------------------------------------
``V = 0`` or ``P′ = 0`` strictly inside the flight makes time undefined. The optimiser keeps both
positive, and :meth:`DirectMethodPlanner.reference_of` refuses such a polynomial with
:class:`ZeroSpeedError`; a mission that needs to stop mid-way must be flown as two plans (stop at
the waypoint, re-plan from rest) — never a NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from quad_drake.flatness import (
    FlatnessSingularityError,
    flat_to_state_input,
    flat_to_state_input_jacobian,
    state_input_to_flat,
)
from quad_drake.limits import (
    ARRIVAL_WEIGHT,
    COST_WEIGHT,
    DIRECT_ORDER,
    GRID_FACTOR,
    ITERATIONS,
    NODE_MARGIN,
    NODES,
    OBSTACLE_MARGIN,
    REFINEMENTS,
    REST_SPEED,
    SPEED_FREE,
    TIME,
)
from quad_drake.planning.constraints import (
    SphereObstacle,
    Violation,
    clear_goal,
    split_constraints,
)
from quad_drake.planning.direct import jets
from quad_drake.planning.direct.guesses import Guesses
from quad_drake.planning.direct.plan import GL_W, DirectReference, VirtualPlan
from quad_drake.planning.direct.structure import structure
from quad_drake.planning.problem import PlanningError, PlanningProblem
from quad_drake.planning.program import SOLVERS, NonlinearProgram, ProgramCache, SolverSettings
from quad_drake.planning.result import PlanResult
from quad_drake.planning.rows import RowBlocks
from quad_drake.planning.solve import solve_loop, time_left
from quad_drake.schema import integer, number, numbers_of
from quad_drake.vehicle import G

__all__ = [
    "PlanningError",
    "ZeroSpeedError",
    "Boundary",
    "DirectOptions",
    "DirectResult",
    "DirectReference",
    "DirectMethodPlanner",
    "COSTS",
]

COSTS = ("distance", "fuel", "radial")
_V_FLOOR = 1e-9
_RADIAL_EPS = 1e-2
_TANGENT_MIN = 0.05
"""Smallest |Q| / distance accepted inside the flight."""


class ZeroSpeedError(PlanningError):
    """The speed (or the path tangent) vanishes strictly inside the flight: λ = dτ/dt = 0 there,
    time is undefined (thesis section 8.4)."""


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Boundary:
    """A boundary state as flat derivatives ``flat[k, j]`` = k-th time derivative (k = 0..3) of
    output j ∈ (x, y, z, ψ); ``moving`` selects eq. 5.24–5.29 (else rest, eq. 5.30–5.31)."""

    flat: np.ndarray
    moving: bool

    @classmethod
    def rest(cls, position, yaw: float = 0.0) -> "Boundary":
        flat = np.zeros((4, 4))
        flat[0, :3] = np.asarray(position, dtype=float)
        flat[0, 3] = float(yaw)
        return cls(flat, False)

    @classmethod
    def from_flat(cls, flat, rest_speed: float = 0.05) -> "Boundary":
        """From flat derivatives (≥ 4, 4) — e.g. ``reference.flat(t)[:, :, 0]`` of an earlier plan."""
        flat = np.asarray(flat, dtype=float)[:4]
        if flat.shape != (4, 4) or not np.all(np.isfinite(flat)):
            raise PlanningError(f"a boundary needs finite flat derivatives (4, 4), got shape {flat.shape}")
        if np.linalg.norm(flat[1, :3]) < rest_speed:
            return cls.rest(flat[0, :3], flat[0, 3])
        return cls(flat.copy(), True)

    @classmethod
    def from_state(cls, x, u1: float | None = None, u1_dot: float = 0.0, rest_speed: float = 0.05) -> "Boundary":
        """From a measured state (docs/conventions.md order); ``u1`` defaults to level flight (``z̈ = 0``)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (12,) or not np.all(np.isfinite(x)):
            raise PlanningError(f"a start state must be 12 finite numbers, got {x!r}")
        if u1 is None:
            u1 = G / max(math.cos(x[6]) * math.cos(x[7]), 1e-3)
        flat = state_input_to_flat(x, np.array([u1, 0.0, 0.0, 0.0]), u1_dot=u1_dot)
        return cls.from_flat(flat, rest_speed)


@dataclass(frozen=True)
class DirectOptions:
    """Settings of :class:`DirectMethodPlanner` (the defaults are the thesis's where it gives them)."""

    order: int = 7
    """Path polynomial order (5, 6, 7 or higher; eq. 5.23 / 5.32–5.39)."""
    moving_order: int | None = 8
    """Path order tried first when a plan with a moving end (a re-plan in flight) fails at
    ``order`` (None: never). A moving end's jerk is given (continuity to the jerk) where a rest
    end's is free, so at order 7 a re-plan's whole path is fixed by τ_f and the final jerk —
    often too little to go round an obstacle that has just appeared; order 8 gives back the
    three free path variables of a rest-to-rest plan of order 7 (docs/decisions.md)."""
    nodes: int = 20
    speed_free: int = 2
    """Free coefficients of the speed polynomial (2: 5th-order V of eq. 5.48 for rest-to-rest)."""
    solver: str = "snopt"
    cost: str | Callable = "distance"
    """"distance" (eq. 5.49), "fuel" (5.50), "radial" (5.53) or ``callable(t, x, u) -> float``."""
    w: float | None = None
    """Weight of eq. 5.49; None: the problem's ``w`` (a mission's ``[planner] w``)."""
    arrival: float | None = None
    """T of eq. 5.49 (s), 0 = minimum time; None: the problem's ``arrival`` (a mission's
    ``[planner] arrival_s``)."""
    speed_weights: tuple = (1.0, 1.0, 1.0)
    """P₁, P₂, P₃ of eq. 5.49."""
    radial_weight: float = 1.0
    """P_γ of eq. 5.53."""
    margin: float = 2e-3
    """Node margin: a fraction of each input/tilt bound's range (absolute for other rows) kept
    free at the nodes, so that the polynomial's bulge between nodes stays inside the limit."""
    obstacle_margin: float = 0.05
    obstacle_factor: int = 4
    max_refinements: int = 6
    rest_speed: float = 0.05
    """Below this speed (m/s) an end is at rest (eq. 5.30–5.31)."""
    max_iterations: int = 150
    """SNOPT's major-iteration limit (IPOPT: three times as many)."""
    speed: str = "lambda"
    """"V": the speed polynomial of eq. 5.48, λ = V/|P′| (eq. 5.15); "lambda": λ = dτ/dt itself
    is the polynomial (V = λ|P′| follows) — see the module docstring."""
    escalation: tuple = (("lambda", 4), ("V", 2))
    """(speed, speed_free) tried in turn after a solver failure."""

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise PlanningError(f"unknown solver {self.solver!r}; known: {', '.join(SOLVERS)}")
        if not callable(self.cost) and self.cost not in COSTS:
            raise PlanningError(f"unknown cost {self.cost!r}; known: {', '.join(COSTS)} or a callable")
        if self.speed not in ("V", "lambda"):
            raise PlanningError(f"unknown speed parametrisation {self.speed!r}; known: V, lambda")
        checks = ((integer, "order", DIRECT_ORDER), (integer, "moving_order", DIRECT_ORDER),  # eq. 5.23: >= 5
                  (integer, "nodes", NODES), (integer, "speed_free", SPEED_FREE),
                  (integer, "obstacle_factor", GRID_FACTOR), (integer, "max_refinements", REFINEMENTS),
                  (integer, "max_iterations", ITERATIONS), (number, "w", ARRIVAL_WEIGHT),
                  (number, "arrival", TIME), (number, "radial_weight", COST_WEIGHT),
                  (number, "margin", NODE_MARGIN), (number, "obstacle_margin", OBSTACLE_MARGIN),
                  (number, "rest_speed", REST_SPEED))
        for check, name, bounds in checks:
            if getattr(self, name) is not None or name not in ("moving_order", "w", "arrival"):
                check(getattr(self, name), name, bounds, PlanningError)
        numbers_of(self.speed_weights, "speed_weights", 3, COST_WEIGHT, PlanningError)


@dataclass
class DirectResult(PlanResult):
    """A :class:`~quad_drake.planning.result.PlanResult` of the direct method, with its variables."""

    variables: np.ndarray | None = None
    """The scaled decision variables of the solution (a warm start for this parametrisation)."""
    tau_f: float = float("nan")
    s_nodes: np.ndarray | None = None
    basis: str = "tau^k/max(1,k(k-1))"
    speed: str = "lambda"
    """The speed parametrisation of this solution (``variables`` belong to it)."""
    speed_free: int = 2
    order: int = 7
    """The path order of this solution."""

    @property
    def t_final_eq513(self) -> float:
        """t_f by the thesis's eq. 5.12–5.14 (Δt = 2 s_j / (V_j + V_{j−1}) on the chords between
        the nodes), for comparison with the exact ``t_final``."""
        if self.reference is None or self.s_nodes is None:
            return float("nan")
        plan = self.reference.plan
        chord = np.linalg.norm(np.diff(plan.positions(self.s_nodes), axis=0), axis=1)
        speed = np.maximum(plan.speed_at(self.s_nodes), 1e-12)
        return float(np.sum(2.0 * chord / (speed[1:] + speed[:-1])))


# ---------------------------------------------------------------------------------------------
class DirectMethodPlanner(Guesses):
    """The chapter 5 planner: ``DirectMethodPlanner(mission_or_problem, options).solve()``.

    ``start``/``end`` (:class:`Boundary`) override the problem's start state / hover at the goal;
    :meth:`replan` starts again from a state in flight, reusing the structure and, through
    ``programs`` (shared with the planners it makes), the solver's programs.
    """

    def __init__(self, mission_or_problem, options: DirectOptions = DirectOptions(),
                 start: Boundary | None = None, end: Boundary | None = None, previous=None,
                 programs: ProgramCache | None = None):
        if isinstance(mission_or_problem, PlanningProblem):
            problem = mission_or_problem
        else:
            problem = PlanningProblem.from_mission(mission_or_problem)
        self.problem = problem
        self.options = options
        self.w = problem.w if options.w is None else float(options.w)
        self.arrival = problem.arrival if options.arrival is None else float(options.arrival)
        self.start = start if start is not None else Boundary.from_state(problem.start, rest_speed=options.rest_speed)
        if end is None:  # hover at the goal, moved off an obstacle's surface (a shaft's floor)
            end = Boundary.rest(clear_goal(problem.goal, problem.obstacles, 2 * options.obstacle_margin),
                                problem.goal_yaw)
        self.end = end
        self.previous = previous
        """``(reference, t)``: the plan being flown and the time on it at this plan's start (a
        re-plan): :meth:`default_guess` also fits its remainder (:meth:`guess_from`)."""
        self._programs = programs if programs is not None else ProgramCache()
        self.distance = float(np.linalg.norm(self.end.flat[0, :3] - self.start.flat[0, :3]))
        if not (self.start.moving or self.end.moving) and self.distance < 1e-6:
            raise ZeroSpeedError("start and goal coincide: a rest-to-rest flight of zero length has no "
                                 "speed profile (V = 0 throughout)")
        # input and tilt limits become two-sided bounds on u and (φ, θ); the goal is met exactly.
        # A heading that never changes (ψ constant, u4 ≡ 0) needs no yaw-acceleration rows.
        steady_yaw = (self.start.flat[0, 3] == self.end.flat[0, 3]
                      and not np.any(self.start.flat[1:, 3]) and not np.any(self.end.flat[1:, 3]))
        self.bounded, self.general, self.obstacles = split_constraints(
            [c for c in problem.constraints if not c.terminal], steady_yaw=steady_yaw)
        self.spheres = tuple(c for c in self.obstacles if isinstance(c, SphereObstacle))
        self._detours = self._find_detours()
        self._layout(np.linspace(0.0, 1.0, options.nodes))

    # -- variables ----------------------------------------------------------------------------
    def _layout(self, s_nodes):
        """Variables and matrices for the nodes ``s_nodes`` (equidistant in s = τ/τ_f at first,
        eq. 5.12; refinement inserts nodes where the dense check failed)."""
        o = self.options
        self.s_nodes = np.asarray(s_nodes, dtype=float)
        self.nodes = len(self.s_nodes)
        self.S = structure(o.order, o.speed_free, not self.start.moving, not self.end.moving,
                            tuple(self.s_nodes), o.obstacle_factor, o.speed)
        jerk_free = self.S.nb == 4
        i = 0
        self.i_tau = None
        if self.start.moving or self.end.moving:
            self.i_tau, i = 0, 1
        self.i_j0 = self.i_jf = None
        if jerk_free and not self.start.moving:
            self.i_j0, i = slice(i, i + 3), i + 3
        if jerk_free and not self.end.moving:
            self.i_jf, i = slice(i, i + 3), i + 3
        self.i_speed, i = slice(i, i + o.speed_free), i + o.speed_free
        self.i_path, i = slice(i, i + 3 * self.S.n_pf), i + 3 * self.S.n_pf
        self.n_var = i
        d = max(self.distance, 1.0)
        self.scale = np.ones(i)
        for sl in (self.i_j0, self.i_jf, self.i_path):
            if sl is not None:
                self.scale[sl] = 30.0 * d  # s-jerks of a smooth rest-to-rest flight: ~30 × distance
        # free speed coefficients: V in tens of m/s; λ_s = ds/dt in units of 1/T when the arrival
        # time T is given (t_f and the cost then move by O(T), not O(T²), per unit variable);
        # minimum time starts from the time-scaled guess instead (:meth:`time_scaled`), λ_s in 1/s
        if o.speed == "V":
            self.scale[self.i_speed] = 10.0
        else:
            self.scale[self.i_speed] = 1.0 / self.expected_time() if self.arrival > 0 else 1.0
        self.blocks = self._row_blocks()
        self._last_evaluation = (None, None)

    def expected_time(self, speed: float | None = None) -> float:
        """The flight time the guesses aim at (s): the arrival time T, else the distance at a
        cruise ``speed`` (default ``min(2, distance/2)`` m/s) on a smooth rest-to-rest profile,
        within the time budget."""
        budget = self.problem.duration
        if self.arrival > 0:
            return min(self.arrival, budget)
        cruise = speed if speed is not None else min(2.0, 0.5 * max(self.distance, 0.5))
        return min(budget, max(self.distance, 0.5) * 1.875 / cruise)

    def tau_f(self, z) -> float:
        return float(z[self.i_tau] * self.scale[self.i_tau]) if self.i_tau is not None else self.distance

    # -- polynomial coefficients as jets ------------------------------------------------------
    def _coefficient_jets(self, zp):
        """Path (1+n, M+1, 4), Ṽ (1+n, nv) and Q (1+n, nq, 3) coefficient jets at physical ``zp``."""
        n, S, nb = self.n_var, self.S, self.S.nb
        sc = self.scale
        b = jets.constant(np.zeros((2 * nb, 4)), n)
        vb = jets.constant(np.zeros(S.VMb.shape[1]), n)
        tau = zp[self.i_tau] if self.i_tau is not None else self.distance
        iv = 0
        for end, row0, jerk in ((self.start, 0, self.i_j0), (self.end, nb, self.i_jf)):
            f = end.flat
            b[0, row0] = f[0]
            if end.moving:
                for k in range(1, nb):
                    b[0, row0 + k] = tau**k * f[k]
                    b[1 + self.i_tau, row0 + k] = k * tau ** (k - 1) * f[k] * sc[self.i_tau]
                if self.options.speed == "lambda":
                    vb[0, iv] = 1.0 / tau
                    vb[1 + self.i_tau, iv] = -sc[self.i_tau] / tau**2
                else:
                    v, a, j = f[1, :3], f[2, :3], f[3, :3]
                    sp = float(np.linalg.norm(v))
                    va = float(v @ a)
                    vs = va / sp
                    vss = (a @ a + v @ j) / sp - va**2 / sp**3
                    vb[0, iv:iv + 3] = [sp, tau * vs, tau**2 * vss]
                    vb[1 + self.i_tau, iv + 1:iv + 3] = np.array([vs, 2 * tau * vss]) * sc[self.i_tau]
                iv += 3
            else:
                if jerk is not None:
                    b[0, row0 + 3, :3] = zp[jerk]
                    b[1 + np.arange(jerk.start, jerk.stop), row0 + 3, :3] = np.diag(sc[jerk])
                iv += 2 if self.options.speed == "V" else 0
        C = S.Mb @ b
        if S.n_pf:
            pf = jets.constant(np.zeros((S.n_pf, 4)), n)
            pf[0, :, :3] = zp[self.i_path].reshape(S.n_pf, 3)
            idx = np.arange(self.i_path.start, self.i_path.stop).reshape(S.n_pf, 3)
            r, c = np.indices(idx.shape)
            pf[1 + idx, r, c] = sc[idx]
            C = C + S.Mf @ pf
        fv = jets.constant(zp[self.i_speed], n)
        fv[1 + np.arange(self.i_speed.start, self.i_speed.stop), np.arange(self.options.speed_free)] = sc[self.i_speed]
        Vc = vb @ S.VMb.T + fv @ S.VMf.T
        Vt = Vc @ S.DV.T
        Q = S.DQ @ C[:, :, :3]
        return C, Vt, Q, Vc

    def plan_of(self, z) -> VirtualPlan:
        zp = np.asarray(z, dtype=float) * self.scale
        C, Vt, Q, Vc = self._coefficient_jets(zp)
        return VirtualPlan(C[0], Vc[0], Vt[0], Q[0], self.tau_f(z), self.options.speed)

    def reference_of(self, z) -> DirectReference:
        """The reference of scaled variables ``z``; :class:`ZeroSpeedError` if V or |P′| vanishes
        (or V turns negative) anywhere in the flight."""
        plan = self.plan_of(z)
        zero = plan.zero_speed()
        if zero is not None:
            s, what = zero
            raise ZeroSpeedError(
                f"{what} vanishes at s = τ/τ_f = {s:.4g}: zero speed during flight makes λ = dτ/dt = 0 "
                "and time undefined (thesis section 8.4); the direct method plans only flights with "
                "V > 0 between the ends (stop at a waypoint as two plans)")
        return DirectReference(plan)

    # -- evaluation ---------------------------------------------------------------------------
    def objective(self, z) -> float:
        """The cost of scaled variables ``z`` as the optimiser sees it (topology plots, Fig. 5.4);
        NaN where the flight would stop midway (λ or |P′| reaches 0) or the flat map is singular."""
        ev = self._evaluate_flying(z)
        return float("nan") if ev is None else float(self._cost(z, ev)[0])

    def nodes_of(self, z):
        """``(t, x, u)`` at the nodes for scaled variables ``z`` (None where :meth:`objective` is NaN)."""
        ev = self._evaluate_flying(z)
        return None if ev is None else (ev["t"][0], ev["x"], ev["u"])

    def _evaluate_flying(self, z):
        """:meth:`_evaluate`, or None where the flight would stop midway (no time defined)."""
        return None if self.plan_of(z).zero_speed() is not None else self._evaluate(z)

    def _cost(self, z, ev):
        """Cost jet (value, gradient) of the configured cost."""
        return self._user_cost(z, ev) if callable(self.options.cost) else self._cost_jet(ev)

    def _evaluate(self, z):
        """Node states/inputs with Jacobians, times, cost and constraint rows for scaled ``z``
        (the last point's kept: a re-plan's warm guess is judged (:meth:`guess_violation`), then
        solved from)."""
        z = np.asarray(z, dtype=float)
        key = z.tobytes()  # a new node set starts a new memo (_layout)
        if self._last_evaluation[0] != key:
            self._last_evaluation = (key, self._evaluate_at(z))
        return self._last_evaluation[1]

    def _evaluate_at(self, z):
        S, n = self.S, self.n_var
        zp = np.asarray(z, dtype=float) * self.scale
        C, Vt, Q, _ = self._coefficient_jets(zp)
        N = self.nodes
        pd = (S.Bp2 @ C).reshape(1 + n, 5, N, 4)  # τ-derivatives 0..4 of the flat outputs
        vd = (Vt @ S.Bv2.T).reshape(1 + n, 4, N)
        vd[:, 0] = jets.floor(vd[:, 0], _V_FLOOR)
        if self.options.speed == "V":  # λ = Ṽ / |Q| (eq. 5.15) as truncated series
            qd = jets.to_series((S.Bq2 @ Q).reshape(1 + n, 4, N, 3))
            norm2 = sum(jets.series_mul(qd[..., j], qd[..., j], 4) for j in range(3))
            norm2[:, 0] = jets.floor(norm2[:, 0], _V_FLOOR**2)
            lam = jets.from_series(jets.series_div(jets.to_series(vd), jets.series_sqrt(norm2)))
        else:  # λ is the polynomial
            lam = vd
        sigma = jets.time_derivatives(pd, lam[..., None])  # (1+n, 5, N, 4), eq. 5.16–5.18
        try:
            x, u, dx, du = flat_to_state_input_jacobian(sigma[0].transpose(0, 2, 1), pitch_beyond_90=True)
        except FlatnessSingularityError:
            return None
        grad = sigma[1:].transpose(2, 1, 3, 0).reshape(N, 20, n)  # d sigma[k, :, j] / dz per node
        Jx = dx.reshape(N, 12, 20) @ grad
        Ju = du.reshape(N, 4, 20) @ grad
        # node times: ∫ |Q|/Ṽ ds by Gauss–Legendre between nodes (eq. 5.12–5.14, exact λ)
        vg = jets.floor(Vt @ S.Gv.T, _V_FLOOR)
        if self.options.speed == "V":
            qg = S.Gq @ Q
            inv_lam = jets.div(jets.sqrt(jets.floor(sum(jets.square(qg[..., j]) for j in range(3)), _V_FLOOR**2)), vg)
        else:
            inv_lam = jets.reciprocal(vg)
        dt = S.g_half * (inv_lam.reshape(1 + n, -1, len(GL_W)) @ GL_W)
        t = np.concatenate([np.zeros((1 + n, 1)), np.cumsum(dt, axis=1)], axis=1)
        ev = {"C": C, "Vt": Vt, "Q": Q, "sigma": sigma, "x": x, "u": u, "Jx": Jx, "Ju": Ju, "dt": dt, "t": t}
        return ev

    def _length(self, C):
        S = self.S
        ps = S.Lp @ C[:, :, :3]
        P = np.asarray(self.options.speed_weights, dtype=float)
        speed = jets.sqrt(jets.floor(sum(P[j] * jets.square(ps[..., j]) for j in range(3)), 1e-18))
        return (S.l_half * (speed.reshape(speed.shape[0], -1, len(GL_W)) @ GL_W)).sum(axis=1)

    @staticmethod
    def _trapezoid(f, dt):
        """∫ f dt over the nodes (jets (1+n, N) and interval jets (1+n, N−1))."""
        return (0.5 * (jets.mul(f[:, 1:], dt) + jets.mul(f[:, :-1], dt))).sum(axis=1)

    def _cost_jet(self, ev):
        o, n = self.options, self.n_var
        tf = ev["t"][:, -1]
        time_term = self.w * jets.square(tf - np.eye(1 + n)[0] * self.arrival)
        if o.cost == "fuel":
            u1 = np.concatenate([ev["u"][None, :, 0], ev["Ju"][:, 0, :].T], axis=0)
            return self._trapezoid(jets.square(u1), ev["dt"])
        if self.w == 1.0:  # the path term has no weight: minimum time or arrival at T
            return time_term
        path = self._length(ev["C"])
        if o.cost == "radial" and self.spheres:
            sig = ev["sigma"]
            for sphere in self.spheres:
                r = sig[:, 0, :, :3] - np.asarray(sphere.centre)[None, None, :]
                d2 = sum(jets.square(r[..., j]) for j in range(3))
                vr = jets.div(sum(jets.mul(sig[:, 1, :, j], r[..., j]) for j in range(3)), jets.sqrt(d2))
                abs_vr = jets.sqrt(jets.square(vr) + np.eye(1 + n)[0][:, None] * _RADIAL_EPS**2)
                abs_vr = abs_vr - np.eye(1 + n)[0][:, None] * _RADIAL_EPS
                path = path + o.radial_weight * self._trapezoid(jets.div(abs_vr, d2), ev["dt"])
        return (1.0 - self.w) * jets.div(path, tf) + time_term

    def _rows(self, ev):
        """Constraint values and Jacobians (rows, n), block by block of :attr:`blocks`."""
        S = self.S
        x, u, Jx, Ju = ev["x"], ev["u"], ev["Jx"], ev["Ju"]
        filled = {}
        for k, (which, index, _, _) in enumerate(self.bounded):
            filled[f"limit {k}: {which}[{index}]"] = ((x if which == "x" else u)[:, index],
                                                      (Jx if which == "x" else Ju)[:, index, :])
        for k, c in enumerate(self.general):
            g, gx, gu = c.jacobian(x, u)
            filled[f"general {k}"] = g.ravel(), (gx @ Jx + gu @ Ju).reshape(-1, self.n_var)
        if self.obstacles:
            pos = S.Fp @ ev["C"][:, :, :3]
            p12 = np.zeros((pos.shape[1], 12))
            p12[:, :3] = pos[0]
            for k, c in enumerate(self.obstacles):
                g, gx, _ = c.jacobian(p12, None)
                filled[f"obstacle {k}"] = g.ravel(), np.einsum("fmj,gfj->fmg", gx[:, :, :3], pos[1:]).reshape(-1, self.n_var)
        vt = ev["Vt"] @ S.Pv.T  # V > 0 (low degree: a few points suffice), |Q| > 0 at the nodes
        q = S.Pq @ ev["Q"]
        qq = sum(jets.square(q[..., j]) for j in range(3))
        # |Q| ≥ 0.05 × distance inside (a path that folds back on itself would stop there, section
        # 8.4), written as the bounded row −|Q|²/(|Q|² + d²) ≤ −t²/(1 + t²) (the same set): the
        # row |Q|²/d² it replaces reached 10⁴ with Jacobian rows of 10³–10⁴ far from its bound
        # (|Q| ≈ 16–200 × d), against O(1) for every other row, and SNOPT crawled in steps of
        # 10⁻³ on mission iii-retarget (docs/decisions.md)
        qs = max(self.distance, 0.1) ** 2
        tangent = -jets.div(qq, qq + np.eye(1 + self.n_var)[0][:, None] * qs)
        filled["speed > 0"] = -vt[0], -vt[1:].T
        filled["|Q| > 0"] = tangent[0], tangent[1:].T
        filled["t_f <= duration"] = ev["t"][:1, -1], ev["t"][1:, -1][None, :]
        return self.blocks.assemble(filled)

    def _row_blocks(self) -> RowBlocks:
        """The constraint rows of the current nodes, block by block, with their bounds (kinds in
        brackets): the input and tilt limits, two-sided at the nodes (``limit``), the general
        constraints and the obstacles, ``g <= 0``, the obstacles on the fine grid (``general``,
        ``obstacle``), V > 0 (``speed``), |Q| > 0 (``tangent``) and ``t_f`` within the time
        budget (``time``)."""
        o, S = self.options, self.S
        blocks = RowBlocks()
        # at node 0 a measured (moving) state is what it is; its inputs still depend on the snap,
        # which is free, so they keep their limits (without the margin)
        free_state = np.inf if self.start.moving else 0.0

        for k, (which, index, lo, hi) in enumerate(self.bounded):
            m = o.margin * (hi - lo)
            rows_lo, rows_hi = np.full(self.nodes, lo + m), np.full(self.nodes, hi - m)
            free = free_state if which == "x" else 0.0
            rows_lo[0], rows_hi[0] = lo - free, hi + free
            blocks.add(f"limit {k}: {which}[{index}]", "limit", rows_hi, rows_lo)
        for k, c in enumerate(self.general):
            rows = np.full((self.nodes, c.size), -o.margin)
            rows[0] = 0.0 if c.uses_input else free_state
            blocks.add(f"general {k}", "general", rows)
        sf = S.s_fine
        for k, c in enumerate(self.obstacles):
            # An end on an obstacle's boundary (mission iii's ground, a shaft's floor) leaves it
            # like s³ at rest (P′ = P″ = 0): the margin ramps in over the first/last 20 % there.
            ramp = np.ones_like(sf)
            for end, dist in ((self.start, sf), (self.end, 1.0 - sf)):
                p12 = np.zeros((1, 12))
                p12[0, :3] = end.flat[0, :3]
                if c.evaluate(p12, None).max() > -o.obstacle_margin:
                    ramp = np.minimum(ramp, np.minimum(1.0, dist / 0.2) ** 3)
            rows = np.repeat((-o.obstacle_margin * ramp)[:, None], c.size, axis=1)
            rows[[0, -1]] = np.inf  # the ends' positions are boundary conditions, not variables
            blocks.add(f"obstacle {k}", "obstacle", rows)
        blocks.add("speed > 0", "speed", np.full(len(S.Pv), -1e-6))
        blocks.add("|Q| > 0", "tangent", np.full(len(S.Pq), -_TANGENT_MIN**2 / (1.0 + _TANGENT_MIN**2)))
        blocks.add("t_f <= duration", "time", [self.problem.duration])
        return blocks

    def evaluate(self, z):
        """``(cost, gradient (n,), rows (m,), Jacobian (m, n))`` at scaled ``z``, exact, for :class:`~quad_drake.planning.program.NonlinearProgram`."""
        ev = self._evaluate(z)
        if ev is None:  # a degenerate iterate (zero thrust, 90° roll): push back hard
            rows = self.blocks.rows
            return 1e6, np.zeros(self.n_var), np.full(rows, 1e3), np.zeros((rows, self.n_var))
        cost = self._cost(z, ev)
        g, jac = self._rows(ev)
        return float(cost[0]), cost[1:], g, jac

    def _user_cost(self, z, ev):
        def value(e):
            return float(self.options.cost(e["t"][0], e["x"], e["u"]))

        z = np.asarray(z, dtype=float)
        out = np.zeros(1 + self.n_var)
        out[0] = value(ev)
        for i in range(self.n_var):  # central differences: a user's cost has no jets
            h = 1e-5 * max(1.0, abs(z[i]))
            zp, zm = z.copy(), z.copy()
            zp[i] += h
            zm[i] -= h
            ep, em = self._evaluate(zp), self._evaluate(zm)
            out[1 + i] = (value(ep) - value(em)) / (2 * h) if ep is not None and em is not None else 0.0
        return out

    def program(self) -> NonlinearProgram:
        """The program of the current nodes, from the planner's :class:`ProgramCache`, which its
        re-plans share (each a new planner of the same shape)."""
        o = self.options
        lb, ub = self.blocks.bounds()
        box = None
        if self.i_tau is not None:
            lo, hi = np.full(self.n_var, -np.inf), np.full(self.n_var, np.inf)
            lo[self.i_tau], hi[self.i_tau] = 1e-2, 1e3
            box = (lo, hi)
        settings = SolverSettings(o.solver, major_iterations=o.max_iterations, ipopt_iteration_factor=3)
        return self._programs.program(self.n_var, self.evaluate, lb, ub, settings, box=box,
                                      linear=self._leaving_rows())

    def _leaving_rows(self) -> list:
        """A rest end on an obstacle's surface (mission iii's start on the ground) leaves it like
        ``P‴ s³/6``: its free jerk must point out of the obstacle, ``∇g · P‴(0) ≤ −δ`` at the
        start and ``∇g · P‴(1) ≥ δ`` at the end (linear in the jerks: SNOPT's constant rows).
        The smooth ground row alone tolerates a few µm of penetration there (``−ε²/4b``), which
        the exact dense check refuses."""
        rows = []
        for end, jerk, sign in ((self.start, self.i_j0, 1.0), (self.end, self.i_jf, -1.0)):
            if end.moving or jerk is None:
                continue
            p12 = np.zeros((1, 12))
            p12[0, :3] = end.flat[0, :3]
            for c in self.obstacles:
                if c.evaluate(p12, None).max() <= -self.options.obstacle_margin:
                    continue
                grad = c.jacobian(p12, None)[1][0, 0, :3]
                if not np.linalg.norm(grad) > 0:
                    continue
                A = np.zeros((1, self.n_var))
                A[0, jerk] = sign * grad * self.scale[jerk]
                delta = 0.01 * self.scale[jerk.start]  # 1 % of a typical rest-to-rest s-jerk
                rows.append((A, [-np.inf], [-delta]))
        return rows

    def refine(self, reference, violation: Violation) -> None:
        """A violation between nodes: insert its instant and its interval's neighbours' midpoints
        as nodes. A flat-map singularity between nodes (e.g. u1 < 0 while a minimum-time climb
        brakes) comes without an instant: the last regular point of a fine grid before the first
        singular one is used (the flat map at the new node is defined, so its rows show SNOPT the
        way back)."""
        if violation.time is None or not np.isfinite(violation.time):
            s_bad = self._first_singular_s(reference.plan)
        else:
            s_bad = float(reference.virtual(violation.time)[0])
        i = int(np.clip(np.searchsorted(self.s_nodes, s_bad) - 1, 0, self.nodes - 2))
        lo, hi = max(i - 1, 0), min(i + 2, self.nodes - 1)
        mids = 0.5 * (self.s_nodes[lo:hi] + self.s_nodes[lo + 1:hi + 1])
        self._layout(np.union1d(self.s_nodes, np.append(mids, s_bad)))

    @staticmethod
    def _first_singular_s(plan, points: int = 4001) -> float:
        """The s of a fine grid just before the first point where the flat map of ``plan`` is
        singular (the middle if there is none)."""
        grid = np.linspace(0.0, 1.0, points)
        try:
            flat_to_state_input(plan.flat(grid))
        except FlatnessSingularityError as err:
            return float(grid[min(max(err.index - 1, 1), points - 2)])
        return 0.5

    # -- solving ------------------------------------------------------------------------------
    def solve(self, initial_guess=None) -> DirectResult:
        """Solve from ``initial_guess`` (scaled variables; default: the straight line, or round the
        obstacles it crosses). If SNOPT/IPOPT fails, a plan with a moving end is tried again at
        ``options.moving_order``, then the speed parametrisations of ``options.escalation`` in turn
        (at that order), each from its default guesses; the result reports the attempts in its
        message and the total time."""
        o = self.options
        # a plan with a moving end that fails at its order is tried at moving_order first (from
        # its default guesses); only that order's attempts fall back to other guesses
        raise_order = ((self.start.moving or self.end.moving) and o.moving_order is not None
                       and o.moving_order > o.order)
        order = o.moving_order if raise_order else o.order
        steps = ([(o.speed, o.speed_free)] if raise_order else []) + list(o.escalation)

        def label(speed, free, at):
            return f"{speed}/{free}" + (f" order {at}" if at != o.order else "")

        first = self._solve(initial_guess, fallbacks=not raise_order)
        if first.success or not steps:
            return first
        attempts = [first]
        for speed, free in steps:
            options = replace(o, speed=speed, speed_free=free, order=order, moving_order=None, escalation=(),
                              w=self.w, arrival=self.arrival)
            escalated = DirectMethodPlanner(self.problem, options, start=self.start, end=self.end,
                                            previous=self.previous, programs=self._programs)._solve(None)
            escalated.attempts = [replace(a, guess=f"{label(speed, free, order)} {a.guess}")
                                  for a in escalated.attempts]
            attempts.append(escalated)
            if escalated.success:
                break
        # the successful attempt, else the least infeasible one (never a blind last fallback)
        result = min(attempts, key=lambda r: (not r.success, not r.feasible, r.reference is None,
                                              r.cost if r.feasible else np.inf,
                                              r.worst_violation if np.isfinite(r.worst_violation) else np.inf))
        result.solve_time_s = sum(r.solve_time_s for r in attempts)
        result.evaluations = sum(r.evaluations for r in attempts)
        result.attempts = [a for r in attempts for a in r.attempts]
        tried = ", ".join(label(r.speed, r.speed_free, r.order) for r in attempts)
        result.message = (f"{result.message} (speed parametrisations tried: {tried}; this one "
                          f"{label(result.speed, result.speed_free, result.order)})")
        return result

    def _solve(self, initial_guess=None, fallbacks: bool = True) -> DirectResult:
        o = self.options
        if initial_guess is None:
            name, z = self.named_default_guess()
            if self.arrival == 0.0 and self.w > 0.0:  # time is costed: start at the limits
                name, z = "default", self.time_scaled(z)
        else:
            name, z = "caller", np.asarray(initial_guess, dtype=float)
        if z.shape != (self.n_var,):
            raise PlanningError(f"initial guess must have {self.n_var} variables, got {z.shape}")
        fallbacks = self._fallbacks(caller_guess=initial_guess is not None) if fallbacks else list
        base, z = solve_loop(self, self.problem.constraints, z, fallbacks, o.max_refinements, name)
        blocked = None if base.success else self.problem.blocked()
        if blocked:
            base.message = f"{blocked}; {base.message}"
        if not base.success and self.i_j0 is None and self.i_jf is None and not self.S.n_pf and self.detour_waypoints():
            base.message += (f"; order {o.order} between rest ends leaves no free path variable: the path is "
                             "the straight line, which crosses an obstacle (use order >= 7)")
        return DirectResult.extending(base, variables=z, tau_f=self.tau_f(z), s_nodes=self.s_nodes,
                                      speed=o.speed, speed_free=o.speed_free, order=o.order)

    def replan(self, state, t_now: float, previous: PlanResult | None = None) -> DirectResult:
        """Plan again from ``state`` at ``t_now`` s on the mission clock to the same goal under the
        same constraints and cost, keeping the original arrival instant (T − t_now of eq. 5.49;
        minimum time stays minimum time) and the time budget left.

        ``state``: a measured 12-element state (:meth:`Boundary.from_state`: level-flight thrust)
        or a :class:`Boundary` (e.g. the flat derivatives of the plan being flown, continuous to
        the jerk). Warm start: ``previous`` (the plan being flown, started at its
        ``start_time``) is fitted over its remainder (:meth:`guess_from`) and used unless the cold
        default guess violates the rows less (:meth:`default_guess`)."""
        budget = time_left(t_now, self.problem.duration)
        t_now = float(t_now)
        start = state if isinstance(state, Boundary) else Boundary.from_state(state, rest_speed=self.options.rest_speed)
        arrival = max(self.arrival - t_now, 0.0) if self.arrival > 0 else 0.0
        options = replace(self.options, w=self.w, arrival=arrival)
        problem = replace(self.problem, start=self.problem.start if isinstance(state, Boundary) else state,
                          duration=budget)
        warm = None
        if previous is not None and previous.reference is not None:
            warm = (previous.reference, t_now - previous.start_time)
        result = DirectMethodPlanner(problem, options, start=start, end=self.end, previous=warm,
                                     programs=self._programs).solve()
        result.start_time = t_now
        return result
