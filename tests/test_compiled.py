"""Compiled forms (quad_drake.dynamics.compiled: the equations as compiled kernels) against the
readable Python LeafSystems: derivatives, outputs, flights and linearisations on random cases, both
vehicles, both models, with and without wind."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.symbolic import Evaluate, MakeVectorVariable
from pydrake.systems.primitives import FirstOrderTaylorApproximation, Linearize

from quad_drake import missions
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.dynamics import ControlModel, FullModel, Mixer, hover_linearization
from quad_drake.dynamics.compiled import (
    CompiledControlModel,
    CompiledFullModel,
    CompiledMixer,
)
from quad_drake.flight import plan_reference
from quad_drake.simulation import simulate
from quad_drake.systems.reference_source import ReferenceSource, SampledReferenceSource
from quad_drake.systems.wind import WindConfig
from quad_drake.vehicle import DRAGANFLYER_V, XPRO, G

VEHICLES = [DRAGANFLYER_V, XPRO]
II_B = missions.load("ii-b")


@pytest.fixture(scope="module")
def planned_ii_b():
    """Mission ii-b's output-space plan (section 3.5)."""
    return plan_reference(II_B)

PLANTS = {
    "control": (CompiledControlModel, ControlModel, "u"),
    "full": (CompiledFullModel, FullModel, "voltages"),
}
OUTPUTS = {
    "control": ("x", "position", "specific_force"),
    "full": ("x", "position", "rotor_thrusts", "rotor_speeds", "specific_force"),
}


def random_case(rng, model, vehicle, windy):
    """A random state (angles within ±60°, so both Euler sets are regular) and input."""
    x = np.concatenate([rng.normal(0, 3, 3), rng.normal(0, 2, 3), rng.uniform(-1.0, 1.0, 3), rng.normal(0, 1, 3)])
    if model == "control":
        u = np.array([rng.uniform(2, 15), *rng.normal(0, 1, 3)])
    else:  # around hover, one rotor sometimes off or negative (no reverse thrust)
        u = vehicle.hover_voltage * rng.uniform(0.3, 1.4, 4)
        u[rng.integers(4)] *= rng.choice([1.0, 0.0, -0.5])
    wind = rng.normal(0, 2, 3) if windy else np.zeros(3)
    return x, u, wind


def evaluate(plant, x, u_port, u, wind, outputs):
    context = plant.CreateDefaultContext()
    plant.set_state(context, x, wind)
    plant.GetInputPort(u_port).FixValue(context, u)
    plant.GetInputPort("wind").FixValue(context, wind)
    derivatives = plant.EvalTimeDerivatives(context).CopyToVector()[:12]  # the vehicle's own states
    return derivatives, {name: plant.GetOutputPort(name).Eval(context) for name in outputs}


@pytest.mark.parametrize("windy", [False, True])
@pytest.mark.parametrize("vehicle", VEHICLES, ids=lambda v: v.name)
@pytest.mark.parametrize("model", ["control", "full"])
def test_compiled_plant_gives_the_python_derivatives_and_outputs(model, vehicle, windy):
    compiled_type, python_type, u_port = PLANTS[model]
    compiled, python = compiled_type(vehicle=vehicle), python_type(vehicle=vehicle)
    rng = np.random.default_rng([7, len(model), windy])
    for _ in range(25):
        x, u, wind = random_case(rng, model, vehicle, windy)
        fast = evaluate(compiled, x, u_port, u, wind, OUTPUTS[model])
        slow = evaluate(python, x, u_port, u, wind, OUTPUTS[model])
        np.testing.assert_allclose(fast[0], slow[0], rtol=1e-12, atol=1e-12 * np.max(np.abs(slow[0])))
        for name in OUTPUTS[model]:
            np.testing.assert_allclose(fast[1][name], slow[1][name], rtol=1e-12, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("vehicle", VEHICLES, ids=lambda v: v.name)
def test_compiled_mixer_gives_the_python_voltages_and_saturation_flags(vehicle):
    compiled, python = CompiledMixer(vehicle=vehicle), Mixer(vehicle=vehicle)
    rng = np.random.default_rng(3)
    saturated = 0
    for _ in range(60):
        u = np.array([rng.uniform(0, 25), *rng.normal(0, 3, 3)])
        x = np.concatenate([rng.normal(0, 1, 6), rng.uniform(-1, 1, 3), rng.normal(0, 2, 3)])
        results = []
        for mixer in (compiled, python):
            context = mixer.CreateDefaultContext()
            mixer.GetInputPort("u").FixValue(context, u)
            mixer.GetInputPort("x").FixValue(context, x)
            results.append([mixer.GetOutputPort(name).Eval(context) for name in ("voltages", "saturated")])
        np.testing.assert_allclose(results[0][0], results[1][0], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(results[0][1], results[1][1])
        saturated += results[1][1].any()
    assert 5 < saturated < 55  # the random cases cover clipped and unclipped demands


def test_compiled_position_has_no_feedthrough_and_x_depends_on_the_wind():
    for plant in (CompiledControlModel(), CompiledFullModel()):
        wind = plant.GetInputPort("wind").get_index()
        assert not plant.HasDirectFeedthrough(wind, plant.GetOutputPort("position").get_index())
        assert plant.HasDirectFeedthrough(wind, plant.GetOutputPort("x").get_index())


@pytest.mark.parametrize("model", ["control", "full"])
def test_compiled_plant_linearises_autodiffs_and_converts_to_symbolic(model):
    compiled_type, python_type, u_port = PLANTS[model]
    rng = np.random.default_rng(11)
    x, u, wind = random_case(rng, model, DRAGANFLYER_V, windy=True)
    if model == "full":  # every rotor on: max(v, 0) has no derivative at v = 0 exactly (NaN in Drake)
        u = DRAGANFLYER_V.hover_voltage * rng.uniform(0.5, 1.3, 4)
    # Linearisation (AutoDiff through the whole Diagram) of the dynamics against the Python form's.
    blocks = []
    for plant in (compiled_type(), python_type()):
        context = plant.CreateDefaultContext()
        plant.set_state(context, x, wind)
        plant.GetInputPort(u_port).FixValue(context, u)
        plant.GetInputPort("wind").FixValue(context, wind)
        lin = FirstOrderTaylorApproximation(plant, context, input_port_index=plant.GetInputPort(u_port).get_index(),
                                            output_port_index=plant.GetOutputPort("x").get_index())
        blocks.append((np.asarray(lin.A())[:12, :12], np.asarray(lin.B())[:12], np.asarray(lin.D())))
    for fast, slow in zip(*blocks):
        np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-9)
    # AutoDiffXd and symbolic conversions of the compiled Diagram evaluate the same derivatives.
    plant = compiled_type()
    expected = evaluate(plant, x, u_port, u, wind, ())[0]
    ad = plant.ToAutoDiffXd()
    context = ad.CreateDefaultContext()
    double_context = plant.CreateDefaultContext()
    plant.set_state(double_context, x, wind)
    state = double_context.get_continuous_state_vector().CopyToVector()
    context.SetContinuousState(InitializeAutoDiff(state))
    for name, value in ((u_port, u), ("wind", wind)):  # constants: zero gradients
        ad.GetInputPort(name).FixValue(context, [AutoDiffXd(v, np.zeros(state.size)) for v in value])
    values = ad.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose([v.value() for v in values[:12]], expected, rtol=1e-12, atol=1e-12)
    jacobian = ExtractGradient(values)[:12, :12]
    np.testing.assert_allclose(jacobian, blocks[0][0], rtol=1e-9, atol=1e-9)
    # The symbolic conversion is the readable form's: the control model has one, the full model none.
    symbolic = plant.ToSymbolicMaybe()
    assert (symbolic is None) == (python_type().ToSymbolicMaybe() is None)
    if symbolic is not None:
        context = symbolic.CreateDefaultContext()
        context.SetContinuousState(state)
        symbolic.GetInputPort(u_port).FixValue(context, u)
        symbolic.GetInputPort("wind").FixValue(context, wind)
        values = Evaluate(symbolic.EvalTimeDerivatives(context).CopyToVector()[:12].reshape(-1, 1)).ravel()
        np.testing.assert_allclose(values, expected, rtol=1e-12, atol=1e-12)


def test_drake_linearize_of_the_compiled_control_model_at_hover_is_eq_2_42():
    plant = CompiledControlModel()
    context = plant.CreateDefaultContext()
    plant.set_state(context, np.zeros(12))
    plant.GetInputPort("u").FixValue(context, [G, 0.0, 0.0, 0.0])
    plant.GetInputPort("wind").FixValue(context, np.zeros(3))
    lin = Linearize(plant, context, input_port_index=plant.GetInputPort("u").get_index(),
                    output_port_index=plant.GetOutputPort("x").get_index())
    hover = hover_linearization()
    np.testing.assert_allclose(np.asarray(lin.A()), hover.A, atol=1e-12)
    np.testing.assert_allclose(np.asarray(lin.B()), hover.B, atol=1e-12)


def test_sampled_reference_equals_the_flat_map_at_every_sample(planned_ii_b):
    reference = planned_ii_b.reference
    period = 0.05
    sampled, exact = SampledReferenceSource(reference, period), ReferenceSource(reference)
    contexts = sampled.CreateDefaultContext(), exact.CreateDefaultContext()
    for t in period * np.arange(int(reference.duration / period) + 40):  # into the final hover
        values = []
        for source, context in zip((sampled, exact), contexts):
            context.SetTime(t)
            values.append(np.concatenate([source.GetOutputPort(n).Eval(context) for n in ("x_ref", "u_ref")]))
        np.testing.assert_allclose(values[0], values[1], rtol=1e-12, atol=1e-12)


WINDS = {"calm": WindConfig(), "gusty": WindConfig(constant=(0.3, -0.2, 0.1), gust_variance=(0.02, 0.02, 0.01))}


@pytest.mark.parametrize("vehicle", VEHICLES, ids=lambda v: v.name)
@pytest.mark.parametrize("wind", sorted(WINDS))
@pytest.mark.parametrize("model", ["control", "full"])
def test_compiled_and_python_loops_fly_the_same_flight(model, wind, vehicle):
    x0 = np.array([1.0, -0.5, -1.0, 0.2, 0, 0, 0.1, -0.1, 0.3, 0, 0, 0])
    logs = [simulate(build_lqr_diagram(LqrConfig(vehicle=vehicle, model=model, weights="identity",
                                                 wind=WINDS[wind], seed=4, form=form)), x0, 4.0)
            for form in ("compiled", "python")]  # fmt: skip
    fast, slow = logs
    assert set(fast.signals) == set(slow.signals)
    np.testing.assert_allclose(fast["x"][:, :3], slow["x"][:, :3], atol=1e-9)
    np.testing.assert_allclose(fast["x"], slow["x"], atol=1e-9)
    for name in ("gyro", "accel", "altitude", "altitude_valid", "wind"):
        np.testing.assert_array_equal(fast[name], slow[name], err_msg=name)


def test_compiled_and_python_forms_track_a_plan_the_same(planned_ii_b):
    logs = [simulate(build_lqr_diagram(LqrConfig(model="full", reference=planned_ii_b.reference, form=form,
                                                 wind=WINDS["gusty"], seed=2)), II_B.start.state(), 4.0)
            for form in ("compiled", "python")]  # fmt: skip
    np.testing.assert_allclose(logs[0]["x"], logs[1]["x"], atol=1e-9)
    np.testing.assert_allclose(logs[0]["x_ref"], logs[1]["x_ref"], atol=1e-12)


def test_form_is_checked():
    with pytest.raises(ValueError, match="unknown form 'fortran'; known: compiled, python"):
        LqrConfig(form="fortran")


_KERNEL_SOURCES = """
import hashlib, sys
from pydrake.symbolic import MakeVectorVariable
if sys.argv[1] == "others first":  # variables made before the library's, in another order
    MakeVectorVariable(40, "user")
import quad_drake.dynamics.compiled as compiled
import quad_drake.jit as jit
sources = {}
compiled.expression_kernel = lambda name, arguments, expressions: sources.setdefault(
    name, jit.kernel_source(name, arguments, expressions))
if sys.argv[1] == "others first":
    compiled._mixer_kernel(); compiled._full_model_kernels(False); compiled._full_model_kernels(True)
else:
    compiled._full_model_kernels(True); compiled._full_model_kernels(False); compiled._mixer_kernel()
print(sorted((name, hashlib.sha256(text.encode()).hexdigest()) for name, text in sources.items()))
"""


def test_the_kernels_are_the_same_source_whatever_a_process_builds_first():
    """Drake orders a sum's terms by variable ID: the kernels' variables are made at import in one
    order, so every process compiles (and rounds) the same kernels."""
    import subprocess
    import sys

    runs = [subprocess.run([sys.executable, "-c", _KERNEL_SOURCES, order], capture_output=True, text=True,
                           check=True).stdout for order in ("others first", "full model first")]
    assert runs[0] == runs[1] and "mixer_voltages_and_flags" in runs[0]


def test_an_expression_kernel_computes_drakes_expressions():
    from pydrake.symbolic import Expression, if_then_else, max as symbolic_max, pow as symbolic_pow, sqrt

    from quad_drake.jit import expression_kernel

    x = MakeVectorVariable(3, "k")
    expressions = [-2.0 * x[0] ** 3 + x[1] / x[2], if_then_else(x[0] > 0.5, sqrt(symbolic_max(x[1], 0.0)), -0.0),
                   symbolic_pow(Expression(-1.5), x[2]) + x[0] ** 2, abs(x[1] - x[2])]
    kernel = expression_kernel("test_kernel", [x], expressions)
    rng = np.random.default_rng(2)
    for _ in range(20):
        value = rng.uniform(-2, 2, 3)
        value[2] = round(value[2])  # an integer power of a negative base
        if value[2] == 0:
            value[2] = 1.0
        out = np.empty(len(expressions))
        kernel(out, value)
        env = dict(zip(x, value))
        np.testing.assert_allclose(out, [e.Evaluate(env) for e in expressions], rtol=1e-14, atol=1e-14)
