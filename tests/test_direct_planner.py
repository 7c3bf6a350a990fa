"""Taranenko's direct method planner (thesis chapter 5; SPEC §4, §9)."""

import math

import numpy as np
import pytest

from quad_drake import missions
from quad_drake.planning.constraints import mission_constraints, worst_violation
from quad_drake.planning.direct.planner import (
    DirectMethodPlanner,
    PlanningError,
    ZeroSpeedError,
    time_derivatives,
)
from quad_drake.vehicle import DRAGANFLYER_V, G


def bang_bang_time(distance, u1_max, u1_min, g=G):
    """Rest-to-rest vertical minimum time: accelerate up at (u1_max − g), decelerate at
    (g − u1_min). Peak speed v: v²/2 (1/a1 + 1/a2) = d, t = v (1/a1 + 1/a2)."""
    a1, a2 = u1_max - g, g - u1_min
    s = 1.0 / a1 + 1.0 / a2
    v = math.sqrt(2.0 * distance / s)
    return v * s


@pytest.fixture(scope="module")
def min_time():
    m = missions.load("i-min-time")
    planner = DirectMethodPlanner(m)
    return m, planner, planner.solve()


def test_time_derivatives_match_closed_forms():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(5, 7))
    lam = rng.normal(size=(4, 7))
    l0, l1, l2, l3 = lam
    x0, x1, x2, x3, x4 = p
    out = time_derivatives(p, lam)
    np.testing.assert_allclose(out[1], l0 * x1)  # eq. 5.16
    np.testing.assert_allclose(out[2], l0**2 * x2 + l0 * l1 * x1)  # eq. 5.17
    np.testing.assert_allclose(out[3], l0**3 * x3 + 3 * l0**2 * l1 * x2 + (l0**2 * l2 + l0 * l1**2) * x1)
    x4t = (l0**4 * x4 + 6 * l0**3 * l1 * x3 + (7 * l0**2 * l1**2 + 4 * l0**3 * l2) * x2
           + l0 * (l1**3 + 4 * l0 * l1 * l2 + l0**2 * l3) * x1)
    np.testing.assert_allclose(out[4], x4t)


def test_bang_bang_reference_value():
    # SPEC §9: about 2.25 s for u1 <= 12.28 (and u1 >= 0.5)
    assert bang_bang_time(5.0, 12.28, 0.5) == pytest.approx(2.25, abs=0.02)


def test_min_time_climb_solves_and_respects_bang_bang(min_time):
    m, planner, res = min_time
    lim = DRAGANFLYER_V.limits
    assert res.success, res.message
    tbb = bang_bang_time(5.0, 12.18, 0.5)
    ratio = res.t_final / tbb
    print(f"direct t_f = {res.t_final:.3f} s, bang-bang = {tbb:.3f} s, ratio = {ratio:.3f}, "
          f"eq. 5.13 estimate = {res.t_final_eq513:.3f} s, solve {res.solve_time_s:.2f} s")
    assert res.t_final >= tbb - 1e-6
    assert ratio < 1.3
    assert res.t_final <= m.duration_s
    assert res.cost == pytest.approx(res.t_final**2)
    t, x, u = res.reference.sample(1001)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(u))
    assert worst_violation(mission_constraints(m, lim), t, x, u).value <= 1e-6
    assert u[:, 0].max() <= 12.18 + 1e-6 and u[:, 0].min() >= 0.5 - 1e-6


def test_min_time_plan_starts_and_ends_at_mission_states(min_time):
    m, _, res = min_time
    ref = res.reference
    x, u = ref.states_inputs([0.0, ref.duration])
    np.testing.assert_allclose(x[0], m.start.state(), atol=1e-9)
    goal = np.zeros(12)
    goal[:3] = m.goal.position
    goal[8] = m.goal.yaw
    np.testing.assert_allclose(x[1], goal, atol=1e-9)
    np.testing.assert_allclose(u[:, 0], [G, G], atol=1e-9)  # hover at both ends


def test_reference_is_consistent_in_time(min_time):
    """Velocities from λ integrate to the positions of the time map t(τ) = ∫ dτ/λ."""
    _, _, res = min_time
    t, x, _ = res.reference.sample(4001)
    z_int = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:, 5] + x[:-1, 5]) * np.diff(t))])
    np.testing.assert_allclose(z_int, x[:, 2], atol=2e-4)
    assert np.all(np.diff(x[:, 2]) <= 1e-12)  # monotone climb (z down)
    assert abs(res.t_final_eq513 - res.t_final) < 0.05 * res.t_final


def test_fixed_arrival_five_seconds():
    m = missions.load("i-t5")
    res = DirectMethodPlanner(m).solve()
    assert res.success, res.message
    assert res.t_final == pytest.approx(5.0, abs=0.02)
    x, _ = res.reference.states_inputs([res.t_final])
    np.testing.assert_allclose(x[0, :3], m.goal.position, atol=1e-9)


def test_mid_flight_zero_speed_raises():
    planner = DirectMethodPlanner(missions.load("i-min-time"))
    z = planner.initial_guess()
    ref = planner.reference_from(z)  # fine
    assert ref.duration > 0
    # Ṽ = V / (τ²(τ_f − τ)²) is linear in τ; a negative slope large enough drives V through zero
    # in mid-flight
    k = 7  # first free speed coefficient (a_4); a_5 sets the slope
    bad = z.copy()
    bad[k + 1] = -3.0 * bad[k] / z[0] * 20.0 / 12.0 * 2.0
    with pytest.raises(ZeroSpeedError, match="zero speed during flight"):
        planner.reference_from(bad)
    # a path whose tangent vanishes inside (jerks against the flight direction) is refused too
    bad = z.copy()
    bad[1:7] *= -20.0
    with pytest.raises(ZeroSpeedError):
        planner.reference_from(bad)


def test_refuses_unsupported_requests():
    m = missions.load("i-min-time")
    with pytest.raises(ZeroSpeedError, match="coincide"):
        from quad_drake.planning.direct.planner import DirectProblem

        DirectMethodPlanner(DirectProblem(np.zeros(12), np.zeros(3), 5.0, ()))
    from quad_drake.planning.direct.planner import DirectProblem

    moving = np.zeros(12)
    moving[3] = 1.0
    with pytest.raises(PlanningError, match="rest-to-rest"):
        DirectMethodPlanner(DirectProblem(moving, np.array([0.0, 0.0, -5.0]), 5.0, ()))
    with pytest.raises(PlanningError):
        DirectMethodPlanner(m, solver="nope")


def test_plan_cli_direct_method_writes_the_json_contract(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "t5.json"
    result = subprocess.run([sys.executable, "-m", "quad_drake.cli", "plan", "i-t5", "--method", "direct",
                             "--json", str(out), "--samples", "51", "--out", str(tmp_path / "fig")],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert data["method"] == "direct" and data["success"] and abs(data["t_final"] - 5.0) < 0.05
    assert len(data["samples"]["x"]) == 51 and len(data["samples"]["u"][0]) == 4
    refused = subprocess.run([sys.executable, "-m", "quad_drake.cli", "plan", "ii-b", "--method", "direct"],
                             capture_output=True, text=True)
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
