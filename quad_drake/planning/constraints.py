"""Inequality constraints of the trajectory optimisers (thesis section 3.4, eq. 3.33–3.42, 4.13, 5.56).

Every constraint is a small object evaluated on many time points at once. The planner evaluates
it on the states and inputs given by the flat map and chains its Jacobians through that map.

Protocol (:class:`Constraint`)
------------------------------
``name``
    Identifies the constraint (an obstacle constraint takes the obstacle's name).
``size``
    Rows per time point; ``row_names`` names each row, e.g. ``"u1 <= u1_max"``.
``evaluate(x, u) -> g``
    ``x`` is ``(N, 12)`` = ``[x, y, z, xd, yd, zd, phi, theta, psi, phid, thetad, psid]`` (docs/conventions.md,
    z down: ground at z = 0, below ground is z > 0), ``u`` is ``(N, 4)`` =
    ``[u1, phi_dd, theta_dd, psi_dd]``; a single point ``(12,)`` / ``(4,)`` counts as ``N = 1``.
    Returns ``g`` with shape ``(N, size)``; the point is feasible iff every ``g <= 0``. Values are
    in natural units (m, m/s, rad, m/s^2) so that a violation reads as "how far over the limit".
    Constraints that do not depend on the input (``uses_input`` false) accept ``u = None``.
``jacobian(x, u) -> (g, dg_dx, dg_du)``
    Analytic and vectorised: ``dg_dx`` is ``(N, size, 12)``, ``dg_du`` is ``(N, size, 4)``
    (zeros when the constraint does not depend on the input).
``active_from_s``
    When the constraint becomes known (an obstacle's detection time; 0 otherwise).
    Informational: nothing here filters on it.
``terminal``
    True for :class:`TerminalBox`, which applies to the final state only
    (:func:`worst_violation` evaluates it at the last point only).

Obstacle constraints (:class:`ObstacleConstraint`) also give the **exact** signed distance
``clearance(p)`` in metres (positive in free space, negative inside the obstacle); the smooth
``g`` is what the optimiser sees, ``clearance`` is what the flight summary (``min_clearance_m``)
and the dense feasibility check (:mod:`quad_drake.planning.feasibility`) judge by.

Decisions (the thesis leaves these open)
----------------------------------------
- **Speed and stability disk** are written as ``(|v|^2 - v_max^2) / (2 v_max)`` and
  ``(phi^2 + theta^2 - r_s^2) / (2 r_s)``: eq. 3.38 / 4.13 squared (smooth everywhere, unlike the
  norm at zero speed) and scaled by a positive constant, so feasibility is unchanged while ``g``
  equals ``|v| - v_max`` (m/s) and ``sqrt(phi^2 + theta^2) - r_s`` (rad) to first order at the
  limit.
- **Tilt** uses the limit as given (90° by default) with ``g <= 0``; the flat map itself raises at
  exactly 90°.
- **Building** ``g`` is eq. 3.41 exactly, with the weights of :class:`quad_drake.missions.Building`
  (metres only along an axis whose half-width equals ``R``); it is evaluated in a scaled form
  (``R·||(dx/a_x, dy/a_y)||_N``) that cannot overflow for distant points.
- **Mineshaft** ("ground plus the shaft cylinder") — one smooth, well-conditioned row whose value
  is approximately a distance in metres and whose gradient has magnitude <= 1. With
  ``a = z - z_top`` (depth below ground), ``b = r - R`` (r the horizontal distance to the axis,
  computed as ``sqrt(dx^2 + dy^2 + delta^2)``, delta = 1e-9, so the gradient is finite — zero
  laterally — on the axis) and ``d = z - z_bottom``, the rock is ``A ∪ B``,
  ``A = {a >= 0, b >= 0}`` (the ground around the hole) and ``B = {d >= 0}`` (the floor). Since
  ``d < a`` this is ``{min(a, max(b, d)) >= 0}``, and the row is
  ``g = smin(a, smax(b, d))`` with ``smin(p, q) = (p + q - sqrt((p - q)^2 + eps^2)) / 2``
  (``<= min``) and ``smax(p, q) = (p + q + sqrt((p - q)^2 + eps^2)) / 2`` (``>= max``),
  ``eps = smoothing`` (default 0.02 m). The equivalent ``smax(smin(a, b), d)`` (same set) is not
  used: with smin outermost the row is strictly negative on the ground away from the shaft
  (``a = 0``, ``b > 0``: ``g ≈ -eps^2 / (4 b)``), so the start of mission iii is feasible without
  any margin, whereas ``smax(smin(a, b), d)`` there is ``≈ -eps^2 / (4 b) + eps^2 / (4 depth)``,
  positive whenever ``b > depth`` (+7.5e-6 m at the start of mission iii). ``smin`` is slightly
  optimistic (by at most ``eps/2``, at the rim corner where ``a = b``) and ``smax`` slightly
  pessimistic (at the bottom corner of the shaft, and by about ``eps^2 / (4 R)`` on the floor at
  the axis: a point exactly on the floor there, like mission iii's goal, reads ``g ≈ +3e-5 m``;
  the terminal box lets the final point sit above the floor). The planner tightens obstacle rows
  by a 5 cm margin at every node after the start, which more than covers ``eps/2``, and its
  dense feasibility check uses the exact geometry (``-clearance``). Guarantees: wherever
  ``g <= -eps/2`` the exact clearance is ``>= 0``, and wherever the clearance is ``< -eps`` (a
  real penetration) ``g > 0``. One row also covers the floor everywhere, so no second, redundant
  row is needed (it would be degenerate at the goal, which lies on the floor).
- **Gradients at singular points** (sphere centre, building centre) are returned as zero rows,
  never NaN.
"""

from __future__ import annotations

import math
from typing import Iterable, NamedTuple, Sequence

import numpy as np

from quad_drake.jit import compiled
from quad_drake.vehicle import ControlLimits

__all__ = [
    "Constraint",
    "ObstacleConstraint",
    "InputLimits",
    "TiltLimits",
    "StabilityDisk",
    "SpeedLimit",
    "SphereObstacle",
    "BuildingObstacle",
    "MineshaftObstacle",
    "TerminalBox",
    "Violation",
    "mission_constraints",
    "obstacle_constraint",
    "worst_violation",
    "min_clearance",
    "split_constraints",
    "DEFAULT_SHAFT_SMOOTHING_M",
]

NX = 12
"""State dimension (docs/conventions.md)."""
NU = 4
"""Input dimension (docs/conventions.md)."""
DEFAULT_SHAFT_SMOOTHING_M = 0.02
"""Smoothing eps of the mineshaft row's smooth min / max (m): the row is optimistic by at most
eps/2 at the rim corner."""
_SHAFT_AXIS_DELTA_M = 1e-9
"""delta in ``r = sqrt(dx^2 + dy^2 + delta^2)``: finite (zero lateral) gradient on the axis."""

# state indices
_P = slice(0, 3)
_V = slice(3, 6)
_PHI, _THETA = 6, 7


def _as_points(a, width: int, what: str) -> np.ndarray:
    """``a`` as a float array (N, width) — or an object array of Drake AutoDiffXd scalars, which
    ``evaluate`` propagates (the gradient study) —; a single point (width,) becomes N = 1."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 2 and a.shape[1] == width:
        return a  # already points (the planners' node arrays): no conversions
    a = np.asarray(a)
    a = a if a.dtype == object else np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{what} must have shape (N, {width}) or ({width},), got {a.shape}")
    return a


def _norm3(d) -> np.ndarray:
    """``|d|`` over the last axis of length 3, summed in numpy's order (its reduction over a
    short last axis is 2x slower)."""
    return np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2])


def _as_positions(p) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.shape[-1:] != (3,):
        raise ValueError(f"positions must have shape (..., 3), got {p.shape}")
    return p


class Constraint:
    """Base class of the constraints: see the module docstring for the protocol.

    Subclasses set ``name``, ``size``, ``row_names`` and implement ``_evaluate(x, u)`` and
    ``_jacobian(x, u)`` on validated ``(N, 12)`` / ``(N, 4)`` (or None) arrays; ``_jacobian``
    returns ``(g, dg_dx, dg_du)`` where ``dg_du`` may be None for state-only constraints.
    """

    name: str = "constraint"
    size: int = 0
    row_names: tuple[str, ...] = ()
    active_from_s: float = 0.0
    terminal: bool = False
    """Applies to the final state only."""
    uses_input: bool = False
    """Whether ``g`` depends on ``u`` (otherwise ``u`` may be None)."""
    linear_form: tuple | None = None
    """``(A (size, 16), b (size,))`` when ``g = A [x, u] + b`` (the compiled dense check reads it)."""
    norm_form: tuple | None = None
    """``(start, stop, bound)`` when ``g`` is :func:`_norm_bound_row` of ``x[start:stop]`` (the
    compiled dense check reads it)."""

    def _prepare(self, x, u):
        x = _as_points(x, NX, "x")
        if u is None:
            if self.uses_input:
                raise ValueError(f"constraint {self.name!r} needs the inputs u (N, 4)")
        else:
            u = _as_points(u, NU, "u")
            if u.shape[0] != x.shape[0]:
                raise ValueError(f"x has {x.shape[0]} points but u has {u.shape[0]}")
        return x, u

    def evaluate(self, x, u=None) -> np.ndarray:
        """``g`` (N, size) at states ``x`` (N, 12) and inputs ``u`` (N, 4); feasible iff ``g <= 0``."""
        x, u = self._prepare(x, u)
        return self._evaluate(x, u)

    def jacobian(self, x, u=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(g (N, size), dg_dx (N, size, 12), dg_du (N, size, 4))``, analytic."""
        x, u = self._prepare(x, u)
        g, dg_dx, dg_du = self._jacobian(x, u)
        if dg_du is None:
            dg_du = np.zeros((x.shape[0], self.size, NU))
        return g, dg_dx, dg_du

    def _evaluate(self, x, u) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _jacobian(self, x, u):  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, size={self.size})"


# --------------------------------------------------------------------------------------------
# Control and state limits (eq. 3.33–3.38, 4.13)


class InputLimits(Constraint):
    """``u1_min <= u1 <= u1_max`` and ``|u2|, |u3|, |u4| <= angular_accel_max`` (eq. 3.33–3.37).

    Eight rows in m/s^2 (u1) and rad/s^2 (u2–u4): each two-sided bound is two rows.
    """

    uses_input = True

    def __init__(self, limits: ControlLimits | None = None, name: str = "input limits"):
        self.limits = limits = ControlLimits() if limits is None else limits
        self.name = name
        a = float(limits.angular_accel_max)
        # g = A u + b  with constant A (8, 4)
        A = np.zeros((8, NU))
        b = np.zeros(8)
        A[0, 0], b[0] = -1.0, float(limits.u1_min)
        A[1, 0], b[1] = 1.0, -float(limits.u1_max)
        rows = ["u1 >= u1_min", "u1 <= u1_max"]
        for k, uname in enumerate(("u2", "u3", "u4"), start=1):
            A[2 * k, k], b[2 * k] = 1.0, -a
            A[2 * k + 1, k], b[2 * k + 1] = -1.0, -a
            rows += [f"{uname} <= angular_accel_max", f"{uname} >= -angular_accel_max"]
        self._A, self._b = A, b
        self.linear_form = (np.hstack([np.zeros((8, NX)), A]), b)
        self.size = 8
        self.row_names = tuple(rows)

    def _evaluate(self, x, u):
        return u @ self._A.T + self._b

    def _jacobian(self, x, u):
        n = x.shape[0]
        return (self._evaluate(x, u), np.zeros((n, self.size, NX)),
                np.broadcast_to(self._A, (n, self.size, NU)).copy())


class TiltLimits(Constraint):
    """``|phi| <= tilt_max`` and ``|theta| <= tilt_max`` (eq. 3.31–3.32), four rows in rad.

    The limit is used as given (90° by default); the flat map itself raises at exactly 90°.
    """

    def __init__(self, limits: ControlLimits | float | None = None, name: str = "tilt limits"):
        if limits is None:
            limits = ControlLimits()
        self.tilt_max = float(limits.tilt_max if isinstance(limits, ControlLimits) else limits)
        self.name = name
        self.size = 4
        self.row_names = ("phi <= tilt_max", "phi >= -tilt_max",
                          "theta <= tilt_max", "theta >= -tilt_max")
        A = np.zeros((4, NX))
        A[0, _PHI], A[1, _PHI], A[2, _THETA], A[3, _THETA] = 1.0, -1.0, 1.0, -1.0
        self._A = A
        self.linear_form = (np.hstack([A, np.zeros((4, NU))]), np.full(4, -self.tilt_max))

    def _evaluate(self, x, u):
        return x @ self._A.T - self.tilt_max

    def _jacobian(self, x, u):
        n = x.shape[0]
        return self._evaluate(x, u), np.broadcast_to(self._A, (n, 4, NX)).copy(), None


class _NormBound(Constraint):
    """``|x[indices]| <= bound`` as one smooth row, ``g = (|x[indices]|^2 - bound^2) / (2 bound)``:
    the squared form is smooth everywhere (also at zero) and ``g`` equals ``|x[indices]| - bound``
    to first order at the limit."""

    indices: slice = slice(0, 0)
    """The state's entries bounded (a slice: a view, not numpy's copy by a list of indices)."""

    def __init__(self, bound: float, name: str, row: str):
        if not bound > 0:
            raise ValueError(f"{name} bound must be > 0, got {bound}")
        self.bound = float(bound)
        self.name = name
        self.size = 1
        self.row_names = (row,)
        self.norm_form = (self.indices.start, self.indices.stop, self.bound)

    def _evaluate(self, x, u):
        part = x[:, self.indices]
        return _norm_bound_row((part * part).sum(axis=1), self.bound)[:, None]

    def _jacobian(self, x, u):
        d = np.zeros((x.shape[0], 1, NX))
        d[:, 0, self.indices] = x[:, self.indices] / self.bound
        return self._evaluate(x, u), d, None


class StabilityDisk(_NormBound):
    """Stability envelope ``phi^2 + theta^2 <= r_s^2`` (eq. 4.13), one row in rad."""

    indices = slice(_PHI, _THETA + 1)

    def __init__(self, radius: float | ControlLimits | None = None, name: str = "stability disk"):
        radius = ControlLimits() if radius is None else radius
        r = float(radius.stability_disk if isinstance(radius, ControlLimits) else radius)
        super().__init__(r, name, "phi^2 + theta^2 <= r_s^2")

    @property
    def radius(self) -> float:
        return self.bound


class SpeedLimit(_NormBound):
    """Speed ``sqrt(xd^2 + yd^2 + zd^2) <= v_max`` (eq. 3.38), one row in m/s."""

    indices = _V

    def __init__(self, v_max: float | ControlLimits | None = None, name: str = "speed limit"):
        v_max = ControlLimits() if v_max is None else v_max
        v = float(v_max.speed_max if isinstance(v_max, ControlLimits) else v_max)
        super().__init__(v, name, "|v| <= v_max")

    @property
    def v_max(self) -> float:
        return self.bound


class TerminalBox(Constraint):
    """Relaxed terminal condition: the final position within ``goal ± tolerance`` (eq. 3.42).

    Six rows in m (upper and lower bound per axis). ``terminal`` is True: it applies to the final
    state only — pass that state alone to ``evaluate`` (:func:`worst_violation` does so).
    ``tolerance`` is one half-width for all axes or one per axis (default 0.25 m).
    """

    terminal = True

    def __init__(self, goal: Sequence[float], tolerance: float | Sequence[float] = 0.25,
                 name: str = "terminal box"):
        self.goal = np.asarray(goal, dtype=float).reshape(3)
        self.tolerance = np.broadcast_to(np.asarray(tolerance, dtype=float), (3,)).copy()
        if np.any(self.tolerance < 0):
            raise ValueError(f"tolerance must be >= 0, got {self.tolerance}")
        self.name = name
        self.size = 6
        rows = []
        A = np.zeros((6, NX))
        for i, axis in enumerate("xyz"):
            rows += [f"{axis} <= {axis}_T + tol", f"{axis} >= {axis}_T - tol"]
            A[2 * i, i], A[2 * i + 1, i] = 1.0, -1.0
        self.row_names = tuple(rows)
        self._A = A
        self._b = np.empty(6)
        self._b[0::2] = -(self.goal + self.tolerance)
        self._b[1::2] = self.goal - self.tolerance

    def _evaluate(self, x, u):
        return x @ self._A.T + self._b

    def _jacobian(self, x, u):
        n = x.shape[0]
        return self._evaluate(x, u), np.broadcast_to(self._A, (n, 6, NX)).copy(), None


# --------------------------------------------------------------------------------------------
# Obstacles (section 3.4.1)


class ObstacleConstraint(Constraint):
    """A constraint on the position only, with an exact signed distance ``clearance``.

    Subclasses implement ``_g(p) -> (N,)``, ``_g_grad(p) -> (g (N,), dg_dp (N, 3))`` and set
    ``shape = (kind, parameters)`` of :func:`_clearance_at`, the exact signed distance.
    """

    size = 1
    shape: tuple = (-1, np.zeros(0))

    def _evaluate(self, x, u):
        return self._g(x[:, _P])[:, None]

    def _jacobian(self, x, u):
        g, dp = self._g_grad(x[:, _P])
        d = np.zeros((x.shape[0], 1, NX))
        d[:, 0, _P] = dp
        return g[:, None], d, None

    def position_jacobian(self, p) -> tuple[np.ndarray, np.ndarray]:
        """``(g (N,), dg_dp (N, 3))`` at positions ``p`` (N, 3): the row and its gradient, as
        :meth:`jacobian` gives them without the state's other nine entries and the inputs."""
        return self._g_grad(_as_positions(p))

    def clearance(self, p) -> np.ndarray:
        """Exact signed distance (m) from points ``p`` (..., 3) to the obstacle: > 0 outside
        (:func:`_clearance_at`, compiled)."""
        p = _as_positions(p)
        points = np.ascontiguousarray(p.reshape(-1, 3))
        out = np.empty(len(points))
        kind, parameters = self.shape
        clearances(kind, parameters, points, out)
        return out.reshape(p.shape[:-1])


class SphereObstacle(ObstacleConstraint):
    """Sphere, ``g = R - |p - c|`` (eq. 3.39), in m.

    At ``p = c`` the gradient is undefined; a zero row is returned there (never NaN).
    """

    def __init__(self, centre: Sequence[float], radius: float, name: str = "sphere",
                 active_from_s: float = 0.0):
        self.centre = np.asarray(centre, dtype=float).reshape(3)
        self.radius = float(radius)
        if not self.radius > 0:
            raise ValueError(f"sphere radius must be > 0, got {radius}")
        self.name = name
        self.active_from_s = float(active_from_s)
        self.row_names = ("R - |p - c| <= 0",)
        self.shape = (0, np.array([*self.centre, self.radius]))

    def _g(self, p):
        return self.radius - _norm3(p - self.centre)

    def _g_grad(self, p):
        d = p - self.centre
        dist = _norm3(d)
        safe = np.where(dist > 0, dist, 1.0)
        grad = np.where((dist > 0)[:, None], -d / safe[:, None], 0.0)
        return self.radius - dist, grad


class BuildingObstacle(ObstacleConstraint):
    """Infinitely tall cuboid building as a superellipse (eq. 3.40–3.41, 5.56).

    ``g = R - ((x - X)^N / w_x + (y - Y)^N / w_y)^(1/N)`` with ``w = (a / R)^N`` for half-widths
    ``(a_x, a_y)``, the weights of :class:`quad_drake.missions.Building` (z is ignored).
    ``R`` defaults to ``max(a_x, a_y)``; ``N = 12`` as in the thesis. ``g`` is in metres along an
    axis whose half-width equals ``R`` (``R (1 - d / a)`` along an axis of half-width a).
    At the centre the gradient is undefined; a zero row is returned there.
    """

    def __init__(self, centre: Sequence[float], half_width: Sequence[float], exponent: int = 12,
                 radius: float | None = None, name: str = "building",
                 active_from_s: float = 0.0):
        self.centre = np.asarray(centre, dtype=float).reshape(-1)[:2].copy()
        self.half_width = np.asarray(half_width, dtype=float).reshape(2)
        if np.any(self.half_width <= 0):
            raise ValueError(f"half_width must be > 0, got {self.half_width}")
        self.exponent = int(exponent)
        if self.exponent < 2:
            raise ValueError(f"exponent must be >= 2, got {exponent}")
        self.radius = float(self.half_width.max() if radius is None else radius)
        if not self.radius > 0:
            raise ValueError(f"radius must be > 0, got {radius}")
        self.w_x = (self.half_width[0] / self.radius) ** self.exponent
        self.w_y = (self.half_width[1] / self.radius) ** self.exponent
        self._scale = self.radius / self.half_width  # e = |d| R / a, so that e^N = d^N / w
        self.name = name
        self.active_from_s = float(active_from_s)
        self.row_names = ("R - ((x-X)^N/w_x + (y-Y)^N/w_y)^(1/N) <= 0",)
        self.shape = (1, np.array([*self.centre, *self.half_width]))

    def _norm(self, p):
        """``(h, e, sign)``: h = ||e||_N with e = |p_xy - c| R / a (computed without overflow)."""
        d = p[:, :2] - self.centre
        e = np.abs(d) * self._scale
        m = e.max(axis=1)
        safe = np.where(m > 0, m, 1.0)
        n = self.exponent
        h = m * np.sum((e / safe[:, None]) ** n, axis=1) ** (1.0 / n)
        return h, e, np.sign(d)

    def _g(self, p):
        return self.radius - self._norm(p)[0]

    def _g_grad(self, p):
        h, e, sign = self._norm(p)
        safe = np.where(h > 0, h, 1.0)
        # dh/de_i = (e_i / h)^(N - 1); de_i/dp_i = sign_i R / a_i
        dh = np.where((h > 0)[:, None], (e / safe[:, None]) ** (self.exponent - 1), 0.0)
        grad = np.zeros((p.shape[0], 3))
        grad[:, :2] = -dh * sign * self._scale
        return self.radius - h, grad


class MineshaftObstacle(ObstacleConstraint):
    """Ground plus a vertical shaft: stay above ground except inside the shaft (mission iii).

    The rock is the ground ``z >= z_top`` outside the cylinder ``r < R`` around the shaft's axis,
    plus everything below the floor ``z >= z_bottom = z_top + depth`` (z down). With
    ``a = z - z_top``, ``b = r - R`` and ``d = z - z_bottom`` a point is outside the rock iff
    ``min(a, max(b, d)) <= 0`` (equivalently ``max(min(a, b), d) <= 0``, as ``d < a``). The
    optimiser's single row, in m, with gradient magnitude <= 1::

        g = smin(a, smax(b, d)),
        smin(p, q) = (p + q - sqrt((p - q)^2 + eps^2)) / 2   (<= min(p, q))
        smax(p, q) = (p + q + sqrt((p - q)^2 + eps^2)) / 2   (>= max(p, q))

    with ``eps = smoothing`` (default 0.02 m) and ``r = sqrt(dx^2 + dy^2 + delta^2)``
    (delta = 1e-9: zero lateral gradient on the axis, never NaN). ``smin`` is slightly optimistic
    (by at most ``eps/2``, at the rim corner ``a = b``), ``smax`` slightly pessimistic; the
    planner's 5 cm node margin covers ``eps/2`` and its dense check uses the exact geometry
    (``-clearance``). On the ground away from the shaft (``a = 0``, ``b > 0``)
    ``g ≈ -eps^2 / (4 b) < 0``: the start of mission iii is feasible without a margin. Wherever
    ``g <= -eps/2`` the exact :meth:`clearance` is ``>= 0``; wherever the clearance is ``< -eps``,
    ``g > 0``. See the module docstring for why smin is the outer operation.
    """

    def __init__(self, top: Sequence[float], radius: float = 2.0, depth: float = 5.0,
                 name: str = "mineshaft", smoothing: float = DEFAULT_SHAFT_SMOOTHING_M,
                 active_from_s: float = 0.0):
        self.top = np.asarray(top, dtype=float).reshape(3)
        self.radius = float(radius)
        self.depth = float(depth)
        self.smoothing = float(smoothing)
        if not self.radius > 0:
            raise ValueError(f"shaft radius must be > 0, got {radius}")
        if not self.depth > 0:
            raise ValueError(f"shaft depth must be > 0, got {depth}")
        if not (math.isfinite(self.smoothing) and self.smoothing > 0):
            raise ValueError(f"smoothing must be finite and > 0, got {smoothing}")
        self.name = name
        self.active_from_s = float(active_from_s)
        self.row_names = ("rock penetration (smooth): "
                          "smin(z - z_top, smax(r - R, z - z_bottom)) <= 0",)
        self.shape = (2, np.array([*self.top, self.radius, self.bottom_z]))

    @property
    def bottom_z(self) -> float:
        """z of the shaft's floor (m, z down)."""
        return float(self.top[2] + self.depth)

    def _g_grad(self, p):
        eps2 = self.smoothing**2
        dxy = p[:, :2] - self.top[:2]
        r = np.sqrt(np.einsum("ij,ij->i", dxy, dxy) + _SHAFT_AXIS_DELTA_M**2)
        a = p[:, 2] - self.top[2]
        b = r - self.radius
        d = p[:, 2] - self.bottom_z
        # inner: m = smax(b, d)
        db = b - d
        sq_in = np.sqrt(db * db + eps2)
        m = 0.5 * (b + d + sq_in)
        wb = 0.5 * (1.0 + db / sq_in)  # dm/db; dm/dd = 1 - wb
        # outer: g = smin(a, m)
        am = a - m
        sq_out = np.sqrt(am * am + eps2)
        g = 0.5 * (a + m - sq_out)
        wa = 0.5 * (1.0 - am / sq_out)  # dg/da; dg/dm = 1 - wa
        wm = 1.0 - wa
        grad = np.empty((p.shape[0], 3), dtype=p.dtype)
        # da/dz = dd/dz = 1, db/dxy = dxy / r
        grad[:, :2] = (wm * wb / r)[:, None] * dxy
        grad[:, 2] = wa + wm * (1.0 - wb)
        return g, grad

    def _g(self, p):
        return self._g_grad(p)[0]  # works on AutoDiffXd arrays too (the gradient study)


def _norm_bound_row(square_sum, bound):
    """A norm bound's row ``(|x|^2 - bound^2) / (2 bound)`` from ``|x|^2`` (:class:`_NormBound`;
    numbers, arrays, or compiled in a kernel: :data:`norm_bound_row`)."""
    return (square_sum - bound**2) / (2.0 * bound)


norm_bound_row = compiled(_norm_bound_row)


def _clearance_at(kind, q, x, y, z):
    """The exact signed distance (m) from ``(x, y, z)`` to an obstacle (> 0 outside), by ``kind``
    with parameters ``q``: 0 a sphere ``(centre, R)``: ``|p - c| - R``; 1 an infinitely tall box
    ``(centre_xy, half-widths)``: outside the Euclidean distance to the footprint rectangle,
    inside minus the distance to the nearest face; 2 the ground with a shaft ``(top, R, z_bottom)``
    (z down): positive above ground or inside the shaft (the distance to the nearest rock: ground,
    rim, wall or floor), negative in the rock (minus the distance to the nearest free point)."""
    if kind == 0:
        dx, dy, dz = x - q[0], y - q[1], z - q[2]
        return math.sqrt(dx * dx + dy * dy + dz * dz) - q[3]
    if kind == 1:
        qx, qy = abs(x - q[0]) - q[2], abs(y - q[1]) - q[3]
        ox, oy = max(qx, 0.0), max(qy, 0.0)
        return math.sqrt(ox * ox + oy * oy) + min(max(qx, qy), 0.0)
    r = math.hypot(x - q[0], y - q[1])
    z_top, radius, z_bottom = q[2], q[3], q[4]
    # rock = A ∪ B: A = {z >= z_top, r >= R} (ground around the hole), B = {z >= z_bottom}
    rock = min(math.hypot(max(radius - r, 0.0), max(z_top - z, 0.0)), max(z_bottom - z, 0.0))
    # free = F1 ∪ F2: F1 = {z <= z_top} (air), F2 = {r <= R, z <= z_bottom} (the shaft)
    free = min(max(z - z_top, 0.0), math.hypot(max(r - radius, 0.0), max(z - z_bottom, 0.0)))
    return rock - free


clearance_at = compiled(_clearance_at)


def _clearances(kind, q, points, out):
    """``out[n]`` = :func:`_clearance_at` of ``points[n]`` (N, 3)."""
    for n in range(points.shape[0]):
        out[n] = clearance_at(kind, q, points[n, 0], points[n, 1], points[n, 2])
    return out


clearances = compiled(_clearances)


# --------------------------------------------------------------------------------------------
# Factories and checks


def obstacle_constraint(obstacle,
                        smoothing: float = DEFAULT_SHAFT_SMOOTHING_M) -> ObstacleConstraint:
    """The constraint object of a mission obstacle (:mod:`quad_drake.missions` dataclass).

    ``Sphere`` → :class:`SphereObstacle`, ``Building`` → :class:`BuildingObstacle`,
    ``Mineshaft`` → :class:`MineshaftObstacle` (with smoothing ``smoothing``, m). The name and
    ``appears_at_s`` (as ``active_from_s``) are carried over. An :class:`ObstacleConstraint` is
    returned unchanged.
    """
    from quad_drake.missions import Building, Mineshaft, Sphere

    if isinstance(obstacle, ObstacleConstraint):
        return obstacle
    if isinstance(obstacle, Sphere):
        return SphereObstacle(obstacle.centre, obstacle.radius, name=obstacle.name,
                              active_from_s=obstacle.appears_at_s)
    if isinstance(obstacle, Building):
        return BuildingObstacle(obstacle.centre, obstacle.half_width, exponent=obstacle.exponent,
                                radius=obstacle.radius, name=obstacle.name,
                                active_from_s=obstacle.appears_at_s)
    if isinstance(obstacle, Mineshaft):
        return MineshaftObstacle(obstacle.top, obstacle.radius, obstacle.depth,
                                 name=obstacle.name, smoothing=smoothing,
                                 active_from_s=obstacle.appears_at_s)
    raise TypeError(f"not a mission obstacle: {obstacle!r}")


def mission_constraints(mission, limits: ControlLimits | None = None, stability_disk: bool = False,
                        include_late_obstacles: bool = False, terminal: bool = False,
                        smoothing: float = DEFAULT_SHAFT_SMOOTHING_M) -> list[Constraint]:
    """The inequality constraints of ``mission`` (a :class:`quad_drake.missions.Mission`).

    :func:`flight_constraints` of the obstacles known at t = 0 (``appears_at_s == 0``; all
    obstacles if ``include_late_obstacles``), and the :class:`TerminalBox` around the goal if
    ``terminal`` and the mission has a goal. ``limits`` defaults to the mission vehicle's.
    """
    if limits is None:
        from quad_drake.vehicle import get_vehicle

        limits = get_vehicle(mission.vehicle).limits
    known = [o for o in mission.obstacles if include_late_obstacles or o.appears_at_s == 0]
    out = flight_constraints(known, limits, stability_disk=stability_disk, smoothing=smoothing)
    if terminal and mission.goal is not None:
        out.append(TerminalBox(mission.goal.position, mission.goal.tolerance_m))
    return out


def flight_constraints(obstacles, limits: ControlLimits, stability_disk: bool = False,
                       smoothing: float = DEFAULT_SHAFT_SMOOTHING_M) -> list[Constraint]:
    """:class:`InputLimits`, :class:`TiltLimits`, :class:`SpeedLimit`, :class:`StabilityDisk` (if
    ``stability_disk``), then one constraint per obstacle in ``obstacles`` (mission obstacles or
    constraints; ``smoothing`` (m) is passed to each :class:`MineshaftObstacle`)."""
    out: list[Constraint] = [InputLimits(limits), TiltLimits(limits), SpeedLimit(limits)]
    if stability_disk:
        out.append(StabilityDisk(limits))
    out.extend(obstacle_constraint(o, smoothing=smoothing) for o in obstacles)
    return out


class Violation(NamedTuple):
    """Result of :func:`worst_violation` (unpacks as a 4-tuple)."""

    value: float
    """Largest g (> 0 is a violation, in the row's units)."""
    constraint: str | None
    """Name of the constraint it belongs to."""
    row: str | None
    """Name of the row."""
    time: float | None
    """Time of the point (s)."""


def worst_violation(constraints: Iterable[Constraint], t, x, u=None) -> Violation:
    """The largest ``g`` over all ``constraints`` and time points: ``(value, name, row, time)``.

    ``t`` (N,), ``x`` (N, 12), ``u`` (N, 4) (None only if no constraint uses the inputs).
    Terminal constraints are evaluated at the last point only. ``active_from_s`` is not
    applied: pass the constraints that hold. With no constraints or points the value is
    ``-inf`` and the other fields None.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    x = _as_points(x, NX, "x")
    if u is not None:
        u = _as_points(u, NU, "u")
    if t.shape != (x.shape[0],):
        raise ValueError(f"t has shape {t.shape} but x has {x.shape[0]} points")
    best = Violation(-math.inf, None, None, None)
    if x.shape[0] == 0:
        return best
    for c in constraints:
        if c.terminal:
            idx = np.array([x.shape[0] - 1])
            g = c.evaluate(x[-1:], None if u is None else u[-1:])
        else:
            idx = np.arange(x.shape[0])
            g = c.evaluate(x, u)
        k = int(np.argmax(g))
        i, j = divmod(k, c.size)
        if g[i, j] > best.value:
            best = Violation(float(g[i, j]), c.name, c.row_names[j], float(t[idx[i]]))
    return best


def min_clearance(obstacles, positions) -> float:
    """Smallest exact clearance (m) over ``obstacles`` and ``positions`` (N, 3).

    ``obstacles`` may be mission obstacle dataclasses or :class:`ObstacleConstraint` objects;
    ``+inf`` when there are none (or no positions).
    """
    p = _as_positions(positions).reshape(-1, 3)
    best = math.inf
    if p.shape[0] == 0:
        return best
    for obstacle in obstacles:
        best = min(best, float(np.min(obstacle_constraint(obstacle).clearance(p))))
    return best


def clear_goal(goal, obstacles, margin):
    """The goal moved away from any obstacle closer than ``margin`` (exact clearance) along the
    obstacle row's analytic gradient (mission iii's goal lies on the shaft's floor: a flight
    hovers half a goal box above it)."""
    goal = np.array(goal, dtype=float)
    for obstacle in obstacles:
        for _ in range(20):
            clearance = float(obstacle.clearance(goal[None, :])[0])
            if clearance >= margin:
                break
            point = np.zeros((1, NX))
            point[0, _P] = goal
            away = -obstacle.jacobian(point)[1][0, 0, _P]  # the row g falls as clearance grows
            if not np.linalg.norm(away) > 0:
                break
            goal += (margin - clearance + 1e-6) * away / np.linalg.norm(away) ** 2
    return goal


UNBINDING_TILT = math.radians(80.0)
"""A tilt limit this wide cannot bind before the flat map turns singular at 90°."""


def xu_column(which: str, index: int) -> int:
    """The column of a bounded row (``which`` ``"x"`` or ``"u"``, :func:`split_constraints`) in
    the nodes' ``[x (12), u (4)]``."""
    return index + (12 if which == "u" else 0)


def split_constraints(constraints, steady_yaw: bool = False):
    """The optimiser's rows of ``constraints``, shared by both planners.

    Input and tilt limits become two-sided bounds on u and (phi, theta) rows; obstacles
    (positions only) go to the fine obstacle grid; the rest stay ``g <= 0`` node rows. Rows
    that cannot bind are left to the dense check (every SNOPT row costs AutoDiff marshalling
    and SNOPT time in proportion to rows × variables): tilt limits of :data:`UNBINDING_TILT` or
    more, and the yaw acceleration when the heading cannot change (``steady_yaw``: ψ ≡ const).
    Returns ``([(which, index, lower, upper)], [general constraints], [obstacles])``."""
    bounded, general, obstacles = [], [], []
    for c in constraints:
        if isinstance(c, InputLimits):
            a = c.limits.angular_accel_max
            bounded.append(("u", 0, c.limits.u1_min, c.limits.u1_max))
            bounded += [("u", k, -a, a) for k in (1, 2, 3)]
        elif isinstance(c, TiltLimits):
            bounded += [("x", 6, -c.tilt_max, c.tilt_max), ("x", 7, -c.tilt_max, c.tilt_max)]
        elif isinstance(c, ObstacleConstraint):
            obstacles.append(c)
        else:
            general.append(c)
    bounded = [(which, i, lo, hi) for which, i, lo, hi in bounded
               if not (which == "x" and min(-lo, hi) >= UNBINDING_TILT)
               and not (which == "u" and i == 3 and steady_yaw and lo < 0.0 < hi)]
    return bounded, general, obstacles
