"""Planner constraints (thesis section 3.4, eq. 3.33–3.42, 4.13, 5.56; docs/conventions.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_drake.missions import Building, Mineshaft, Sphere, load
from quad_drake.planning.feasibility import violations
from quad_drake.planning.constraints import (
    DEFAULT_SHAFT_SMOOTHING_M,
    BuildingObstacle,
    InputLimits,
    MineshaftObstacle,
    SpeedLimit,
    SphereObstacle,
    StabilityDisk,
    TerminalBox,
    TiltLimits,
    min_clearance,
    mission_constraints,
    obstacle_constraint,
    worst_violation,
)
from quad_drake.vehicle import ControlLimits

LIMITS = ControlLimits()


def _all_constraints():
    return [
        InputLimits(LIMITS),
        TiltLimits(LIMITS),
        StabilityDisk(LIMITS.stability_disk),
        SpeedLimit(LIMITS.speed_max),
        SphereObstacle((3.0, 0.0, 0.0), 1.0, name="ball"),
        BuildingObstacle((2.5, 0.6), (1.0, 1.0), name="square"),
        BuildingObstacle((5.0, -0.9), (1.5, 0.7), name="rectangle"),
        MineshaftObstacle((10.0, 0.0, 0.0), 2.0, 5.0, name="shaft"),
        TerminalBox((7.0, 0.0, -1.0), 0.25),
    ]


IDS = [type(c).__name__ + ":" + c.name for c in _all_constraints()]


def _random_points(rng, n):
    x = rng.normal(size=(n, 12))
    # positions spread over the obstacles (sphere near x=3, buildings near x=2.5..5, shaft x=10)
    x[:, 0] = rng.uniform(-1.0, 13.0, n)
    x[:, 1] = rng.uniform(-3.0, 3.0, n)
    x[:, 2] = rng.uniform(-2.0, 6.0, n)
    x[:, 3:6] *= 3.0
    x[:, 6:8] = rng.uniform(-1.4, 1.4, (n, 2))
    u = rng.normal(size=(n, 4))
    u[:, 0] = rng.uniform(0.0, 14.0, n)
    return x, u


@pytest.mark.parametrize("c", _all_constraints(), ids=IDS)
def test_protocol_shapes(c):
    x, u = _random_points(np.random.default_rng(0), 7)
    assert len(c.row_names) == c.size and isinstance(c.name, str)
    assert c.active_from_s == 0.0
    g = c.evaluate(x, u)
    assert g.shape == (7, c.size)
    g2, gx, gu = c.jacobian(x, u)
    assert gx.shape == (7, c.size, 12) and gu.shape == (7, c.size, 4)
    np.testing.assert_array_equal(g, g2)
    # one point as (12,), (4,)
    assert c.evaluate(x[0], u[0]).shape == (1, c.size)
    if not c.uses_input:
        np.testing.assert_array_equal(c.evaluate(x), g)
        assert not np.any(gu)


def _shaft_edge_points(rng, n, centre=(10.0, 0.0), R=2.0, z_top=0.0, z_bot=5.0):
    """Points around the shaft (radius R) of _all_constraints: near the rim corner (r = R,
    z = z_top), the wall, the floor, the bottom corner and the axis (r in [1e-3, 0.3])."""
    kind = np.arange(n) % 5
    r = np.where(kind == 0, R + rng.uniform(-0.1, 0.1, n),  # rim corner
        np.where(kind == 1, R + rng.uniform(-0.1, 0.1, n),  # wall
        np.where(kind == 2, rng.uniform(0.3, R - 0.3, n),  # floor
        np.where(kind == 3, R + rng.uniform(-0.1, 0.1, n),  # bottom corner
                 rng.uniform(1e-3, 0.3, n)))))  # near the axis
    z = np.where(kind == 0, z_top + rng.uniform(-0.1, 0.1, n),
        np.where(kind == 1, rng.uniform(z_top + 0.5, z_bot - 0.5, n),
        np.where(kind == 2, z_bot + rng.uniform(-0.1, 0.1, n),
        np.where(kind == 3, z_bot + rng.uniform(-0.1, 0.1, n),
                 rng.uniform(z_top - 1.0, z_bot + 1.0, n)))))
    a = rng.uniform(0, 2 * math.pi, n)
    return np.column_stack([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a), z])


@pytest.mark.parametrize("c", _all_constraints(), ids=IDS)
def test_jacobian_matches_central_differences(c):
    rng = np.random.default_rng(1)
    x, u = _random_points(rng, 300)
    if isinstance(c, MineshaftObstacle):
        # also many points near the rock's edges, where the smooth min / max blend
        x[:200, :3] = _shaft_edge_points(rng, 200)
    g, gx, gu = c.jacobian(x, u)
    h = 1e-6
    num_x = np.empty_like(gx)
    for j in range(12):
        e = np.zeros(12)
        e[j] = h
        num_x[:, :, j] = (c.evaluate(x + e, u) - c.evaluate(x - e, u)) / (2 * h)
    num_u = np.empty_like(gu)
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        num_u[:, :, j] = (c.evaluate(x, u + e) - c.evaluate(x, u - e)) / (2 * h)
    np.testing.assert_allclose(gx, num_x, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(gu, num_u, rtol=1e-5, atol=1e-6)


def test_input_limits_signs():
    c = InputLimits(LIMITS)
    x = np.zeros((1, 12))
    assert np.all(c.evaluate(x, [9.81, 0.0, 0.0, 0.0]) < 0)
    g = c.evaluate(x, [13.18, 0.7, -0.6, 0.0])[0]
    rows = dict(zip(c.row_names, g))
    assert rows["u1 <= u1_max"] == pytest.approx(1.0)
    assert rows["u2 <= angular_accel_max"] == pytest.approx(0.2)
    assert rows["u3 >= -angular_accel_max"] == pytest.approx(0.1)
    assert rows["u1 >= u1_min"] < 0 and rows["u4 <= angular_accel_max"] < 0
    assert c.evaluate(x, [0.0, 0, 0, 0])[0, 0] == pytest.approx(LIMITS.u1_min)
    with pytest.raises(ValueError, match="needs the inputs"):
        c.evaluate(x)


def test_tilt_disk_speed_signs_and_units():
    x = np.zeros((3, 12))
    x[0, 6] = math.radians(91.0)
    x[1, 7] = -math.radians(91.0)
    x[2, 6:8] = math.radians(30.0)
    tilt = TiltLimits(LIMITS).evaluate(x)
    assert tilt[0, 0] == pytest.approx(math.radians(1.0))
    assert tilt[1, 3] == pytest.approx(math.radians(1.0))
    assert np.all(tilt[2] < 0)
    disk = StabilityDisk(math.radians(60.0)).evaluate(x)[:, 0]
    assert disk[0] > 0 and disk[1] > 0 and disk[2] < 0  # 42.4° inside the 60° disk
    # first order in rad near the rim
    xr = np.zeros(12)
    xr[6] = math.radians(60.5)
    assert StabilityDisk(math.radians(60.0)).evaluate(xr)[0, 0] == pytest.approx(
        math.radians(0.5), rel=1e-2)
    v = np.zeros((2, 12))
    v[0, 3:6] = (3.0, 0.0, 4.0)  # exactly 5 m/s
    v[1, 3:6] = (0.0, 5.1, 0.0)
    s = SpeedLimit(5.0).evaluate(v)[:, 0]
    assert s[0] == pytest.approx(0.0, abs=1e-12)
    assert s[1] == pytest.approx(0.1, rel=2e-2)


def test_sphere_signs_clearance_and_centre_gradient():
    c = SphereObstacle((3.0, 0.0, 0.0), 1.0, name="ball")
    x = np.zeros((3, 12))
    x[0, :3] = (3.0, 0.0, 0.0)  # centre
    x[1, :3] = (3.0, 0.5, 0.0)  # inside
    x[2, :3] = (3.0, 0.0, -2.0)  # 2 m above the centre
    g, gx, _ = c.jacobian(x)
    np.testing.assert_allclose(g[:, 0], [1.0, 0.5, -1.0])
    assert np.all(np.isfinite(gx))
    np.testing.assert_array_equal(gx[0], 0.0)
    np.testing.assert_allclose(gx[2, 0, :3], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(c.clearance(x[:, :3]), [-1.0, -0.5, 1.0])
    from_mission = obstacle_constraint(Sphere("ball", (3, 0, 0), 1.0))
    np.testing.assert_allclose(from_mission.evaluate(x), c.evaluate(x))


def test_building_from_mission_dataclass_is_eq_3_41():
    """``R - ((x-X)^N/w_x + (y-Y)^N/w_y)^(1/N)`` written out, with the mission file's weights."""
    rng = np.random.default_rng(2)
    p = rng.uniform(-6, 6, (500, 3))
    for b in (Building("sq", (2.5, 0.6), (1.0, 1.0)),
              Building("rect", (-1.0, 2.0), (2.0, 0.5), exponent=12),
              Building("r", (0.0, 0.0), (1.5, 1.0), exponent=8, radius=1.2)):
        c = obstacle_constraint(b)
        assert isinstance(c, BuildingObstacle)
        assert c.w_x == pytest.approx(b.w_x) and c.w_y == pytest.approx(b.w_y)
        x = np.zeros((500, 12))
        x[:, :3] = p
        n = b.exponent
        dx, dy = np.abs(p[:, 0] - b.centre[0]), np.abs(p[:, 1] - b.centre[1])
        eq_3_41 = b.radius - (dx**n / b.w_x + dy**n / b.w_y) ** (1.0 / n)
        np.testing.assert_allclose(c.evaluate(x)[:, 0], eq_3_41, rtol=1e-12, atol=1e-12)


def test_building_signs_clearance_and_far_points():
    c = BuildingObstacle((2.0, 1.0), (1.0, 0.5))  # x in [1, 3], y in [0.5, 1.5]
    p = np.array([
        [2.0, 1.0, -100.0],  # centre, any height (infinitely tall)
        [2.8, 1.0, 0.0],  # inside, 0.2 m from the north face
        [2.0, 1.3, 0.0],  # inside, 0.2 m from the east face
        [4.0, 1.0, 0.0],  # 1 m north of the north face
        [4.0, 2.5, 0.0],  # 1 m north, 1 m east of the corner (3, 1.5)
        [3.0, 0.0, 5.0],  # 0.5 m west of the face y = 0.5, at the corner's x
    ])
    np.testing.assert_allclose(c.clearance(p), [-0.5, -0.2, -0.2, 1.0, math.sqrt(2), 0.5],
                               atol=1e-12)
    x = np.zeros((len(p), 12))
    x[:, :3] = p
    g, gx, _ = c.jacobian(x)
    assert np.all(g[:3, 0] > 0) and np.all(g[3:, 0] < 0)
    np.testing.assert_array_equal(gx[0], 0.0)  # centre: zero row, not NaN
    # on the x axis g = R (1 - d / a_x)
    assert g[1, 0] == pytest.approx(1.0 * (1 - 0.8 / 1.0))
    # far away: no overflow
    far = np.zeros((1, 12))
    far[0, :2] = (1e30, -1e30)
    g, gx, _ = c.jacobian(far)
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(gx)) and g[0, 0] < 0


def test_mineshaft_signs_and_clearance():
    c = MineshaftObstacle((10.0, 0.0, 0.0), 2.0, 5.0, name="shaft")
    assert c.bottom_z == 5.0 and c.smoothing == DEFAULT_SHAFT_SMOOTHING_M == 0.02
    assert c.size == 1 and len(c.row_names) == 1
    p = np.array([
        [0.0, 0.0, -1.0],  # 1 m above the ground, far from the shaft
        [0.0, 0.0, 0.0],  # on the ground (start of mission iii)
        [0.0, 0.0, 0.5],  # 0.5 m into the rock, far from the shaft
        [10.0, 0.0, 3.0],  # on the axis, 3 m down: 2 m to the wall and the floor
        [10.0, 0.0, 4.5],  # on the axis, 0.5 m above the floor
        [11.5, 0.0, 1.0],  # 0.5 m from the wall
        [10.0, 0.0, 6.0],  # 1 m below the floor
        [12.5, 0.0, 1.0],  # in the rock 0.5 m outside the wall, 1 m below ground
        [12.5, 0.0, 0.2],  # in the rock 0.5 m outside the wall, 0.2 m below ground
        [13.0, 0.0, 6.0],  # below the floor, outside: 1 m to the floor's rim (12, 5)
        [11.5, 0.0, -0.5],  # above the hole: 0.5 m to the rim (12, 0) diagonally
        [10.0, 0.0, -1.0],  # above the centre: to the rim (12, 0), sqrt(2^2 + 1^2)
    ])
    expected = [1.0, 0.0, -0.5, 2.0, 0.5, 0.5, -1.0, -0.5, -0.2, -math.sqrt(2),
                math.hypot(0.5, 0.5), math.hypot(2.0, 1.0)]
    np.testing.assert_allclose(c.clearance(p), expected, atol=1e-12)
    x = np.zeros((len(p), 12))
    x[:, :3] = p
    g = c.evaluate(x)[:, 0]
    # a distance in metres, within eps of the exact penetration away from the rock's corners
    eps = c.smoothing
    np.testing.assert_allclose(g[[0, 2, 3, 4, 5, 6, 7, 8]],
                               [-1.0, 0.5, -2.0, -0.5, -0.5, 1.0, 0.5, 0.2], atol=eps)
    assert np.all(g[[0, 3, 4, 5, 10, 11]] < 0)  # free
    assert np.all(g[[2, 6, 7, 8, 9]] > 0)  # rock
    assert g[10] == pytest.approx(-0.5 - eps / 2, abs=1e-4)  # a = b = -0.5: smin's eps/2
    # the exact penetration the dense check judges by
    np.testing.assert_allclose(violations(c, x, None)[:, 0], -np.asarray(expected), atol=1e-12)
    # the mission dataclass gives the same shaft
    m = obstacle_constraint(Mineshaft("shaft", (10.0, 0.0, 0.0), 2.0, 5.0))
    np.testing.assert_allclose(m.clearance(p), expected, atol=1e-12)
    np.testing.assert_allclose(m.evaluate(x), c.evaluate(x))
    with pytest.raises(ValueError, match="smoothing"):
        MineshaftObstacle((0.0, 0.0, 0.0), 2.0, 5.0, smoothing=0.0)


def test_mineshaft_start_on_the_ground_is_strictly_feasible():
    """Mission iii starts on the ground 8 m from the shaft's wall: g ≈ -eps^2 / (4 * 8) < 0."""
    iii = load("iii-a")
    (c,) = [c for c in mission_constraints(iii, LIMITS) if isinstance(c, MineshaftObstacle)]
    x = np.zeros((1, 12))
    x[0, :3] = iii.start.position
    eps = c.smoothing
    g = c.evaluate(x)[0, 0]
    assert g < 0
    assert g == pytest.approx(-eps**2 / (4 * 8.0), rel=1e-3)
    # everywhere on the ground outside the rim: strictly feasible, the closer the more so
    q = np.zeros((50, 12))
    q[:, 0] = 10.0 + np.linspace(2.05, 40.0, 50)
    gq = c.evaluate(q)[:, 0]
    assert np.all(gq < 0) and np.all(np.diff(gq) > 0)
    # the smoothing is passed through the factories
    (c2,) = [c for c in mission_constraints(iii, LIMITS, smoothing=0.05)
             if isinstance(c, MineshaftObstacle)]
    assert c2.smoothing == 0.05
    assert obstacle_constraint(iii.obstacles[0], smoothing=0.01).smoothing == 0.01


def test_mineshaft_gradient_well_conditioned_and_finite_on_the_axis():
    c = MineshaftObstacle((10.0, 0.0, 0.0), 2.0, 5.0)
    rng = np.random.default_rng(5)
    x = np.zeros((5000, 12))
    x[:, :3] = _shaft_edge_points(rng, 5000)
    x[:1000, 0] = rng.uniform(5.0, 15.0, 1000)  # and a wider cloud
    x[:1000, 1] = rng.uniform(-5.0, 5.0, 1000)
    x[:1000, 2] = rng.uniform(-2.0, 7.0, 1000)
    _, gx, _ = c.jacobian(x)
    assert np.all(np.isfinite(gx))
    assert np.max(np.linalg.norm(gx[:, 0, :3], axis=1)) <= 1.0 + 1e-9
    # on the axis exactly: zero lateral gradient, matching central differences
    axis = np.zeros((4, 12))
    axis[:, 0] = 10.0
    axis[:, 2] = [-1.0, 0.0, 2.5, 5.0]
    g, gx, _ = c.jacobian(axis)
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(gx))
    np.testing.assert_array_equal(gx[:, 0, :2], 0.0)
    h = 1e-6
    for j in range(3):
        e = np.zeros(12)
        e[j] = h
        num = (c.evaluate(axis + e) - c.evaluate(axis - e))[:, 0] / (2 * h)
        np.testing.assert_allclose(gx[:, 0, j], num, rtol=1e-5, atol=1e-6)
    # the rim corner (r = R, z = z_top): the gradient is a blend of the two faces
    rim = np.zeros((1, 12))
    rim[0, 0] = 12.0
    g, gx, _ = c.jacobian(rim)
    assert g[0, 0] == pytest.approx(-c.smoothing / 2, abs=1e-4)  # smin is eps/2 optimistic
    np.testing.assert_allclose(gx[0, 0, :3], [0.5, 0.0, 0.5], atol=1e-3)


def test_mineshaft_smooth_constraint_brackets_the_exact_geometry():
    c = MineshaftObstacle((1.0, -2.0, 0.5), 2.0, 5.0, smoothing=0.02)
    eps = c.smoothing
    rng = np.random.default_rng(3)
    n = 200_000
    r = 2.0 * np.sqrt(rng.uniform(0, 1.8, n))  # dense near and across the wall
    a = rng.uniform(0, 2 * math.pi, n)
    p = np.column_stack([1.0 + r * np.cos(a), -2.0 + r * np.sin(a), rng.uniform(-1.0, 6.5, n)])
    # and a dense layer around the rim corner and the floor
    k = n // 4
    p[:k, 2] = 0.5 + rng.uniform(-0.1, 0.1, k)
    p[k:2 * k, 2] = 5.5 + rng.uniform(-0.1, 0.1, k)
    x = np.zeros((n, 12))
    x[:, :3] = p
    g = c.evaluate(x)[:, 0]
    clear = c.clearance(p)
    np.testing.assert_array_equal(violations(c, x, None)[:, 0], -clear)
    feasible = g <= -eps / 2
    assert feasible.sum() > n // 4 and (g > 0).sum() > n // 4
    # with the eps/2 margin the smooth row never lets a point into the rock
    assert np.all(clear[feasible] >= -1e-12)
    # and it detects every real penetration (deeper than eps)
    assert np.all(g[clear < -eps] > 0)
    # deep inside the shaft's core it allows the whole depth
    core = (r < 1.7) & (p[:, 2] > 0.6) & (p[:, 2] < 5.4)
    assert core.sum() > 1000 and np.all(g[core] < 0)


def test_terminal_box():
    c = TerminalBox((6.0, 0.0, 0.0), 0.25)
    assert c.terminal
    x = np.zeros((2, 12))
    x[0, :3] = (6.1, -0.2, 0.0)
    x[1, :3] = (6.5, 0.0, -0.3)
    g = c.evaluate(x)
    assert np.all(g[0] <= 0)
    rows = dict(zip(c.row_names, g[1]))
    assert rows["x <= x_T + tol"] == pytest.approx(0.25)
    assert rows["z >= z_T - tol"] == pytest.approx(0.05)
    per_axis = TerminalBox((0, 0, 0), (0.1, 0.2, 0.3)).evaluate(np.zeros(12))
    np.testing.assert_allclose(per_axis[0], [-0.1, -0.1, -0.2, -0.2, -0.3, -0.3])


def test_vectorised_2000_points():
    x, u = _random_points(np.random.default_rng(4), 2000)
    for c in _all_constraints():
        g = c.evaluate(x, u)
        g2, gx, gu = c.jacobian(x, u)
        assert g.shape == (2000, c.size) and gx.shape == (2000, c.size, 12)
        assert gu.shape == (2000, c.size, 4)
        assert np.all(np.isfinite(g)) and np.all(np.isfinite(gx)) and np.all(np.isfinite(gu))
        np.testing.assert_array_equal(g, g2)
        if isinstance(c, SphereObstacle | BuildingObstacle | MineshaftObstacle):
            assert c.clearance(x[:, :3]).shape == (2000,)


def test_mission_constraints_factory():
    ii = load("ii-a")
    cs = mission_constraints(ii, LIMITS)
    kinds = [type(c) for c in cs]
    assert kinds == [InputLimits, TiltLimits, SpeedLimit, SphereObstacle]
    assert cs[3].radius == 1.0
    with_disk = mission_constraints(ii, LIMITS, stability_disk=True, terminal=True)
    assert StabilityDisk in map(type, with_disk) and with_disk[-1].terminal
    vii = load("vii")
    now = [c for c in mission_constraints(vii, None) if isinstance(c, BuildingObstacle)]
    every = [c for c in mission_constraints(vii, None, include_late_obstacles=True)
             if isinstance(c, BuildingObstacle)]
    assert [c.name for c in now] == ["building-1"]
    assert [c.name for c in every] == ["building-1", "building-2"]
    assert every[1].active_from_s == 3.0
    iii = load("iii-a")
    shaft = [c for c in mission_constraints(iii, LIMITS) if isinstance(c, MineshaftObstacle)]
    assert len(shaft) == 1 and shaft[0].bottom_z == 5.0
    with pytest.raises(TypeError, match="not a mission obstacle: 'not an obstacle'"):
        obstacle_constraint("not an obstacle")


def test_worst_violation_and_min_clearance():
    cs = [InputLimits(LIMITS), SpeedLimit(5.0), SphereObstacle((3, 0, 0), 1.0, name="ball"),
          TerminalBox((6.0, 0.0, 0.0), 0.25)]
    t = np.linspace(0, 1, 5)
    x = np.zeros((5, 12))
    x[:, 0] = np.linspace(0, 6, 5)  # passes through x = 3 at t = 0.5 (the sphere's centre)
    u = np.tile([9.81, 0, 0, 0], (5, 1))
    value, name, row, time = worst_violation(cs, t, x, u)
    assert (value, name, time) == (pytest.approx(1.0), "ball", 0.5)
    assert row == cs[2].row_names[0]
    # terminal box only at the last point: the start (6 m away) is not a violation
    x2 = x.copy()
    x2[:, 1] = 3.0  # away from the sphere; final point 3 m east of the goal
    v = worst_violation(cs, t, x2, u)
    assert v.constraint == "terminal box" and v.row == "y <= y_T + tol"
    assert v.value == pytest.approx(2.75) and v.time == 1.0
    assert worst_violation([], t, x, u).value == -math.inf
    # min clearance over mission dataclasses or constraint objects
    ball = Sphere("ball", (3.0, 0.0, 0.0), 1.0)
    assert min_clearance([ball], x2[:, :3]) == pytest.approx(2.0)
    assert min_clearance([cs[2], obstacle_constraint(ball)], x[:, :3]) == pytest.approx(-1.0)
    assert min_clearance([], x[:, :3]) == math.inf
