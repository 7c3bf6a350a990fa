"""Differential flatness of the control model (section 3.3, eq. 3.2–3.27; corrections: docs/conventions.md).

Flat outputs ``sigma = (x, y, z, psi)``. Every state and control input of eq. 2.31 is an algebraic
function of ``sigma`` and its time derivatives up to 4th order.

Array convention (used by every function here)
----------------------------------------------
Flat derivatives are an array ``sigma`` of shape ``(K, 4, N)``: ``sigma[k, j, n]`` is the k-th time
derivative of flat output ``j`` (0 = x, 1 = y, 2 = z, 3 = psi) at time point ``n``. The forward map
needs ``K = 5`` (orders 0..4); a single point may be given as ``(5, 4)``, and then the results drop
the leading ``N`` axis. States and inputs follow docs/conventions.md (z down):
``x = [x, y, z, xd, yd, zd, phi, theta, psi, phid, thetad, psid]``, ``u = [u1, u2, u3, u4]`` =
``[thrust/mass (m/s^2), phi_dd, theta_dd, psi_dd]``.

The map (corrected eq. 3.2–3.4, 3.13–3.27)
-------------------------------------------
With the specific-thrust vector (eq. 2.31 rearranged)
``q = (-xdd, ydd, g - zdd) = u1 (sin th cos ph, sin ph, cos th cos ph)``::

    u1    = |q|                          (eq. 3.4/3.19)
    theta = atan2(-xdd, g - zdd)         (eq. 3.2/3.14, sign corrected)
    phi   = asin(ydd / u1) = atan2(qy, h),  h = sqrt(qx^2 + qw^2) = u1 cos(phi)   (eq. 3.3/3.13)

and the rates / accelerations (replacing the mis-printed eq. 3.16–3.17 and 3.21–3.26) follow by
the chain rule: with ``Gt = d theta/d q = (qw, 0, -qx)/h^2`` and
``Fp = d phi/d q = (-qy qx, h^2, -qy qw)/(h u1^2)``::

    thetad = Gt . q',   theta_dd = u3 = Gt' . q' + Gt . q''
    phid   = Fp . q',   phi_dd   = u2 = Fp' . q' + Fp . q''

where ``q' = (-x''', y''', -z''')``, ``q'' = (-x'''', y'''', -z'''')`` and a prime on ``Gt`` or
``Fp`` is the total time derivative. The Jacobian uses the identity
``d f^(k) / d q^(i) = C(k, i) d^(k-i)/dt^(k-i) (df/dq)``.

Singularities (section 3.3, eq. 3.5–3.6, 3.31–3.33): free fall (``u1 -> 0``), roll reaching
±90° (``cos phi -> 0``) and pitch reaching or passing ±90° (``cos theta -> 0``, which includes
``g - zdd <= 0``). They raise :class:`FlatnessSingularityError`; non-finite input raises too, so
no function here returns NaN.
"""

from __future__ import annotations

import numpy as np

from quad_drake.vehicle import G

__all__ = [
    "SINGULARITY_TOL",
    "FlatnessSingularityError",
    "flat_to_state_input",
    "flat_to_state_input_jacobian",
    "state_input_to_flat",
]

SINGULARITY_TOL = 1e-6
"""Default tolerance: raise when ``u1`` (m/s^2), ``cos(phi)`` or ``cos(theta)`` falls below it."""

_SIGN = np.array([-1.0, 1.0, -1.0])
"""``q^(k) = _SIGN * (x, y, z)^(k+2)`` for the translational components (and ``qw = g - zdd``)."""


class FlatnessSingularityError(ValueError):
    """The flat map is singular (free fall, |phi| or |theta| at 90°) or its input is non-finite.

    Attributes ``index`` (first offending time index) and ``condition`` (short name:
    ``"non-finite"``, ``"free fall"``, ``"roll"`` or ``"pitch"``).
    """

    def __init__(self, message: str, index: int, condition: str):
        super().__init__(message)
        self.index = index
        self.condition = condition


def _as_sigma(sigma) -> tuple[np.ndarray, bool]:
    """Return ``(array (5, 4, N), single_point)``; validate the shape."""
    s = np.asarray(sigma)
    s = s if s.dtype == object else s.astype(float)  # object: Drake AutoDiffXd scalars
    single = s.ndim == 2
    if single:
        s = s[:, :, None]
    if s.ndim != 3 or s.shape[:2] != (5, 4):
        raise ValueError(
            "flat derivatives must have shape (5, 4, N) or (5, 4) [order, output, time], "
            f"got {s.shape}"
        )
    return s, single


def _raise_first(conditions, what: str):
    """Raise for the first time index at which any condition holds.

    ``conditions``: list of ``(mask (N,), name, message(i))`` in priority order.
    """
    bad = np.zeros(conditions[0][0].shape, dtype=bool)
    for mask, _, _ in conditions:
        bad |= mask
    if not bad.any():
        return
    i = int(np.argmax(bad))
    for mask, name, message in conditions:
        if mask[i]:
            raise FlatnessSingularityError(
                f"{what} singular at time index {i}: {message(i)}", i, name
            )


def _check_finite(arrays, what: str):
    """Raise on the first time index (last axis) where any array holds a non-finite value."""
    for a in arrays:
        if a.dtype == object:  # AutoDiffXd: check the values
            a = np.vectorize(lambda v: v.value(), otypes=[float])(a)
        ok = np.isfinite(a)
        if not ok.all():
            flat = ok.reshape(-1, ok.shape[-1]).all(axis=0)
            i = int(np.argmin(flat))
            raise FlatnessSingularityError(
                f"{what}: non-finite value (NaN or inf) at time index {i}",
                index=i,
                condition="non-finite",
            )


def _thrust_geometry(s: np.ndarray, g: float, tol: float, pitch_beyond_90: bool = False):
    """q, q', q'' (each (3, N)), h = u1 cos(phi), u1 = |q|; raise on singular points.

    ``pitch_beyond_90`` skips the pitch check: atan2 is defined past ±90° (only u1 = 0 and
    |phi| = 90° are true singularities of the map), which lets an optimiser's iterates stray there
    while a tilt constraint pulls them back.
    """
    _check_finite([s], "flat map input")
    q = _SIGN[:, None] * s[2, :3]
    q[2] += g
    qd = _SIGN[:, None] * s[3, :3]
    qdd = _SIGN[:, None] * s[4, :3]
    with np.errstate(over="ignore"):  # accelerations past ~1e154 m/s^2 (a failed plan's): refused below
        D = q[0] * q[0] + q[2] * q[2]  # h^2
        U = D + q[1] * q[1]  # u1^2
    if U.dtype != object:  # AutoDiffXd overflows without a warning, into the checks below
        _check_finite([U], "flat map: u1^2 = |(xdd, ydd, g - zdd)|^2 overflows")
    h = np.sqrt(D)
    u1 = np.sqrt(U)
    _raise_first(
        [
            (u1 < tol, "free fall", lambda i: (
                f"free fall: u1 = ||(xdd, ydd, g - zdd)|| = {u1[i]:.3g} m/s^2 < {tol:g} "
                "(thrust must stay positive, eq. 3.6/3.33)")),
            (h <= tol * u1, "roll", lambda i: (
                f"|phi| reaches 90 deg: cos(phi) = {h[i] / u1[i]:.3g} <= {tol:g} "
                f"(ydd = {s[2, 1, i]:.6g} m/s^2 carries all the thrust, eq. 3.31)")),
            ((q[2] <= tol * h) & (not pitch_beyond_90), "pitch", lambda i: (
                f"|theta| reaches or exceeds 90 deg: cos(theta) = {q[2, i] / h[i]:.3g} <= {tol:g} "
                f"(g - zdd = {q[2, i]:.6g} m/s^2, xdd = {s[2, 0, i]:.6g} m/s^2, eq. 3.32)")),
        ],
        "flat map",
    )
    return q, qd, qdd, D, h, U, u1


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _attitude_terms(q, qd, qdd, D, h, U, second: bool = True):
    """Gradients of theta and phi w.r.t. q and their 1st and 2nd total time derivatives.

    Returns ``(Gr, Gr1, Gr2, Fr, Fr1, Fr2)``, each (3, N):
    ``Gr = d theta/dq = (qw, 0, -qx)/D`` and ``Fr = d phi/dq = (-qy qx, D, -qy qw)/(h U)``;
    ``Gr2`` and ``Fr2`` (needed only by the Jacobian) are ``None`` unless ``second``.
    """
    qx, qy, qw = q
    qxd, qyd, qwd = qd
    qxdd, qydd, qwdd = qdd
    P = qx * qxd + qw * qwd  # D'/2
    S = P + qy * qyd  # U'/2
    zero = np.zeros_like(qx)

    # theta: v / D with v = (qw, 0, -qx); (v/D)' = v'/D - v D'/D^2,
    # (v/D)'' = v''/D - 2 v' D'/D^2 + v (2 D'^2/D^3 - D''/D^2).
    iD = 1.0 / D
    Dd = 2.0 * P
    v = np.stack([qw, zero, -qx])
    v1 = np.stack([qwd, zero, -qxd])
    Gr = v * iD
    Gr1 = v1 * iD - v * (Dd * iD * iD)

    # phi: w * r with w = (-qy qx, D, -qy qw), r = 1/(h U);
    # r'/r = -a, a = h'/h + U'/U = P/D + 2S/U; r'' = r (a^2 - a').
    r = 1.0 / (h * U)
    a = P * iD + 2.0 * S / U
    r1 = -r * a
    w = np.stack([-qy * qx, D, -qy * qw])
    w1 = np.stack([-(qyd * qx + qy * qxd), Dd, -(qyd * qw + qy * qwd)])
    Fr = w * r
    Fr1 = w1 * r + w * r1
    if not second:
        return Gr, Gr1, None, Fr, Fr1, None

    P1 = qxd * qxd + qwd * qwd + qx * qxdd + qw * qwdd  # D''/2
    S1 = P1 + qyd * qyd + qy * qydd  # U''/2
    Ddd = 2.0 * P1
    v2 = np.stack([qwdd, zero, -qxdd])
    Gr2 = v2 * iD - 2.0 * v1 * (Dd * iD * iD) + v * (2.0 * Dd * Dd * iD**3 - Ddd * iD * iD)
    a1 = P1 * iD - 2.0 * P * P * iD * iD + 2.0 * S1 / U - 4.0 * S * S / (U * U)
    r2 = r * (a * a - a1)
    w2 = np.stack([
        -(qydd * qx + 2.0 * qyd * qxd + qy * qxdd),
        Ddd,
        -(qydd * qw + 2.0 * qyd * qwd + qy * qwdd),
    ])
    Fr2 = w2 * r + 2.0 * w1 * r1 + w * r2
    return Gr, Gr1, Gr2, Fr, Fr1, Fr2


def _assemble(s, q, qd, qdd, h, u1, Gr, Gr1, Fr, Fr1):
    """States (N, 12) and inputs (N, 4) from the flat derivatives and attitude terms."""
    n = s.shape[2]
    x = np.empty((n, 12), dtype=s.dtype)
    x[:, 0:3] = s[0, :3].T
    x[:, 3:6] = s[1, :3].T
    x[:, 6] = np.arctan2(q[1], h)
    x[:, 7] = np.arctan2(q[0], q[2])
    x[:, 8] = s[0, 3]
    x[:, 9] = _dot(Fr, qd)
    x[:, 10] = _dot(Gr, qd)
    x[:, 11] = s[1, 3]
    u = np.empty((n, 4), dtype=s.dtype)
    u[:, 0] = u1
    u[:, 1] = _dot(Fr1, qd) + _dot(Fr, qdd)
    u[:, 2] = _dot(Gr1, qd) + _dot(Gr, qdd)
    u[:, 3] = s[2, 3]
    return x, u


def flat_to_state_input(sigma, g: float = G, tol: float = SINGULARITY_TOL, pitch_beyond_90: bool = False):
    """States and inputs from flat derivatives (eq. 3.7–3.27 as corrected in docs/conventions.md).

    ``sigma``: ``(5, 4, N)`` array (or ``(5, 4)`` for one point), orders 0..4 of
    ``(x, y, z, psi)``. Returns ``x`` ``(N, 12)`` and ``u`` ``(N, 4)`` in docs/conventions.md order (``(12,)``
    and ``(4,)`` for a single ``(5, 4)`` point). Vectorised over N.
    Raises :class:`FlatnessSingularityError` on free fall, |phi| or |theta| at 90° or non-finite
    input.
    """
    s, single = _as_sigma(sigma)
    q, qd, qdd, D, h, U, u1 = _thrust_geometry(s, g, tol, pitch_beyond_90)
    Gr, Gr1, _, Fr, Fr1, _ = _attitude_terms(q, qd, qdd, D, h, U, second=False)
    x, u = _assemble(s, q, qd, qdd, h, u1, Gr, Gr1, Fr, Fr1)
    if single:
        return x[0], u[0]
    return x, u


def flat_to_state_input_jacobian(sigma, g: float = G, tol: float = SINGULARITY_TOL,
                                 pitch_beyond_90: bool = False):
    """:func:`flat_to_state_input` plus its analytic Jacobian.

    Returns ``(x, u, dx, du)``: ``dx[n, i, k, j] = d x_i / d sigma[k, j]`` at point n, shape
    ``(N, 12, 5, 4)``; ``du`` shape ``(N, 4, 5, 4)`` (leading N dropped for a single point).
    Hand-derived chain rule: with ``q = (-xdd, ydd, g - zdd)`` and ``f`` = theta or phi,
    ``d f^(k)/d q^(i) = C(k, i) (df/dq)^(k-i)``, so ``d theta/d q = d thetad/d q' = d u3/d q''``,
    ``d thetad/d q = (d theta/dq)'``, ``d u3/d q' = 2 (d theta/dq)'``, ``d u3/d q = (d theta/dq)''``
    (same for phi, phid, u2); ``d u1/dq = q/u1``; positions, velocities and psi terms are
    identities.
    Most entries are structurally zero. ``pitch_beyond_90``: see :func:`_thrust_geometry`.
    """
    s, single = _as_sigma(sigma)
    q, qd, qdd, D, h, U, u1 = _thrust_geometry(s, g, tol, pitch_beyond_90)
    Gr, Gr1, Gr2, Fr, Fr1, Fr2 = _attitude_terms(q, qd, qdd, D, h, U)
    x, u = _assemble(s, q, qd, qdd, h, u1, Gr, Gr1, Fr, Fr1)
    n = s.shape[2]
    sg = _SIGN[None, :]
    dx = np.zeros((n, 12, 5, 4))
    du = np.zeros((n, 4, 5, 4))
    for j in range(3):
        dx[:, j, 0, j] = 1.0
        dx[:, 3 + j, 1, j] = 1.0
    dx[:, 8, 0, 3] = 1.0
    dx[:, 11, 1, 3] = 1.0
    du[:, 3, 2, 3] = 1.0
    # derivatives w.r.t. sigma^(k)_j (j < 3) are _SIGN[j] * d/d q^(k-2)_j
    dx[:, 6, 2, :3] = Fr.T * sg
    dx[:, 7, 2, :3] = Gr.T * sg
    dx[:, 9, 2, :3] = Fr1.T * sg
    dx[:, 9, 3, :3] = dx[:, 6, 2, :3]
    dx[:, 10, 2, :3] = Gr1.T * sg
    dx[:, 10, 3, :3] = dx[:, 7, 2, :3]
    du[:, 0, 2, :3] = (q / u1).T * sg
    du[:, 1, 2, :3] = Fr2.T * sg
    du[:, 1, 3, :3] = 2.0 * dx[:, 9, 2, :3]
    du[:, 1, 4, :3] = dx[:, 6, 2, :3]
    du[:, 2, 2, :3] = Gr2.T * sg
    du[:, 2, 3, :3] = 2.0 * dx[:, 10, 2, :3]
    du[:, 2, 4, :3] = dx[:, 7, 2, :3]
    if single:
        return x[0], u[0], dx[0], du[0]
    return x, u, dx, du


def state_input_to_flat(x, u, u1_dot=None, g: float = G, u4_dot=None):
    """Flat derivatives from states and inputs: the inverse of :func:`flat_to_state_input`.

    ``x`` ``(N, 12)``, ``u`` ``(N, 4)`` (or ``(12,)``, ``(4,)`` for one point). Returns an array
    ``(3, 4, N)`` [order, output, time]: positions and velocities from the state, accelerations from
    eq. 2.31 (``xdd = -u1 s_th c_ph``, ``ydd = u1 s_ph``, ``zdd = g - u1 c_th c_ph``), ``psi``,
    ``psid`` and ``psidd = u4``. With ``u1_dot`` ``(N,)`` it returns ``(4, 4, N)``, adding the jerk,
    the time derivative of eq. 2.31's translational rows::

        d/dt [u1 (s_th c_ph, s_ph, c_th c_ph)] = (-x''', y''', -z''')

    The 4th derivative of ``psi`` row 3, order 3 is ``u4_dot`` when given, else 0 (it is not
    determined by the state and input). Raises :class:`FlatnessSingularityError` on non-finite
    input.
    """
    xa = np.asarray(x, dtype=float)
    ua = np.asarray(u, dtype=float)
    single = xa.ndim == 1
    xa = np.atleast_2d(xa)
    ua = np.atleast_2d(ua)
    if xa.ndim != 2 or xa.shape[1] != 12 or ua.shape != (xa.shape[0], 4):
        raise ValueError(f"x must be (N, 12) and u (N, 4), got {xa.shape} and {ua.shape}")
    n = xa.shape[0]
    extra = []
    if u1_dot is not None:
        u1d = np.broadcast_to(np.asarray(u1_dot, dtype=float).reshape(-1), (n,))
        extra.append(u1d)
        if u4_dot is not None:
            u4d = np.broadcast_to(np.asarray(u4_dot, dtype=float).reshape(-1), (n,))
            extra.append(u4d)
    _check_finite([xa.T, ua.T] + extra, "state/input")
    phi, theta = xa[:, 6], xa[:, 7]
    sf, cf, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    u1 = ua[:, 0]
    out = np.zeros((3 if u1_dot is None else 4, 4, n))
    out[0, :3] = xa[:, 0:3].T
    out[1, :3] = xa[:, 3:6].T
    out[0, 3] = xa[:, 8]
    out[1, 3] = xa[:, 11]
    out[2, 0] = -u1 * st * cf
    out[2, 1] = u1 * sf
    out[2, 2] = g - u1 * ct * cf
    out[2, 3] = ua[:, 3]
    if u1_dot is not None:
        phid, thetad = xa[:, 9], xa[:, 10]
        # d/dt of b = (st cf, sf, ct cf)
        bx = ct * cf * thetad - st * sf * phid
        by = cf * phid
        bw = -st * cf * thetad - ct * sf * phid
        out[3, 0] = -(u1d * st * cf + u1 * bx)
        out[3, 1] = u1d * sf + u1 * by
        out[3, 2] = -(u1d * ct * cf + u1 * bw)
        if u4_dot is not None:
            out[3, 3] = u4d
    if single:
        return out[:, :, 0]
    return out
