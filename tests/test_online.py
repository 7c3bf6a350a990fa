"""The on-line layer (thesis sections 4.1, 4.3, 5.5): the world as known in flight, the update
switch, the trajectory generator and the combined controller flying missions iv–vii and
iii-retarget, plus mission files written here that the repository does not have."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from quad_drake import missions
from quad_drake.flight import fly
from quad_drake.online.config import OnlineConfig
from quad_drake.online.generator import Active
from quad_drake.online.planners import FlightPlanner
from quad_drake.online.switch import SwitchConfig, UpdateSwitch
from quad_drake.online.world import Environment, true_world, world_at
from quad_drake.planning.constraints import obstacle_constraint

PERIOD = 0.05  # the control period: the switch decides this often


def _flight(mission_id, **kwargs):
    summary, log = fly(missions.load(mission_id), **kwargs)
    return summary, log


@pytest.fixture(scope="module")
def iv_out(tmp_path_factory):
    return tmp_path_factory.mktemp("iv")


@pytest.fixture(scope="module")
def iv_flight(iv_out):
    return _flight("iv", out=iv_out, html=True)


def _event_replanned(summary, mission):
    """The first re-plan after each event came within one control period of it."""
    for event in mission.events:
        after = [r for r in summary["replan_log"] if r["t_s"] >= event.t_s - 1e-9]
        assert after, f"no re-plan after the event at {event.t_s} s"
        assert after[0]["t_s"] - event.t_s <= PERIOD + 1e-9, (event, after[0])
        assert after[0]["reason"] in ("infeasible", "goal moved")


def _safe_and_arrived(summary, log, mission):
    assert summary["controller"] == "combined"
    assert not summary["collided"]
    airborne = log.t >= 0.5  # a mineshaft mission starts touching the ground
    clearance = [obstacle_constraint(o).clearance(log["x"][airborne, :3]).min() for o in true_world(mission).obstacles]
    assert min(clearance, default=np.inf) > 0.0
    assert summary["reached_goal"], summary["outcome"]
    final = log["x"][-1, :3]
    assert np.all(np.abs(final - np.array(true_world(mission).goal)) <= mission.goal.tolerance_m)


# -- the world -------------------------------------------------------------------------------------
def test_world_follows_the_mission_events():
    iv = missions.load("iv")
    assert [o.name for o in world_at(iv, 4.99).obstacles] == ["sphere-1"]
    assert [o.name for o in world_at(iv, 5.0).obstacles] == ["sphere-1", "sphere-2"]
    vi = missions.load("vi")
    moved = world_at(vi, 5.0)
    assert moved.obstacles[0].top == (12.0, 0.0, 0.0) and moved.goal == (12.0, 0.0, 5.0)
    assert world_at(vi, 4.0).version == 0 and moved.version == 1
    assert true_world(missions.load("v")).goal == (7.0, 2.0, -2.0)


def test_sensing_range_discovers_obstacles_only_near_the_vehicle():
    ii = missions.load("ii-a")  # the sphere's surface is 2 m from the start
    env = Environment(ii, sensing_range_m=1.5)
    assert env.initial_world((0.0, 0.0, 0.0)).obstacles == ()
    assert [o.name for o in env.initial_world((0.8, 0.0, 0.0)).obstacles] == ["sphere"]
    simulator = Simulator(env)
    context = simulator.get_mutable_context()
    env.GetInputPort("position").FixValue(context, [0.0, 0.0, 0.0])
    simulator.AdvanceTo(0.12)
    assert env.GetOutputPort("world").Eval(context).obstacles == ()
    env.GetInputPort("position").FixValue(context, [0.9, 0.0, 0.0])  # 1.1 m from the surface
    simulator.AdvanceTo(0.22)
    world = env.GetOutputPort("world").Eval(context)
    assert [o.name for o in world.obstacles] == ["sphere"] and world.changes == ((pytest.approx(0.15), "sphere detected"),)
    env.GetInputPort("position").FixValue(context, [0.0, 0.0, 0.0])  # once seen, always known
    simulator.AdvanceTo(0.32)
    assert [o.name for o in env.GetOutputPort("world").Eval(context).obstacles] == ["sphere"]


def test_a_replay_of_a_flight_without_a_goal(cli, tmp_path):
    result = cli("fly", "step-roll", "--model", "control", "--html", "--out", tmp_path)
    assert result.returncode == 0 and (tmp_path / "replay.html").stat().st_size > 10_000


def test_bad_online_settings_are_refused():
    with pytest.raises(ValueError, match="sensing range"):
        Environment(missions.load("iv"), sensing_range_m=0.0)
    with pytest.raises(ValueError, match="drift_m"):
        SwitchConfig(drift_m=-1.0)
    with pytest.raises(ValueError, match="MBPC period"):
        OnlineConfig(mbpc_period_s=0.0)
    with pytest.raises(ValueError, match="unknown controller"):
        fly(missions.load("iv"), controller="pid")


# -- the switch ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def iv_first_plan():
    mission = missions.load("iv")
    planner = FlightPlanner(mission)
    world = world_at(mission, 0.0)
    return mission, planner, world, planner.plan(world)


def test_switch_keeps_a_feasible_reference_and_flags_new_obstacles(iv_first_plan):
    mission, _, world, plan = iv_first_plan
    switch = UpdateSwitch()
    active = Active(plan, 0.0, world)
    x_ref = active.states_inputs(4.0)[0]
    assert switch.decide(4.0, x_ref, x_ref, world, active).reason is None
    later = world_at(mission, 5.0)
    decision = switch.decide(5.0, x_ref, x_ref, later, active)
    assert decision.reason == "infeasible" and "sphere-2" in decision.detail
    assert not decision.threat  # the reference reaches the sphere seconds later
    # Late in the flight the same violation is immediate: hover.
    first_violation = switch._verdict(5.0, later, active)[1]
    assert switch.decide(first_violation - 0.5, x_ref, x_ref, later, active).threat


def test_switch_detects_drift_and_a_moved_goal(iv_first_plan):
    _, _, world, plan = iv_first_plan
    switch = UpdateSwitch(SwitchConfig(drift_m=0.5))
    active = Active(plan, 0.0, world)
    x_ref = active.states_inputs(3.0)[0]
    off = x_ref.copy()
    off[1] += 0.6
    assert switch.decide(3.0, off, x_ref, world, active).reason == "drift"
    moved = world_at(missions.load("v"), 2.0)  # same start, goal moved to (7, 2, -2)
    assert switch.decide(3.0, x_ref, x_ref, moved, active).reason == "goal moved"


# -- combined flights of the thesis ----------------------------------------------------------------
def test_iv_replans_within_a_period_of_the_detection_and_arrives_clear(iv_flight):
    summary, log = iv_flight
    mission = missions.load("iv")
    _event_replanned(summary, mission)
    _safe_and_arrived(summary, log, mission)
    # Without re-planning the same flight runs into the second sphere.
    lqr, _ = fly(mission, controller="lqr")
    assert lqr["collided"] and lqr["obstacle_clearance_m"]["sphere-2"] < 0


def test_the_flight_directory_shows_the_replan(iv_flight, iv_out):
    summary, _ = iv_flight
    written = json.loads((iv_out / "summary.json").read_text())
    assert written["replan_log"] == summary["replan_log"] and written["outcome"] == summary["outcome"]
    assert (iv_out / "replans.png").stat().st_size > 10_000
    page = (iv_out / "replay.html").read_text()  # the scene itself is checked in a browser (test_replay.py)
    for entry in ("first plan", "re-plan at 5.05 s", "sphere-2 detected"):
        assert entry in page, entry  # the page's legend


def test_replan_starts_where_the_old_reference_was(iv_flight):
    """The new reference continues the old one's state at the switch-over (the output-space
    start fixes the 12-state, eq. 3.29; the direct method's also the jerk, section 5.5)."""
    summary, log = iv_flight
    flown = log.history.flown
    assert len(flown) == 2
    old, new = flown
    t = new.start_time
    assert np.allclose(old.states_inputs(t)[0], new.states_inputs(t)[0], atol=1e-6)


@pytest.mark.parametrize("mission_id", ["v", "vi"])
def test_moved_target_and_moved_shaft(mission_id):
    mission = missions.load(mission_id)
    summary, log = _flight(mission_id)
    _event_replanned(summary, mission)
    _safe_and_arrived(summary, log, mission)


@pytest.mark.parametrize("mission_id", ["vii", "iii-retarget"])
def test_direct_method_missions_of_section_5_5(mission_id):
    mission = missions.load(mission_id)
    summary, log = _flight(mission_id)
    assert summary["plan"]["method"] == "direct"
    _event_replanned(summary, mission)
    _safe_and_arrived(summary, log, mission)


def test_direct_method_replans_around_a_late_sphere(tmp_path):
    """A direct-method re-plan around a sphere (the planner's detour guess), continuous to the jerk."""
    mission = _write(tmp_path, "direct-late", """
        description = "direct method to (6,0,0), arrival 8 s; a sphere appears on the way at 2 s"
        kind = "trajectory"
        duration_s = 14.0
        [goal]
        position = [6.0, 0.0, 0.0]
        [wind]
        constant = [0.1, 0.0, 0.0]
        [planner]
        method = "direct"
        w = 0.75
        arrival_s = 8.0
        [[obstacles]]
        kind = "sphere"
        name = "late"
        centre = [4.0, 0.0, 0.0]
        radius = 0.5
        appears_at_s = 2.0
        [[events]]
        t_s = 2.0
        kind = "obstacle-appears"
        obstacle = "late"
        """)
    summary, log = fly(mission, model="control")
    assert summary["plan"]["method"] == "direct"
    _event_replanned(summary, mission)
    _safe_and_arrived(summary, log, mission)
    old, new = log.history.flown
    t = new.start_time  # the direct method continues the old reference to the jerk
    assert np.allclose(old.plan.reference.flat([t - old.start_time])[:4, :, 0],
                       new.plan.reference.flat([0.0])[:4, :, 0], atol=1e-6)


def test_combined_flights_are_deterministic(iv_flight):
    summary, log = iv_flight
    again, log2 = _flight("iv")
    assert np.array_equal(log["x"], log2["x"])
    assert [(r["t_s"], r["reason"], r["outcome"]) for r in summary["replan_log"]] == \
        [(r["t_s"], r["reason"], r["outcome"]) for r in again["replan_log"]]


# -- mission files the repository does not have ----------------------------------------------------
def _write(tmp_path, name, text):
    path = tmp_path / f"{name}.toml"
    path.write_text(textwrap.dedent(text))
    return missions.load(path)


def test_a_target_that_moves_twice(tmp_path):
    mission = _write(tmp_path, "twice", """
        description = "to (6,0,0) round a sphere; the target moves at 3 s and again at 7 s"
        kind = "retarget"
        duration_s = 15.0
        [goal]
        position = [6.0, 0.0, 0.0]
        [wind]
        constant = [0.1, 0.0, 0.0]
        [[obstacles]]
        kind = "sphere"
        name = "rock"
        centre = [3.0, 0.0, 0.0]
        radius = 1.0
        [[events]]
        t_s = 3.0
        kind = "target-moves"
        position = [6.0, -2.0, -1.0]
        [[events]]
        t_s = 7.0
        kind = "target-moves"
        position = [5.0, 1.5, -1.5]
        """)
    summary, log = fly(mission)
    _event_replanned(summary, mission)
    _safe_and_arrived(summary, log, mission)


def test_an_obstacle_that_appears_late_and_off_the_axis(tmp_path):
    mission = _write(tmp_path, "late", """
        description = "to (8,0,-1) in 16 s; a sphere beside the way appears at 6.5 s"
        kind = "trajectory"
        duration_s = 16.0
        [goal]
        position = [8.0, 0.0, -1.0]
        [[obstacles]]
        kind = "sphere"
        name = "balloon"
        centre = [5.5, 0.4, -0.9]
        radius = 0.7
        appears_at_s = 6.5
        [[events]]
        t_s = 6.5
        kind = "obstacle-appears"
        obstacle = "balloon"
        """)
    summary, log = fly(mission)
    _event_replanned(summary, mission)
    _safe_and_arrived(summary, log, mission)


def test_an_impossible_new_goal_keeps_the_vehicle_safe_and_says_so(tmp_path, cli):
    text = """
        description = "the target moves into the rock at 3 s"
        kind = "retarget"
        duration_s = 12.0
        [goal]
        position = [5.0, 0.0, 0.0]
        [[obstacles]]
        kind = "sphere"
        name = "rock"
        centre = [3.0, 3.0, 0.0]
        radius = 1.0
        [[events]]
        t_s = 3.0
        kind = "target-moves"
        position = [3.0, 3.0, 0.0]
        """
    mission = _write(tmp_path, "impossible", text)
    summary, log = fly(mission, model="control")
    assert not summary["collided"] and summary["min_clearance_m"] > 0
    assert summary["reached_goal"] is False
    assert summary["replan_failures"] >= 1 and "inside rock" in summary["outcome"]
    # The CLI flies it too: no traceback, exit code 1, the outcome in the summary.
    result = cli("fly", tmp_path / "impossible.toml", "--model", "control", "--out", tmp_path / "out")
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert "inside rock" in result.stdout


# -- MBPC --------------------------------------------------------------------------------------------
def test_mbpc_climb_resolves_every_tick():
    mission = missions.load("i-a")  # Fig. 4.1
    summary, log = fly(mission, controller="mbpc", model="control")
    ticks = summary["replan_log"]
    assert summary["reached_goal"] and summary["controller"] == "mbpc"
    times = np.array([r["t_s"] for r in ticks])
    assert np.allclose(np.diff(times), 0.1) and times[0] == pytest.approx(0.1)
    assert times[-1] <= mission.duration_s - 0.5 + 1e-9  # section 4.1.3: T < 0.5 s flies the last plan
    early = [r for r in ticks if r["t_s"] <= 3.0 + 1e-9]  # short horizons often fail (section 4.1.3)
    assert sum(r["success"] for r in early) >= 0.8 * len(early)


def test_mbpc_is_deterministic_and_its_budget_discards_long_solves(tmp_path):
    mission = _write(tmp_path, "short-climb", """
        description = "climb 2 m in 4 s"
        kind = "trajectory"
        duration_s = 4.0
        [goal]
        position = [0.0, 0.0, -2.0]
        [wind]
        constant = [0.1, 0.0, 0.0]
        """)
    # Arriving at the mission's end (no reserve), the last ticks of this short climb are hard
    # enough to overrun the budgets; the reserve of MBPC's first plan (tests/test_mbpc_missions.py) spares them.
    for online in (OnlineConfig(budget_evaluations=4, arrival_reserve=0.0),
                   OnlineConfig(rti=False, budget_evaluations=24, arrival_reserve=0.0)):
        budget = online.budget_evaluations  # RTI ticks take 1 + steps + refinements, SNOPT's dozens
        summary, log = fly(mission, controller="mbpc", model="control", online=online)
        again, log2 = fly(mission, controller="mbpc", model="control", online=online)
        assert np.array_equal(log["x"], log2["x"])
        assert [r["outcome"] for r in summary["replan_log"]] == [r["outcome"] for r in again["replan_log"]]
        overruns = [r for r in summary["replan_log"] if r["outcome"].startswith("overrun")]
        assert overruns and all(r["evaluations"] > budget for r in overruns)
        assert all(r["evaluations"] <= budget for r in summary["replan_log"] if r["success"])
        assert summary["reached_goal"]


def test_mbpc_falls_back_to_the_last_feasible_reference(tmp_path):
    mission = _write(tmp_path, "mbpc-fallback", """
        description = "climb 3 m in 6 s; at 2 s the target moves into a rock"
        kind = "retarget"
        duration_s = 6.0
        [goal]
        position = [0.0, 0.0, -3.0]
        [[obstacles]]
        kind = "sphere"
        name = "rock"
        centre = [4.0, 0.0, -3.0]
        radius = 1.0
        [[events]]
        t_s = 2.0
        kind = "target-moves"
        position = [4.0, 0.0, -3.0]
        """)
    summary, log = fly(mission, controller="mbpc", model="control")
    after = [r for r in summary["replan_log"] if r["t_s"] > 2.0 + 1e-9]  # the tick at 2 s still saw the old goal
    assert after and not any(r["success"] for r in after)  # the new goal lies inside the rock
    assert all(r["outcome"] == "kept reference" and "inside rock" in r["message"] for r in after)
    # The flight went on along the last feasible plan, to the old target.
    assert np.linalg.norm(log["x"][-1, :3] - (0.0, 0.0, -3.0)) < 0.25
    assert not summary["collided"]


def test_modelled_latency_delays_the_switch_over():
    summary, log = _flight("iv", online=OnlineConfig(latency_s=0.3))
    record = summary["replan_log"][0]
    assert record["ready_s"] == pytest.approx(record["t_s"] + 0.3)
    new = log.history.flown[1]
    assert new.start_time == pytest.approx(record["t_s"]) and new.took_over == pytest.approx(record["ready_s"])
    assert summary["reached_goal"] and not summary["collided"]


def test_an_immediate_threat_hovers_while_the_new_plan_is_computed(tmp_path):
    course = """
        description = "to (8,0,0) in 12 s; at 4 s a sphere is seen just ahead"
        kind = "trajectory"
        duration_s = 12.0
        [goal]
        position = [8.0, 0.0, 0.0]
        """
    first = FlightPlanner(_write(tmp_path, "course", course)).plan()  # the sphere is not known before 4 s
    ahead = float(first.reference.states_inputs([5.5])[0][0, 0])  # where the plan is 1.5 s after the event
    mission = _write(tmp_path, "threat", course + f"""
        [[obstacles]]
        kind = "sphere"
        name = "ahead"
        centre = [{ahead + 0.4:.3f}, 0.0, 0.0]
        radius = 0.4
        appears_at_s = 4.0
        [[events]]
        t_s = 4.0
        kind = "obstacle-appears"
        obstacle = "ahead"
        """)
    online = OnlineConfig(latency_s=0.5, switch=SwitchConfig(threat_horizon_s=2.0))
    summary, log = fly(mission, model="control", online=online)
    first, second = summary["replan_log"][:2]
    assert first["t_s"] == pytest.approx(4.05) and first["reason"] == "infeasible"
    assert first["outcome"] == "hover"  # the vehicle cannot fly on while the new plan is computed
    assert second["reason"] == "holding" and second["outcome"] == "new reference (after latency)"
    first_plan, hover, new = log.history.flown[:3]
    assert hover.plan is None and hover.start_time == pytest.approx(4.05)
    assert new.took_over == pytest.approx(second["ready_s"])
    at = np.searchsorted(log.t, 4.3)
    assert np.allclose(log["x_ref"][at, :3], hover.hover[:3])  # holding, not flying into the sphere
    assert not summary["collided"] and summary["reached_goal"]
