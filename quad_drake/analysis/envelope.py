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

:func:`nonlinear_check` flies the nonlinear closed loop from tilted initial attitudes on rings of
growing radius and :func:`compare` lists where that disagrees with the linear answer. The linear
test is a frozen-attitude heuristic (the thesis: "not rigorous ... only an indicator"), so
disagreements are expected and are what the comparison is for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

from quad_drake.atomic import json_safe
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.dynamics.linear import linearize
from quad_drake.plots import plt, save_figure
from quad_drake.simulation import DIVERGENCE_LIMIT, flight_simulator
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

    def to_dict(self) -> dict:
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

    def to_dict(self) -> dict:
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
            "disks": {name: self.disks[name].to_dict() for name in READINGS},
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


# --------------------------------------------------------------------------------------------
# Figures 4.5–4.6
# --------------------------------------------------------------------------------------------


def _disk_xy(r):
    a = np.linspace(0, 2 * math.pi, 361)
    return np.degrees(r * np.cos(a)), np.degrees(r * np.sin(a))


_RUN_STYLE = {
    "recovered": ("o", "tab:green", "recovered"),
    "returning": ("^", "tab:orange", "still returning"),
    "failed": ("x", "tab:red", "not recovered / diverged"),
}


def _contour_panel(ax, result, rows=None):
    th, ph = np.degrees(result.theta), np.degrees(result.phi)
    ax.contourf(th, ph, result.stable("worst").T.astype(float), levels=[0.5, 1.5], colors=["#cde7cd"])
    styles = {"worst": ("k", "-"), "hover": ("tab:blue", "--")}
    for name in READINGS:
        colour, ls = styles[name]
        ax.contour(th, ph, result.abscissa[name].T, levels=[0.0], colors=colour, linestyles=ls, linewidths=1.2)
        r = result.disks[name].r_s
        ax.plot(*_disk_xy(r), color="tab:red" if name == "worst" else "tab:orange", ls=ls,
                label=f"$S_c$ ({name}): $r_s$ = {math.degrees(r):.1f}°")  # fmt: skip
    ax.plot([], [], "k-", label="boundary of S (all u1)")
    ax.plot([], [], color="tab:blue", ls="--", label="boundary at u1 = g")
    if rows:
        for row in rows:
            for run in row["runs_detail"]:
                key = "recovered" if run["recovered"] else "returning" if run.get("returning") else "failed"
                marker, colour, _ = _RUN_STYLE[key]
                ax.plot(run["theta0_deg"], run["phi0_deg"], marker, color=colour, ms=4, mew=1.2)
        for marker, colour, label in _RUN_STYLE.values():
            ax.plot([], [], marker, color=colour, ms=4, label=f"nonlinear: {label}")
    ax.set_aspect("equal")
    ax.set_xlabel("pitch θ (deg)")
    ax.set_ylabel("roll φ (deg)")
    ax.legend(loc="lower left", fontsize=7, framealpha=0.85)


def plot_envelope(result: EnvelopeResult, path, rows=None) -> Path:
    """One PNG: Fig. 4.5 (worst-case spectral abscissa over θ, φ as a heat map) and Fig. 4.6
    (the stable set's contour with the fitted disk r_s, both readings). With ``rows`` from
    :func:`nonlinear_check` the initial attitudes flown are marked on the contour."""
    from matplotlib.colors import TwoSlopeNorm

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    th, ph = np.degrees(result.theta), np.degrees(result.phi)
    a = result.abscissa["worst"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5.2))
    vmin, vmax = float(a.min()), float(a.max())
    norm = TwoSlopeNorm(vcenter=0.0, vmin=min(vmin, -1e-12), vmax=max(vmax, 1e-12))
    mesh = ax1.pcolormesh(th, ph, a.T, shading="auto", cmap="RdBu_r", norm=norm)
    ax1.contour(th, ph, a.T, levels=[0.0], colors="k", linewidths=1.0)
    ticks = np.unique(np.concatenate([np.linspace(norm.vmin, 0.0, 4), np.linspace(0.0, norm.vmax, 5)]))
    bar = fig.colorbar(mesh, ax=ax1, ticks=ticks, label="spectral abscissa α(A − BK) (1/s), worst over u1")
    bar.ax.set_yticklabels([f"{t:.2g}" for t in ticks])
    ax1.set_aspect("equal")
    ax1.set_xlabel("pitch θ (deg)")
    ax1.set_ylabel("roll φ (deg)")
    ax1.set_title(f"Fig. 4.5: stability surface ({result.weights} weights)")
    _contour_panel(ax2, result, rows)
    ax2.set_title("Fig. 4.6: stability region S and disk $S_c$")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_nonlinear(result: EnvelopeResult, rows, path) -> Path:
    """One PNG: the stable set with the nonlinear initial attitudes marked, and the recovery
    fraction per ring against radius with both r_s."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5.2))
    _contour_panel(ax1, result, rows)
    ax1.set_title(f"Nonlinear recovery from tilted attitudes ({result.weights} weights)")
    radii = [row["radius_deg"] for row in rows]
    ax2.plot(radii, [row["recovery_fraction"] for row in rows], "o-", label="recovered")
    ax2.plot(radii, [row["returning"] / row["runs"] for row in rows], "^-.", label="still returning")
    ax2.plot(radii, [row["diverged"] / row["runs"] for row in rows], "s--", label="diverged")
    for name, colour in (("worst", "tab:red"), ("hover", "tab:orange")):
        ax2.axvline(result.disks[name].r_s_deg, color=colour, ls=":", label=f"r_s ({name})")
    ax2.set_ylim(-0.05, 1.05)
    ax2.set_xlabel("initial tilt radius √(θ0² + φ0²) (deg)")
    ax2.set_ylabel("fraction of directions")
    if rows:
        r0 = rows[0]
        ax2.set_title(f"{r0['model']} model, delay {r0['delay_s']} s, {r0['duration_s']:g} s flights")
        runs = sum(row["runs"] for row in rows)
        flights = sum(row["flights"] for row in rows)
        stopped = sum(row["stopped_early"] for row in rows)
        mean = sum(row["flown_s"] for row in rows) / flights
        fig.suptitle(f"Checks: linear and nonlinear. Nonlinear check: {runs} runs, {flights} flights (mirror images "
                     f"share one),\n{stopped} stopped early once the verdict was clear (recovered, returning or "
                     f"diverged); mean {mean:.0f} s flown of {r0['duration_s']:g} s", fontsize=10)
    ax2.legend(loc="best", fontsize=8)
    ax2.grid(True, alpha=0.3)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return save_figure(fig, path)


# --------------------------------------------------------------------------------------------
# Nonlinear check
# --------------------------------------------------------------------------------------------


RETURNING_FRACTION = 0.01
"""A non-recovered run whose final position error is below this fraction of its largest excursion
(attitude within tolerance) is reported as still *returning*."""

RING_FUNCTION = "quad_drake.analysis.envelope:ring_flight"
"""The sweep function of the ring check (registered in :mod:`quad_drake.analysis.sweep_limits`)."""

CHECK_S = 5.0
"""A ring flight is flown in chunks of this many seconds (a whole number of control periods) and
judged after each (docs/decisions.md, "The ring check stops early")."""
LINEAR_ATTITUDE_DEG = 5.0
"""The hover forecast is trusted while the attitude stays within this angle, over the chunk just
flown and over the whole forecast: there eq. 2.31's sines and cosines differ from their
linearisation by < 0.4 %."""
VERDICT_MARGIN = 1.25
"""A forecast verdict is taken only if every threshold it depends on is cleared by this factor
(the forecast is below threshold / 1.25 or above threshold × 1.25)."""


def _verdict(position_error_m, attitude_deg, excursion_m, position_tol_m, attitude_tol_deg, margin=1.0):
    """``"recovered"``, ``"returning"`` or ``"not recovered"`` (:func:`nonlinear_check`) from the
    final position error, largest attitude angle and largest excursion; None if a threshold the
    verdict depends on is not cleared by ``margin`` (a factor)."""

    def below(value, threshold):  # True, False, or None when within the margin
        return True if value < threshold / margin else False if value >= threshold * margin else None

    attitude_ok = below(attitude_deg, attitude_tol_deg)
    if attitude_ok is None:
        return None
    if not attitude_ok:
        return "not recovered"
    close = below(position_error_m, position_tol_m)
    if close is None:
        return None
    if close:
        return "recovered"
    still = below(position_error_m, RETURNING_FRACTION * excursion_m)
    return None if still is None else "returning" if still else "not recovered"


class _HoverForecast:
    """The linearised hover loop sampled at the control period (eq. 2.31 at hover through Drake's
    zero-order-hold ``DiscreteTimeApproximation``, the LQR acting on the measurement ``n`` periods
    old): ``z_(k+1) = Phi z_k`` on ``z_k = (x_k, x_(k−1), ..., x_(k−n))``, exact for the linear
    loop the LQR was designed on."""

    BLOCK = 200

    def __init__(self, vehicle: Vehicle, weights: str, delay_s: float, period_s: float):
        from pydrake.systems.analysis import DiscreteTimeApproximation
        from pydrake.systems.primitives import LinearSystem

        from quad_drake.dynamics.linear import hover_linearization

        lin = hover_linearization(vehicle)
        discrete = DiscreteTimeApproximation(LinearSystem(lin.A, lin.B, np.zeros((0, 12)), np.zeros((0, 4))),
                                             period_s)
        self.delay_steps = n = round(delay_s / period_s)
        size = 12 * (n + 1)
        phi = np.zeros((size, size))
        phi[:12, :12] = discrete.A()
        phi[:12, 12 * n:] -= discrete.B() @ lqr_gain(vehicle, weights)
        phi[12:, :-12] = np.eye(12 * n)  # the delay line shifts
        powers = [np.eye(size)]
        for _ in range(self.BLOCK):
            powers.append(phi @ powers[-1])
        self._powers, self._jump = np.array(powers[:-1]), powers[-1]  # Phi^0..Phi^(B-1), Phi^B

    def states(self, recent: np.ndarray, steps: int) -> np.ndarray:
        """x_k for k = 0..steps (rows) from ``recent`` (12, ≥ n + 1): the logged states up to now."""
        z = recent[:, ::-1][:, : self.delay_steps + 1].T.reshape(-1)
        blocks = []
        for _ in range(steps // self.BLOCK + 1):
            blocks.append(self._powers @ z)
            z = self._jump @ z
        return np.concatenate(blocks)[: steps + 1, :12]


_LOOPS: dict = {}


def _ring_loop(vehicle: str, model: str, weights: str, delay_s: float, period_s: float):
    """``(built diagram, forecast or None)`` of a ring flight, made once per process: the LQR loop
    (no wind, no sensors) and, for the control model, its hover forecast."""
    key = (vehicle, model, weights, delay_s, period_s)
    if key not in _LOOPS:
        from quad_drake.vehicle import get_vehicle

        flown = get_vehicle(vehicle)
        config = LqrConfig(vehicle=flown, model=model, weights=weights, delay_s=delay_s, sensors=None,
                           control_period_s=period_s)
        forecast = _HoverForecast(flown, weights, delay_s, period_s) if model == "control" else None
        _LOOPS[key] = (build_lqr_diagram(config), forecast)
    return _LOOPS[key]


def ring_flight(theta0_rad: float, phi0_rad: float, weights: str = "thesis", duration_s: float = 20.0,
                model: str = "control", delay_s: float = 0.0, control_period_s: float = 0.05,
                vehicle: str = DRAGANFLYER_V.name, position_tol_m: float = 0.25, attitude_tol_deg: float = 2.0,
                early_stop: bool = True) -> dict:
    """One flight of the ring check (:func:`nonlinear_check`) from the tilt ``(theta0, phi0)`` at
    hover thrust, all other states zero, to the hover reference at the origin; flat arguments, so
    a sweep can run it (the diagram is built once per process).

    Flown with Drake's Simulator exactly as :func:`quad_drake.simulation.simulate` flies it (RK3,
    accuracy 1e-4, steps of at most one control period), in chunks of :data:`CHECK_S` s:
    ``AdvanceTo`` at sample instants, so the trajectory is the one-shot flight's, bit for bit.
    With ``early_stop`` the flight ends as soon as its verdict at ``duration_s`` is clear
    (docs/decisions.md, "The ring check stops early"):

    * **diverged**: the simulator failed, or a logged state is non-finite or beyond
      :data:`~quad_drake.simulation.DIVERGENCE_LIMIT` — the full flight keeps that sample and
      raises :class:`~quad_drake.simulation.FlightDivergedError`, so this is its verdict exactly;
    * **forecast** (control model only): the attitude stayed within :data:`LINEAR_ATTITUDE_DEG`
      over the chunk just flown and stays so over the whole exact forecast of the linearised hover
      loop (:class:`_HoverForecast`) to ``duration_s``, and that forecast's verdict clears each
      threshold it rests on by :data:`VERDICT_MARGIN`.

    Returns ``diverged``, ``recovered``, ``returning`` (the verdict), ``final_position_error_m``,
    ``final_attitude_deg`` (at ``duration_s``: flown, or forecast when ``stop`` is
    ``"forecast"``; inf when diverged), ``max_excursion_m`` (over the flight, forecast included),
    ``flown_s`` (simulated seconds), ``stop`` (``"diverged"``, ``"forecast"`` or ``"duration"``)
    and ``divergence`` (why it diverged, else empty).
    """
    from quad_drake.limits import ANGLE, DURATION, TOLERANCE

    DURATION.require(duration_s, "duration_s")
    for name, value in (("theta0_rad", theta0_rad), ("phi0_rad", phi0_rad)):
        ANGLE.require(math.degrees(value), f"{name} (in degrees)")
    TOLERANCE.require(position_tol_m, "position_tol_m")
    ANGLE.require(attitude_tol_deg, "attitude_tol_deg")
    built, forecast = _ring_loop(vehicle, model, weights, float(delay_s), float(control_period_s))
    x0, _ = operating_point(theta0_rad, phi0_rad, G)
    simulator = flight_simulator(built, x0)  # as simulate() flies it
    context = simulator.get_mutable_context()
    log = built.loggers["x"]
    period = control_period_s
    chunk = max(1, round(CHECK_S / period))  # periods per chunk
    total = int(round(duration_s / period))
    ends = [k * period for k in range(chunk, total, chunk)] if early_stop else []
    ends.append(duration_s)
    excursion = 0.0
    simulator.Initialize()
    for end in ends:
        try:
            simulator.AdvanceTo(end)
        except RuntimeError as err:
            return _ring_result("diverged", context.get_time(), divergence=f"simulation failed at t = "
                                f"{context.get_time():.3f} s: {' '.join(str(err).split())}")
        x = log.FindLog(context).data()
        out = ~np.isfinite(x).all(axis=0) | (np.abs(x) > DIVERGENCE_LIMIT).any(axis=0)
        if out.any():
            when = log.FindLog(context).sample_times()[int(np.argmax(out))]
            return _ring_result("diverged", end, divergence=f"flight diverged: state out of range at t = {when:.2f} s")
        excursion = max(excursion, float(np.max(np.linalg.norm(x[:3], axis=0))))
        if end == duration_s:
            break
        recent_att = np.degrees(np.max(np.abs(x[6:9, -(chunk + 1):])))
        if forecast is None or recent_att > LINEAR_ATTITUDE_DEG:
            continue
        future = forecast.states(x, total - int(round(end / period)))
        if np.degrees(np.max(np.abs(future[:, 6:9]))) > LINEAR_ATTITUDE_DEG:
            continue
        pos = float(np.linalg.norm(future[-1, :3]))
        att = float(np.degrees(np.max(np.abs(future[-1, 6:9]))))
        reach = max(excursion, float(np.max(np.linalg.norm(future[:, :3], axis=1))))
        verdict = _verdict(pos, att, reach, position_tol_m, attitude_tol_deg, VERDICT_MARGIN)
        if verdict is not None:
            return _ring_result(verdict, end, pos, att, reach, stop="forecast")
    final = x[:, -1]  # flown to duration_s
    pos, att = float(np.linalg.norm(final[:3])), float(np.degrees(np.max(np.abs(final[6:9]))))
    verdict = _verdict(pos, att, excursion, position_tol_m, attitude_tol_deg)
    return _ring_result(verdict, duration_s, pos, att, excursion, stop="duration")


def _ring_result(verdict, flown_s, position_error_m=math.inf, attitude_deg=math.inf, excursion_m=math.inf,
                 stop="diverged", divergence=""):
    return {
        "diverged": verdict == "diverged", "recovered": verdict == "recovered",
        "returning": verdict == "returning", "final_position_error_m": position_error_m,
        "final_attitude_deg": attitude_deg, "max_excursion_m": excursion_m, "flown_s": float(flown_s),
        "stop": stop, "divergence": divergence,
    }  # fmt: skip


def nonlinear_check(
    weights: str = "thesis",
    radii_deg=(10, 20, 30, 40, 50, 60, 70, 80),
    directions: int = 8,
    duration: float = 20.0,
    model: str = "control",
    delay_s: float = 0.0,
    control_period_s: float = 0.05,
    vehicle: Vehicle = DRAGANFLYER_V,
    position_tol_m: float = 0.25,
    attitude_tol_deg: float = 2.0,
    early_stop: bool = True,
    workers: int | None = 1,
    scheduler=None,
    progress: bool = False,
) -> list[dict]:
    """Fly the nonlinear LQR loop (hover reference at the origin, no wind, no sensors) from
    initial attitudes ``theta0 = r cos(alpha)``, ``phi0 = r sin(alpha)`` (``directions`` values of
    alpha evenly over 360°, all other states zero) for each ring radius r.

    A run *recovers* if it does not diverge (:class:`~quad_drake.simulation.FlightDivergedError`)
    and after ``duration`` s its position error is < ``position_tol_m`` and its largest attitude
    angle |phi|, |theta|, |psi| < ``attitude_tol_deg``. A run that has not recovered but has not
    diverged is *returning* if its attitude is within tolerance and its final position error is
    below ``RETURNING_FRACTION`` (1 %) of its largest excursion: still converging, only slowly
    (the thesis weights' position loop needs minutes).

    The flights are one sweep of :func:`ring_flight` (:func:`~quad_drake.analysis.sweep.run_sweep`:
    ``workers`` local processes, 1 = in this process, None = one per CPU; or the Dask
    ``scheduler``; ``progress`` shows its progress bar). With ``early_stop`` each ends as soon as
    its verdict at ``duration`` is clear (:func:`ring_flight`); the verdicts are those of the
    full-length flights. On the control model, runs whose tilts are mirror images
    (:data:`MIRRORS`: (±theta0, ±phi0), to 1e-12 rad) share one flight, flown from the
    first-quadrant tilt: 3 flights for a ring of 8 directions. Returns one row per ring::

        {"radius_deg", "runs", "recovered", "returning", "diverged", "recovery_fraction",
         "worst_final_position_error_m", "worst_final_attitude_deg", "max_excursion_m",
         "flights", "stopped_early", "flown_s" (of the ring's flights), "model", "delay_s",
         "duration_s", "runs_detail": [per-run dicts, with the ``flight`` that judged the run and
         whether the run is its ``mirror_image``]}
    """
    from quad_drake.analysis.sweep import run_sweep
    from quad_drake.vehicle import VEHICLES

    if VEHICLES.get(vehicle.name) != vehicle:
        raise ValueError(f"nonlinear_check flies registered vehicles only ({', '.join(VEHICLES)}), "
                         f"got a changed {vehicle.name!r}")
    # Tilts that are mirror images (MIRRORS) share one flight when the loop has the symmetry: the
    # control model flies a mirrored start as the mirror image of the flight, bit for bit; the full
    # model does not (its rotors spin one way).
    mirrored = model == "control" and mirror_symmetric(lqr_gain(vehicle, weights))
    flights, tilts, flight_of = [], [], {}
    for r_deg in radii_deg:
        r = math.radians(r_deg)
        for k in range(directions):
            alpha = 2 * math.pi * k / directions
            theta0, phi0 = r * math.cos(alpha), r * math.sin(alpha)
            key = (float(r_deg), round(abs(theta0), 12), round(abs(phi0), 12)) if mirrored else (float(r_deg), k)
            if key not in flight_of:
                flight_of[key] = len(flights)
                flights.append({
                    "run": len(flights), "weights": weights, "duration_s": float(duration), "model": model,
                    "theta0_rad": abs(theta0) if mirrored else theta0, "phi0_rad": abs(phi0) if mirrored else phi0,
                    "delay_s": float(delay_s), "control_period_s": float(control_period_s),
                    "vehicle": vehicle.name, "position_tol_m": float(position_tol_m),
                    "attitude_tol_deg": float(attitude_tol_deg), "early_stop": bool(early_stop),
                })  # fmt: skip
            tilts.append((float(r_deg), alpha, theta0, phi0, flight_of[key]))
    table = run_sweep(flights, workers=workers, scheduler=scheduler, progress=progress, function=RING_FUNCTION)
    failed = table[~table["ok"]]
    if len(failed):
        raise RuntimeError(f"ring flight {int(failed['run'].iloc[0])} failed: {failed['error'].iloc[0]}")
    results = table.to_dict("records")  # sorted by run
    keys = ("diverged", "recovered", "returning", "final_position_error_m", "final_attitude_deg",
            "max_excursion_m", "flown_s", "stop", "divergence")
    by_radius: dict = {}
    for r_deg, alpha, theta0, phi0, flight in tilts:
        run = {"alpha_deg": math.degrees(alpha), "theta0_deg": math.degrees(theta0), "phi0_deg": math.degrees(phi0),
               "flight": flight, "mirror_image": (theta0, phi0) != (flights[flight]["theta0_rad"],
                                                                    flights[flight]["phi0_rad"])}
        run.update({key: results[flight][key] for key in keys})
        by_radius.setdefault(r_deg, []).append(run)
    rows = []
    for r_deg, runs in by_radius.items():
        recovered = sum(run["recovered"] for run in runs)
        flown = {run["flight"]: run for run in runs}.values()
        rows.append({
            "radius_deg": r_deg,
            "runs": len(runs),
            "recovered": int(recovered),
            "returning": int(sum(run["returning"] for run in runs)),
            "diverged": int(sum(run["diverged"] for run in runs)),
            "recovery_fraction": recovered / len(runs),
            "worst_final_position_error_m": max(run["final_position_error_m"] for run in runs),
            "worst_final_attitude_deg": max(run["final_attitude_deg"] for run in runs),
            "max_excursion_m": max(run["max_excursion_m"] for run in runs),
            "flights": len(flown),
            "stopped_early": int(sum(run["stop"] != "duration" for run in flown)),
            "flown_s": float(sum(run["flown_s"] for run in flown)),
            "model": model,
            "delay_s": float(delay_s),
            "duration_s": float(duration),
            "runs_detail": runs,
        })  # fmt: skip
    return rows


def compare(result: EnvelopeResult, rows: list[dict], reading: str = "worst") -> list[dict]:
    """Linear against nonlinear, one row per ring, with the runs where they differ.

    Two linear answers per initial attitude: the disk (inside r_s ⇒ "stable", outside: no claim,
    since S_c is only a sufficient inner bound) and the stability set itself (abscissa of
    ``reading`` at that attitude < 0 ⇒ "stable", else "unstable"). A difference is

    * ``"disk stable, not recovered"`` — inside r_s but the nonlinear flight did not recover;
    * ``"S stable, not recovered"`` — in S (outside the disk) but not recovered;
    * ``"S unstable, recovered"`` — outside S but the nonlinear flight recovered.
    """
    r_s = result.disks[reading].r_s
    table = []
    for row in rows:
        inside_disk = math.radians(row["radius_deg"]) < r_s
        diffs, in_set = [], 0
        for run in row["runs_detail"]:
            th, ph = math.radians(run["theta0_deg"]), math.radians(run["phi0_deg"])
            set_stable = bool(result.abscissa_at(th, ph, reading) < 0.0)
            in_set += set_stable
            nonlinear = ("diverged" if run["diverged"] else "recovered" if run["recovered"]
                         else "returning" if run.get("returning") else "not recovered")  # fmt: skip
            kind = None
            if inside_disk and not run["recovered"]:
                kind = "disk stable, not recovered"
            elif set_stable and not run["recovered"]:
                kind = "S stable, not recovered"
            elif not set_stable and run["recovered"]:
                kind = "S unstable, recovered"
            if kind:
                diffs.append({
                    "alpha_deg": run["alpha_deg"], "theta0_deg": run["theta0_deg"],
                    "phi0_deg": run["phi0_deg"], "kind": kind, "nonlinear": nonlinear,
                })  # fmt: skip
        n = max(len(row["runs_detail"]), 1)
        table.append({
            "radius_deg": row["radius_deg"],
            "linear_disk": "stable" if inside_disk else "no claim",
            "linear_set_stable_fraction": in_set / n,
            "recovery_fraction": row["recovery_fraction"],
            "returning": row.get("returning", 0),
            "diverged": row["diverged"],
            "agree": not diffs,
            "differences": diffs,
        })  # fmt: skip
    return table


def format_comparison(table: list[dict], r_s_deg: float | None = None) -> str:
    """A plain-text table of :func:`compare`'s rows."""
    head = "radius  disk      in S   recovered  returning  diverged  differences"
    lines = [head if r_s_deg is None else f"{head}   (r_s = {r_s_deg:.2f}°)"]
    for row in table:
        kinds = sorted({d["kind"] for d in row["differences"]})
        lines.append(
            f"{row['radius_deg']:5.0f}°  {row['linear_disk']:8s}  {row['linear_set_stable_fraction']:4.2f}"
            f"   {row['recovery_fraction']:7.2f}   {row['returning']:8d}   {row['diverged']:7d}   "
            f"{len(row['differences'])}{' (' + '; '.join(kinds) + ')' if kinds else ''}"
        )
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Report (for ``quad-drake envelope``)
# --------------------------------------------------------------------------------------------

DEFAULT_DURATION_S = {"identity": 20.0, "thesis": 600.0}
"""Default nonlinear flight length per weight set: the thesis weights' position loop has poles
near −0.04 1/s (gains ~1e-7 on position), so it needs minutes, not 20 s, to come back."""


def envelope_report(
    weights: str = "thesis",
    path_prefix="envelope",
    vehicle: Vehicle = DRAGANFLYER_V,
    n: int = 61,
    radii_deg=(10, 20, 30, 40, 50, 60, 70, 80),
    directions: int = 8,
    duration: float | None = None,
    model: str = "control",
    delay_s: float = 0.0,
    nonlinear: bool = False,
    early_stop: bool = True,
    workers: int | None = 1,
    scheduler=None,
    progress: bool = False,
) -> dict:
    """The linearised envelope and its disk fits (eq. 4.12–4.13, both readings; Fig. 4.5–4.6,
    ``<path_prefix>_envelope.png``) and, with ``nonlinear``, the nonlinear ring check and the
    comparison (``<path_prefix>_nonlinear.png``, :func:`plot_nonlinear`).

    ``duration=None`` uses :data:`DEFAULT_DURATION_S` for the weight set (20 s otherwise). The
    ring flights are a sweep (``workers``, ``scheduler``, ``progress``: :func:`nonlinear_check`),
    each stopped as soon as its verdict is clear unless ``early_stop`` is False.
    Returns a JSON-ready dict (non-finite numbers become ``None``) with ``checks`` (the checks
    that ran: ``["linear"]`` or ``["linear", "nonlinear"]``), ``r_s_deg`` for both readings, the
    figure paths and, with ``nonlinear``, the ring table (``nonlinear``: its ``early_stop`` says
    how many flights stopped early and how long they flew) and the comparison (``comparison``,
    ``differences``, ``comparison_text``).
    """
    result = envelope(weights, vehicle=vehicle, n=n)
    prefix = str(path_prefix)
    figures = [str(plot_envelope(result, f"{prefix}_envelope.png", rows=None))]
    summary = {"checks": ["linear"], **result.to_dict(), "figures": figures}
    if not nonlinear:
        return json_safe(summary)
    if duration is None:
        duration = DEFAULT_DURATION_S.get(weights, 20.0)
    rows = nonlinear_check(weights, radii_deg=radii_deg, directions=directions, duration=duration,
                           model=model, delay_s=delay_s, vehicle=vehicle, early_stop=early_stop,
                           workers=workers, scheduler=scheduler, progress=progress)  # fmt: skip
    table = compare(result, rows, "worst")
    figures.append(str(plot_nonlinear(result, rows, f"{prefix}_nonlinear.png")))
    differences = [{"radius_deg": row["radius_deg"], **d} for row in table for d in row["differences"]]
    report = {
        **summary,
        "checks": ["linear", "nonlinear"],
        "nonlinear": {
            "model": model, "delay_s": delay_s, "duration_s": duration, "directions": directions,
            "early_stop": _early_stop_summary(rows, early_stop),
            "rings": [{k: v for k, v in row.items() if k != "runs_detail"} for row in rows],
            "runs": [{"radius_deg": row["radius_deg"], **run} for row in rows for run in row["runs_detail"]],
        },  # fmt: skip
        "comparison": [{k: v for k, v in row.items() if k != "differences"} for row in table],
        "differences": differences,
        "comparison_text": format_comparison(table, result.disks["worst"].r_s_deg),
        "figures": figures,
    }
    return json_safe(report)


def _early_stop_summary(rows: list[dict], early_stop: bool) -> dict:
    """How the ring flights ended: counts per ``stop`` and the simulated seconds flown."""
    runs = [run for row in rows for run in row["runs_detail"]]
    flights = list({run["flight"]: run for run in runs}.values())
    stops = [flight["stop"] for flight in flights]
    return {
        "enabled": early_stop,
        "rule": ("each flight stops once diverged (as the full flight would raise) or once the exact "
                 f"forecast of the linearised hover loop, trusted while the attitude stays within "
                 f"{LINEAR_ATTITUDE_DEG:g} deg, clears every verdict threshold by a factor "
                 f"{VERDICT_MARGIN:g} (docs/decisions.md)") if early_stop else "every flight flies its full duration",
        "runs": len(runs),
        "flights": len(flights),
        "mirror_images": sum(run["mirror_image"] for run in runs),
        "stopped_early": sum(stop != "duration" for stop in stops),
        "by_stop": {name: stops.count(name) for name in ("diverged", "forecast", "duration")},
        "mean_flown_s": float(np.mean([flight["flown_s"] for flight in flights])) if flights else 0.0,
    }  # fmt: skip
