"""Issue 2's speed and memory targets: 15 s of LQR regulation, against Drake's C++ quadrotor.

* ``sim_full_lqr_15s``: full model + mixer + wind (constant + gusts) + 0.1 s delay + sensors,
  target ≥ 20× real time (≤ 0.75 s), peak RSS of one flight in a fresh process < 300 MB.
* ``sim_control_lqr_15s``: the same with the control model, target ≥ 100× (≤ 0.15 s).
* ``sim_drake_cpp_15s`` (baseline): Drake's C++ ``QuadrotorPlant`` with ``StabilizingLQRController``.
"""

import subprocess
import sys

import numpy as np
from pydrake.examples import QuadrotorPlant, StabilizingLQRController
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from quad_drake.benchmarks import benchmark
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.simulation import simulate
from quad_drake.systems.wind import WindConfig

DURATION = 15.0
X0 = np.array([1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0])
WIND = WindConfig(constant=(0.1, 0.1, 0.1), gust_variance=(0.01, 0.01, 0.01))


def regulation(model):
    config = LqrConfig(model=model, weights="identity", wind=WIND, seed=1)
    return lambda: build_lqr_diagram(config)


def drake_cpp_quadrotor():
    builder = DiagramBuilder()
    plant = builder.AddSystem(QuadrotorPlant())
    controller = builder.AddSystem(StabilizingLQRController(plant, [0.0, 0.0, 1.0]))
    builder.Connect(plant.get_output_port(0), controller.get_input_port(0))
    builder.Connect(controller.get_output_port(0), plant.get_input_port(0))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(X0)
    return simulator


@benchmark("sim_drake_cpp_15s", setup=drake_cpp_quadrotor, target="baseline")
def _drake_cpp(simulator):
    simulator.AdvanceTo(DURATION)


def peak_rss_mb(model) -> float:
    # VmHWM is this process image's own peak (ru_maxrss would include the forking parent's).
    code = (
        "from benchmarks_flight import fly_once; fly_once(%r);"
        "print([int(l.split()[1]) for l in open('/proc/self/status') if l.startswith('VmHWM')][0] / 1024)"
        % model
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=__file__.rsplit("/", 1)[0])
    return float(out.stdout.strip().splitlines()[-1])


def ratio_check(name, wall_limit, memory=None):
    def check(results):
        median = results[name]["median_s"]
        extra = {
            "realtime_factor": DURATION / median,
            "ratio_to_drake_cpp": median / results["sim_drake_cpp_15s"]["median_s"],
        }
        met = median <= wall_limit
        if memory:
            extra["peak_rss_mb"] = peak_rss_mb(memory)
            met = met and extra["peak_rss_mb"] < 300
        return extra, met

    check.needs = ("sim_drake_cpp_15s",)
    return check


@benchmark("sim_full_lqr_15s", setup=regulation("full"), target="≤ 0.75 s (≥ 20× RT), < 300 MB",
           check=ratio_check("sim_full_lqr_15s", 0.75, memory="full"))
def _full(built):
    simulate(built, X0, DURATION)


@benchmark("sim_control_lqr_15s", setup=regulation("control"), target="≤ 0.15 s (≥ 100× RT)",
           check=ratio_check("sim_control_lqr_15s", 0.15))
def _control(built):
    simulate(built, X0, DURATION)
