"""Mission files (docs/decisions.md, Missions): every mission loads, bad files fail with one precise line."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from quad_drake import missions
from quad_drake.missions import (
    MISSIONS_DIR,
    Building,
    Mineshaft,
    MissionError,
    Sphere,
    list_missions,
    load,
)
from quad_drake.planning.constraints import obstacle_constraint

MISSION_IDS = """
    i-a i-b i-c i-d i-e ii-a ii-b ii-c iii-a iii-b iii-c iv v vi vii iii-retarget
    i-min-time i-t5 i-t10 i-w075 hover-xpro step-roll step-north
    rendezvous-1 rendezvous-2 rendezvous-3
""".split()

BAD_DIR = Path(__file__).parent / "bad_missions"
BAD_FILES = sorted(BAD_DIR.glob("*.toml"))


def obstacle_g(obstacle, points):
    """The planner's constraint value g (<= 0 outside, eq. 3.39 / 3.41) at points (N, 2 or 3)."""
    p = np.asarray(points, dtype=float)
    x = np.zeros((len(p), 12))
    x[:, : p.shape[1]] = p
    return obstacle_constraint(obstacle).evaluate(x)[:, 0]


def _expectations(path: Path) -> tuple[str, int | None]:
    lines = path.read_text().splitlines()
    expect = re.fullmatch(r"# expect: (.+)", lines[0])
    assert expect, f"{path.name}: first line must be '# expect: <field substring>'"
    line = re.fullmatch(r"# line: (\d+)", lines[1]) if len(lines) > 1 else None
    return expect.group(1).strip(), int(line.group(1)) if line else None


@pytest.mark.parametrize("path", sorted(MISSIONS_DIR.glob("*.toml")), ids=lambda p: p.stem)
def test_every_mission_file_loads_with_a_one_line_description(path):
    mission = load(path)
    assert mission.id == path.stem
    assert mission.description and "\n" not in mission.description
    assert "\n" not in mission.summary() and mission.id in mission.summary()


def test_list_missions_covers_exactly_the_spec_ids_sorted():
    ids = [m.id for m in list_missions()]
    assert ids == sorted(ids)
    assert set(ids) == set(MISSION_IDS)


def test_load_by_id_and_by_path_agree():
    assert load("ii-b") == load(MISSIONS_DIR / "ii-b.toml") == load(str(MISSIONS_DIR / "ii-b.toml"))


def test_bad_corpus_covers_the_required_defects():
    assert len(BAD_FILES) >= 12


@pytest.mark.parametrize("path", BAD_FILES, ids=lambda p: p.stem)
def test_bad_file_raises_one_line_error_naming_file_and_field(path):
    expected, line = _expectations(path)
    with pytest.raises(MissionError) as info:
        load(path)
    message = str(info.value)
    assert "\n" not in message
    assert path.name in message
    assert expected in message
    if line is not None:
        assert message.endswith(f"(line {line})")


def test_unknown_mission_name_lists_known_missions():
    with pytest.raises(MissionError) as info:
        load("ii-z")
    message = str(info.value)
    assert "\n" not in message and "ii-z" in message
    assert "ii-a" in message  # a close match is suggested


def test_missing_file_is_a_mission_error(tmp_path):
    with pytest.raises(MissionError, match="no such mission file"):
        load(tmp_path / "absent.toml")


def test_hover_xpro_start_goal_wind_and_control_are_as_section_4_2_3():
    m = load("hover-xpro")
    assert (m.kind, m.vehicle, m.duration_s) == ("hover", "x-pro", 30.0)
    np.testing.assert_array_equal(m.start.state(), [1, 0, 0] + [0] * 9)
    assert m.goal.position == (0.0, 0.0, -5.0)  # 5 m up, z down
    assert m.wind.constant == m.wind.gust_mean == (0.1, 0.1, 0.1)
    assert m.wind.gust_variance == (0.01, 0.01, 0.01)
    assert (m.control.weights, m.control.delay_s) == ("identity", 0.1)


def test_setpoint_step_angles_are_stored_in_radians():
    roll = load("step-roll").setpoint_steps
    assert len(roll) == 1 and roll[0].state == "phi" and roll[0].index == 6
    assert roll[0].value == pytest.approx(math.radians(10.0))
    north = load("step-north").setpoint_steps[0]
    assert (north.state, north.value, north.t_s) == ("x", 1.0, 1.0)  # metres: not converted


def test_start_attitude_rates_and_goal_yaw_are_converted_to_radians(tmp_path):
    path = tmp_path / "tilted.toml"
    path.write_text("""
description = "tilted start"
kind = "hover"
duration_s = 5
[start]
position = [1, 2, -3]
velocity = [0.5, 0, 0]
attitude_deg = [10, -20, 90]
rates_deg_s = [0, 0, 180]
[goal]
position = [0, 0, -1]
yaw_deg = 45
""")
    m = load(path)
    expected = [1, 2, -3, 0.5, 0, 0, *np.radians([10, -20, 90]), 0, 0, math.pi]
    np.testing.assert_allclose(m.start.state(), expected)
    assert m.goal.yaw == pytest.approx(math.pi / 4)
    assert m.goal.tolerance_m == 0.25


def test_climb_and_mineshaft_use_z_down():
    assert load("i-a").goal.position == (0.0, 0.0, -5.0)
    iii = load("iii-a")
    shaft = iii.mineshaft
    assert isinstance(shaft, Mineshaft) and shaft.top == (10.0, 0.0, 0.0)
    assert shaft.bottom == iii.goal.position == (10.0, 0.0, 5.0)
    assert iii.wind.calm_below_ground_in_shaft


def test_mission_i_wind_variants_follow_section_3_1_1():
    winds = {k: load(f"i-{k}").wind for k in "abcde"}
    assert winds["a"].constant == (0.1, 0.0, 0.0)
    assert winds["b"].constant == (0.01, 0.0, 0.0)
    assert winds["c"].constant == (0.1, 0.1, 0.1)
    assert winds["d"].constant == (0.0, 0.0, 0.0) and not winds["d"].gusty
    assert winds["e"].gust_variance == (0.01, 0.01, 0.01) and winds["e"].gust_mean == (0, 0, 0)


def test_obstacle_appears_event_sets_detection_time():
    iv = load("iv")
    assert iv.obstacle("sphere-1").appears_at_s == 0.0
    assert iv.obstacle("sphere-2").appears_at_s == 5.0
    events = [(e.t_s, e.kind, e.obstacle) for e in iv.events]
    assert events == [(5.0, "obstacle-appears", "sphere-2")]


def test_mission_iv_second_sphere_blocks_every_path_round_the_first():
    """The tangent from the target to sphere 1 (any side, by symmetry) crosses sphere 2."""
    iv = load("iv")
    first, second = iv.obstacle("sphere-1"), iv.obstacle("sphere-2")
    target = np.array(iv.goal.position)
    d = np.linalg.norm(target - first.centre)
    angle = math.asin(first.radius / d)
    s = np.linspace(0.0, d * math.cos(angle), 200)[:, None]
    tangent = target + s * np.array([-math.cos(angle), math.sin(angle), 0.0])
    assert np.all(obstacle_g(first, tangent) <= 1e-9)  # the path skirts sphere 1 ...
    assert np.max(obstacle_g(second, tangent)) > 0  # ... and runs into sphere 2


def test_mission_vii_second_building_blocks_the_short_way_round_the_first():
    vii = load("vii")
    first, second = vii.obstacle("building-1"), vii.obstacle("building-2")
    assert isinstance(first, Building) and first.exponent == 12 and first.w_x == first.w_y == 1.0
    corners = np.array([[0, 0], [1.5, -0.4], [3.5, -0.4], [7, 0]], dtype=float)
    route = np.concatenate([np.linspace(a, b, 100) for a, b in zip(corners[:-1], corners[1:])])
    assert np.all(obstacle_g(first, route) <= 1e-9)
    assert np.max(obstacle_g(second, route)) > 0
    assert second.appears_at_s == vii.events[0].t_s == 3.0
    assert vii.planner.method == "direct"


def test_building_weights_are_those_of_eq_3_41():
    b = Building("b", centre=(1.0, 2.0), half_width=(2.0, 1.0))
    assert b.radius == 2.0 and b.w_x == 1.0 and b.w_y == pytest.approx(0.5**12)
    # On the footprint's edges the constraint is 0; 3 m east of the centre it is R - R * 3 / a_y.
    values = obstacle_g(b, [[3.0, 2.0], [1.0, 3.0], [1.0, 5.0]])
    np.testing.assert_allclose(values, [0, 0, -4], atol=1e-12)


def test_shaft_moves_event_moves_the_goal_with_the_shaft():
    vi = load("vi")
    (event,) = vi.events
    assert (event.kind, event.t_s, event.top, event.position) == \
        ("shaft-moves", 5.0, (12.0, 0.0, 0.0), (12.0, 0.0, 5.0))


def test_retarget_missions_move_the_destination():
    v = load("v")
    assert v.events[0].position == (7.0, 2.0, -2.0)  # the thesis's [7,2,2], 2 m up
    retarget = load("iii-retarget")
    assert retarget.events[0].t_s == 4.0 and retarget.events[0].position == (10.0, 5.0, 0.0)
    assert (retarget.planner.method, retarget.planner.arrival_s) == ("direct", 10.0)


def test_direct_method_vertical_flights_set_eq_5_49():
    planners = {k: load(f"i-{k}").planner for k in ("min-time", "t5", "t10", "w075")}
    assert (planners["min-time"].w, planners["min-time"].arrival_s) == (1.0, 0.0)
    assert (planners["t5"].w, planners["t5"].arrival_s) == (1.0, 5.0)
    assert (planners["t10"].w, planners["t10"].arrival_s) == (1.0, 10.0)
    assert (planners["w075"].w, planners["w075"].arrival_s) == (0.75, 5.0)
    assert all(p.method == "direct" for p in planners.values())
    assert load("ii-a").planner.method == "output-space" and load("ii-a").planner.arrival_s == 15.0


def test_rendezvous_start_positions_are_those_of_tables_6_1_6_3_6_7():
    tables = {
        "rendezvous-1": [(10, 10, -10), (10, 10, 10), (30, 10, 10), (30, 10, 30), (10, 30, 10)],
        "rendezvous-2": [(0, 10, 10), (19, 10, 10), (38, 10, 10), (57, 10, 10), (76, 10, 10)],
        "rendezvous-3": [(0, 0, 0), (20, 0, 0), (20, 20, 0), (20, 20, 20), (40, 20, 20)],
    }
    for name, positions in tables.items():
        spec = load(name).rendezvous
        assert spec.positions == tuple(tuple(float(c) for c in p) for p in positions)
        assert (spec.visibility_m, spec.step_s, spec.min_separation_m) == (20.0, 10.0, 2.0)


def test_mission_error_is_one_line_whatever_the_cause():
    error = MissionError("f.toml", "goal.position", "bad\nvalue", 3)
    assert str(error) == "f.toml: goal.position: bad value (line 3)"
    assert isinstance(error, ValueError)


def test_wind_config_has_a_calm_shaft_only_when_asked():
    pytest.importorskip("pydrake")
    config = load("iii-a").wind_config()
    assert config.constant == (1.0, 0.0, 0.0)
    assert config.calm.contains([10.5, 0.0, 1.0]) and not config.calm.contains([10.5, 0.0, -1.0])
    assert load("ii-a").wind_config().calm is None


def test_module_exports_the_enumerations_it_validates():
    assert missions.KINDS == ("hover", "regulation", "trajectory", "retarget", "rendezvous")
    assert missions.VEHICLES == ("draganflyer-v", "x-pro")
    assert isinstance(load("ii-a").obstacles[0], Sphere)
