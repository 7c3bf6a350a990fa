"""Flying direct-method references (chapter 5, missions i (c)–(e) of section 5.5) under LQR."""

import json

import numpy as np
import pytest

from quad_drake import missions
from quad_drake.flight import UnsupportedMissionError, fly, plan_reference
from quad_drake.planning.direct.planner import DirectResult
from quad_drake.planning.result import PlanResult


def test_vertical_climb_planned_by_the_direct_method_is_tracked_to_the_goal():
    mission = missions.load("i-d")  # an output-space mission file, flown with the direct method
    summary, log = fly(mission, model="control", method="direct")
    assert summary["plan"]["method"] == "direct" and summary["plan"]["success"]
    assert summary["plan"]["t_final"] == pytest.approx(mission.duration_s, abs=1e-6)  # w = 1, T = duration
    assert np.isfinite(summary["plan"]["tau_f"])
    assert summary["reached_goal"] is True
    assert summary["final_position_error_m"] < 0.05
    # the 0.1 s measurement delay makes the vehicle lead the reference by about 0.1 s of flight
    assert summary["max_tracking_error_m"] < 0.3
    x, x_ref = log["x"], log["x_ref"]
    np.testing.assert_allclose(x_ref[-1, :3], mission.goal.position, atol=1e-4)  # the goal itself (sampled)
    assert np.abs(x[:, :2]).max() < 1e-6  # no wind: a purely vertical flight


def test_plan_reference_follows_the_mission_files_method():
    result = plan_reference(missions.load("i-t5"))  # [planner] method = "direct", T = 5 s, w = 1
    assert isinstance(result, DirectResult) and result.success
    assert result.reference.duration == pytest.approx(5.0, abs=1e-3)
    x, _ = result.reference.states_inputs([result.reference.duration])
    np.testing.assert_allclose(x[0, :3], (0.0, 0.0, -5.0), atol=1e-9)
    assert isinstance(plan_reference(missions.load("i-d")), PlanResult)  # output-space by file
    with pytest.raises(UnsupportedMissionError, match="unknown planning method 'shooting'"):
        plan_reference(missions.load("i-d"), method="shooting")


def test_fly_cli_with_the_direct_method_writes_the_speed_profile(tmp_path, cli):
    result = cli("fly", "i-d", "--method", "direct", "--model", "control", "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["plan"]["method"] == "direct" and summary["reached_goal"]
    assert (tmp_path / "speed.png").stat().st_size > 0
