"""Issue 20 item 3: the vehicle's constants are numeric parameters of the Context (control model
eq. 2.31, full model Appendix A, mixer eq. 2.32-2.36), so a sweep sets them and re-runs one diagram."""

from dataclasses import replace

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator

from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.dynamics.compiled import CompiledFullModel, CompiledMixer
from quad_drake.dynamics.full_model import FullModel, FullModel_
from quad_drake.dynamics.mixer import Mixer
from quad_drake.analysis.sweep_flight import sweep_flight
from quad_drake.simulation import simulate
from quad_drake.vehicle import DRAGANFLYER_V, XPRO
from quad_drake.systems.noise import randomize

HEAVY = replace(DRAGANFLYER_V, name="heavy", mass=0.5, inertia=(9e-3, 8e-3, 1.5e-3), arm_length=0.2)
STATE = np.array([0.1, -0.2, -1.0, 0.3, 0.1, -0.2, 0.1, -0.05, 0.2, 0.1, -0.1, 0.05])


def _fly_open_loop(plant, vehicle, voltages, duration=1.0):
    """The plant's final state after ``duration`` at fixed ``voltages``, its vehicle set on the Context."""
    context = plant.CreateDefaultContext()
    if vehicle is not None:
        plant.set_vehicle(context, vehicle)
    plant.set_state(context, STATE)
    plant.GetInputPort("voltages").FixValue(context, voltages)
    plant.GetInputPort("wind").FixValue(context, [0.3, 0.0, -0.1])
    simulator = Simulator(plant, context)
    simulator.AdvanceTo(duration)
    return plant.GetOutputPort("x").Eval(simulator.get_context())


@pytest.mark.parametrize("form", [FullModel, CompiledFullModel])
def test_a_parameter_set_on_the_context_flies_as_a_plant_built_with_that_vehicle(form):
    voltages = HEAVY.hover_voltage * np.array([1.02, 0.99, 1.01, 0.98])
    built = _fly_open_loop(form(HEAVY), None, voltages)
    set_on_context = _fly_open_loop(form(DRAGANFLYER_V), HEAVY, voltages)
    nominal = _fly_open_loop(form(DRAGANFLYER_V), None, voltages)
    np.testing.assert_array_equal(set_on_context, built)
    assert np.max(np.abs(nominal - built)) > 1e-2  # the parameter matters


@pytest.mark.parametrize("form", [Mixer, CompiledMixer])
def test_mixer_voltages_follow_the_vehicle_on_the_context(form):
    mixer = form(DRAGANFLYER_V)
    context = mixer.CreateDefaultContext()
    mixer.GetInputPort("u").FixValue(context, [9.81, 0.1, -0.1, 0.05])
    mixer.GetInputPort("x").FixValue(context, STATE)
    nominal = mixer.GetOutputPort("voltages").Eval(context).copy()
    mixer.set_vehicle(context, XPRO)
    other = form(XPRO)
    other_context = other.CreateDefaultContext()
    other.GetInputPort("u").FixValue(other_context, [9.81, 0.1, -0.1, 0.05])
    other.GetInputPort("x").FixValue(other_context, STATE)
    np.testing.assert_allclose(mixer.GetOutputPort("voltages").Eval(context),
                               other.GetOutputPort("voltages").Eval(other_context), rtol=1e-12)
    assert not np.allclose(nominal, mixer.GetOutputPort("voltages").Eval(context))
    assert mixer.vehicle_parameters(context) == XPRO.parameters


def test_scalar_conversion_keeps_the_parameters():
    plant = FullModel(DRAGANFLYER_V)
    context = plant.CreateDefaultContext()
    plant.set_vehicle(context, HEAVY)
    plant.set_state(context, STATE)
    plant.GetInputPort("voltages").FixValue(context, np.full(4, 6.0))
    plant.GetInputPort("wind").FixValue(context, np.zeros(3))
    ad = plant.ToAutoDiffXd()
    assert isinstance(ad, FullModel_[AutoDiffXd])
    ad_context = ad.CreateDefaultContext()
    ad_context.SetTimeStateAndParametersFrom(context)
    ad.GetInputPort("voltages").FixValue(ad_context, np.full(4, 6.0))
    ad.GetInputPort("wind").FixValue(ad_context, np.zeros(3))
    derivatives = [d.value() for d in ad.EvalTimeDerivatives(ad_context).CopyToVector()]
    np.testing.assert_allclose(derivatives, plant.EvalTimeDerivatives(context).CopyToVector(), rtol=1e-14)


@pytest.mark.parametrize("form", ["compiled", "python"])
def test_a_diagram_flies_another_vehicle_from_its_context(form):
    """The mass study's path: one built diagram, the true vehicle set on each flight's Context."""
    config = LqrConfig(model="full", form=form, sensors=None)
    x0 = np.r_[0.5, 0.0, 0.0, np.zeros(9)]
    built_with = simulate(build_lqr_diagram(replace(config, plant_vehicle=HEAVY)), x0, 3.0)
    built = build_lqr_diagram(config)
    context = built.diagram.CreateDefaultContext()
    randomize(built.diagram, context, config.seed)  # the realisation first: it resets the parameters
    built.set_plant_vehicle(context, HEAVY)
    set_on_context = simulate(built, x0, 3.0, context=context)
    np.testing.assert_array_equal(set_on_context["x"], built_with["x"])
    np.testing.assert_array_equal(set_on_context["voltages"], built_with["voltages"])
    again = simulate(built, x0, 3.0)  # a fresh Context flies the nominal vehicle again
    assert np.max(np.abs(again["x"] - built_with["x"])) > 1e-4


def test_sweep_flight_mass_runs_on_one_diagram_and_flies_the_true_mass():
    from quad_drake import flight
    from quad_drake.analysis import sweep_flight as sweeps

    sweeps._sweep_diagram.cache_clear()
    light, heavy = sweep_flight("step-north", mass_kg=0.40), sweep_flight("step-north", mass_kg=0.50)
    sweep_flight("step-north", mass_kg=0.40, seed=7)  # another realisation: the same diagram too
    assert sweeps._sweep_diagram.cache_info().misses == 1
    assert light["final_position_error_m"] != heavy["final_position_error_m"]
    # The same flight as the diagram built with the heavier vehicle (the path before issue 20).
    config, _ = sweeps._sweep_diagram("step-north", "full", None, None, None, None, None, None)
    mission, _ = sweeps._mission_and_plan("step-north")
    rebuilt = build_lqr_diagram(replace(config, plant_vehicle=replace(DRAGANFLYER_V, mass=0.50)))
    log = simulate(rebuilt, mission.start.state(), mission.duration_s)
    assert heavy["final_position_error_m"] == flight.summarise(mission, config, log, 0)["final_position_error_m"]
