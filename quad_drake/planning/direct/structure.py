"""What the direct method's matrices depend on only through the problem's shape (order, free
speed coefficients, rest ends, nodes, grids), computed once per shape: the boundary and free
coefficient maps (eq. 5.32–5.39), the speed polynomial's Hermite map, the monomial evaluation
matrices at the nodes and quadrature points (docs/decisions.md, Direct method)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import polynomial as npoly

from quad_drake.planning.direct.boundary import basis_weight, boundary_coefficients, n_conditions
from quad_drake.planning.direct.plan import gauss_points


def monomial_weights(n):
    return np.array([basis_weight(k) for k in range(n)])


def derivative_matrix(n):
    """(n−1, n): monomial coefficients of the derivative."""
    D = np.zeros((max(n - 1, 1), n))
    for k in range(1, n):
        D[k - 1, k] = k
    return D


def division_matrix(n, r0, rf):
    """Linear map of a degree n−1 polynomial with double roots at 0 (``r0``) and 1 (``rf``) to its
    quotient by ``s^{2r0} (1 − s)^{2rf}`` (exact for such polynomials; least squares otherwise)."""
    d = np.array([1.0])
    if r0:
        d = npoly.polymul(d, [0.0, 0.0, 1.0])
    if rf:
        d = npoly.polymul(d, [1.0, -2.0, 1.0])
    m = len(d) - 1
    nq = n - m
    Mul = np.zeros((n, nq))
    for i in range(nq):
        Mul[i:i + m + 1, i] = d
    return np.linalg.pinv(Mul)


def eval_matrices(n, s, k):
    """(k+1, len(s), n): derivatives 0..k of the monomials s^0..s^{n−1} at ``s``."""
    out = np.zeros((k + 1, len(s), n))
    for m in range(n):
        c = np.zeros(n)
        c[m] = 1.0
        out[:, :, m] = np.array([npoly.polyval(s, npoly.polyder(c, d)) if d < n else 0 * s for d in range(k + 1)])
    return out


def hermite(n_start, n_end, n_free):
    """Speed polynomial: monomial coefficients = Mb @ [start derivs 0..n_start−1, end derivs] +
    Mf @ free (the top ``n_free`` coefficients), in s."""
    n = n_start + n_end + n_free
    E = np.zeros((n_start + n_end, n))
    for d in range(n_start):
        E[d, d] = math.factorial(d)
    for d in range(n_end):
        for m in range(d, n):
            E[n_start + d, m] = math.factorial(m) / math.factorial(m - d)
    low, high = E[:, : n_start + n_end], E[:, n_start + n_end :]
    inv = np.linalg.inv(low)
    Mb = np.zeros((n, n_start + n_end))
    Mf = np.zeros((n, n_free))
    Mb[: n_start + n_end] = inv
    Mf[: n_start + n_end] = -inv @ high
    Mf[n_start + n_end :] = np.eye(n_free)
    return Mb, Mf


@dataclass
class Structure:
    """Everything that depends only on (order, speed_free, rest ends, nodes, grids)."""

    nb: int
    n_pf: int
    Mb: np.ndarray  # (M+1, 2nb) boundary → path coefficients (monomial in s)
    Mf: np.ndarray  # (M+1, n_pf)
    VMb: np.ndarray
    VMf: np.ndarray
    DQ: np.ndarray  # path coefficients → Q coefficients
    DV: np.ndarray  # V → Ṽ
    s_nodes: np.ndarray
    Bp: np.ndarray  # (5, N, M+1)
    Bq: np.ndarray  # (4, N, nq)
    Bv: np.ndarray  # (4, N, nv)
    Gq: np.ndarray  # time quadrature points between nodes
    Gv: np.ndarray
    g_half: np.ndarray
    Lp: np.ndarray  # path length quadrature (first derivative of P)
    l_half: np.ndarray
    s_fine: np.ndarray
    Fp: np.ndarray
    Pq: np.ndarray  # positivity checks of |Q| and of Ṽ / λ
    Pv: np.ndarray

    def __post_init__(self):
        self.Bp2 = self.Bp.reshape(-1, self.Bp.shape[-1])  # (5N, M+1), derivative-major
        self.Bq2 = self.Bq.reshape(-1, self.Bq.shape[-1])
        self.Bv2 = self.Bv.reshape(-1, self.Bv.shape[-1])


@lru_cache(maxsize=64)
def structure(order, speed_free, rest0, restf, s_nodes: tuple, obstacle_factor, speed: str) -> Structure:
    nb = n_conditions(order)
    n_pf = order + 1 - 2 * nb
    n_coef = order + 1
    w = monomial_weights(n_coef)
    Mb = np.zeros((n_coef, 2 * nb))
    for i in range(2 * nb):
        e = np.zeros(2 * nb)
        e[i] = 1.0
        Mb[:, i] = boundary_coefficients(e[:nb], e[nb:], 1.0, order) * w
    Mf = np.zeros((n_coef, n_pf))
    for i in range(n_pf):
        f = np.zeros(n_pf)
        f[i] = 1.0
        Mf[:, i] = boundary_coefficients(np.zeros(nb), np.zeros(nb), 1.0, order, f) * w
    if speed == "V":  # V: V = V′ = 0 at rest, V, V′, V″ at a moving end; Ṽ = V / D
        VMb, VMf = hermite(2 if rest0 else 3, 2 if restf else 3, speed_free)
        DV = division_matrix(VMb.shape[0], rest0, restf)
    else:  # λ itself: free at a rest end, λ = 1/τ_f, λ′ = λ″ = 0 at a moving end
        VMb, VMf = hermite(0 if rest0 else 3, 0 if restf else 3, speed_free)
        DV = np.eye(VMb.shape[0])
    DQ = division_matrix(order, rest0, restf) @ derivative_matrix(n_coef)
    nq, nv = DQ.shape[0], DV.shape[0]
    s = np.asarray(s_nodes, dtype=float)
    pts, g_half = gauss_points(s)
    lpts, l_half = gauss_points(np.linspace(0.0, 1.0, 33))
    sub = np.linspace(0.0, 1.0, obstacle_factor + 1)[:-1]
    fine = np.append((s[:-1, None] + np.diff(s)[:, None] * sub[None, :]).ravel(), 1.0)
    return Structure(
        nb=nb, n_pf=n_pf, Mb=Mb, Mf=Mf, VMb=VMb, VMf=VMf, DQ=DQ, DV=DV, s_nodes=s,
        Bp=eval_matrices(n_coef, s, 4), Bq=eval_matrices(nq, s, 3), Bv=eval_matrices(nv, s, 3),
        Gq=eval_matrices(nq, pts.ravel(), 0)[0], Gv=eval_matrices(nv, pts.ravel(), 0)[0], g_half=g_half,
        Lp=eval_matrices(n_coef, lpts.ravel(), 1)[1], l_half=l_half, s_fine=fine,
        Fp=eval_matrices(n_coef, fine, 0)[0], Pq=eval_matrices(nq, s, 0)[0],
        Pv=eval_matrices(nv, np.linspace(0.0, 1.0, max(2 * nv + 1, 9)), 0)[0],
    )  # fmt: skip
