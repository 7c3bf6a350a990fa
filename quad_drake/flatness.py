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

Evaluation: one function, :func:`_flat_map_nodes`, computes a point's states, inputs and
Jacobian in scalar arithmetic; numba compiles it for float arrays (one pass over the points,
~25x faster than the numpy expressions it replaced at the planners' 12–20 nodes:
docs/decisions.md), and arrays of Drake AutoDiffXd scalars run the same function in Python.
"""

from __future__ import annotations

import numpy as np

from quad_drake.jit import compiled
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


_CONDITIONS = ("", "free fall", "roll", "pitch", "non-finite", "non-finite")
"""``status`` codes of :func:`_flat_map_nodes`, in the priority order of the checks."""


def _flat_map_nodes(s, g, tol, pitch_beyond_90, finite_check, x, u, dx, du, status):
    """The flat map (and, when ``dx`` has the N points, its Jacobian) node by node, into
    ``x`` (N, 12), ``u`` (N, 4), ``dx`` (N, 12, 5, 4), ``du`` (N, 4, 5, 4) (zeroed by the caller).

    One source for two routes: compiled by numba for float arrays
    (:func:`quad_drake.jit.compiled`), run as this Python function on arrays of Drake AutoDiffXd
    scalars (the gradient study). With
    ``q = (-xdd, ydd, g - zdd)``, ``D = h^2 = qx^2 + qw^2``, ``U = u1^2 = D + qy^2``::

        theta: d theta/dq = v c,  v = (qw, 0, -qx),      c = 1/D
        phi:   d phi/dq   = w r,  w = (-qy qx, D, -qy qw), r = 1/(h U)

    and their time derivatives by Leibniz (``(v c)'' = v'' c + 2 v' c' + v c''``), with
    ``c' = -D'/D^2``, ``c'' = 2 D'^2/D^3 - D''/D^2``, ``r' = -r a``, ``a = h'/h + U'/U``,
    ``r'' = r (a^2 - a')``. A singular node (free fall, 90° roll, pitch at or past 90° unless
    ``pitch_beyond_90``; with ``finite_check``, ``u1^2`` overflowing (4) or a non-finite input
    (5)) gets its ``status`` code (:data:`_CONDITIONS`) and no values.
    """
    jacobian = dx.shape[0] > 0
    for n in range(s.shape[2]):
        if finite_check:
            for k in range(5):
                for j in range(4):
                    if not np.isfinite(s[k, j, n]):
                        status[n] = 5
            if status[n]:
                continue
        qx, qy, qw = -s[2, 0, n], s[2, 1, n], g - s[2, 2, n]
        qxd, qyd, qwd = -s[3, 0, n], s[3, 1, n], -s[3, 2, n]
        qxdd, qydd, qwdd = -s[4, 0, n], s[4, 1, n], -s[4, 2, n]
        D = qx * qx + qw * qw
        U = D + qy * qy
        if finite_check and not np.isfinite(U):
            status[n] = 4
            continue
        h, u1 = np.sqrt(D), np.sqrt(U)
        if u1 < tol:
            status[n] = 1
            continue
        if h <= tol * u1:
            status[n] = 2
            continue
        if qw <= tol * h and not pitch_beyond_90:
            status[n] = 3
            continue
        P = qx * qxd + qw * qwd  # D'/2
        S = P + qy * qyd  # U'/2
        iD = 1.0 / D
        c1 = -2.0 * P * iD * iD
        r0 = 1.0 / (h * U)
        a = P * iD + 2.0 * S / U
        r1 = -r0 * a
        # d theta/dq, d phi/dq (order 0) and their first time derivatives, per axis
        g0x, g0w, g1x, g1w = qw * iD, -qx * iD, qwd * iD + qw * c1, -(qxd * iD + qx * c1)
        w0x, w0y, w0w = -qy * qx, D, -qy * qw
        w1x, w1y, w1w = -(qyd * qx + qy * qxd), 2.0 * P, -(qyd * qw + qy * qwd)
        f0x, f0y, f0w = w0x * r0, w0y * r0, w0w * r0
        f1x, f1y, f1w = w1x * r0 + w0x * r1, w1y * r0 + w0y * r1, w1w * r0 + w0w * r1
        for j in range(3):
            x[n, j] = s[0, j, n]
            x[n, 3 + j] = s[1, j, n]
        x[n, 6] = np.arctan2(qy, h)
        x[n, 7] = np.arctan2(qx, qw)
        x[n, 8] = s[0, 3, n]
        x[n, 9] = f0x * qxd + f0y * qyd + f0w * qwd
        x[n, 10] = g0x * qxd + g0w * qwd
        x[n, 11] = s[1, 3, n]
        u[n, 0] = u1
        u[n, 1] = f1x * qxd + f1y * qyd + f1w * qwd + f0x * qxdd + f0y * qydd + f0w * qwdd
        u[n, 2] = g1x * qxd + g1w * qwd + g0x * qxdd + g0w * qwdd
        u[n, 3] = s[2, 3, n]
        if not jacobian:
            continue
        P1 = qxd * qxd + qwd * qwd + qx * qxdd + qw * qwdd  # D''/2
        S1 = P1 + qyd * qyd + qy * qydd  # U''/2
        c2 = (8.0 * P * P * iD - 2.0 * P1) * iD * iD
        a1 = P1 * iD - 2.0 * P * P * iD * iD + 2.0 * S1 / U - 4.0 * S * S / (U * U)
        r2 = r0 * (a * a - a1)
        g2x = qwdd * iD + 2.0 * qwd * c1 + qw * c2
        g2w = -(qxdd * iD + 2.0 * qxd * c1 + qx * c2)
        w2x = -(qydd * qx + 2.0 * qyd * qxd + qy * qxdd)
        w2w = -(qydd * qw + 2.0 * qyd * qwd + qy * qwdd)
        f2x = w2x * r0 + 2.0 * w1x * r1 + w0x * r2
        f2y = 2.0 * P1 * r0 + 2.0 * w1y * r1 + w0y * r2
        f2w = w2w * r0 + 2.0 * w1w * r1 + w0w * r2
        # d/d sigma^(k)_j = sign_j d/d q^(k-2)_j, sign = (-1, 1, -1); d f^(k)/d q^(i) = C(k, i) (df/dq)^(k-i)
        for j in range(3):
            dx[n, j, 0, j] = 1.0
            dx[n, 3 + j, 1, j] = 1.0
        dx[n, 8, 0, 3] = dx[n, 11, 1, 3] = du[n, 3, 2, 3] = 1.0
        for j, sign, f0, f1, f2, g0, g1, g2, q in (
                (0, -1.0, f0x, f1x, f2x, g0x, g1x, g2x, qx),
                (1, 1.0, f0y, f1y, f2y, 0.0, 0.0, 0.0, qy),
                (2, -1.0, f0w, f1w, f2w, g0w, g1w, g2w, qw)):
            dx[n, 6, 2, j] = dx[n, 9, 3, j] = du[n, 1, 4, j] = sign * f0
            dx[n, 7, 2, j] = dx[n, 10, 3, j] = du[n, 2, 4, j] = sign * g0
            dx[n, 9, 2, j] = sign * f1
            dx[n, 10, 2, j] = sign * g1
            du[n, 1, 3, j] = 2.0 * sign * f1
            du[n, 2, 3, j] = 2.0 * sign * g1
            du[n, 1, 2, j] = sign * f2
            du[n, 2, 2, j] = sign * g2
            du[n, 0, 2, j] = sign * q / u1


flat_map_kernel = compiled(_flat_map_nodes)


def _flat_map(sigma, g, tol, pitch_beyond_90, jacobian):
    """``(x, u, dx, du)`` (``dx``, ``du`` empty without ``jacobian``) of :func:`_flat_map_nodes`,
    compiled for floats, raising :class:`FlatnessSingularityError` at the first singular node."""
    s, single = _as_sigma(sigma)
    n = s.shape[2]
    x, u = np.empty((n, 12), dtype=s.dtype), np.empty((n, 4), dtype=s.dtype)
    shape = n if jacobian else 0
    dx, du = np.zeros((shape, 12, 5, 4), dtype=s.dtype), np.zeros((shape, 4, 5, 4), dtype=s.dtype)
    status = np.zeros(n, dtype=np.int8)
    if s.dtype == object:  # Drake AutoDiffXd scalars: the same function, in Python
        _check_finite([s], "flat map input")
        _flat_map_nodes(s, float(g), float(tol), bool(pitch_beyond_90), False, x, u, dx, du, status)
    else:
        flat_map_kernel(s, float(g), float(tol), bool(pitch_beyond_90), True, x, u, dx, du, status)
    if status.any():
        _raise_singular(s, g, tol, status)
    if single:
        return (x[0], u[0], dx[0], du[0]) if jacobian else (x[0], u[0], dx, du)
    return x, u, dx, du


def _raise_singular(s, g, tol, status):
    """Raise for the first singular node: a non-finite input first, then an overflowing ``u1^2``,
    then the singularities."""
    for code in (5, 4):
        if (status == code).any():
            i = int(np.argmax(status == code))
            break
    else:
        i = int(np.argmax(status > 0))
    condition = _CONDITIONS[status[i]]
    if status[i] == 5:
        raise FlatnessSingularityError(f"flat map input: non-finite value (NaN or inf) at time index {i}", i,
                                       condition)
    if status[i] == 4:
        raise FlatnessSingularityError(
            f"flat map: u1^2 = |(xdd, ydd, g - zdd)|^2 overflows: non-finite value (NaN or inf) at time index {i}",
            i, condition)
    qx, qy, qw = -s[2, 0, i], s[2, 1, i], g - s[2, 2, i]
    h, u1 = np.hypot(qx, qw), np.sqrt(qx * qx + qy * qy + qw * qw)
    if condition == "free fall":
        message = (f"free fall: u1 = ||(xdd, ydd, g - zdd)|| = {u1:.3g} m/s^2 < {tol:g} "
                   "(thrust must stay positive, eq. 3.6/3.33)")
    elif condition == "roll":
        message = (f"|phi| reaches 90 deg: cos(phi) = {h / u1:.3g} <= {tol:g} "
                   f"(ydd = {s[2, 1, i]:.6g} m/s^2 carries all the thrust, eq. 3.31)")
    else:
        message = (f"|theta| reaches or exceeds 90 deg: cos(theta) = {qw / h:.3g} <= {tol:g} "
                   f"(g - zdd = {qw:.6g} m/s^2, xdd = {s[2, 0, i]:.6g} m/s^2, eq. 3.32)")
    raise FlatnessSingularityError(f"flat map singular at time index {i}: {message}", i, condition)


def flat_to_state_input(sigma, g: float = G, tol: float = SINGULARITY_TOL, pitch_beyond_90: bool = False):
    """States and inputs from flat derivatives (eq. 3.7–3.27 as corrected in docs/conventions.md).

    ``sigma``: ``(5, 4, N)`` array (or ``(5, 4)`` for one point), orders 0..4 of
    ``(x, y, z, psi)``. Returns ``x`` ``(N, 12)`` and ``u`` ``(N, 4)`` in docs/conventions.md order (``(12,)``
    and ``(4,)`` for a single ``(5, 4)`` point). Compiled, one pass over the N points.
    Raises :class:`FlatnessSingularityError` on free fall, |phi| or |theta| at 90° or non-finite
    input; ``pitch_beyond_90`` skips the pitch check: atan2 is defined past ±90° (only u1 = 0
    and |phi| = 90° are true singularities of the map), which lets an optimiser's iterates stray
    there while a tilt constraint pulls them back.
    """
    return _flat_map(sigma, g, tol, pitch_beyond_90, jacobian=False)[:2]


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
    Most entries are structurally zero. ``pitch_beyond_90``: see :func:`flat_to_state_input`.
    """
    return _flat_map(sigma, g, tol, pitch_beyond_90, jacobian=True)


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
