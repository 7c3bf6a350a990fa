"""15 s of LQR regulation against Drake's C++ quadrotor (issues 2 and 12).

* ``sim_full_lqr_15s``: full model + mixer + wind (constant + gusts) + 0.1 s delay + sensors, in
  the compiled form (the default): target ≤ 15× ``sim_drake_cpp_15s`` in the same run; peak RSS of
  one flight in a fresh process < 300 MB. Its figures say where the flight's time goes
  (:func:`quad_drake.timing.flight_breakdown`).
* ``sim_control_lqr_15s``: the same with the control model, target ≤ 8× the baseline.
* ``sim_full_lqr_15s_python`` / ``sim_control_lqr_15s_python``: the same flights in the readable
  Python form, reported beside (no target).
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
from quad_drake.timing import flight_breakdown, format_breakdown

DURATION = 15.0
X0 = np.array([1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0])
WIND = WindConfig(constant=(0.1, 0.1, 0.1), gust_variance=(0.01, 0.01, 0.01))


def regulation(model, form="compiled"):
    config = LqrConfig(model=model, weights="identity", wind=WIND, seed=1, form=form)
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


def ratio_check(name, ratio_limit=None, memory=None, model=None):
    def check(results):
        median = results[name]["median_s"]
        ratio = median / results["sim_drake_cpp_15s"]["median_s"]
        extra = {"ratio_to_drake_cpp": ratio, "realtime_factor": DURATION / median}
        met = None if ratio_limit is None else ratio <= ratio_limit
        if memory:
            extra["peak_rss_mb"] = peak_rss_mb(memory)
            met = met and extra["peak_rss_mb"] < 300
        if model:
            extra["where_the_time_goes"] = "\n" + format_breakdown(flight_breakdown(regulation(model)(), X0, DURATION))
        return extra, met

    check.needs = ("sim_drake_cpp_15s",)
    return check


def _fly(built):
    simulate(built, X0, DURATION)


benchmark("sim_full_lqr_15s", setup=regulation("full"), target="≤ 15× sim_drake_cpp_15s, < 300 MB",
          check=ratio_check("sim_full_lqr_15s", 15.0, memory="full", model="full"))(_fly)
benchmark("sim_control_lqr_15s", setup=regulation("control"), target="≤ 8× sim_drake_cpp_15s",
          check=ratio_check("sim_control_lqr_15s", 8.0, model="control"))(_fly)
benchmark("sim_full_lqr_15s_python", setup=regulation("full", "python"), target="(Python form, beside)",
          check=ratio_check("sim_full_lqr_15s_python"))(_fly)
benchmark("sim_control_lqr_15s_python", setup=regulation("control", "python"), target="(Python form, beside)",
          check=ratio_check("sim_control_lqr_15s_python"))(_fly)
