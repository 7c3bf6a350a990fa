"""Tests of the polynomial bases (quad_drake.planning.bases, thesis section 3.6), by independent routes.

- derivatives (from the differentiated recurrences) against central finite differences of the
  values and of the lower derivatives;
- Laguerre / Chebyshev values against ``numpy.polynomial`` (lagval / chebval, scaled arguments),
  monomial / Taylor against the closed forms;
- ``to_monomial`` reproduces the basis values and derivatives via ``numpy.polynomial.Polynomial``;
  ``refit`` reproduces ``f(t + shift)`` and its derivatives for all four bases;
- conditioning: scaled far better than raw for the monomial basis at T = 25 s (section 3.6.3);
- validation of names and orders.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import Polynomial
from numpy.polynomial import chebyshev as C
from numpy.polynomial import laguerre as L

from quad_drake.planning.bases import (
    laguerre_span,
    BASES,
    Basis,
    conditioning,
    make_basis,
    refit,
    to_monomial,
)
from quad_drake.reports.chapter3 import plot_conditioning

CASES = [(name, scaled) for name in BASES for scaled in (True, False)]


def _ids(case):
    return f"{case[0]}-{'scaled' if case[1] else 'raw'}"


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_shape_and_values_against_numpy(case):
    name, scaled = case
    T, M = 7.0, 6
    basis = make_basis(name, M, scaled)
    assert basis.n_coefficients == M + 1
    t = np.linspace(0.0, T, 37)
    B = basis.matrices(t, T)
    assert B.shape == (5, t.size, M + 1)
    x = t / T if scaled else t
    for k in range(M + 1):
        e = np.eye(M + 1)[k]
        if name == "monomial":
            ref = x**k
        elif name == "taylor":
            ref = x**k / math.factorial(k)
        elif name == "laguerre":  # scaled Laguerre runs over [0, span], its best-conditioned range
            ref = L.lagval(x * laguerre_span(M) if scaled else x, e)
        else:
            ref = C.chebval(2.0 * x - 1.0 if scaled else x, e)
        np.testing.assert_allclose(B[0, :, k], ref, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(ref).max()))


def test_laguerre_recurrence_and_chebyshev_cosine_definitions():
    # eq. 3.50 directly (Γ_1 = 1 − t) and eq. 3.51 (Γ_k = cos(k y), t = cos y) on [−1, 1].
    raw_l = make_basis("laguerre", 4, scaled=False)
    t = np.array([0.0, 0.5, 2.0])
    np.testing.assert_allclose(raw_l.matrices(t, 1.0, 0)[0, :, 1], 1.0 - t)
    np.testing.assert_allclose(raw_l.matrices(t, 1.0, 0)[0, :, 2], (t**2 - 4 * t + 2) / 2)
    cheb = make_basis("chebyshev", 5, scaled=True)
    T = 3.0
    tt = np.linspace(0.0, T, 11)
    y = np.arccos(2 * tt / T - 1)
    np.testing.assert_allclose(cheb.matrices(tt, T, 0)[0], np.cos(np.outer(y, np.arange(6))), atol=1e-13)


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_derivatives_match_central_differences(case):
    name, scaled = case
    T = 5.0
    basis = make_basis(name, 5, scaled)
    t = np.linspace(0.3, T - 0.3, 23)
    h = 1e-5 * (T if scaled else 1.0)
    B = basis.matrices(t, T)
    Bp = basis.matrices(t + h, T)
    Bm = basis.matrices(t - h, T)
    for d in range(1, 5):
        fd = (Bp[d - 1] - Bm[d - 1]) / (2 * h)
        scale = max(1.0, np.abs(B[d]).max())
        np.testing.assert_allclose(B[d], fd, rtol=0, atol=1e-6 * scale)
    # the second derivative also from the values alone
    h2 = 1e-3 * (T if scaled else 1.0)
    fd2 = (basis.matrices(t + h2, T, 0)[0] - 2 * B[0] + basis.matrices(t - h2, T, 0)[0]) / h2**2
    np.testing.assert_allclose(B[2], fd2, rtol=0, atol=1e-4 * max(1.0, np.abs(B[2]).max()))


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_to_monomial_reproduces_values_and_derivatives(case):
    name, scaled = case
    T = 12.0
    basis = make_basis(name, 5, scaled)
    P = to_monomial(basis, T)
    assert P.shape == (6, 6)
    t = np.linspace(0.0, T, 29)
    B = basis.matrices(t, T)
    rng = np.random.default_rng(0)
    a = rng.normal(size=6)
    p = Polynomial(P @ a)
    for d in range(5):
        ref = p.deriv(d)(t) if d else p(t)
        np.testing.assert_allclose(B[d] @ a, ref, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(ref).max()))


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_refit_reproduces_shifted_function(case):
    name, scaled = case
    basis = make_basis(name, 5, scaled)
    rng = np.random.default_rng(1)
    old_T, shift, new_T = 25.0, 3.7, 18.0
    # coefficients giving an O(1..10) trajectory: fit a random smooth profile
    a = rng.normal(size=(6, 3))
    if not scaled:  # keep raw-time polynomials moderate over [0, 25] s
        a = np.linalg.solve(to_monomial(basis, old_T), rng.normal(size=(6, 3)) / 25.0 ** np.arange(6)[:, None])
    a_new = refit(basis, a, old_T, shift, new_T)
    assert a_new.shape == a.shape
    t = np.linspace(0.0, new_T, 41)
    new = basis.matrices(t, new_T)
    old = basis.matrices(t + shift, old_T)
    for d in range(5):
        ref = old[d] @ a
        np.testing.assert_allclose(new[d] @ a_new, ref, rtol=0, atol=1e-9 * max(1.0, np.abs(ref).max()))
    # a 1-D coefficient vector keeps its shape; zero shift and equal duration is the identity
    np.testing.assert_allclose(refit(basis, a[:, 0], old_T, shift, new_T), a_new[:, 0], atol=1e-12)
    np.testing.assert_allclose(refit(basis, a, old_T, 0.0, old_T), a, atol=1e-12)


def test_scaled_conditioning_far_better_than_raw():
    raw = conditioning("monomial", 5, scaled=False, duration=25.0)
    scl = conditioning("monomial", 5, scaled=True, duration=25.0)
    assert raw.condition_number > 1e7
    assert scl.condition_number < 1e4
    assert raw.condition_number > 1e3 * scl.condition_number
    # scaled conditioning does not depend on the duration
    for T in (7.0, 15.0):
        assert conditioning("monomial", 5, scaled=True, duration=T).condition_number == pytest.approx(
            scl.condition_number, rel=1e-9)
    assert conditioning("chebyshev", 5, scaled=True, duration=25.0).condition_number < 10.0


def test_sensitivities_are_thesis_eq_3_54_3_55():
    t = (1, 2, 3, 4, 5)
    mono = conditioning("monomial", 5, t, scaled=False)
    tayl = conditioning("taylor", 5, t, scaled=False)
    k = np.arange(6)
    tt = np.asarray(t, float)[:, None]
    np.testing.assert_allclose(mono.sensitivities, tt**k)
    np.testing.assert_allclose(tayl.sensitivities, tt**k / np.array([math.factorial(i) for i in k]))
    assert mono.sensitivities[-1, -1] == pytest.approx(3125.0)


def test_plot_conditioning_writes_png(tmp_path):
    out = plot_conditioning(tmp_path / "conditioning.png")
    assert out.exists() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_names_and_orders():
    with pytest.raises(ValueError, match="laguerre"):
        make_basis("legendre")
    with pytest.raises(ValueError, match="basis order must be an integer >= 1, got 0"):
        make_basis("laguerre", 0)
    with pytest.raises(ValueError, match="basis order must be an integer >= 1, got -2"):
        make_basis("monomial", -2)
    with pytest.raises(ValueError, match="unknown basis 'spline'; known bases: monomial, laguerre"):
        Basis("spline", 5)
    with pytest.raises(ValueError, match=r"basis order must be an integer >= 1, got 2\.5"):
        make_basis("taylor", 2.5)
    with pytest.raises(ValueError, match="duration must be a positive finite number of seconds, got 0.0"):
        make_basis("chebyshev").matrices([0.0, 1.0], 0.0)
    assert make_basis("Chebyshev").name == "chebyshev"
    assert make_basis("laguerre") == Basis("laguerre", 5, True)
