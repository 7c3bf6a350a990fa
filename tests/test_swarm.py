"""The flown rendezvous of chapter 6 (Fig. 6.7): one Drake Diagram of five full-model vehicles,
each the combined controller with the direct consequence measurement."""

from functools import lru_cache

import numpy as np
import pytest

from quad_drake.diagrams.lqr_tracking import LqrConfig
from quad_drake.diagrams.swarm import build_swarm_diagram
from quad_drake.missions import load
from quad_drake.online.planners import FLIGHT_DIRECT_PLAN, UnsupportedMissionError
from quad_drake.online.generator import hover_at
from quad_drake.online.rendezvous import (
    COASTING,
    Neighbours,
    RendezvousSwitch,
    StepPlanner,
    direct_consequence,
    in_range,
    step_world,
)
from quad_drake.online.switch import SwitchConfig
from quad_drake.planning.problem import PlanFailedError
from quad_drake.rendezvous import CircumcenterLaw, kinematic_run
from quad_drake.rendezvous_flight import fly_rendezvous
from quad_drake.simulation import flight_simulator
from quad_drake.systems.noise import randomize
from quad_drake.systems.wind import WindConfig
from quad_drake.vehicle import DRAGANFLYER_V

TRACKING_TOLERANCE_M = 2 * SwitchConfig().drift_m
"""A vehicle more than ``drift_m`` (0.5 m) from its reference plans again from where it is, so
each flies within that of the path it was given and two vehicles may come that much closer each:
they keep 2 m apart less 1 m (docs/decisions.md; measured: 1.48 m at the closest)."""


@lru_cache(maxsize=None)
def flown(case: str, steps: int | None = None, collision_avoidance: bool = True, seed: int = 0):
    return fly_rendezvous(load(case), steps=steps, collision_avoidance=collision_avoidance, seed=seed)


def neighbours(own, others):
    others = np.array(others, dtype=float).reshape(-1, 3)
    return Neighbours(np.array(own, dtype=float), tuple(range(1, len(others) + 1)), others,
                      np.linalg.norm(others - own, axis=1))


def test_range_sensing_is_a_closed_ball():
    positions = np.array([[0.0, 0, 0], [20.0, 0, 0], [0, 20.0 + 1e-6, 0], [5.0, 5, 5]])
    seen = in_range(positions, 0, 20.0)
    assert seen.others == (1, 3)
    np.testing.assert_allclose(seen.positions, positions[[1, 3]])
    np.testing.assert_allclose(seen.distances, [20.0, np.sqrt(75.0)])
    middle = in_range(positions, 3, 20.0)  # the sensor's view leaves vehicle 3 out: numbers still match
    assert middle.others == (0, 1, 2)
    np.testing.assert_allclose(middle.positions, positions[:3])


def test_each_vehicle_moves_as_the_law_moves_the_swarm():
    positions = np.array(load("rendezvous-1").rendezvous.positions)
    for constraint in ("ando", "unconstrained"):
        law = CircumcenterLaw(constraint=constraint)
        moved = [law.move(p, in_range(positions, i, 20.0).positions) for i, p in enumerate(positions)]
        np.testing.assert_allclose(moved, law.step(positions), atol=1e-12)


def test_the_direct_consequence_measurement():
    path = np.linspace([0.0, 0, 0], [10.0, 0, 0], 101)
    # another vehicle 1.5 m beside the path ahead blocks it; 2.5 m beside does not
    assert direct_consequence(path, neighbours([0, 0, 0], [[6.0, 1.5, 0]]), 2.0) == (1, pytest.approx(1.5))
    assert direct_consequence(path, neighbours([0, 0, 0], [[6.0, 2.5, 0]]), 2.0) is None
    # a vehicle already 1 m away behind: the path leads away from it, so it is not in the way
    assert direct_consequence(path, neighbours([0, 0, 0], [[-1.0, 0, 0]]), 2.0) is None
    # the closest blocking vehicle is named
    blocked = direct_consequence(path, neighbours([0, 0, 0], [[8.0, 1.8, 0], [4.0, 0.5, 0]]), 2.0)
    assert blocked == (2, pytest.approx(0.5))


def test_a_hovering_vehicle_still_coasting_towards_another_hovers_again_instead_of_planning():
    switch = RendezvousSwitch(2.0, 0, 2, 20.0)
    world = step_world([10.0, 0.0, 0.0], 0, 0.0)
    hovering = hover_at([0.0, 0.0, 0.0], 1.0, world)
    beside = neighbours([0, 0, 0], [[2.5, 1.8, 0.0]])  # the first metre of the way passes it 2.3 m off
    x = np.zeros(12)
    x[3] = 2.0  # still flying at 2 m/s: over the threat horizon it would pass 1.9 m off
    decision = switch.decide_with(1.5, x, x, world, hovering, beside)
    assert decision.reason == COASTING and decision.threat and decision.other == 1
    x[3] = 0.0  # at rest: the way is clear, plan again
    assert switch.decide_with(1.5, x, x, world, hovering, beside).reason == "holding"


def test_a_coasting_vehicle_hovers_where_it_is_measured_without_planning():
    """The generator's side of the coasting rule, flown: the 10-vehicle lattice's first step (the
    `swarm_scaling_10` benchmark's) coasts; each coasting hover holds where the vehicle was
    measured at that decision, and no plan is made for it."""
    lattice = 8.0 * np.array([(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0), (0, 0, 1), (1, 0, 1), (0, 1, 1),
                              (1, 1, 1), (2, 0, 0), (2, 1, 0)], dtype=float)
    case = load("rendezvous-1")
    swarm = build_swarm_diagram(LqrConfig(), CircumcenterLaw(), lattice, 1, FLIGHT_DIRECT_PLAN,
                                case.planner.arrival_s, case.planner.w)
    simulator = flight_simulator(swarm, None)
    simulator.Initialize()
    simulator.AdvanceTo(swarm.law.step_s)
    context = simulator.get_context()
    coasted = 0
    for vehicle in swarm.vehicles:
        history, log = vehicle.history(context), vehicle.loggers["x"].FindLog(context)
        for record in history.records:
            if record.reason != COASTING:
                continue
            coasted += 1
            assert record.outcome == "hover" and record.evaluations == 0
            hover = next(active for active in history.flown if active.hover is not None and active.start_time == record.t_s)
            # the state the switch judged: the true one a measurement delay and a sample before
            measured = record.t_s - swarm.config.delay_s - swarm.config.control_period_s
            at = int(np.argmin(np.abs(log.sample_times() - measured)))
            np.testing.assert_allclose(hover.hover[:3], log.data()[:3, at], atol=1e-9)
            assert np.linalg.norm(log.data()[3:6, at]) > 0.5  # still flying: coasting
    assert coasted > 0


def test_a_step_is_planned_rest_to_rest_within_the_step():
    planner = StepPlanner(DRAGANFLYER_V, FLIGHT_DIRECT_PLAN, step_s=10.0, arrival_s=10.0, w=1.0)
    world = step_world([16.8, 10.0, 10.0], 0, 0.0)
    plan = planner.plan(world, np.array([10.0, 10.0, 10.0]))
    assert plan.feasible
    reference = plan.reference
    assert reference.duration == pytest.approx(10.0)
    x, _ = reference.states_inputs([0.0, reference.duration])
    np.testing.assert_allclose(x[0, :3], [10.0, 10.0, 10.0], atol=1e-9)
    np.testing.assert_allclose(x[1, :3], world.goal, atol=1e-6)
    np.testing.assert_allclose(x[:, 3:6], 0.0, atol=1e-6)  # at rest at both ends (eq. 6.1, 6.2)
    # a re-plan 9.5 s into step 1 cannot cover 15 m: refused at once, not handed to SNOPT
    late = step_world([25.0, 10.0, 10.0], 1, 10.0)
    with pytest.raises(PlanFailedError, match="needed for"):
        planner.replan(late, 19.5, measured=np.r_[10.0, 10.0, 10.0, np.zeros(9)])


def test_the_swarm_is_one_diagram_of_full_vehicles():
    mission = load("rendezvous-1")
    spec = mission.rendezvous
    gusty = LqrConfig(model="full", wind=WindConfig(gust_variance=(0.01, 0.01, 0.01)))
    swarm = build_swarm_diagram(gusty, CircumcenterLaw(), spec.positions, 2, FLIGHT_DIRECT_PLAN, 10.0, 1.0)
    names = [system.get_name() for system in swarm.diagram.GetSystems()]
    assert names.count("swarm_positions") == 1 and sum(n.startswith("vehicle_") for n in names) == 5
    inside = {s.get_name(): type(s).__name__ for s in swarm.vehicles[0].diagram.GetSystems()}
    assert inside["plant"] == "CompiledFullModel"
    for part in ("mission_planner", "update_switch", "trajectory_generator", "lqr", "wind"):
        assert part in inside
    context = swarm.diagram.CreateDefaultContext()
    randomize(swarm.diagram, context, 0)
    gusts = set()
    for vehicle in swarm.vehicles:  # every vehicle its own random stream, from the one generator
        wind = vehicle.diagram.GetSubsystemByName("wind")
        gusts.add(tuple(wind.GetOutputPort("wind").Eval(wind.GetMyContextFromRoot(context))))
    assert len(gusts) == 5


def test_every_vehicle_flies_in_its_own_gusts():
    spec = load("rendezvous-1").rendezvous
    gusty = LqrConfig(model="full", wind=WindConfig(constant=(0.3, 0.0, 0.0), gust_variance=(0.05, 0.05, 0.0)))
    swarm = build_swarm_diagram(gusty, CircumcenterLaw(), spec.positions, 1, FLIGHT_DIRECT_PLAN, 10.0, 1.0)
    simulator = flight_simulator(swarm, None)
    simulator.Initialize()
    simulator.AdvanceTo(1.0)
    context = simulator.get_context()
    winds = [v.diagram.GetSubsystemByName("wind").GetOutputPort("wind").Eval(
        v.diagram.GetSubsystemByName("wind").GetMyContextFromRoot(context)) for v in swarm.vehicles]
    assert len({tuple(np.round(w, 12)) for w in winds}) == 5  # five gust streams
    np.testing.assert_allclose(np.mean(winds, axis=0)[2], 0.0)  # no vertical gusts asked for


def test_a_mission_that_is_not_a_rendezvous_is_refused():
    with pytest.raises(UnsupportedMissionError, match="not a rendezvous"):
        fly_rendezvous(load("ii-b"))


@pytest.mark.parametrize("case", ["rendezvous-1", "rendezvous-2", "rendezvous-3"])
def test_the_test_cases_rendezvous_without_collision(case):
    run = flown(case)
    distance, t, i, j = run.min_separation()
    assert distance >= 2.0 - TRACKING_TOLERANCE_M, f"v{i + 1} and v{j + 1} {distance:.2f} m apart at {t:.2f} s"
    assert run.hover_events  # the direct consequence measurement acted
    assert not run.links_lost()  # Ando's constraint, flown
    d_t = run.total_distance()
    assert d_t[-1] < 0.5 * d_t[0]  # they converge (Fig. 6.9, 6.12, 6.16)
    assert np.all(np.isfinite(run.targets))
    assert run.steps == load(case).rendezvous.steps


def test_the_flown_first_step_follows_the_law():
    """Without collision avoidance every vehicle ends step 1 where the law sent it (Table 6.7 A)."""
    run = flown("rendezvous-3", steps=1, collision_avoidance=False)
    kinematic = kinematic_run(CircumcenterLaw(), load("rendezvous-3").rendezvous.positions, 1)
    np.testing.assert_allclose(run.targets[0], kinematic.targets[0], atol=1e-9)
    np.testing.assert_allclose(run.step_positions[1], kinematic.step_positions[1], atol=0.1)
    assert run.hover_events == ()


def test_a_flown_rendezvous_is_deterministic_per_seed():
    first = flown("rendezvous-3", steps=1, collision_avoidance=False)
    again = fly_rendezvous(load("rendezvous-3"), steps=1, collision_avoidance=False)
    np.testing.assert_array_equal(first.positions, again.positions)
