"""The on-line layer's targets (thesis sections 4.1, 4.3).

* ``fly_combined_iv``: the combined controller flying mission iv on the full model (first plan
  and diagram built in setup, not timed; the in-flight re-plan after the second sphere's
  detection is timed): ≥ 10× real time. Also its ratio to ``sim_drake_cpp_15s``.
* ``fly_mbpc_ii_a`` / ``fly_mbpc_ii_a_snopt``: a closed-loop MBPC flight of mission ii-a (10 Hz
  re-solves, full model; real-time iteration ticks, the default / SNOPT ticks): ≥ 20× real time
  (issue 21) / less wall time than the flight lasts. One run each (the SNOPT flight is long).
* ``replan_latency_iv``: the detection of iv's second sphere to the new reference — building the
  planner of the new world and re-planning from the reference's state one control period after
  the event, as the trajectory generator does (real-time iteration, SNOPT as its fallback):
  median ≤ 1.5× ``snopt_floor`` (issue 21). ``replan_latency_iv_snopt``: the same by SNOPT,
  beside it (≤ 5×).
"""

from quad_drake import missions
from quad_drake.benchmarks import SNOPT_FLOOR, benchmark, relative_to
from quad_drake.diagrams.combined import build_combined_diagram
from quad_drake.diagrams.mbpc import build_mbpc_diagram
from quad_drake.flight import lqr_config
from quad_drake.online.config import OnlineConfig
from quad_drake.online.planners import FlightPlanner, mbpc_planner
from quad_drake.online.world import world_at
from quad_drake.simulation import simulate

IV = missions.load("iv")
II_A = missions.load("ii-a")
DETECTED_AT_S = 5.05
"""iv's second sphere appears at 5 s; the generator acts on it at its next update."""
_first = {}


def _first_plan(mission):
    if mission.id not in _first:  # the same every run: plan once
        _first[mission.id] = FlightPlanner(mission).plan(world_at(mission, 0.0))
    return _first[mission.id]


def combined_setup():
    first = _first_plan(IV)
    config = lqr_config(IV, reference=first.reference)
    return build_combined_diagram(config, IV, FlightPlanner(IV), first, world_at(IV, 0.0))


def realtime(name, mission, at_least):
    def check(results):
        factor = mission.duration_s / results[name]["median_s"]
        extra = {"realtime_factor": factor}
        if "sim_drake_cpp_15s" in results:
            extra["over_sim_drake_cpp_15s"] = results[name]["median_s"] / results["sim_drake_cpp_15s"]["median_s"]
        return extra, factor >= at_least

    check.needs = ("sim_drake_cpp_15s",)
    return check


@benchmark("fly_combined_iv", setup=combined_setup, repeats=3, target="≥ 10× real time",
           check=realtime("fly_combined_iv", IV, 10.0))
def _fly_combined(built):
    simulate(built, IV.start.state(), IV.duration_s)


def mbpc_setup(rti: bool):
    def setup():
        first = _first_plan(II_A)
        online = OnlineConfig(rti=rti)
        planner = mbpc_planner(II_A, tick_iterations=online.tick_iterations, rti=rti)
        config = lqr_config(II_A, reference=first.reference)
        return build_mbpc_diagram(config, II_A, planner, first, world_at(II_A, 0.0), online)

    return setup


def _fly_mbpc(built):
    simulate(built, II_A.start.state(), II_A.duration_s)


for _name, _rti, _factor in (("fly_mbpc_ii_a", True, 20.0), ("fly_mbpc_ii_a_snopt", False, 1.0)):
    benchmark(_name, setup=mbpc_setup(_rti), repeats=1, warmup=False, target=f"≥ {_factor:g}× real time",
              check=realtime(_name, II_A, _factor))(_fly_mbpc)


def latency_setup(rti: bool):
    def setup():
        first = _first_plan(IV)
        return FlightPlanner(IV, rti=rti), world_at(IV, DETECTED_AT_S), first

    return setup


LATENCY_FACTOR = {"replan_latency_iv": 1.5, "replan_latency_iv_snopt": 5.0}
"""The detection-to-reference targets, in ``snopt_floor`` solves (issue 21's; SNOPT's issue 10's)."""


def latency_check(name):
    def check(results):
        ratio = results[name]["median_s"] / results[name][f"{SNOPT_FLOOR}_alongside_s"]
        return {}, ratio <= LATENCY_FACTOR[name]

    return check


def _latency(state):
    planner, world, first = state
    result = planner.replan(world, DETECTED_AT_S, first, warm=False)
    assert result.feasible


for _name, _rti in (("replan_latency_iv", True), ("replan_latency_iv_snopt", False)):
    benchmark(_name, setup=latency_setup(_rti), repeats=9, target=f"≤ {LATENCY_FACTOR[_name]:g}× snopt_floor",
              check=relative_to(SNOPT_FLOOR, _name, latency_check(_name)))(_latency)
