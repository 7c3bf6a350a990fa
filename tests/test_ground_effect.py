"""Ground effect (section 7.3, Fig. 7.3; issue 22 item 6): the Cheeseman–Bennett factor of the full
model, its compiled form, the hover curve against the closed form, the take-offs and ``fly
--ground-effect``."""

import json

import numpy as np
import pytest

from quad_drake import missions
from quad_drake.analysis.ground_effect import hover_curve, normalised_hover_thrust
from quad_drake.cli import main
from quad_drake.diagrams.lqr_tracking import LqrConfig
from quad_drake.dynamics.compiled import CompiledFullModel
from quad_drake.dynamics.full_model import FullModel
from quad_drake.dynamics.ground_effect import GroundEffect, thrust_factor
from quad_drake.flight import FlightOverrides, fly, lqr_config, mission_ground
from quad_drake.vehicle import DRAGANFLYER_V, XPRO

SHAFT = GroundEffect(shaft=(1.0, 0.0, 0.5, 3.0))
OUTPUTS = ("x", "position", "rotor_thrusts", "rotor_speeds", "specific_force")


def evaluate(plant, x, volts, wind=(0.0, 0.0, 0.0)):
    context = plant.CreateDefaultContext()
    plant.set_state(context, x, wind)
    plant.GetInputPort("voltages").FixValue(context, volts)
    plant.GetInputPort("wind").FixValue(context, wind)
    derivatives = plant.EvalTimeDerivatives(context).CopyToVector()[:12]
    return derivatives, {name: plant.GetOutputPort(name).Eval(context) for name in OUTPUTS}


def near_ground(rng, vehicle):
    """A state within a metre of the ground (or in the shaft), tilted up to 30°, and voltages."""
    x = np.concatenate([[rng.uniform(-0.5, 2.0), rng.normal(0, 0.3), rng.uniform(-1.0, 3.2)], rng.normal(0, 1, 3),
                        rng.uniform(-0.5, 0.5, 3), rng.normal(0, 1, 3)])
    return x, vehicle.hover_voltage * rng.uniform(0.5, 1.3, 4)


def test_the_factor_is_cheeseman_bennett_clamped_at_half_a_radius():
    r = DRAGANFLYER_V.rotor_radius
    for h in (0.1, 0.3, 1.0, 5.0):
        assert thrust_factor(r, h, 0.5) == pytest.approx(1.0 / (1.0 - (r / (4.0 * h)) ** 2), rel=1e-15)
    assert thrust_factor(r, 0.0, 0.5) == thrust_factor(r, -1.0, 0.5) == pytest.approx(4.0 / 3.0)
    assert thrust_factor(r, 0.5 * r, 0.5) == pytest.approx(4.0 / 3.0)
    assert normalised_hover_thrust(10.0) == pytest.approx(1.0, abs=1e-4)


@pytest.mark.parametrize("vehicle", [DRAGANFLYER_V, XPRO], ids=lambda v: v.name)
def test_the_compiled_form_gives_the_python_derivatives_and_outputs_in_ground_effect(vehicle):
    compiled, python = CompiledFullModel(vehicle, ground_effect=SHAFT), FullModel(vehicle, ground_effect=SHAFT)
    rng = np.random.default_rng(3)
    for _ in range(25):
        x, volts = near_ground(rng, vehicle)
        fast, slow = evaluate(compiled, x, volts, (0.3, 0, 0)), evaluate(python, x, volts, (0.3, 0, 0))
        np.testing.assert_allclose(fast[0], slow[0], rtol=1e-12, atol=1e-12 * np.max(np.abs(slow[0])))
        for name in OUTPUTS:
            np.testing.assert_allclose(fast[1][name], slow[1][name], rtol=1e-12, atol=1e-12, err_msg=name)


def test_off_by_default_and_far_from_the_ground_nothing_changes():
    assert LqrConfig().ground_effect is None and FlightOverrides().ground_effect is False
    assert FullModel().CreateDefaultContext().num_numeric_parameter_groups() == 1
    assert CompiledFullModel().CreateDefaultContext().num_numeric_parameter_groups() == 1
    rng = np.random.default_rng(4)
    x, volts = near_ground(rng, DRAGANFLYER_V)
    x[2] = -200.0
    for plant in (FullModel, CompiledFullModel):
        with_effect, without = evaluate(plant(ground_effect=GroundEffect()), x, volts), evaluate(plant(), x, volts)
        np.testing.assert_allclose(with_effect[0], without[0], rtol=1e-6, atol=1e-9)


def test_each_rotor_sees_its_own_ground_and_the_shaft_its_floor():
    x = np.zeros(12)
    x[2], x[6] = -0.2, 0.3  # rolled right: rotor 3 (right) lower, rotor 4 higher
    volts = np.full(4, DRAGANFLYER_V.hover_voltage)
    thrusts = evaluate(FullModel(ground_effect=GroundEffect()), x, volts)[1]["rotor_thrusts"]
    assert thrusts[2] > thrusts[0] > thrusts[3] and thrusts[0] == pytest.approx(thrusts[1])
    level = np.zeros(12)
    level[:3] = (1.0, 0.0, 2.9)  # 10 cm above the shaft's floor, 2.9 m below ground level
    inside = evaluate(FullModel(ground_effect=SHAFT), level, volts)[1]["rotor_thrusts"]
    assert inside / evaluate(FullModel(), level, volts)[1]["rotor_thrusts"] == pytest.approx(
        [thrust_factor(DRAGANFLYER_V.rotor_radius, 0.1, 0.5)] * 4)


def test_the_ground_is_a_context_parameter():
    for plant in (FullModel(ground_effect=GroundEffect()), CompiledFullModel(ground_effect=GroundEffect())):
        context = plant.CreateDefaultContext()
        x = np.zeros(12)
        x[2] = -0.2
        plant.set_state(context, x)
        plant.GetInputPort("voltages").FixValue(context, np.full(4, DRAGANFLYER_V.hover_voltage))
        plant.GetInputPort("wind").FixValue(context, np.zeros(3))
        near = plant.EvalTimeDerivatives(context).CopyToVector()[5]
        plant.set_ground_effect(context, GroundEffect(ground_z=50.0))
        assert plant.EvalTimeDerivatives(context).CopyToVector()[5] > near
    with pytest.raises(ValueError, match="without ground effect"):
        FullModel().set_ground_effect(FullModel().CreateDefaultContext(), GroundEffect())


def test_fig_7_3_at_hover_lies_on_the_closed_form():
    points = hover_curve((-0.3, 0.0, 0.3, 1.0))
    heights = [p.height_m for p in points]
    assert heights == sorted(heights) and heights[0] > 0.5 * DRAGANFLYER_V.rotor_radius
    assert heights[1] > 0.15  # the cushion holds a set-point at ground level 0.16 m up
    for p in points:
        assert p.thrust == pytest.approx(1.0 - (DRAGANFLYER_V.rotor_radius / (4.0 * p.height_m)) ** 2, abs=1e-4)
        assert p.thrust == pytest.approx(p.closed_form, abs=1e-4)


def test_the_mineshaft_takeoff_kicks_and_the_landing_floats():
    mission = missions.load("iii-a")
    assert mission_ground(mission) == GroundEffect(0.0, (10.0, 0.0, 2.0, 5.0))
    assert mission_ground(missions.load("vi")).shaft[0] == 12.0  # where the shaft really is
    runs = {on: fly(mission, model="full", overrides=FlightOverrides(ground_effect=on)) for on in (False, True)}
    (plain, plain_log), (cushioned, log) = runs[False], runs[True]
    assert cushioned["ground_effect"] is True and "ground_effect" not in plain
    climb = lambda flight_log: np.max(flight_log["x_ref"][flight_log.t <= 3, 2] - flight_log["x"][flight_log.t <= 3, 2])  # noqa: E731
    assert climb(log) > climb(plain_log) + 0.2
    assert log["x"][-1, 2] < plain_log["x"][-1, 2]  # held above the shaft's floor


@pytest.mark.parametrize("args, words", [
    (["iii-a", "--ground-effect", "--model", "control"], "--ground-effect acts on the rotors of the full model"),
    (["i-a", "--ground-effect"], "has no ground"),
])
def test_what_ground_effect_cannot_do_is_refused_in_one_line(args, words, tmp_path, capsys):
    assert main(["fly", *args, "--out", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not (tmp_path / "f").exists()


def test_bad_ground_is_refused():
    with pytest.raises(ValueError, match="min_height_ratio"):
        GroundEffect(min_height_ratio=0.25)
    with pytest.raises(ValueError, match="floor_z"):
        GroundEffect(shaft=(0, 0, 1.0, -1.0))
    with pytest.raises(ValueError, match="control model"):
        LqrConfig(model="control", ground_effect=GroundEffect())
    with pytest.raises(ValueError, match="GroundEffect"):
        FullModel(ground_effect=0.5)
    with pytest.raises(ValueError, match="no ground"):
        lqr_config(missions.load("ii-b"), overrides=FlightOverrides(ground_effect=True))


def test_fly_in_ground_effect_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "flight"
    main(["fly", "iii-a", "--ground-effect", "--feedback", "sensors", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ground_effect"] is True and summary["model"] == "full"
    assert summary["estimation_error"]["position"]["rms"] < 0.01
