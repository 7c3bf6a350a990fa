"""Tests of the flat map (quad_drake.flatness), by routes independent of its formulas.

- reintegration: the mapped inputs drive Drake's ControlModel (eq. 2.31) from the mapped initial
  state and must reproduce the flat trajectory;
- Jacobians against central finite differences;
- the inverse against the forward map, with u1_dot taken from an exact polynomial for u1^2;
- closed-form special cases and the singularities.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import Polynomial
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from quad_drake.dynamics.control_model import ControlModel
from quad_drake.flatness import (
    FlatnessSingularityError,
    flat_to_state_input,
    flat_to_state_input_jacobian,
    state_input_to_flat,
)
from quad_drake.vehicle import G

T_FINAL = 4.0


def _smoothstep7(s):
    return 35 * s**4 - 84 * s**5 + 70 * s**6 - 20 * s**7


def _trajectory_polys():
    """Degree-7 polynomials in t (s) for x, y, z (m) and psi (rad), not starting at hover."""
    s = Polynomial([0.0, 1.0 / T_FINAL])  # s = t / T
    step = _smoothstep7(s)
    x = 6.0 * step + 0.3 * s - 0.4 * s**2
    y = -4.0 * step + 0.5 * s**2 + 0.2 * s**3
    z = -2.0 * step + 0.3 * s**3 - 0.1 * s
    psi = 0.4 * s**2 - 0.15 * s**3 + 0.05
    return [x, y, z, psi]


POLYS = _trajectory_polys()


def _flat_at(t, polys=POLYS):
    """Flat derivatives (5, 4, N) at times t, straight from the polynomials."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    out = np.empty((5, 4, t.size))
    for j, p in enumerate(polys):
        for k in range(5):
            out[k, j] = p.deriv(k)(t) if k else p(t)
    return out


class _FlatInput(LeafSystem):
    """Evaluates u(t) of the flat map exactly at the context time (no interpolation)."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("u", 4, self._calc)

    def _calc(self, context, output):
        _, u = flat_to_state_input(_flat_at(context.get_time()))
        output.SetFromVector(u[0])


def test_trajectory_has_meaningful_tilt():
    x, u = flat_to_state_input(_flat_at(np.linspace(0, T_FINAL, 801)))
    tilt = np.degrees(np.max(np.abs(x[:, 6:8])))
    assert 10.0 < tilt < 30.0
    assert np.ptp(u[:, 0]) > 1.0  # thrust varies


# builder.Build() runs Drake's symbolic feedthrough analysis through ControlModel; numpy then
# reports stale floating-point flags on its object-dtype (Expression) arithmetic. The simulated
# numbers themselves are checked below (assert_allclose fails on NaN).
def test_flat_map_reintegrates_to_1e_6():
    builder = DiagramBuilder()
    plant = builder.AddSystem(ControlModel())
    source = builder.AddSystem(_FlatInput())
    wind = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    builder.Connect(source.get_output_port(), plant.GetInputPort("u"))
    builder.Connect(wind.get_output_port(), plant.GetInputPort("wind"))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    ResetIntegratorFromFlags(simulator, "runge_kutta5", 0.01)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(1e-12)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    x0, _ = flat_to_state_input(_flat_at(0.0))
    plant_context.SetContinuousState(x0[0])
    simulator.Initialize()

    times = np.linspace(0.0, T_FINAL, 81)[1:]
    simulated = []
    for t in times:
        simulator.AdvanceTo(t)
        simulated.append(plant.GetOutputPort("x").Eval(plant_context).copy())
    simulated = np.array(simulated)

    sigma = _flat_at(times)
    # Positions and velocities straight from the polynomials (not from the map).
    np.testing.assert_allclose(simulated[:, 0:3], sigma[0, :3].T, rtol=0, atol=1e-6)
    np.testing.assert_allclose(simulated[:, 3:6], sigma[1, :3].T, rtol=0, atol=1e-6)
    np.testing.assert_allclose(simulated[:, 8], sigma[0, 3], rtol=0, atol=1e-6)
    np.testing.assert_allclose(simulated[:, 11], sigma[1, 3], rtol=0, atol=1e-6)
    # Attitudes and rates: against the map's angles at the same times.
    x_ref, _ = flat_to_state_input(sigma)
    np.testing.assert_allclose(simulated[:, 6:8], x_ref[:, 6:8], rtol=0, atol=1e-7)
    np.testing.assert_allclose(simulated[:, 9:11], x_ref[:, 9:11], rtol=0, atol=1e-7)


def _random_points(rng, n):
    """Well-conditioned flat derivatives: tilts below ~40 deg, thrust near g."""
    s = rng.normal(size=(5, 4, n))
    s[2, :3] = rng.uniform(-4.0, 4.0, size=(3, n))
    return s


def test_jacobian_matches_central_differences():
    rng = np.random.default_rng(1)
    sigma = _random_points(rng, 40)
    x, u, dx, du = flat_to_state_input_jacobian(sigma)
    assert dx.shape == (40, 12, 5, 4) and du.shape == (40, 4, 5, 4)
    x_plain, u_plain = flat_to_state_input(sigma)
    np.testing.assert_array_equal(x, x_plain)
    np.testing.assert_array_equal(u, u_plain)
    eps = 1e-5
    for k in range(5):
        for j in range(4):
            sp, sm = sigma.copy(), sigma.copy()
            sp[k, j] += eps
            sm[k, j] -= eps
            xp, up = flat_to_state_input(sp)
            xm, um = flat_to_state_input(sm)
            np.testing.assert_allclose(dx[:, :, k, j], (xp - xm) / (2 * eps), rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(du[:, :, k, j], (up - um) / (2 * eps), rtol=1e-6, atol=1e-6)


def test_jacobian_structure():
    rng = np.random.default_rng(2)
    _, _, dx, du = flat_to_state_input_jacobian(_random_points(rng, 5))
    # position/velocity/psi rows are identities
    for j in range(3):
        assert np.all(dx[:, j, 0, j] == 1.0) and np.all(dx[:, 3 + j, 1, j] == 1.0)
    assert np.all(du[:, 3, 2, 3] == 1.0)
    # attitudes need only accelerations, rates add jerk, u2/u3 add snap
    assert np.all(dx[:, 6:8, 3:, :] == 0.0)
    assert np.all(dx[:, 9:11, 4, :] == 0.0)
    assert np.all(du[:, 0, 3:, :] == 0.0)
    assert np.any(du[:, 1:3, 4, :3] != 0.0)


def test_inverse_round_trips_forward_map():
    t = np.linspace(0.0, T_FINAL, 201)
    sigma = _flat_at(t)
    x, u = flat_to_state_input(sigma)
    back = state_input_to_flat(x, u)
    assert back.shape == (3, 4, t.size)
    np.testing.assert_allclose(back, sigma[:3], rtol=0, atol=1e-10)

    # u1_dot independently: u1^2 = xdd^2 + ydd^2 + (g - zdd)^2 is an exact polynomial in t.
    px, py, pz = (p.deriv(2) for p in POLYS[:3])
    u1_sq = px**2 + py**2 + (G - pz) ** 2
    u1_dot = u1_sq.deriv(1)(t) / (2.0 * np.sqrt(u1_sq(t)))
    np.testing.assert_allclose(np.sqrt(u1_sq(t)), u[:, 0], rtol=1e-12)
    back4 = state_input_to_flat(x, u, u1_dot=u1_dot, u4_dot=POLYS[3].deriv(3)(t))
    assert back4.shape == (4, 4, t.size)
    np.testing.assert_allclose(back4, sigma[:4], rtol=0, atol=1e-9)
    # without u4_dot the undetermined psi''' entry is zero, never NaN
    back4 = state_input_to_flat(x, u, u1_dot=u1_dot)
    np.testing.assert_allclose(back4[:, :3], sigma[:4, :3], rtol=0, atol=1e-9)
    assert np.all(back4[3, 3] == 0.0)


def test_inverse_acceleration_matches_control_model():
    from quad_drake.dynamics.control_model import control_model_derivatives

    rng = np.random.default_rng(3)
    x = rng.normal(size=(6, 12)) * 0.3
    u = np.column_stack([rng.uniform(5, 12, 6), rng.normal(size=(6, 3))])
    flat = state_input_to_flat(x, u)
    for n in range(6):
        xdot = control_model_derivatives([float(v) for v in x[n]], u[n], np.zeros(3))
        np.testing.assert_allclose(flat[2, :3, n], xdot[3:6], atol=1e-12)
        np.testing.assert_allclose(flat[2, 3, n], u[n, 3], atol=1e-12)


def test_hover():
    sigma = np.zeros((5, 4))
    sigma[0, :3] = [1.0, -2.0, -3.0]
    x, u = flat_to_state_input(sigma)
    assert x.shape == (12,) and u.shape == (4,)
    np.testing.assert_allclose(u, [G, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(x[6:], 0.0, atol=1e-15)
    np.testing.assert_allclose(x[:3], [1.0, -2.0, -3.0])


@pytest.mark.parametrize("theta0", [0.3, -0.6, 1.2])
def test_pitch_tilt(theta0):
    sigma = np.zeros((5, 4))
    sigma[2, 0] = -G * math.tan(theta0)
    x, u = flat_to_state_input(sigma)
    assert x[7] == pytest.approx(theta0, abs=1e-14)
    assert x[6] == pytest.approx(0.0, abs=1e-14)
    assert u[0] == pytest.approx(G / math.cos(theta0), rel=1e-14)


@pytest.mark.parametrize("phi0", [0.25, -0.8])
def test_roll_tilt_and_yaw(phi0):
    sigma = np.zeros((5, 4))
    sigma[2, 1] = G * math.tan(phi0)  # ydd = u1 sin(phi), g = u1 cos(phi)
    sigma[:3, 3] = [0.7, 0.2, -0.1]
    x, u = flat_to_state_input(sigma)
    assert x[6] == pytest.approx(phi0, abs=1e-14)
    assert x[7] == pytest.approx(0.0, abs=1e-14)
    assert (x[8], x[11], u[3]) == pytest.approx((0.7, 0.2, -0.1))


def test_array_shapes_and_batching():
    sigma = _flat_at(np.linspace(0, 1, 7))
    assert sigma.shape == (5, 4, 7)  # [order, output (x, y, z, psi), time]
    x2, u2 = flat_to_state_input(sigma)
    assert x2.shape == (7, 12) and u2.shape == (7, 4)
    np.testing.assert_array_equal(x2[:, 0:3], sigma[0, :3].T)  # positions and velocities pass through
    np.testing.assert_array_equal(x2[:, 3:6], sigma[1, :3].T)
    np.testing.assert_array_equal(u2[:, 3], sigma[2, 3])  # u4 = psi_dd
    # batch equals point-by-point
    for n in range(7):
        xn, un = flat_to_state_input(sigma[:, :, n])
        np.testing.assert_allclose(xn, x2[n], rtol=1e-15, atol=1e-15)
        np.testing.assert_allclose(un, u2[n], rtol=1e-15, atol=1e-15)
    xs, us, dxs, dus = flat_to_state_input_jacobian(sigma[:, :, 0])
    assert dxs.shape == (12, 5, 4) and dus.shape == (4, 5, 4)
    assert state_input_to_flat(x2[0], u2[0]).shape == (3, 4)
    with pytest.raises(ValueError, match=r"flat derivatives must have shape \(5, 4, N\) or \(5, 4\)"):
        flat_to_state_input(np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match=r"x must be \(N, 12\) and u \(N, 4\), got \(3, 12\) and \(2, 4\)"):
        state_input_to_flat(np.zeros((3, 12)), np.zeros((2, 4)))


def _with_point(index, n=10, **values):
    sigma = _flat_at(np.linspace(0, T_FINAL, n))
    for key, v in values.items():
        k, j = int(key[1]), int(key[3])  # key "kKjJ"
        sigma[k, j, index] = v
    return sigma


@pytest.mark.parametrize(
    "values, condition",
    [
        ({"k2j0": 0.0, "k2j1": 0.0, "k2j2": G}, "free fall"),  # zdd = g
        ({"k2j0": 50.0, "k2j1": 0.0, "k2j2": G + 1.0}, "pitch"),  # g - zdd < 0, huge xdd
        ({"k2j0": 5.0, "k2j1": 0.0, "k2j2": G}, "pitch"),  # theta exactly 90 deg
        ({"k2j0": 0.0, "k2j1": 5.0, "k2j2": G}, "roll"),  # phi exactly 90 deg
        ({"k4j1": float("nan")}, "non-finite"),
        ({"k3j0": float("inf")}, "non-finite"),
        ({"k0j3": float("-inf")}, "non-finite"),
    ],
)
@pytest.mark.parametrize("func", [flat_to_state_input, flat_to_state_input_jacobian])
def test_singularities_raise(values, condition, func):
    sigma = _with_point(3, **values)
    sigma = np.concatenate([sigma, _with_point(6, **values)], axis=2)  # also at index 16
    with pytest.raises(FlatnessSingularityError, match="time index 3") as info:
        func(sigma)
    assert info.value.index == 3
    assert info.value.condition == condition
    assert isinstance(info.value, ValueError)


def test_near_singular_points_never_nan():
    """Approaching (but not reaching) the singularities gives finite values or an error, not NaN."""
    sigma = np.zeros((5, 4, 6))
    sigma[2, 2] = G - np.array([1e-3, 1e-5, 1e-7, 1e-9, 0.0, -1e-9])  # approach free fall
    sigma[3:] = 0.1
    for n in range(6):
        try:
            out = flat_to_state_input_jacobian(sigma[:, :, n])
        except FlatnessSingularityError:
            continue
        assert all(np.all(np.isfinite(a)) for a in out)


def test_inverse_rejects_non_finite():
    x, u = flat_to_state_input(_flat_at(np.linspace(0, 1, 5)))
    x[2, 7] = np.nan
    with pytest.raises(FlatnessSingularityError, match="time index 2"):
        state_input_to_flat(x, u)
    x[2, 7] = 0.0
    with pytest.raises(FlatnessSingularityError, match="time index 4"):
        state_input_to_flat(x, u, u1_dot=np.array([0, 0, 0, 0, np.inf]))
