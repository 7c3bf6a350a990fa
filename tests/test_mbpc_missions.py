"""MBPC and the combined controller on the thesis's missions (issue 21 item 3): a re-plan's warm
start is the plan being flown, MBPC's first plan arrives with a reserve that its ticks keep, and
(slow) the shaft missions flown to the goal without a collision."""

from __future__ import annotations

import numpy as np
import pytest

from quad_drake import missions
from quad_drake.flight import fly
from quad_drake.online.config import OnlineConfig
from quad_drake.online.planners import FlightPlanner, mbpc_planner
from quad_drake.online.world import Environment, world_at
from quad_drake.planning.bases import refit


@pytest.fixture(scope="module")
def shaft():
    mission = missions.load("iii-a")
    world = Environment(mission).initial_world(mission.start.state()[:3])
    planner = FlightPlanner(mission)
    return mission, world, planner, planner.plan(world)


def test_a_warm_start_that_keeps_its_margin_is_the_plan_itself(shaft):
    """iii-a's plan keeps exactly its 0.25 m from the ground and the rim: re-posed from its own
    state, the warm start is its tail, not a path "pushed" to 0.30 m and refitted by positions
    (which broke its start and terminal rows by up to 0.3 m and 125 in the terminal rows' units)."""
    mission, world, planner, first = shaft
    assert first.feasible
    inner = planner.planner(world, in_flight=True).planner  # the OutputSpacePlanner under RTI
    for t in (2.0, 8.0, 13.0):
        state = first.reference.states_inputs([t])[0][0]
        guess = inner.restart(state, t, first)
        tail = refit(inner.basis, first.reference.coefficients, first.reference.duration, t,
                     mission.duration_s - t)
        assert np.allclose(np.ravel(guess), np.ravel(tail), atol=1e-9), t


def test_a_path_through_a_new_obstacle_is_still_pushed_clear():
    mission = missions.load("iv")  # the second sphere, seen at 5 s, lies on the first plan's path
    planner = FlightPlanner(mission)
    first = planner.plan(Environment(mission).initial_world(mission.start.state()[:3]))
    seen = world_at(mission, 5.0)
    inner = planner.planner(seen, in_flight=True).planner
    state = first.reference.states_inputs([5.0])[0][0]
    guess = inner.restart(state, 5.0, first)
    tail = refit(inner.basis, first.reference.coefficients, first.reference.duration, 5.0, mission.duration_s - 5.0)
    assert not np.allclose(np.ravel(guess), np.ravel(tail))
    path = inner.reference_of(np.ravel(guess)).states_inputs(np.linspace(0.0, mission.duration_s - 5.0, 200))[0][:, :3]
    assert min(float(o.clearance(path).min()) for o in inner.problem.obstacles) > 0.0


def test_mbpc_first_plan_arrives_with_the_reserve_and_the_combined_controllers_does_not(shaft):
    mission, world, _, first = shaft
    assert first.reference.duration == pytest.approx(mission.duration_s)
    mbpc = mbpc_planner(mission).plan(world)
    assert mbpc.feasible
    assert mbpc.reference.duration == pytest.approx((1.0 - OnlineConfig.arrival_reserve) * mission.duration_s)
    with pytest.raises(ValueError, match="arrival reserve"):
        OnlineConfig(arrival_reserve=1.0)


def test_mbpc_ticks_arrive_when_the_first_plan_does():
    mission = missions.load("i-a")
    summary, _ = fly(mission, controller="mbpc", model="control")
    arrival = (1.0 - OnlineConfig.arrival_reserve) * mission.duration_s
    ticks = summary["replan_log"]
    for r in ticks:  # "x.x s horizon": to the first plan's arrival, not the mission's end
        assert float(r["detail"].split()[0]) == pytest.approx(arrival - r["t_s"], abs=0.051)
    assert ticks[-1]["t_s"] <= arrival - 0.5 + 1e-9
    assert summary["reached_goal"]


@pytest.mark.slow
@pytest.mark.parametrize("mission_id", ["iii-a", "vi"])
def test_mbpc_flies_the_shaft_missions_to_the_goal(mission_id):
    summary, _ = fly(missions.load(mission_id), controller="mbpc")
    assert summary["reached_goal"], summary["outcome"]
    assert not summary["collided"]


@pytest.mark.slow
def test_the_combined_controller_flies_iii_a_clear_of_the_rim_and_short():
    mission = missions.load("iii-a")
    combined, log = fly(mission, controller="combined")
    lqr, lqr_log = fly(mission, controller="lqr")

    def length(x):
        return float(np.linalg.norm(np.diff(x[:, :3], axis=0), axis=1).sum())

    assert combined["reached_goal"] and not combined["collided"]
    assert length(log["x"]) <= 1.3 * length(lqr_log["x"])
