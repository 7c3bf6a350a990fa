"""Rotation kinematics for both Euler sets of the thesis (section 2.1.4, Appendix A; docs/conventions.md).

* Control-model set ``(phi, theta, psi)``: DCM ``R_zxy = R_z(psi) R_x(phi) R_y(theta)`` (eq. 2.21–2.22,
  with the (2,2) entry ``c_psi c_phi`` as corrected in docs/conventions.md).
* Full-model set ``(phi^, theta^, psi^)``: the conventional DCM ``R_xyz = R_x R_y R_z`` (eq. 2.14–2.15).

Both DCMs map earth-axis vectors to body axes: ``v_body = DCM @ v_earth`` (eq. 2.16).
All functions accept floats or Drake scalars (AutoDiffXd, symbolic.Expression): they use NumPy's
ufuncs on scalars, which dispatch to Drake's overloads.
"""

from __future__ import annotations

import math

import numpy as np


def _trig(angle):
    """``(sin, cos)`` suited to the scalar type: ``math`` for floats (fast), NumPy otherwise."""
    if isinstance(angle, float):
        return math.sin, math.cos
    return np.sin, np.cos


def _matrix(rows, like):
    dtype = float if isinstance(like, float) else object
    return np.array(rows, dtype=dtype)


def dcm_zxy(phi, theta, psi):
    """Earth-to-body DCM of the control model, ``R_zxy`` (eq. 2.22 corrected)."""
    sin, cos = _trig(phi)
    sf, cf, st, ct, sp, cp = sin(phi), cos(phi), sin(theta), cos(theta), sin(psi), cos(psi)
    return _matrix(
        [
            [st * sf * sp + cp * ct, cf * sp, ct * sp * sf - st * cp],
            [sf * st * cp - ct * sp, cp * cf, ct * sf * cp + st * sp],
            [st * cf, -sf, ct * cf],
        ],
        phi,
    )


def dcm_xyz(phi, theta, psi):
    """Earth-to-body DCM of the full model, ``R_xyz`` (eq. 2.15)."""
    sin, cos = _trig(phi)
    sf, cf, st, ct, sp, cp = sin(phi), cos(phi), sin(theta), cos(theta), sin(psi), cos(psi)
    return _matrix(
        [
            [ct * cp, ct * sp, -st],
            [sf * st * cp - sp * cf, sf * st * sp + cf * cp, sf * ct],
            [cf * st * cp + sf * sp, cf * st * sp - cp * sf, ct * cf],
        ],
        phi,
    )


def body_rates_zxy(phi, psi, phid, thetad, psid):
    """Body rates ``(p, q, r)`` from control-model Euler rates (eq. 2.27, 2.29)."""
    sin, cos = _trig(phi)
    sf, cf, sp, cp = sin(phi), cos(phi), sin(psi), cos(psi)
    return (cp * phid + sp * cf * thetad, -sp * phid + cp * cf * thetad, -sf * thetad + psid)


def body_accels_zxy(phi, psi, phid, thetad, psid, phidd, thetadd, psidd):
    """Body angular accelerations ``(pd, qd, rd)`` = ``L eta_dd + L_dot eta_d`` (eq. 2.30 corrected)."""
    sin, cos = _trig(phi)
    sf, cf, sp, cp = sin(phi), cos(phi), sin(psi), cos(psi)
    pd = cp * phidd + sp * cf * thetadd - sp * psid * phid + (cf * cp * psid - sp * sf * phid) * thetad
    qd = -sp * phidd + cp * cf * thetadd - cp * psid * phid - (cp * sf * phid + cf * sp * psid) * thetad
    rd = -sf * thetadd + psidd - cf * phid * thetad
    return pd, qd, rd


def euler_rates_zxy(phi, psi, p, q, r):
    """Control-model Euler rates from body rates: the inverse of eq. 2.29 (singular at |phi| = 90°)."""
    sin, cos = _trig(phi)
    sf, cf, sp, cp = sin(phi), cos(phi), sin(psi), cos(psi)
    phid = cp * p - sp * q
    thetad = (sp * p + cp * q) / cf
    psid = r + sf * thetad
    return phid, thetad, psid


def euler_rates_xyz(phi, theta, p, q, r):
    """Full-model Euler rates from body rates (eq. 2.61; singular at |theta^| = 90°)."""
    sin, cos = _trig(phi)
    sf, cf, st, ct = sin(phi), cos(phi), sin(theta), cos(theta)
    return (p + (q * sf + r * cf) * st / ct, q * cf - r * sf, (q * sf + r * cf) / ct)


def _asin_atan2(like):
    if isinstance(like, float):
        return (lambda s: math.asin(min(1.0, max(-1.0, s)))), math.atan2
    return np.arcsin, np.arctan2


def angles_zxy_from_dcm(dcm):
    """Control-model angles ``(phi, theta, psi)`` of an earth-to-body DCM (inverse of eq. 2.22)."""
    asin, atan2 = _asin_atan2(dcm[2, 1])
    return asin(-dcm[2, 1]), atan2(dcm[2, 0], dcm[2, 2]), atan2(dcm[0, 1], dcm[1, 1])


def angles_xyz_from_dcm(dcm):
    """Full-model angles ``(phi^, theta^, psi^)`` of an earth-to-body DCM (inverse of eq. 2.15)."""
    asin, atan2 = _asin_atan2(dcm[0, 2])
    return atan2(dcm[1, 2], dcm[2, 2]), asin(-dcm[0, 2]), atan2(dcm[0, 1], dcm[0, 0])
