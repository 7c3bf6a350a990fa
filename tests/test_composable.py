"""Issue 20 item 4: the library composed by hand — the hover operating point of any vehicle system
or diagram, linearisation that refuses instead of ending the process, ``simulate`` on any Diagram,
one LQR weight default."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Linearize, LogVectorOutput

from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.dynamics import (
    ControlModel,
    FullModel,
    Mixer,
    NotAnEquilibriumError,
    hover_context,
    hover_linearization,
    linearize_system,
)
from quad_drake.dynamics.compiled import CompiledFullModel
from quad_drake.missions import ControlSpec
from quad_drake.simulation import simulate
from quad_drake.systems.lqr import lqr_gain
from quad_drake.vehicle import DRAGANFLYER_V, XPRO


def finite_difference_jacobians(system, context, step=1e-6):
    """A and B of ``system`` at ``context`` by central differences of its time derivatives."""
    x0 = context.get_continuous_state_vector().CopyToVector()
    port = system.get_input_port(0)
    u0 = port.Eval(context).copy()

    def f(x, u):
        c = context.Clone()
        c.SetContinuousState(x)
        port.FixValue(c, u)
        return system.EvalTimeDerivatives(c).CopyToVector()

    A = np.column_stack([(f(x0 + step * e, u0) - f(x0 - step * e, u0)) / (2 * step) for e in np.eye(len(x0))])
    B = np.column_stack([(f(x0, u0 + step * e) - f(x0, u0 - step * e)) / (2 * step) for e in np.eye(len(u0))])
    return A, B


@pytest.mark.parametrize("plant", [ControlModel(), FullModel(XPRO), FullModel(DRAGANFLYER_V)])
def test_linearize_at_hover_context_is_one_call_and_matches_finite_differences(plant):
    context = hover_context(plant, position=(1.0, -2.0, -3.0), yaw=0.3)
    lin = Linearize(plant, context, input_port_index=plant.get_input_port(0).get_index(),
                    output_port_index=plant.GetOutputPort("x").get_index())
    A, B = finite_difference_jacobians(plant, context)
    np.testing.assert_allclose(lin.A(), A, atol=1e-6)
    np.testing.assert_allclose(lin.B(), B, atol=1e-6)


def test_hover_context_of_the_full_model_flies_the_hover_voltages_of_its_context_vehicle():
    plant = FullModel(DRAGANFLYER_V)
    context = plant.CreateDefaultContext()
    plant.set_vehicle(context, XPRO)
    context = hover_context(plant, context=context)
    np.testing.assert_allclose(plant.GetInputPort("voltages").Eval(context), np.full(4, XPRO.hover_voltage))
    np.testing.assert_allclose(plant.EvalTimeDerivatives(context).CopyToVector(), 0.0, atol=1e-12)


def test_hover_context_of_the_mixer_and_of_a_compiled_plant():
    mixer = Mixer(XPRO)
    voltages = mixer.GetOutputPort("voltages").Eval(hover_context(mixer))
    np.testing.assert_allclose(voltages, np.full(4, XPRO.hover_voltage), rtol=1e-12)
    plant = CompiledFullModel(XPRO)
    lin = Linearize(plant, hover_context(plant), input_port_index=plant.GetInputPort("voltages").get_index(),
                    output_port_index=plant.GetOutputPort("x").get_index())
    assert lin.A().shape[0] >= 12


def test_the_control_model_at_hover_is_eq_2_42():
    plant = ControlModel()
    lin = Linearize(plant, hover_context(plant))  # first input u, first output x
    np.testing.assert_allclose(lin.A(), hover_linearization().A, atol=1e-12)
    np.testing.assert_allclose(lin.B(), hover_linearization().B, atol=1e-12)


def test_a_point_that_is_not_an_equilibrium_is_refused_naming_the_residual():
    plant = ControlModel()
    context = plant.CreateDefaultContext()
    plant.GetInputPort("u").FixValue(context, [5.0, 0.0, 0.0, 0.0])
    plant.GetInputPort("wind").FixValue(context, np.zeros(3))
    with pytest.raises(NotAnEquilibriumError, match=r"d/dt of state 5 .* is 4\.81"):
        linearize_system(plant, context)


def test_a_closed_loop_with_gusts_or_a_delay_is_refused_in_python_not_by_ending_the_process():
    done = subprocess.run([sys.executable, "-c", textwrap.dedent("""
        from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
        from quad_drake.dynamics import NotAnEquilibriumError, hover_context, linearize_system
        from quad_drake.systems.wind import WindConfig
        built = build_lqr_diagram(LqrConfig(model="full", sensors=None))
        try:
            linearize_system(built.diagram, hover_context(built.diagram))
        except NotAnEquilibriumError as err:
            print("refused:", err)
        gusty = build_lqr_diagram(LqrConfig(model="full", sensors=None, wind=WindConfig(gust_variance=(0.1,) * 3)))
        try:
            hover_context(gusty.diagram)
        except NotAnEquilibriumError as err:
            print("refused:", err)
    """)], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    assert lines[0].startswith("refused: Linearize needs a system with only continuous or only discrete state")
    assert lines[1].startswith("refused: not an equilibrium:")


def test_the_hover_context_of_a_closed_loop_is_an_equilibrium():
    built = build_lqr_diagram(LqrConfig(model="full", sensors=None))
    context = hover_context(built.diagram)
    log = simulate(built, np.zeros(12), 2.0)  # the library's own start gives the same hover
    assert np.max(np.abs(log["x"])) < 1e-9
    assert np.max(np.abs(built.diagram.EvalTimeDerivatives(context).CopyToVector())) < 1e-9


def _open_loop(voltage, log_period=None):
    builder = DiagramBuilder()
    plant = builder.AddSystem(FullModel(XPRO))
    volts = builder.AddSystem(ConstantVectorSource(np.full(4, voltage)))
    wind = builder.AddSystem(ConstantVectorSource([0.5, 0.0, 0.0]))
    builder.Connect(volts.get_output_port(), plant.GetInputPort("voltages"))
    builder.Connect(wind.get_output_port(), plant.GetInputPort("wind"))
    builder.ExportOutput(plant.GetOutputPort("x"), "state")
    if log_period:
        LogVectorOutput(plant.GetOutputPort("x"), builder, log_period)
    return builder.Build()


def test_simulate_flies_any_diagram_by_its_state_port_or_its_logger():
    x0 = np.r_[0.0, 0.0, -1.0, np.zeros(9)]
    sampled = simulate(_open_loop(XPRO.hover_voltage), x0, 2.0, state="state", period_s=0.1)
    logged = simulate(_open_loop(XPRO.hover_voltage, log_period=0.1), x0, 2.0)
    np.testing.assert_allclose(sampled.t, np.arange(21) * 0.1, atol=1e-12)
    np.testing.assert_allclose(sampled["state"], logged["x"], atol=1e-9)
    # Hover thrust in a 0.5 m/s wind: the vehicle drifts with the air (docs/conventions.md, Wind).
    np.testing.assert_allclose(logged["x"][-1, :3], [1.0, 0.0, -1.0], atol=1e-9)
    with pytest.raises(ValueError, match="state"):
        simulate(_open_loop(XPRO.hover_voltage), x0, 1.0, state="nope")


def test_one_default_for_the_lqr_weights():
    assert LqrConfig().weights == ControlSpec.weights == "identity"
    np.testing.assert_array_equal(lqr_gain(), lqr_gain(DRAGANFLYER_V, LqrConfig().weights))
