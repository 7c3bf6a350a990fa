"""Flying on what the sensors measure (issue 22 item 4; docs/decisions.md, Flying on estimates):
``fly --feedback sensors`` closes the loop through sensors, link and EKF, reaches the goals with
a few millimetres of position error, and refuses what it cannot fly in one line."""

import json
from dataclasses import replace

import numpy as np
import pytest

from quad_drake import missions
from quad_drake.cli import main
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.flight import FlightOverrides, fly, lqr_config
from quad_drake.simulation import FlightDivergedError, simulate
from quad_drake.systems.estimator import STATE_GROUPS
from quad_drake.systems.position_sensors import DEFAULT_ROOM, Mocap, WallRangers

SENSORS = FlightOverrides(feedback="sensors")


@pytest.mark.parametrize("mission, position", [("ii-b", "mocap"), ("i-a", "mocap"), ("ii-b", "walls")])
def test_a_flight_on_the_estimate_reaches_the_goal(mission, position):
    summary, log = fly(missions.load(mission), model="control", overrides=replace(SENSORS, position=position))
    assert summary["reached_goal"] and not summary["collided"]
    assert summary["feedback"] == "sensors" and summary["position_sensor"] == position
    errors = summary["estimation_error"]
    assert set(errors) == set(STATE_GROUPS)
    assert errors["position"]["rms"] < (0.01 if position == "mocap" else 0.03), errors
    assert errors["position"]["worst"] < 0.05 and errors["angles"]["rms"] < 0.02, errors
    # the log keeps the estimate, the truth it estimates and the EKF's variances
    assert log["x_hat"].shape == log["x_hat_truth"].shape == log["covariance_diag"].shape == (len(log.t), 12)
    assert np.all(log["covariance_diag"] > 0)
    assert "gyro" in log.signals  # the readings the loop flew on


def test_the_controller_sees_the_estimate_not_the_truth():
    """The same flight fed the truth and fed the estimate differs; the estimate-fed one's commands
    follow from the estimate the controller held."""
    mission = missions.load("i-a")
    truth, _ = fly(mission, model="control")
    sensors, log = fly(mission, model="control", overrides=SENSORS)
    assert "estimation_error" not in truth and truth["feedback"] == "truth"
    assert truth["final_position_error_m"] != sensors["final_position_error_m"]


def test_the_update_switch_the_generator_and_the_mixer_judge_on_the_estimate():
    """On sensors every consumer of the measured state reads the held estimate, none the plant."""
    from tests.test_reuse import built

    diagram = built("combined", "full", "compiled", "sensors").diagram
    sources = {(sink.get_name(), sink.get_input_port(port).get_name()): source.get_name()
               for (sink, port), (source, _) in diagram.connection_map().items()}
    for consumer in ("update_switch", "trajectory_generator", "lqr", "mixer"):
        assert sources[(consumer, "x")] == "estimate_hold", consumer
    assert sources[("estimate_hold", "u")] == "ekf"


def test_the_full_model_flies_on_the_estimate_in_both_forms():
    mission = missions.load("i-a")
    results = [fly(mission, model="full", overrides=replace(SENSORS, form=form))[0] for form in ("compiled", "python")]
    for summary in results:
        assert summary["reached_goal"], summary
    assert results[0]["final_position_error_m"] == pytest.approx(results[1]["final_position_error_m"], abs=1e-3)


def test_the_walls_need_a_room_holding_start_and_goal():
    assert isinstance(lqr_config(missions.load("ii-b"), overrides=replace(SENSORS, position="walls")).position,
                      WallRangers)
    with pytest.raises(ValueError, match="does not contain the goal"):
        lqr_config(missions.load("iii-a"), overrides=replace(SENSORS, position="walls"))
    assert DEFAULT_ROOM.contains(missions.load("iv").goal.position)


class _BlindMocap(Mocap):
    """Motion capture that starts reporting NaN above 1 m: an estimator fed garbage."""

    def sample(self, x, noise, dropout):
        reading, valid = super().sample(x, noise, dropout)
        return (reading * np.nan if x[2] < -1.0 else reading), valid


def test_a_lost_estimate_is_a_stated_outcome_not_a_traceback():
    mission = missions.load("i-a")
    config = replace(lqr_config(mission, model="control"), feedback="sensors", position=_BlindMocap())
    with pytest.raises(FlightDivergedError, match="the estimate was lost at t = "):
        simulate(build_lqr_diagram(config), mission.start.state(), mission.duration_s)


def test_a_lost_estimate_exits_1_with_one_line(monkeypatch, tmp_path, capsys):
    from quad_drake import flight

    monkeypatch.setattr(flight, "position_sensing", lambda mission, position: (_BlindMocap(), LqrConfig().sensors))
    assert main(["fly", "i-a", "--model", "control", "--feedback", "sensors", "--out", str(tmp_path / "f")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the estimate was lost" in err[0] and "Traceback" not in err[0]


def test_fly_on_sensors_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "flight"
    assert main(["fly", "i-a", "--model", "control", "--feedback", "sensors", "--position", "mocap",
                 "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    summary = json.loads((out / "summary.json").read_text())
    assert printed["estimation_error"] == summary["estimation_error"]
    assert summary["estimation_error"]["position"]["rms"] < 0.01
    log = np.load(out / "log.npz")
    assert {"x_hat", "x_hat_truth", "covariance_diag"} <= set(log.files)


def test_fly_at_a_chosen_delay(tmp_path):
    mission = missions.load("step-north")
    assert lqr_config(mission, overrides=FlightOverrides(delay_s=0.2)).delay_s == 0.2
    assert main(["fly", "step-north", "--model", "control", "--delay", "0.2", "--out", str(tmp_path / "slow")]) == 0
    assert main(["fly", "step-north", "--model", "control", "--delay", "0", "--out", str(tmp_path / "none")]) == 0
    x = [np.load(tmp_path / name / "log.npz")["x"] for name in ("slow", "none")]
    assert x[0].shape == x[1].shape and not np.array_equal(*x)


def test_fly_on_the_estimate_at_a_chosen_delay(tmp_path):
    """On the sensors ``--delay`` delays the estimate after the EKF; the truth-fed delay is untouched."""
    mission = missions.load("step-north")
    config = lqr_config(mission, overrides=FlightOverrides(delay_s=0.05, feedback="sensors"))
    assert (config.estimate_delay_s, config.delay_s) == (0.05, mission.control.delay_s)
    assert config.measurement_age_s == pytest.approx(0.144)
    assert lqr_config(mission, overrides=FlightOverrides(feedback="sensors")).measurement_age_s == pytest.approx(0.094)
    runs = {}
    for name, delay in (("late", "0.05"), ("none", "0")):
        assert main(["fly", "step-north", "--model", "control", "--feedback", "sensors", "--delay", delay,
                     "--out", str(tmp_path / name)]) == 0
        runs[name] = np.load(tmp_path / name / "log.npz")["x"]
        assert json.loads((tmp_path / name / "summary.json").read_text())["estimate_delay_s"] == float(delay)
    assert runs["late"].shape == runs["none"].shape and not np.array_equal(runs["late"], runs["none"])


@pytest.mark.parametrize("args, words", [
    (["i-a", "--position", "walls"], "--position chooses the position sensor of --feedback sensors"),
    (["i-a", "--feedback", "sensors", "--delay", "0.07"], "estimate_delay_s = 0.07 s is not a whole number"),
    (["i-a", "--delay", "0.07"], "not a whole number of control periods"),
    (["i-a", "--delay", "-0.05"], "--delay"),
    (["i-a", "--delay", "2"], "--delay"),
    (["iii-a", "--feedback", "sensors", "--position", "walls"], "does not contain the goal"),
    (["i-a", "--feedback", "kalman"], "--feedback"),
    (["rendezvous-1", "--feedback", "sensors"], "is a rendezvous mission"),
])
def test_what_fly_cannot_do_is_refused_in_one_line(args, words, tmp_path, capsys):
    try:
        code = main(["fly", *args, "--out", str(tmp_path / "f")])
    except SystemExit as exit:  # argparse's refusals
        code = exit.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not (tmp_path / "f").exists()


def test_a_delay_as_long_as_the_flight_is_refused(tmp_path, capsys):
    path = tmp_path / "short.toml"
    path.write_text(missions.load("step-north").source.read_text().replace("duration_s = ", "duration_s = 1.0 #", 1))
    assert main(["fly", str(path), "--delay", "1.0", "--out", str(tmp_path / "f")]) == 2
    assert "shorter than the flight" in capsys.readouterr().err
