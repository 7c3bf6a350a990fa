"""LQR tracking of planned references (section 4.2.3–4.2.4) on the full model."""

import json
import subprocess
import sys

import numpy as np
import pytest

from quad_drake import missions
from quad_drake.flight import FlightOverrides, fly, plan_reference
from quad_drake.systems.reference_source import ReferenceSource


@pytest.mark.parametrize("mission_id", ["ii-b", "iii-b"])
def test_tracked_mission_keeps_clear_of_obstacles_and_ends_in_the_goal_box(mission_id):
    summary, log = fly(missions.load(mission_id), model="full")
    assert summary["reached_goal"] is True
    assert not summary["collided"]
    # Touching is allowed only where the mission starts, on the ground (mission iii).
    moving = log.t > 0.5
    from quad_drake.flight import obstacle_clearances
    clearances = obstacle_clearances(missions.load(mission_id), log["x"][moving, :3])
    assert min(clearances.values()) > 0.0, clearances
    assert summary["plan"]["success"]


def test_reference_source_outputs_the_plan():
    plan = plan_reference(missions.load("ii-b"))
    source = ReferenceSource(plan.reference)
    context = source.CreateDefaultContext()
    for t in (0.0, 3.3, 14.9, 20.0):
        context.SetTime(t)
        x, u = plan.reference.states_inputs([t])
        np.testing.assert_array_equal(source.GetOutputPort("x_ref").Eval(context), x[0])
        np.testing.assert_array_equal(source.GetOutputPort("u_ref").Eval(context), u[0])


@pytest.mark.parametrize("mass, sign", [(0.40, -1.0), (0.50, +1.0)])
def test_wrong_mass_climbs_when_light_and_drops_when_heavy(mass, sign):
    """Fig. 4.16: the feed-forward thrust is the nominal model's, so a lighter vehicle rises above
    its reference at first (z down: x_z - ref_z < 0) and a heavier one sinks below it."""
    _, log = fly(missions.load("ii-b"), overrides=FlightOverrides(plant_mass_kg=mass))
    early = log.t < 3.0
    dz = log["x"][early, 2] - log["x_ref"][early, 2]
    assert sign * dz[np.argmax(np.abs(dz))] > 0.05


def test_fly_cli_plans_and_flies_a_trajectory_mission(tmp_path):
    result = subprocess.run([sys.executable, "-m", "quad_drake.cli", "fly", "i-b", "--model", "control",
                             "--out", str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["reached_goal"] and summary["plan"]["success"]
    assert (tmp_path / "path3d.png").exists()
