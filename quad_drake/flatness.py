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
    """``Q`` (3, 3, N): q, q', q'' stacked; ``D = h^2``, ``U = u1^2``, ``h = u1 cos(phi)``,
    ``u1 = |q|`` (each (N,)); raise on singular points.

    ``pitch_beyond_90`` skips the pitch check: atan2 is defined past ±90° (only u1 = 0 and
    |phi| = 90° are true singularities of the map), which lets an optimiser's iterates stray there
    while a tilt constraint pulls them back.
    """
    _check_finite([s], "flat map input")
    Q = _SIGN[None, :, None] * s[2:5, :3]
    Q[0, 2] = Q[0, 2] + g
    q = Q[0]
    with np.errstate(over="ignore"):  # accelerations past ~1e154 m/s^2 (a failed plan's): refused below
        D = q[0] * q[0] + q[2] * q[2]  # h^2
        U = D + q[1] * q[1]  # u1^2
    if U.dtype != object:  # AutoDiffXd overflows without a warning, into the checks below
        _check_finite([U], "flat map: u1^2 = |(xdd, ydd, g - zdd)|^2 overflows")
    h = np.sqrt(D)
    u1 = np.sqrt(U)
    bad = (u1 < tol) | (h <= tol * u1)
    if not pitch_beyond_90:
        bad = bad | (q[2] <= tol * h)
    if bad.any():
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
    return Q, D, h, U, u1


def _attitude_terms(Q, D, h, U, second: bool = True):
    """Gradients of theta and phi w.r.t. q and their total time derivatives, stacked by order.

    Returns ``(Gr, Fr)``, each (3 or 2, 3, N): ``Gr[k]`` is the k-th time derivative of
    ``d theta/dq = v / D``, ``v = (qw, 0, -qx)``, and ``Fr[k]`` that of
    ``d phi/dq = w r``, ``w = (-qy qx, D, -qy qw)``, ``r = 1/(h U)``; orders 0..2 (the second only
    needed by the Jacobian) with ``second``, else 0..1. Each is a product ``vector × scalar``,
    differentiated by Leibniz: ``(v c)'' = v'' c + 2 v' c' + v c''``.
    """
    orders = 3 if second else 2
    qx, qy, qw = Q[0]
    P = (Q[0, 0] * Q[1, 0] + Q[0, 2] * Q[1, 2])  # D'/2
    S = P + qy * Q[1, 1]  # U'/2
    iD = 1.0 / D
    # theta: c = 1/D, c' = -D'/D^2, c'' = 2 D'^2/D^3 - D''/D^2
    v = Q[:orders, ::-1] * _V_SIGN  # (orders, 3, N): (qw, 0, -qx) and its derivatives
    c0, c1 = iD, -2.0 * P * iD * iD
    # phi: r = 1/(h U), r'/r = -a with a = P/D + 2S/U; r'' = r (a^2 - a')
    r0 = 1.0 / (h * U)
    a = P * iD + 2.0 * S / U
    r1 = -r0 * a
    # w = (-qy qx, D, -qy qw): (qx, qw) rows are -(qy (qx, qw))^(k), the middle row D^(k)
    xw = Q[:orders, ::2]  # (orders, 2, N): (qx, qw) and their derivatives
    qyk = Q[:orders, 1]  # (orders, N)
    w = np.empty((orders, 3, Q.shape[2]), dtype=Q.dtype)
    w[0, ::2] = -qy * xw[0]
    w[0, 1] = D
    w[1, ::2] = -(qyk[1] * xw[0] + qy * xw[1])
    w[1, 1] = 2.0 * P
    Gr = np.empty((orders, 3, Q.shape[2]), dtype=Q.dtype)
    Fr = np.empty((orders, 3, Q.shape[2]), dtype=Q.dtype)
    Gr[0] = v[0] * c0
    Gr[1] = v[1] * c0 + v[0] * c1
    Fr[0] = w[0] * r0
    Fr[1] = w[1] * r0 + w[0] * r1
    if second:
        P1 = (Q[1, 0] * Q[1, 0] + Q[1, 2] * Q[1, 2] + Q[0, 0] * Q[2, 0] + Q[0, 2] * Q[2, 2])  # D''/2
        S1 = P1 + Q[1, 1] * Q[1, 1] + qy * Q[2, 1]  # U''/2
        c2 = (8.0 * P * P * iD - 2.0 * P1) * iD * iD
        a1 = P1 * iD - 2.0 * P * P * iD * iD + 2.0 * S1 / U - 4.0 * S * S / (U * U)
        r2 = r0 * (a * a - a1)
        w[2, ::2] = -(qyk[2] * xw[0] + 2.0 * qyk[1] * xw[1] + qy * xw[2])
        w[2, 1] = 2.0 * P1
        Gr[2] = v[2] * c0 + 2.0 * v[1] * c1 + v[0] * c2
        Fr[2] = w[2] * r0 + 2.0 * w[1] * r1 + w[0] * r2
    return Gr, Fr


_V_SIGN = np.array([1.0, 0.0, -1.0])[:, None]
"""``v = (qw, 0, -qx)`` is ``q`` reversed times this."""


def _assemble(s, Q, h, u1, Gr, Fr):
    """States (N, 12) and inputs (N, 4) from the flat derivatives and attitude terms."""
    n = s.shape[2]
    qd, qdd = Q[1], Q[2]
    x = np.empty((n, 12), dtype=s.dtype)
    x[:, 0:3] = s[0, :3].T
    x[:, 3:6] = s[1, :3].T
    x[:, 6] = np.arctan2(Q[0, 1], h)
    x[:, 7] = np.arctan2(Q[0, 0], Q[0, 2])
    x[:, 8] = s[0, 3]
    x[:, 9:11] = (np.stack([Fr[0], Gr[0]]) * qd).sum(axis=1).T  # phid, thetad
    x[:, 11] = s[1, 3]
    u = np.empty((n, 4), dtype=s.dtype)
    u[:, 0] = u1
    u[:, 1:3] = (np.stack([Fr[1], Gr[1]]) * qd + np.stack([Fr[0], Gr[0]]) * qdd).sum(axis=1).T  # u2, u3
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
    Q, D, h, U, u1 = _thrust_geometry(s, g, tol, pitch_beyond_90)
    Gr, Fr = _attitude_terms(Q, D, h, U, second=False)
    x, u = _assemble(s, Q, h, u1, Gr, Fr)
    if single:
        return x[0], u[0]
    return x, u


def _jacobian_template() -> tuple[np.ndarray, np.ndarray]:
    """The constant entries of ``dx`` (12, 5, 4) and ``du`` (4, 5, 4): positions, velocities and
    the psi terms are identities."""
    dx, du = np.zeros((12, 5, 4)), np.zeros((4, 5, 4))
    for j in range(3):
        dx[j, 0, j] = 1.0
        dx[3 + j, 1, j] = 1.0
    dx[8, 0, 3] = dx[11, 1, 3] = du[3, 2, 3] = 1.0
    return dx, du


_DX, _DU = _jacobian_template()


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
    Q, D, h, U, u1 = _thrust_geometry(s, g, tol, pitch_beyond_90)
    Gr, Fr = _attitude_terms(Q, D, h, U)
    x, u = _assemble(s, Q, h, u1, Gr, Fr)
    n = s.shape[2]
    # derivatives w.r.t. sigma^(k)_j (j < 3) are _SIGN[j] * d/d q^(k-2)_j
    FG = np.stack([Fr, Gr], axis=1).transpose(3, 1, 0, 2) * _SIGN  # (N, 2 [phi, theta], 3 [order], 3)
    dx = np.broadcast_to(_DX, (n, 12, 5, 4)).copy()
    du = np.broadcast_to(_DU, (n, 4, 5, 4)).copy()
    dx[:, 6:8, 2, :3] = FG[:, :, 0]
    dx[:, 9:11, 2, :3] = FG[:, :, 1]
    dx[:, 9:11, 3, :3] = FG[:, :, 0]
    du[:, 0, 2, :3] = (Q[0] / u1).T * _SIGN
    du[:, 1:3, 2, :3] = FG[:, :, 2]
    du[:, 1:3, 3, :3] = 2.0 * FG[:, :, 1]
    du[:, 1:3, 4, :3] = FG[:, :, 0]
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
