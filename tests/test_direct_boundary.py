"""Tests of the direct method's analytic boundary conditions (quad_drake.planning.direct.boundary,
thesis section 5.3, eq. 5.23, 5.32–5.39 as corrected in docs/conventions.md, eq. 5.48), by independent routes:

- order 7: the closed-form coefficients meet all 8 conditions (via ``evaluate``) and equal
  ``numpy.linalg.solve`` of the numerically built ``boundary_system``;
- order 5 meets value / 1st / 2nd at both ends (and equals the 6×6 solve of eq. 5.23);
  order 9 (and 6) with random free coefficients still meets every condition;
- ``evaluate``'s derivatives against central finite differences;
- the thesis's printed eq. 5.36–5.39 (with the §9 sign corrections) reproduced term by term;
- speed polynomial end conditions, rest-to-rest states, bad inputs.
"""

from __future__ import annotations

import numpy as np
import pytest

from quad_drake.planning.direct.boundary import (
    basis_matrices,
    boundary_coefficients,
    boundary_system,
    evaluate,
    rest_state,
    speed_coefficients,
)

RNG_SEED = 20240605
N_CASES = 40


def _cases(n_out=None):
    rng = np.random.default_rng(RNG_SEED)
    shape = (4,) if n_out is None else (4, n_out)
    for _ in range(N_CASES):
        yield (
            rng.uniform(-3, 3, shape),
            rng.uniform(-3, 3, shape),
            float(rng.uniform(0.5, 20.0)),
        )


def _assert_meets(a, start, end, tau_f, m, rtol=1e-9):
    vals = evaluate(a, np.array([0.0, tau_f]), derivatives=m - 1)
    scale = max(1.0, np.abs(start).max(), np.abs(end).max())
    np.testing.assert_allclose(vals[:, 0], start[:m], rtol=0, atol=rtol * scale)
    np.testing.assert_allclose(vals[:, 1], end[:m], rtol=0, atol=rtol * scale)


@pytest.mark.parametrize("n_out", [None, 4])
def test_order7_meets_all_conditions_and_matches_solve(n_out):
    for start, end, tau_f in _cases(n_out):
        a = boundary_coefficients(start, end, tau_f, order=7)
        assert a.shape == (8,) + start.shape[1:]
        _assert_meets(a, start, end, tau_f, 4)
        M, b = boundary_system(tau_f, 7, start, end)
        assert M.shape == (8, 8)
        ref = np.linalg.solve(M, b)
        np.testing.assert_allclose(a, ref, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(ref).max()))


def test_order5_meets_value_first_second():
    for start, end, tau_f in _cases(3):
        a = boundary_coefficients(start, end, tau_f, order=5)
        assert a.shape == (6, 3)
        _assert_meets(a, start, end, tau_f, 3)
        M, b = boundary_system(tau_f, 5, start, end)
        assert M.shape == (6, 6)
        # eq. 5.23's matrix, printed
        h = tau_f
        printed = np.array(
            [
                [1, 0, 0, 0, 0, 0],
                [0, 1, 0, 0, 0, 0],
                [0, 0, 1, 0, 0, 0],
                [1, h, h**2 / 2, h**3 / 6, h**4 / 12, h**5 / 20],
                [0, 1, h, h**2 / 2, h**3 / 3, h**4 / 4],
                [0, 0, 1, h, h**2, h**3],
            ]
        )
        np.testing.assert_allclose(M, printed, rtol=1e-14)
        ref = np.linalg.solve(M, b)
        np.testing.assert_allclose(a, ref, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(ref).max()))
        # jerk rows are ignored for order 5 (3-row states accepted too)
        np.testing.assert_array_equal(boundary_coefficients(start[:3], end[:3], tau_f, order=5), a)


@pytest.mark.parametrize("order", [6, 9, 11])
def test_higher_order_with_free_coefficients(order):
    rng = np.random.default_rng(7)
    m = 3 if order < 7 else 4
    n_free = order - (2 * m - 1)
    for start, end, tau_f in _cases(2):
        free = rng.uniform(-1, 1, (n_free, 2)) / tau_f ** np.arange(2 * m, order + 1)[:, None]
        a = boundary_coefficients(start, end, tau_f, order=order, free=free)
        assert a.shape == (order + 1, 2)
        np.testing.assert_array_equal(a[2 * m :], free)
        _assert_meets(a, start, end, tau_f, m)
        # default free = zeros reduces to the minimal-order polynomial
        a0 = boundary_coefficients(start, end, tau_f, order=order)
        amin = boundary_coefficients(start, end, tau_f, order=2 * m - 1)
        np.testing.assert_allclose(a0[: 2 * m], amin, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(a0[2 * m :], 0.0)


def test_evaluate_matches_finite_differences():
    rng = np.random.default_rng(3)
    for order in (5, 7, 9):
        for tau_f in (0.7, 5.0, 18.0):
            c = rng.uniform(-1, 1, (order + 1, 3)) / tau_f ** np.arange(order + 1)[:, None]
            tau = np.linspace(0.1 * tau_f, 0.9 * tau_f, 9)
            step = 1e-5 * tau_f
            V = evaluate(c, tau, derivatives=4)
            assert V.shape == (5, 9, 3)
            Vp = evaluate(c, tau + step, derivatives=4)
            Vm = evaluate(c, tau - step, derivatives=4)
            fd = (Vp[:-1] - Vm[:-1]) / (2 * step)
            for d in range(4):
                scale = max(np.abs(V[d + 1]).max(), np.abs(V[d]).max() / tau_f, 1e-12)
                np.testing.assert_allclose(fd[d], V[d + 1], rtol=0, atol=1e-6 * scale)
    # 1-D coefficients, scalar tau
    c = np.arange(8.0)
    out = evaluate(c, 0.5, derivatives=2)
    assert out.shape == (3, 1)
    np.testing.assert_allclose(out[0, 0], sum(c[k] * 0.5**k / max(1, k * (k - 1)) for k in range(8)))
    # derivatives beyond the order vanish
    np.testing.assert_array_equal(evaluate(np.ones(4), [1.0, 2.0], derivatives=5)[4:], 0.0)


def test_basis_is_thesis_basis():
    B = basis_matrices(np.array([2.0]), 7, 0)[0, 0]
    np.testing.assert_allclose(B, [1, 2, 4 / 2, 8 / 6, 16 / 12, 32 / 20, 64 / 30, 128 / 42])


def _thesis_order7(x0, xf, h):
    """Eq. 5.32–5.39 as printed, with the corrections to eq. 5.39 (docs/conventions.md, Corrected equations).

    The thesis prints ``−84 (x_f″ + x_0″)/τ_f⁵`` and ``−840 (x_f + x_0)/τ_f⁷`` in eq. 5.39: a
    polynomial whose top coefficient depended on ``x_f + x_0`` would change when both ends are
    shifted by the same constant, which cannot be (the conditions are translation invariant:
    only ``x_f − x_0`` may enter, as it does in 5.36–5.38). Deriving the 4×4 inverse for the basis
    τ^k / max(1, k(k−1)) gives ``−84 (x_f″ − x_0″)`` and ``−840 (x_f − x_0)``; the remaining
    printed constants (and signs) of 5.36–5.39 are reproduced exactly. In another basis (e.g.
    monomial τ^k) these constants would differ by the factors max(1, k(k−1)).
    """
    p0, d0, a0, j0 = x0
    pf, df, af, jf = xf
    c = np.empty(8)
    c[0], c[1], c[2], c[3] = p0, d0, a0, j0
    c[4] = -(2 * jf + 8 * j0) / h + (30 * af - 60 * a0) / h**2 - (180 * df + 240 * d0) / h**3 + 420 * (pf - p0) / h**4
    c[5] = (10 * jf + 20 * j0) / h**2 - (140 * af - 200 * a0) / h**3 + (780 * df + 900 * d0) / h**4 - 1680 * (pf - p0) / h**5
    c[6] = -(15 * jf + 20 * j0) / h**3 + (195 * af - 225 * a0) / h**4 - (1020 * df + 1080 * d0) / h**5 + 2100 * (pf - p0) / h**6
    c[7] = 7 * (jf + j0) / h**4 - 84 * (af - a0) / h**5 + 420 * (df + d0) / h**6 - 840 * (pf - p0) / h**7
    return c


def test_reproduces_corrected_eq_5_36_to_5_39():
    for start, end, tau_f in _cases():
        a = boundary_coefficients(start, end, tau_f, order=7)
        ref = _thesis_order7(start, end, tau_f)
        np.testing.assert_allclose(a, ref, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(ref).max()))
    # the uncorrected (printed) eq. 5.39 fails, e.g. for a pure translation of both ends
    start = np.array([5.0, 0, 0, 0])
    end = np.array([5.0, 0, 0, 0])
    a = boundary_coefficients(start, end, 2.0)
    np.testing.assert_allclose(a[4:], 0.0, atol=1e-12)  # constant polynomial
    printed_c7 = -840 * (end[0] + start[0]) / 2.0**7
    assert abs(printed_c7) > 1.0


def test_rest_to_rest():
    start, end = rest_state([0.0, 1.0, -2.0]), rest_state([3.0, 1.0, 4.0], jerk=0.5)
    assert start.shape == (4, 3)
    a = boundary_coefficients(start, end, 4.0)
    vals = evaluate(a, [0.0, 4.0], derivatives=3)
    np.testing.assert_allclose(vals[1:3], 0.0, atol=1e-12)  # P′ = P″ = 0 → λ = 0 at the ends
    np.testing.assert_allclose(vals[3, 1], 0.5, atol=1e-12)
    assert rest_state(2.0).tolist() == [2.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("free", [(), (0.3,), (0.3, -0.05), (1.0, -0.2, 0.01, 0.001)])
def test_speed_polynomial(free):
    rng = np.random.default_rng(11)
    for _ in range(20):
        v0, vf, dv0, dvf = rng.uniform(-2, 2, 4)
        tau_f = float(rng.uniform(0.5, 20))
        a = speed_coefficients(v0, vf, dv0, dvf, tau_f, free=free)
        assert a.shape == (4 + len(free),)
        np.testing.assert_array_equal(a[4:], free)
        V = evaluate(a, [0.0, tau_f], derivatives=1)
        scale = max(1.0, *np.abs([v0, vf, dv0, dvf]), *np.abs(free))
        np.testing.assert_allclose(V[:, 0], [v0, dv0], atol=1e-9 * scale)
        np.testing.assert_allclose(V[:, 1], [vf, dvf], atol=1e-9 * scale * tau_f**len(free))
    # rest to rest, zero derivative at the ends: 3τ²/h² − 2τ³/h³ shape scaled, symmetric
    a = speed_coefficients(0.0, 0.0, 1.0, -1.0, 2.0)
    V = evaluate(a, [0.5, 1.5], 0)[0]
    np.testing.assert_allclose(V[0], V[1])


def test_bad_inputs():
    s = np.zeros(4)
    for tau_f in (0.0, -1.0, np.inf, np.nan, "a", None, [1.0, 2.0], True):
        expected = "tau_f must be finite and > 0" if isinstance(tau_f, float) else "tau_f must be a real scalar"
        with pytest.raises(ValueError, match=expected):
            boundary_coefficients(s, s, tau_f)
        with pytest.raises(ValueError, match=expected):
            boundary_system(tau_f, 7)
        with pytest.raises(ValueError, match=expected):
            speed_coefficients(0, 1, 0, 0, tau_f)
    for order in (4, 0, -1, 7.0, True, "7"):
        expected = "order must be >= 5" if type(order) is int else "order must be an integer"
        with pytest.raises(ValueError, match=expected):
            boundary_coefficients(s, s, 1.0, order=order)
        with pytest.raises(ValueError, match=expected):
            boundary_system(1.0, order)
    for bad in (np.zeros(3), np.zeros(5), np.zeros((4, 2, 2)), np.zeros((2, 4)), np.zeros((4, 0)), [np.nan, 0, 0, 0]):
        problem = "must be finite" if np.size(bad) == 4 and np.ndim(bad) == 1 else r"must have shape \(4,\) / \(4, n\)"
        with pytest.raises(ValueError, match=f"start {problem}"):
            boundary_coefficients(bad, s, 1.0)
        with pytest.raises(ValueError, match=f"end {problem}"):
            boundary_coefficients(s, bad, 1.0)
    with pytest.raises(ValueError, match="start and end must have the same shape"):
        boundary_coefficients(np.zeros((4, 2)), np.zeros((4, 3)), 1.0)
    with pytest.raises(ValueError, match=r"start must have shape \(3,\) / \(3, n\) or \(4,\)"):  # order 5, 2 rows
        boundary_coefficients(np.zeros(2), np.zeros(2), 1.0, order=5)
    with pytest.raises(ValueError, match=r"free must have shape \(2,\) for this order, got \(3,\)"):
        boundary_coefficients(s, s, 1.0, order=9, free=np.zeros(3))
    with pytest.raises(ValueError, match=r"free must have shape \(2, 2\) for this order, got \(2,\)"):
        boundary_coefficients(np.zeros((4, 2)), np.zeros((4, 2)), 1.0, order=9, free=np.zeros(2))
    with pytest.raises(ValueError, match=r"free must have shape \(0,\) for this order"):  # none to give
        boundary_coefficients(s, s, 1.0, order=7, free=np.zeros(1))
    with pytest.raises(ValueError, match="give both start and end, or neither"):
        boundary_system(1.0, 7, start=s)
    for bad in (np.zeros((2, 2, 2)), np.zeros(0), [[np.nan]]):
        with pytest.raises(ValueError, match="coefficients must (have shape|be finite)"):
            evaluate(bad, 1.0)
    with pytest.raises(ValueError, match="tau must be a scalar or a 1-D array"):
        evaluate(np.ones(3), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="derivatives must be a non-negative integer"):
        evaluate(np.ones(3), 1.0, derivatives=-1)
    with pytest.raises(ValueError, match="tau must be finite"):
        evaluate(np.ones(3), [np.nan])
    with pytest.raises(ValueError, match="v0 must be finite"):
        speed_coefficients(np.nan, 0, 0, 0, 1.0)
    with pytest.raises(ValueError, match="free must be a 1-D sequence"):
        speed_coefficients(0, 0, 0, 0, 1.0, free=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="value must be a scalar or 1-D"):
        rest_state(np.zeros((2, 2)))