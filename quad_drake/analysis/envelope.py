"""Linearised stability envelope of the LQR loop (section 4.2.2, eq. 4.12–4.13, Fig. 4.5–4.6).

The LQR gain K is designed at hover (u1 = g, level). Away from hover the control model of
eq. 2.31 linearises to ``A(theta, phi, u1)``, ``B(theta, phi)``; the frozen-attitude closed loop
``A − B K`` is stable where its spectral abscissa (largest real part of its eigenvalues) is < 0.

Two readings of the stability set are computed:

* ``"worst"`` — eq. 4.12 as printed: (theta, phi) belongs to S only if ``A − B K`` is stable for
  **every** u1 in (0.5, u1_max). u1 is sampled (default: 9 values evenly over
  [u1_min, u1_max], both ends included, plus g) and the worst (largest) abscissa is kept. Over the
  Draganflyer V grid the worst u1 is always an end of the interval (u1_min near hover, u1_max at
  the boundary), so the sampling loses nothing.
* ``"hover"`` — the same at hover thrust u1 = g only.

For each reading ``r_s`` is the radius of the largest origin-centred disk ``theta² + phi² <= r²``
(eq. 4.13) inside the stable set: first the smallest radius of an unstable grid point, then a
1-D root search (false position) along rays near that direction and a local search over the ray
direction, so r_s is resolved far below the grid spacing.

The grid uses :func:`closed_form_ab` (A, B derived by hand from eq. 2.31), vectorised; it is
checked against Drake's AutoDiff linearisation :func:`quad_drake.dynamics.linear.linearize`
(the independent route, used by :func:`spectral_abscissa`) in ``tests/test_envelope.py``.
Nearly all the time goes into LAPACK's eigenvalue routine on 12 × 12 matrices (about 0.1 ms
each, already one batched call per step), so the work is cut by asking for fewer matrices: the
loop's mirror symmetries (:data:`MIRRORS`) leave one quadrant to compute, the hover reading reuses
the worst reading's u1 = g sample, and false position needs a third of bisection's steps.

The linear test is a frozen-attitude heuristic (the thesis: "not rigorous ... only an
indicator"): :mod:`quad_drake.analysis.ring_check` flies the nonlinear loop against it,
:mod:`quad_drake.analysis.envelope_report` assembles ``quad-drake envelope``'s report and
:func:`quad_drake.plots.plot_envelope` draws Fig. 4.5–4.6 from :meth:`EnvelopeResult.plot_data`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

from quad_drake.dynamics.linear import linearize
from quad_drake.systems.lqr import lqr_gain
from quad_drake.vehicle import DRAGANFLYER_V, G, Vehicle

READINGS = ("worst", "hover")
"""Stability-set readings: ``"worst"`` (all u1 in (0.5, u1_max), eq. 4.12) and ``"hover"`` (u1 = g)."""

PHI, THETA = 6, 7
"""State indices of roll phi and pitch theta (docs/conventions.md order)."""


# --------------------------------------------------------------------------------------------
# Linearisation and spectral abscissa
# --------------------------------------------------------------------------------------------


def closed_form_ab(theta, phi, u1):
    """A (…, 12, 12) and B (…, 12, 4) of eq. 2.31 linearised at attitude (theta, phi), thrust u1.

    Inputs broadcast against each other (scalars or arrays). Rows of eq. 2.31::

        xdd = −u1 sinθ cosφ,   ydd = u1 sinφ,   zdd = g − u1 cosθ cosφ,   angle rates' = u2..u4

    so A has the two integrator blocks plus the attitude columns (phi: 6, theta: 7) of the
    translational rows, which depend on theta, phi and u1; B has the thrust column (depends on
    theta and phi only) and the identity angular-acceleration block. Neither depends on position,
    velocity, psi, the rates or g.
    """
    theta, phi, u1 = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (theta, phi, u1)))
    shape = theta.shape
    A = np.zeros(shape + (12, 12))
    B = np.zeros(shape + (12, 4))
    for i in range(3):
        A[..., i, 3 + i] = 1.0  # position' = velocity
        A[..., 6 + i, 9 + i] = 1.0  # angles' = angle rates
        B[..., 9 + i, 1 + i] = 1.0  # angle rates' = u2, u3, u4
    st, ct, sf, cf = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    A[..., 3, PHI] = u1 * st * sf
    A[..., 3, THETA] = -u1 * ct * cf
    A[..., 4, PHI] = u1 * cf
    A[..., 5, PHI] = u1 * ct * sf
    A[..., 5, THETA] = u1 * st * cf
    B[..., 3, 0] = -st * cf
    B[..., 4, 0] = sf
    B[..., 5, 0] = -ct * cf
    return A, B


def operating_point(theta: float, phi: float, u1: float):
    """``(x0, u0)`` of the linearisation: the given angles, all other states zero, u = [u1, 0, 0, 0]."""
    x0 = np.zeros(12)
    x0[PHI], x0[THETA] = phi, theta
    return x0, np.array([u1, 0.0, 0.0, 0.0])


def spectral_abscissa(theta: float, phi: float, u1: float, K, vehicle: Vehicle = DRAGANFLYER_V) -> float:
    """max Re eig(A(θ, φ, u1) − B(θ, φ) K), with A, B from Drake's ``linearize`` (not the closed form)."""
    lin = linearize(*operating_point(theta, phi, u1), vehicle)
    return float(np.max(np.linalg.eigvals(lin.A - lin.B @ np.asarray(K)).real))


MIRRORS = (((0, 3, 7, 10), (2,)), ((1, 4, 6, 9), (1,)))
"""The loop's two mirror symmetries, as (states, inputs) whose signs flip: x, vx, theta, q and u3
(theta → −theta), y, vy, phi, p and u2 (phi → −phi). A(theta, phi, u1) and B(theta, phi) map into
each other under them (sin is odd, cos even), and so does the hover LQR gain of a diagonal Q, R
(:func:`mirror_symmetric`); then ``A − B K`` at (±theta, ±phi) are similar matrices with one
spectrum, and the abscissa is computed at (|theta|, |phi|): a quarter of the grid and of the rays."""


def mirror_symmetric(K, rtol: float = 1e-12) -> bool:
    """``K`` maps into itself under both :data:`MIRRORS`: no gain couples a flipped input to an
    unflipped state or the reverse (beyond ``rtol`` × its largest gain)."""
    K = np.asarray(K, float)
    for states, inputs in MIRRORS:
        flip_x, flip_u = np.ones(12), np.ones(4)
        flip_x[list(states)], flip_u[list(inputs)] = -1.0, -1.0
        if np.any(np.abs(K[np.outer(flip_u, flip_x) < 0]) > rtol * np.abs(K).max()):
            return False
    return True


def _abscissa(theta, phi, u1, K) -> np.ndarray:
    """Vectorised spectral abscissa from the closed form (inputs broadcast), evaluated at
    (|theta|, |phi|) (:data:`MIRRORS`; a gain without the symmetry is refused)."""
    if not mirror_symmetric(K):
        raise ValueError("the envelope needs a gain with the loop's mirror symmetries (a diagonal Q, R): "
                         "no gain may couple theta's or phi's mirrored states to the others")
    A, B = closed_form_ab(np.abs(theta), np.abs(phi), u1)
    return np.linalg.eigvals(A - B @ K).real.max(axis=-1)


def _abscissa_over_u1(theta, phi, u1_values, K):
    """``(worst abscissa, index of the worst u1)`` at the points (theta, phi) (any equal shapes)."""
    theta, phi = np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float))
    u1 = np.asarray(u1_values, float)
    values = _abscissa(theta[..., None], phi[..., None], u1, K)  # (..., n_u1)
    return values.max(axis=-1), values.argmax(axis=-1)


def default_u1_values(vehicle: Vehicle = DRAGANFLYER_V, samples: int = 9) -> np.ndarray:
    """``samples`` values evenly over [u1_min, u1_max] (both ends) plus g, sorted."""
    lim = vehicle.limits
    return np.unique(np.append(np.linspace(lim.u1_min, lim.u1_max, samples), G))


# --------------------------------------------------------------------------------------------
# Envelope and disk fit
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DiskFit:
    """The largest origin-centred disk inside one reading's stable set (eq. 4.13)."""

    r_s: float
    """Radius (rad), resolved by a root search along rays (the grid's inscribed radius if the whole
    grid is stable)."""
    r_grid: float
    """Smallest radius of an unstable grid point (rad): an upper bound on r_s (inf if none)."""
    direction: float
    """Ray angle alpha of the limiting boundary point, theta = r cos(alpha), phi = r sin(alpha) (rad),
    in [0, pi/2]: the point's mirror images (±theta, ±phi) limit the disk too (:data:`MIRRORS`)."""
    u1: float
    """Thrust (m/s^2) that makes the limiting point unstable."""

    @property
    def r_s_deg(self) -> float:
        return math.degrees(self.r_s)

    @property
    def limiting_point(self) -> tuple[float, float]:
        """``(theta, phi)`` (rad) where the disk touches the unstable set."""
        return self.r_s * math.cos(self.direction), self.r_s * math.sin(self.direction)

    def to_json(self) -> dict:
        """JSON-ready: degrees, ``r_grid_deg`` None when the whole grid is stable."""
        theta, phi = self.limiting_point
        return {
            "r_s_deg": self.r_s_deg,
            "r_grid_deg": math.degrees(self.r_grid) if math.isfinite(self.r_grid) else None,
            "direction_deg": math.degrees(self.direction),
            "limiting_theta_deg": math.degrees(theta),
            "limiting_phi_deg": math.degrees(phi),
            "u1": self.u1,
        }


@dataclass
class EnvelopeResult:
    """Spectral abscissa of ``A − B K`` over a (theta, phi) grid, both readings, and their disks.

    ``abscissa[reading][i, j]`` is at ``theta[i]``, ``phi[j]``. Reading ``"worst"`` is eq. 4.12:
    the largest abscissa over the sampled ``u1_values`` in [0.5, u1_max] (stable for all u1);
    reading ``"hover"`` is at u1 = g.
    """

    weights: str
    theta: np.ndarray
    """Pitch grid (rad), shape (n,)."""
    phi: np.ndarray
    """Roll grid (rad), shape (n,)."""
    u1_values: np.ndarray
    """Thrusts sampled for the worst-case reading (m/s^2)."""
    K: np.ndarray
    """The hover LQR gain (4×12)."""
    abscissa: dict
    """Reading → (n, n) spectral abscissa (1/s)."""
    worst_u1: np.ndarray
    """(n, n): the sampled u1 giving the worst abscissa."""
    disks: dict
    """Reading → :class:`DiskFit`."""
    vehicle: Vehicle = field(default=DRAGANFLYER_V, repr=False)

    def stable(self, reading: str = "worst") -> np.ndarray:
        """(n, n) boolean: abscissa < 0."""
        return self.abscissa[reading] < 0.0

    def r_s(self, reading: str = "worst") -> float:
        """r_s (rad) of a reading."""
        return self.disks[reading].r_s

    def abscissa_at(self, theta, phi, reading: str = "worst"):
        """Abscissa of a reading at arbitrary (theta, phi) (closed form, not grid interpolation)."""
        u1 = self.u1_values if reading == "worst" else [G]
        return _abscissa_over_u1(theta, phi, u1, self.K)[0]

    def plot_data(self) -> dict:
        """The plain data Fig. 4.5–4.6 draw, as the keyword arguments of
        :func:`quad_drake.plots.plot_envelope` and :func:`~quad_drake.plots.plot_nonlinear`."""
        return {"weights": self.weights, "theta": self.theta, "phi": self.phi, "abscissa": self.abscissa,
                "r_s": {name: self.disks[name].r_s for name in READINGS}}

    def to_json(self) -> dict:
        """JSON-ready summary (no grids)."""
        return {
            "weights": self.weights,
            "grid_points": int(self.theta.size),
            "max_angle_deg": math.degrees(float(self.theta.max())),
            "u1_values": [float(u) for u in self.u1_values],
            "readings": {
                "worst": "stable for every sampled u1 in [u1_min, u1_max] (eq. 4.12)",
                "hover": "stable at hover thrust u1 = g",
            },
            "r_s_deg": {name: self.disks[name].r_s_deg for name in READINGS},
            "disks": {name: self.disks[name].to_json() for name in READINGS},
            "stable_fraction": {name: float(self.stable(name).mean()) for name in READINGS},
        }


def _ray_crossing(alpha, r_lo, r_hi, u1_values, K, step, tol):
    """Smallest first-crossing radius over the rays ``alpha`` (worst abscissa becomes >= 0).

    Vectorised over rays: a scan of [r_lo, r_hi] with ``step`` brackets each ray's first crossing,
    then false position with the Illinois rule (the abscissa is continuous along a ray; the end
    that stays twice has its value halved, so both ends converge) narrows the brackets that can
    still hold the minimum to ``tol``. Returns per-ray radii where the refined rays carry their
    crossing (the unstable end of the bracket) and the others (pruned, or stable over the whole
    interval) ``inf``. Assumes the rays are stable at ``r_lo`` (checked by the caller).
    """
    alpha = np.atleast_1d(np.asarray(alpha, float))
    radii = np.arange(r_lo, r_hi + step, step)
    c, s = np.cos(alpha), np.sin(alpha)
    worst, _ = _abscissa_over_u1(radii * c[:, None], radii * s[:, None], u1_values, K)  # (rays, radii)
    unstable = worst >= 0.0
    found = unstable.any(axis=1)
    rays = np.arange(alpha.size)
    first = np.where(found, unstable.argmax(axis=1), 0)
    before = np.maximum(first - 1, 0)  # first == 0 (unstable at r_lo) leaves lo == hi: the caller avoids it
    lo, f_lo, hi, f_hi = radii[before], worst[rays, before], radii[first], worst[rays, first]
    moved = np.zeros(alpha.size)  # +1: the last step moved hi, −1: lo
    active = found.copy()
    while True:
        active &= lo <= hi[active].min() if active.any() else False  # cannot beat the best bracket
        todo = np.flatnonzero(active & (hi - lo > tol))
        if not todo.size:
            break
        r = (lo[todo] * f_hi[todo] - hi[todo] * f_lo[todo]) / (f_hi[todo] - f_lo[todo])
        r = np.clip(r, lo[todo] + tol / 4, hi[todo] - tol / 4)
        f, _ = _abscissa_over_u1(r * c[todo], r * s[todo], u1_values, K)
        bad, good = todo[f >= 0.0], todo[f < 0.0]
        f_lo[bad[moved[bad] > 0]] *= 0.5
        f_hi[good[moved[good] < 0]] *= 0.5
        hi[bad], f_hi[bad], moved[bad] = r[f >= 0.0], f[f >= 0.0], 1.0
        lo[good], f_lo[good], moved[good] = r[f < 0.0], f[f < 0.0], -1.0
    return np.where(active, hi, np.inf)


N_RAYS = 360
"""Evenly spread rays of :func:`fit_disk`'s first pass (besides those through unstable grid points)."""


def fit_disk(theta, phi, abscissa, u1_values, K, tol: float = 1e-9, xatol: float = 1e-6) -> DiskFit:
    """Largest origin-centred disk inside ``abscissa < 0`` (grid), refined along rays.

    The stable set is mirror-symmetric in theta and phi (:data:`MIRRORS`), so only rays of the
    first quadrant are searched (each stands for its four mirror images), and the limiting point
    is reported in that quadrant.

    1. ``r_grid`` = the smallest radius of an unstable grid point (an upper bound on r_s).
    2. Rays at the directions of all unstable grid points within ~2 spacings of ``r_grid`` plus
       the 91 of 360 evenly spread rays in [0°, 90°] are scanned from ``r_grid − 2·spacing``
       (from 0 on any ray that is unstable there) to ``r_grid`` in half spacings, and their first
       crossing is refined to ``tol`` (:func:`_ray_crossing`; rays that cannot beat the best
       bracket are dropped).
    3. A bounded Brent search (:func:`scipy.optimize.minimize_scalar`, ``xatol``) over the
       direction, within one even-ray spacing of the best ray.
    """
    TH, PH = np.meshgrid(theta, phi, indexing="ij")
    R = np.hypot(TH, PH)
    unstable = abscissa >= 0.0
    spacing = float(min(np.diff(theta).min(), np.diff(phi).min()))
    if not unstable.any():  # stable over the whole grid: the largest disk inside the grid
        r_in = float(min(np.abs(theta).max(), np.abs(phi).max()))
        return DiskFit(r_s=r_in, r_grid=math.inf, direction=0.0, u1=float("nan"))
    r_grid = float(R[unstable].min())
    near = unstable & (R <= r_grid + 2 * spacing)
    alphas = np.unique(np.concatenate([np.arctan2(np.abs(PH[near]), np.abs(TH[near])),
                                       np.linspace(0.0, math.pi / 2, N_RAYS // 4 + 1)]))
    r_lo = max(0.0, r_grid - 2 * spacing)
    r_hi = r_grid
    step = spacing / 2

    def crossing(alpha):
        alpha = np.atleast_1d(np.asarray(alpha, float))
        start = np.full(alpha.shape, r_lo)
        if r_lo > 0:  # a ray already unstable at r_lo: scan it from the origin instead
            w, _ = _abscissa_over_u1(r_lo * np.cos(alpha), r_lo * np.sin(alpha), u1_values, K)
            start[w >= 0.0] = 0.0
        out = np.full(alpha.shape, np.inf)
        for s0 in np.unique(start):
            sel = start == s0
            out[sel] = _ray_crossing(alpha[sel], s0, r_hi, u1_values, K, step, tol)
        return out

    radii = crossing(alphas)
    best = int(np.argmin(radii))
    a_best, r_best = float(alphas[best]), float(radii[best])
    # Bounded Brent search (scipy) over the direction, within one even-ray spacing of the best ray
    # (it may cross an axis: the mirror image of a ray is the same ray); a ray that does not cross
    # below r_grid counts as r_grid (keeps the objective finite).
    span = 2 * math.pi / N_RAYS
    search = minimize_scalar(lambda alpha: min(float(crossing(alpha)[0]), r_grid), method="bounded",
                             bounds=(a_best - span, a_best + span), options={"xatol": xatol})
    if search.fun < r_best:
        a_best, r_best = float(search.x), float(search.fun)
    r_best = min(r_best, r_grid)
    a_best = math.atan2(abs(math.sin(a_best)), abs(math.cos(a_best)))  # the first quadrant's image
    # The u1 that makes the limiting point unstable.
    out = r_best + 10 * tol
    _, idx = _abscissa_over_u1(out * math.cos(a_best), out * math.sin(a_best), u1_values, K)
    return DiskFit(r_s=r_best, r_grid=r_grid, direction=a_best, u1=float(np.asarray(u1_values)[int(idx)]))


def envelope(
    weights: str = "thesis",
    vehicle: Vehicle = DRAGANFLYER_V,
    n: int = 61,
    max_angle_deg: float = 90.0,
    u1_values=None,
) -> EnvelopeResult:
    """Stability envelope of eq. 4.12–4.13 for the hover LQR gain of ``weights``.

    Grid: theta, phi each ``n`` points on [−max_angle_deg, max_angle_deg]. Reading ``"worst"``
    (eq. 4.12, "stable for all u1 in (0.5, u1_max)") keeps the largest abscissa over
    ``u1_values`` (default :func:`default_u1_values`: 9 evenly spaced values over
    [u1_min, u1_max], both ends included, plus g); reading ``"hover"`` uses u1 = g. Both get an
    r_s (:func:`fit_disk`). A and B come from :func:`closed_form_ab`.
    """
    K = lqr_gain(vehicle, weights)
    u1 = default_u1_values(vehicle) if u1_values is None else np.unique(np.asarray(u1_values, float))
    grid = np.radians(np.linspace(-max_angle_deg, max_angle_deg, n))
    # One eigenvalue call for every point of the grid's first quadrant (|theta|, |phi|; the rest
    # are mirror images, MIRRORS) and every u1 of either reading (g is among the default samples).
    half, mirror = np.unique(np.abs(grid), return_inverse=True)
    u1_all = np.union1d(u1, [G])
    TH, PH = np.meshgrid(half, half, indexing="ij")
    values = _abscissa(TH[..., None], PH[..., None], u1_all, K)[mirror][:, mirror]  # (n, n, u1_all)
    sampled = values[..., np.isin(u1_all, u1)]
    worst, idx = sampled.max(axis=-1), sampled.argmax(axis=-1)
    hover = values[..., int(np.flatnonzero(u1_all == G)[0])]
    abscissa = {"worst": worst, "hover": hover}
    disks = {
        "worst": fit_disk(grid, grid, worst, u1, K),
        "hover": fit_disk(grid, grid, hover, np.array([G]), K),
    }
    return EnvelopeResult(
        weights=weights, theta=grid, phi=grid.copy(), u1_values=u1, K=K,
        abscissa=abscissa, worst_u1=u1[idx], disks=disks, vehicle=vehicle,
    )  # fmt: skip
