"""Issue 20 "Bad input" and issue 24 "The interpreter must survive": wrong shapes, types and values
given to the public constructors and options fail at the call with one ``ValueError`` line naming
the argument, never later inside Drake. The reproductions that used to hang or end the process
run in a subprocess with a timeout, so a regression cannot take the test runner with it."""

import subprocess
import sys
import textwrap
from dataclasses import replace

import numpy as np
import pytest

from quad_drake.dynamics.compiled import CompiledFullModel, CompiledMixer
from quad_drake.dynamics.control_model import ControlModel
from quad_drake.dynamics.full_model import FullModel
from quad_drake.dynamics.mixer import Mixer
from quad_drake.planning.direct.planner import DirectOptions
from quad_drake.planning.output_space import PlannerOptions
from quad_drake.systems.lqr import LqrTracker, lqr_gain
from quad_drake.vehicle import DRAGANFLYER_V, ControlLimits

TIMEOUT_S = 90


def survive(code: str) -> str:
    """Run ``code`` in a fresh interpreter; it must end by itself, within the timeout, with exit
    status 0 (not killed by Drake). Returns its stdout."""
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=TIMEOUT_S, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def one_line_value_error(call, *names):
    with pytest.raises(ValueError) as caught:
        call()
    message = str(caught.value)
    assert "\n" not in message and all(name in message for name in names), message
    return message


@pytest.mark.parametrize("change, names", [
    (dict(mass="heavy"), ("mass", "number")),
    (dict(mass=-0.4), ("mass",)),
    (dict(mass=0.0), ("mass",)),
    (dict(mass=float("nan")), ("mass", "finite")),
    (dict(inertia=(0.0, 0.0, 0.0)), ("inertia[0]",)),
    (dict(inertia=(1e-3, 1e-3)), ("inertia", "3 numbers")),
    (dict(inertia="big"), ("inertia",)),
    (dict(arm_length=float("inf")), ("arm_length",)),
    (dict(thrust_per_volt_sq=None), ("thrust_per_volt_sq",)),
    (dict(blades=True), ("blades",)),
    (dict(limits="none"), ("limits",)),
])
def test_a_vehicle_is_validated_at_construction(change, names):
    one_line_value_error(lambda: replace(DRAGANFLYER_V, **change), *names)


def test_control_limits_are_validated_at_construction():
    one_line_value_error(lambda: ControlLimits(u1_min=5.0, u1_max=1.0), "u1_min", "u1_max")
    one_line_value_error(lambda: ControlLimits(speed_max=-1.0), "speed_max")


@pytest.mark.parametrize("system", [ControlModel, FullModel, Mixer, CompiledFullModel, CompiledMixer])
def test_the_vehicle_systems_refuse_what_is_not_a_vehicle(system):
    one_line_value_error(lambda: system("draganflyer-v"), "vehicle")
    one_line_value_error(lambda: system(vehicle=0.44), "vehicle")


@pytest.mark.parametrize("plant", [ControlModel, FullModel, CompiledFullModel])
@pytest.mark.parametrize("x, names", [(np.zeros(3), ("x", "12 numbers")), ([np.nan] * 12, ("x[0]", "finite")),
                                      ("hover", ("x",))])
def test_set_state_refuses_a_wrong_state(plant, x, names):
    system = plant()
    one_line_value_error(lambda: system.set_state(system.CreateDefaultContext(), x), *names)


@pytest.mark.parametrize("K", [np.zeros(3), np.zeros((12, 4)), "K", np.full((4, 12), np.nan)])
def test_an_lqr_gain_of_the_wrong_shape_or_type_is_refused(K):
    one_line_value_error(lambda: LqrTracker(K), "K")


@pytest.mark.parametrize("options, field", [
    (lambda: PlannerOptions(margin=float("nan")), "margin"),
    (lambda: PlannerOptions(margin="small"), "margin"),
    (lambda: PlannerOptions(weights=(1.0, 1.0)), "weights"),
    (lambda: PlannerOptions(obstacle_margin=-1.0), "obstacle_margin"),
    (lambda: PlannerOptions(nodes=12.5), "nodes"),
    (lambda: PlannerOptions(speed_smoothing=0.0), "speed_smoothing"),
    (lambda: PlannerOptions(terminal_rest="yes"), "terminal_rest"),
    (lambda: DirectOptions(margin=float("nan")), "margin"),
    (lambda: DirectOptions(rest_speed=float("inf")), "rest_speed"),
    (lambda: DirectOptions(speed_weights=(1.0, "a", 1.0)), "speed_weights[1]"),
    (lambda: DirectOptions(max_iterations=0), "max_iterations"),
])
def test_planner_options_are_validated_at_construction(options, field):
    one_line_value_error(options, field)


def test_a_nan_planner_margin_no_longer_ends_the_interpreter():
    out = survive("""
        from quad_drake import OutputSpacePlanner, PlannerOptions, PlanningProblem, load_mission
        problem = PlanningProblem.from_mission(load_mission("ii-b"))
        try:
            OutputSpacePlanner(problem, PlannerOptions(margin=float("nan"))).solve()
        except ValueError as err:
            print("refused:", err)
    """)
    assert "refused: margin must be a finite number" in out


@pytest.mark.parametrize("build", [
    "replace(DRAGANFLYER_V, mass=0.0)", "replace(DRAGANFLYER_V, mass=float('nan'))",
    "replace(DRAGANFLYER_V, inertia=(0.0, 0.0, 0.0))",
])
def test_a_full_model_of_a_bad_vehicle_is_refused_before_it_can_hang(build):
    out = survive(f"""
        from dataclasses import replace
        from quad_drake.dynamics.full_model import FullModel
        from quad_drake.vehicle import DRAGANFLYER_V
        try:
            FullModel({build})
        except ValueError as err:
            print("refused:", err)
    """)
    assert out.startswith("refused:")


@pytest.mark.parametrize("form", ["FullModel", "ControlModel"])
@pytest.mark.parametrize("what", ["state", "inputs"])
def test_nan_state_or_inputs_end_a_simulation_with_a_value_error(form, what):
    inputs = "[float('nan')] * 4" if what == "inputs" else "[6.0] * 4"
    state = "[float('nan')] * 12" if what == "state" else "[0.0] * 12"
    port = "voltages" if form == "FullModel" else "u"
    out = survive(f"""
        from pydrake.systems.analysis import Simulator
        from quad_drake.dynamics import {form}
        plant = {form}()
        context = plant.CreateDefaultContext()
        try:
            plant.set_state(context, {state})
            plant.GetInputPort("{port}").FixValue(context, {inputs})
            plant.GetInputPort("wind").FixValue(context, [0.0] * 3)
            Simulator(plant, context).AdvanceTo(1.0)
        except ValueError as err:
            print("refused:", err)
    """)
    assert out.startswith("refused:") and ("finite" in out)


def test_a_ring_flight_sweep_with_a_zero_control_period_gives_an_error_row():
    out = survive("""
        from quad_drake.analysis.sweep import run_sweep
        table = run_sweep([{"run": 0, "theta0_rad": 0.1, "phi0_rad": 0.0, "control_period_s": 0.0}],
                          workers=1, progress=False, function="quad_drake.analysis.ring_check:ring_flight")
        print(bool(table["ok"][0]), table["error"][0])
    """)
    assert out.startswith("False") and "control_period_s" in out


def test_a_sweep_refuses_a_negative_true_mass():
    from quad_drake.analysis.sweep_flight import sweep_flight

    one_line_value_error(lambda: sweep_flight("step-north", mass_kg=-0.4), "mass")


def test_positional_arguments_work():
    from quad_drake.vehicle import XPRO

    assert FullModel(XPRO).vehicle is XPRO and Mixer(XPRO).vehicle is XPRO and ControlModel(XPRO).vehicle is XPRO
    K = lqr_gain(XPRO)
    np.testing.assert_array_equal(LqrTracker(K).K, K)
    np.testing.assert_array_equal(LqrTracker(K).ToAutoDiffXd().K, K)  # scalar conversion keeps it
