"""Issue 13's flown-swarm targets (thesis chapter 6, Fig. 6.7).

* ``rendezvous_case1``: test case 1 (Table 6.1) flown end to end by ``fly_rendezvous`` — five
  full-model vehicles, each the combined controller with the direct consequence measurement,
  5 steps, 50 s simulated, the default law (exact centre, Ando's constraint): ≤ 10 s wall. Its
  ratio to ``sim_drake_cpp_15s`` is reported beside it.
* ``swarm_scaling_5`` / ``_10`` / ``_20`` / ``_50``: the swarm diagram of N vehicles (on a lattice 8 m apart,
  one connected group) flying one 10 s step: the cost per vehicle (``per_vehicle_s``) must not
  grow with N — at most 1.25× the 5-vehicle swarm's for 10, 20 and 50 (issue 21) — so the swarm's cost grows at
  most linearly with its size.
"""

import itertools

import numpy as np

from quad_drake import missions
from quad_drake.benchmarks import benchmark, relative_to
from quad_drake.diagrams.swarm import build_swarm_diagram
from quad_drake.flight import lqr_config
from quad_drake.online.planners import FLIGHT_DIRECT_PLAN
from quad_drake.rendezvous import CircumcenterLaw
from quad_drake.rendezvous_flight import fly_rendezvous
from quad_drake.simulation import flight_simulator

CASE_1 = missions.load("rendezvous-1")
SCALING = (5, 10, 20, 50)
PER_VEHICLE_GROWTH = 1.25
LATTICE_M = 8.0


def lattice(n: int) -> np.ndarray:
    """``n`` points of a cubic lattice ``LATTICE_M`` apart, filled shell by shell from a corner."""
    side = int(np.ceil(n ** (1 / 3)))
    points = sorted(itertools.product(range(side), repeat=3), key=lambda p: (max(p), p))
    return LATTICE_M * np.array(points[:n], dtype=float)


def _case_1_check(results):
    median = results["rendezvous_case1"]["median_s"]
    return {"realtime_factor": CASE_1.duration_s / median}, median <= 10.0


@benchmark("rendezvous_case1", repeats=3, warmup=False, target="≤ 10 s",
           check=relative_to("sim_drake_cpp_15s", "rendezvous_case1", _case_1_check))
def _rendezvous_case1(_):
    fly_rendezvous(CASE_1)


def swarm_setup(n: int):
    def setup():
        law = CircumcenterLaw()
        swarm = build_swarm_diagram(lqr_config(CASE_1), law, lattice(n), 1, FLIGHT_DIRECT_PLAN,
                                    CASE_1.planner.arrival_s, CASE_1.planner.w)
        return swarm

    return setup


def _fly_one_step(swarm):
    simulator = flight_simulator(swarm, None)
    simulator.Initialize()
    simulator.AdvanceTo(swarm.law.step_s)


def scaling_check(n: int):
    name = f"swarm_scaling_{n}"

    def check(results):
        per_vehicle = results[name]["median_s"] / n
        extra = {"per_vehicle_s": per_vehicle}
        if n == SCALING[0]:
            return extra, None
        growth = per_vehicle / (results[f"swarm_scaling_{SCALING[0]}"]["median_s"] / SCALING[0])
        return {**extra, f"per_vehicle_over_{SCALING[0]}": growth}, growth <= PER_VEHICLE_GROWTH

    check.needs = () if n == SCALING[0] else (f"swarm_scaling_{SCALING[0]}",)
    return check


for _n in SCALING:
    benchmark(f"swarm_scaling_{_n}", setup=swarm_setup(_n), repeats=5,
              target="reference" if _n == SCALING[0] else f"per vehicle ≤ {PER_VEHICLE_GROWTH}× the 5-vehicle swarm's",
              check=scaling_check(_n))(_fly_one_step)
