"""LQR tracking of planned references (section 4.2.3–4.2.4) on the full model."""

import json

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


@pytest.mark.parametrize("mission_id", ["ii-b", "iv", "i-t5"])
def test_plan_writes_the_reference_that_fly_flies(tmp_path, cli, mission_id):
    """``plan MISSION`` and ``fly MISSION`` make one first plan (LQR tracking, the combined
    controller until its first re-plan, the direct method of a chapter 5 mission)."""
    mission = missions.load(mission_id)
    summary, log = fly(mission, model="control")
    period = log.t[1] - log.t[0]
    samples = round(summary["plan"]["t_final"] / period) + 1  # the plan's samples fall on the log's instants
    assert cli("plan", mission_id, "--json", tmp_path / "plan.json", "--samples", samples,
               "--out", tmp_path / "fig").returncode == 0
    data = json.loads((tmp_path / "plan.json").read_text())
    assert data["method"] == summary["plan"]["method"] and data["cost"] == summary["plan"]["cost"]
    t, x = np.array(data["samples"]["t"]), np.array(data["samples"]["x"])
    first = summary["replan_log"][0]["t_s"] if summary.get("replan_log") else np.inf
    flown = (log.t[1:] <= first) & (log.t[1:] <= t[-1])
    np.testing.assert_allclose(t[: flown.sum()], log.t[:-1][flown], rtol=0, atol=1e-12)
    # the loop's zero-order hold logs each reference sample one control period later
    np.testing.assert_allclose(x[: flown.sum()], log["x_ref"][1:][flown], rtol=0, atol=1e-9)


def test_reference_source_outputs_the_plan():
    plan = plan_reference(missions.load("ii-b"))
    source = ReferenceSource(plan.reference)
    context = source.CreateDefaultContext()
    for t in (0.0, 3.3, 14.9, 20.0):
        context.SetTime(t)
        x, u = plan.reference.states_inputs([t])
        np.testing.assert_array_equal(source.GetOutputPort("x_ref").Eval(context), x[0])
        np.testing.assert_array_equal(source.GetOutputPort("u_ref").Eval(context), u[0])


class CountingReference:
    """A rest-to-rest 1 m reference that counts its flat-map evaluations."""

    def __init__(self):
        from quad_drake.planning.bases import make_basis
        from quad_drake.planning.reference import Reference

        coefficients = np.zeros((6, 4))
        coefficients[3:, 0] = [10.0, -15.0, 6.0]
        self.reference = Reference(make_basis("monomial"), coefficients, 5.0)
        self.calls = 0

    def states_inputs(self, t):
        self.calls += 1
        return self.reference.states_inputs(t)


def test_reference_source_evaluates_the_flat_map_once_per_context_and_time():
    """Two contexts of one source, read alternately (two simulations of one diagram): each gets
    its own values from one flat-map evaluation per time, kept in its own context's cache."""
    reference = CountingReference()
    source = ReferenceSource(reference, start_time_s=1.0)
    contexts = [source.CreateDefaultContext(), source.CreateDefaultContext()]
    ports = [source.GetOutputPort("x_ref"), source.GetOutputPort("u_ref")]
    for times in [(1.5, 3.0), (3.0, 4.5)]:
        for context, t in zip(contexts, times):
            context.SetTime(t)
        calls = reference.calls
        for port in ports:
            for context, t in zip(contexts, times):
                x, u = reference.reference.states_inputs([t - 1.0])
                np.testing.assert_array_equal(port.Eval(context), (x if port.size() == 12 else u)[0])
        assert reference.calls - calls == 2  # one per context and time, shared by both ports
    assert ports[0].Eval(contexts[0])[0] != ports[0].Eval(contexts[1])[0]  # different times


@pytest.mark.parametrize("mass, sign", [(0.40, -1.0), (0.50, +1.0)])
def test_wrong_mass_climbs_when_light_and_drops_when_heavy(mass, sign):
    """Fig. 4.16: the feed-forward thrust is the nominal model's, so a lighter vehicle rises above
    its reference at first (z down: x_z - ref_z < 0) and a heavier one sinks below it."""
    _, log = fly(missions.load("ii-b"), overrides=FlightOverrides(plant_mass_kg=mass))
    early = log.t < 3.0
    dz = log["x"][early, 2] - log["x_ref"][early, 2]
    assert sign * dz[np.argmax(np.abs(dz))] > 0.05


def test_fly_cli_plans_and_flies_a_trajectory_mission(tmp_path, cli):
    result = cli("fly", "i-b", "--model", "control", "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["reached_goal"] and summary["plan"]["success"]
    assert (tmp_path / "path3d.png").exists()
