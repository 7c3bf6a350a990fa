"""Every System keeps its state in the Context, and every random draw comes from it
(docs/architecture.md, "State in the Context"; issue 20).

For every diagram builder (LQR tracking, regulation, MBPC, combined, swarm; control and full
model; compiled and Python forms; LQR, MBPC and combined also flown on the sensors' estimate) on mission iv (a sphere detected at 5 s: the combined
controller re-plans at 5.05 s, MBPC's world changes under its ticks):

* two simulations of one built diagram are bit-identical;
* two Contexts of it advanced in interleaved steps (A to t1, B to t1, A to t2, ...) give the
  logs of one advanced alone through the same stops (a stop is an integration step boundary);
* ``SetRandomContext`` with another seed is another realisation, with the same seed the same one.
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest

from quad_drake import missions
from quad_drake.diagrams.combined import build_combined_diagram
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.diagrams.mbpc import build_mbpc_diagram
from quad_drake.diagrams.swarm import build_swarm_diagram
from quad_drake.flight import FlightOverrides, lqr_config
from quad_drake.online.config import OnlineConfig
from quad_drake.online.planners import FLIGHT_DIRECT_PLAN, FlightPlanner, mbpc_planner
from quad_drake.online.world import Environment
from quad_drake.rendezvous_flight import rendezvous_law
from quad_drake.simulation import flight_log, flight_simulator, simulate
from quad_drake.systems.wind import WindConfig

MISSION = "iv"
END_S = 5.4
"""Past the re-plan at 5.05 s."""
STOPS_S = (0.7, 2.0, 5.1, END_S)
"""Where the interleaved simulators take turns (one just after the re-plan)."""
SWARM_S = 2.0
MODELS_FORMS = [(model, form) for model in ("control", "full") for form in ("compiled", "python")]
BUILDERS = ["lqr", "regulation", "mbpc", "combined"]
SENSOR_CASES = [("lqr", "full", "compiled"), ("mbpc", "control", "compiled"), ("combined", "full", "compiled")]
"""The loops flown on the sensors' estimate (``feedback="sensors"``): every builder, both models (the chain
of :func:`~quad_drake.diagrams.estimation.add_estimation` is the same Python systems in either form)."""


@lru_cache(maxsize=None)
def _mission():
    mission = missions.load(MISSION)
    start = mission.start.state()
    world = Environment(mission).initial_world(start[:3])
    planners = {"combined": FlightPlanner(mission), "mbpc": mbpc_planner(mission)}
    firsts = {name: planner.plan(world) for name, planner in planners.items()}
    return mission, start, world, planners, firsts


@lru_cache(maxsize=None)
def built(kind: str, model: str, form: str, feedback: str = "truth"):
    """One diagram of each builder (built once: the point is to reuse it)."""
    mission, start, world, planners, firsts = _mission()
    if kind == "regulation":  # section 4.2.3's set-points, with gusts, the Bluetooth link and sensors
        config = LqrConfig(model=model, form=form, weights="identity", link="bluetooth", seed=3,
                           wind=WindConfig(constant=(0.1, 0.0, 0.0), gust_variance=(0.01, 0.01, 0.01)),
                           setpoints=((0.0, tuple(start)), (1.0, tuple(start + np.r_[1.0, np.zeros(11)]))))
        return build_lqr_diagram(config)
    first = firsts["mbpc" if kind == "mbpc" else "combined"]
    config = lqr_config(mission, model, 3, first.reference, FlightOverrides(form=form, feedback=feedback))
    if kind == "lqr":
        return build_lqr_diagram(config)
    build = build_mbpc_diagram if kind == "mbpc" else build_combined_diagram
    return build(config, mission, planners[kind], first, world, OnlineConfig())


@lru_cache(maxsize=None)
def swarm(form: str):
    mission = missions.load("rendezvous-1")
    config = replace(lqr_config(mission, "full", 3), form=form)
    spec = mission.rendezvous
    return build_swarm_diagram(config, rendezvous_law(mission), np.array(spec.positions), 1, FLIGHT_DIRECT_PLAN,
                               mission.planner.arrival_s, mission.planner.w, spec.min_separation_m)


def record(history) -> list:
    """A generator's re-plans without their wall times."""
    return [{k: v for k, v in r.to_dict().items() if k != "solve_time_s"} for r in history.records]


def flown(diagram, context) -> dict:
    """Everything a flight leaves in ``context``: every logged signal and every re-plan."""
    if hasattr(diagram, "vehicles"):
        return {f"vehicle {i}": (v.loggers["x"].FindLog(context).data().copy(), record(v.history(context)))
                for i, v in enumerate(diagram.vehicles)}
    return flown_log(flight_log(diagram, context))


def flown_log(log) -> dict:
    out = {name: log[name] for name in log.signals}
    if log.history is not None:
        out["replans"] = record(log.history)
    return out


def solo(diagram, stops) -> dict:
    """One Context of ``diagram`` advanced alone to each of ``stops``."""
    simulator = flight_simulator(diagram, _mission()[1])
    simulator.Initialize()
    for t in stops:
        simulator.AdvanceTo(t)
    return flown(diagram, simulator.get_context())


def interleaved(diagram, stops) -> tuple[dict, dict]:
    """Two Contexts of ``diagram``, advanced in turns to each of ``stops``."""
    simulators = [flight_simulator(diagram, _mission()[1]) for _ in range(2)]
    for simulator in simulators:
        simulator.Initialize()
    for t in stops:
        for simulator in simulators:
            simulator.AdvanceTo(t)
    return tuple(flown(diagram, s.get_context()) for s in simulators)


def assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for name in a:
        if isinstance(a[name], tuple):
            assert np.array_equal(a[name][0], b[name][0]), name
            assert a[name][1] == b[name][1], name
        elif isinstance(a[name], list):
            assert a[name] == b[name], name
        else:
            assert np.array_equal(a[name], b[name]), name


@pytest.mark.parametrize("model, form", MODELS_FORMS)
@pytest.mark.parametrize("kind", BUILDERS)
def test_one_diagram_flies_the_same_flight_every_time_and_in_any_order(kind, model, form):
    diagram = built(kind, model, form)
    x0 = _mission()[1]
    once = simulate(diagram, x0, END_S)
    again = simulate(diagram, x0, END_S)
    assert_same(flown_log(once), flown_log(again))
    alone = solo(diagram, STOPS_S)
    for other in interleaved(diagram, STOPS_S):
        assert_same(alone, other)
    if kind == "combined":  # the flight did meet the event
        assert [r["reason"] for r in alone["replans"]][:1] == ["infeasible"]


@pytest.mark.parametrize("kind, model, form", SENSOR_CASES)
def test_a_loop_on_the_estimate_flies_the_same_flight_every_time_and_in_any_order(kind, model, form):
    """Sensors, links, position sensor and EKF keep every sample, buffer and draw in the Context."""
    diagram = built(kind, model, form, "sensors")
    x0 = _mission()[1]
    once = simulate(diagram, x0, END_S)
    assert_same(flown_log(once), flown_log(simulate(diagram, x0, END_S)))
    alone = solo(diagram, STOPS_S)
    for other in interleaved(diagram, STOPS_S):
        assert_same(alone, other)
    other_seed = simulate(diagram, x0, END_S, seed=4)
    for name in ("x_hat", "gyro"):
        assert not np.array_equal(once[name], other_seed[name]), name


@pytest.mark.parametrize("form", ["compiled", "python"])
def test_a_swarm_flies_the_same_flight_every_time_and_in_any_order(form):
    diagram = swarm(form)
    alone = solo(diagram, (SWARM_S,))
    assert_same(alone, solo(diagram, (SWARM_S,)))
    stops = (0.5, 1.0, SWARM_S)
    alone = solo(diagram, stops)
    for other in interleaved(diagram, stops):
        assert_same(alone, other)
    paths = [alone[name][0] for name in alone]
    assert not np.array_equal(paths[0][:3] - paths[0][:3, :1], paths[1][:3] - paths[1][:3, :1])


@pytest.mark.parametrize("form", ["compiled", "python"])
def test_set_random_context_draws_a_realisation_per_seed(form):
    """Gusts, the Bluetooth link's jitter, the sensors' noise and calibration all come from the
    Context: another seed is another flight of the same diagram, the same seed the same flight."""
    diagram = built("regulation", "full", form)
    x0 = _mission()[1]
    one, again, other = (simulate(diagram, x0, 2.0, seed=seed) for seed in (1, 1, 2))
    for name in ("x", "wind", "gyro", "accel", "altitude"):
        assert np.array_equal(one[name], again[name]), name
        assert not np.array_equal(one[name], other[name]), name
    # the seed of the configuration is the default realisation
    assert np.array_equal(simulate(diagram, x0, 2.0)["x"], simulate(diagram, x0, 2.0, seed=diagram.config.seed)["x"])
