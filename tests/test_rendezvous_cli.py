"""``quad-drake rendezvous`` (chapter 6): the output set, Table 6.6, the replay, bad input, the
chapter 6 report. Kinematic runs take milliseconds; one flown step shows the flown path end to end."""

import json

import numpy as np
import pytest
from rendering import assert_renders_from_json

from quad_drake.missions import MISSIONS_DIR
from quad_drake.reports import chapter6

TABLE_6_6 = np.array(chapter6.THESIS["6.6"], dtype=float)  # x of v1..v5 at J = 0..5
SUMMARY_FIELDS = ("mission", "description", "kinematic", "centre", "law", "seed", "vehicles", "steps", "step_times_s",
                  "positions", "targets", "total_distance", "total_distance_at_steps_m", "total_distance_floor_m",
                  "min_separation_m", "min_separation_at", "hover_events", "links_lost", "groups_at_end", "split")
SPLITS = [[35.0, 22.0, 0.0], [12.0, 17.0, 0.0], [1.0, 5.0, 0.0], [27.0, 26.0, 0.0]]
"""Four vehicles, one group, that the thesis's centre without Ando's constraint splits in two
steps (v2 leaves: its links to v3 and v4 are lost)."""


def summary(out):
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize("case, steps", [("1", 5), ("2", 6), ("3", 4)])
def test_each_test_case_writes_the_output_set(case, steps, cli, tmp_path):
    out = tmp_path / "run"
    result = cli("rendezvous", case, "--kinematic", "--out", out)
    assert result.returncode == 0, result.stderr
    s = summary(out)
    assert set(SUMMARY_FIELDS) <= set(s)
    assert s["mission"] == f"rendezvous-{case}" and s["description"].startswith(f"Rendezvous test case {case}")
    assert s["kinematic"] is True and s["centre"] == "exact" and s["law"] == "ando"
    assert np.array(s["positions"]).shape == (steps + 1, 5, 3) and np.array(s["targets"]).shape == (steps, 5, 3)
    assert len(s["total_distance"]["t_s"]) == len(s["total_distance"]["d_t_m"]) == steps + 1
    assert s["total_distance_floor_m"] == 40.0  # 2 n (n - 1), section 6.5.1
    assert s["links_lost"] == [] and s["split"] is False and s["hover_events"] == []
    for figure in ("paths3d", "total_distance"):
        assert (out / f"{figure}.png").stat().st_size > 10_000
    assert not (out / "replay.html").exists()
    assert f"rendezvous-{case}" in result.stdout and "D_t" in result.stdout


@pytest.mark.parametrize("centre", ["exact", "thesis"])
def test_case_2_unconstrained_is_table_6_6(centre, cli, tmp_path):
    result = cli("rendezvous", "2", "--kinematic", "--law", "unconstrained", "--centre", centre, "--steps", "5",
                 "--out", tmp_path / "run")
    assert result.returncode == 0, result.stderr
    positions = np.array(summary(tmp_path / "run")["positions"])
    np.testing.assert_allclose(positions[:, :, 0].T, TABLE_6_6, atol=1e-9)
    np.testing.assert_allclose(positions[:, :, 1:], 10.0, atol=1e-9)


def test_html_writes_a_replay_and_a_rerun_replaces_the_set(cli, tmp_path):
    out = tmp_path / "run"
    assert cli("rendezvous", "3", "--kinematic", "--html", "--out", out).returncode == 0
    page = (out / "replay.html").read_text()
    assert "<title>rendezvous-3: 5 vehicles, kinematic" in page and "quad-drake-legend" in page
    assert "5 vehicles: body in a sphere of diameter 2 m" in page and len(page) > 1_000_000  # the scene is embedded
    assert cli("rendezvous", "3", "--kinematic", "--steps", "2", "--out", out).returncode == 0
    assert summary(out)["steps"] == 2 and not (out / "replay.html").exists()  # one set, replaced whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temporary directory left


def test_a_split_is_exit_1_and_ando_keeps_the_group(cli, tmp_path):
    text = (MISSIONS_DIR / "rendezvous-1.toml").read_text()
    start, end = text.index("positions = ["), text.index("]\nvisibility_m")
    text = text[:start] + f"positions = {SPLITS}" + text[end + 1:]
    path = tmp_path / "splits.toml"
    path.write_text(text.replace("steps = 5", "steps = 2"))
    result = cli("rendezvous", path, "--kinematic", "--centre", "thesis", "--law", "unconstrained",
                 "--out", tmp_path / "a")
    assert result.returncode == 1, result.stderr
    s = summary(tmp_path / "a")
    assert s["split"] is True and s["groups_at_end"] == [[0, 2, 3], [1]]
    assert [lost["vehicles"] for lost in s["links_lost"]] == [[1, 2], [1, 3]]
    assert cli("rendezvous", path, "--kinematic", "--centre", "thesis", "--out", tmp_path / "b").returncode == 0
    assert summary(tmp_path / "b")["links_lost"] == []


@pytest.mark.parametrize("args, message", [
    (["9", "--kinematic"], "unknown mission '9'"),
    (["i-b", "--kinematic"], "i-b is a trajectory mission, not a rendezvous one"),
    (["1", "--kinematic", "--steps", "0"], "--steps: must be in [1, 1000]"),
    (["1", "--kinematic", "--steps", "1001"], "--steps: must be in [1, 1000]"),
    (["1", "--kinematic", "--centre", "middle"], "--centre: invalid choice"),
    (["1", "--kinematic", "--law", "fast"], "--law: invalid choice"),
    (["1", "--kinematic", "--feedback", "sensors"], "--kinematic runs the law alone"),
    (["1", "--feedback", "kalman"], "--feedback: invalid choice"),
], ids=["unknown-case", "not-rendezvous", "steps-0", "steps-1001", "centre", "law", "kinematic-sensors", "feedback"])
def test_bad_input_exits_2_with_one_line(args, message, cli, tmp_path):
    result = cli("rendezvous", *args, "--out", tmp_path / "run")
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and message in result.stderr, result.stderr
    assert not (tmp_path / "run").exists()


def test_a_directory_holding_other_files_is_refused(cli, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    result = cli("rendezvous", "1", "--kinematic", "--out", tmp_path)
    assert result.returncode == 2 and "a rendezvous run's outputs (notes.txt)" in result.stderr
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_the_quick_chapter_6_report_has_the_kinematic_tables(cli, tmp_path):
    result = cli("report", "--chapter", "6", "--quick", "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    text = (tmp_path / "reproduction-ch6.md").read_text()
    for table in ("Table 6.6", "Table 6.2", "Table 6.4", "Table 6.5", "Table 6.7"):
        assert table in text
    assert "Largest difference from the thesis: 0 m (thesis centre), 0 m (exact centre)" in text
    assert "Not in this copy" in text
    data = json.loads((tmp_path / "reproduction-ch6.json").read_text())
    assert data["mode"] == "quick" and data["flown"] is None
    assert all((tmp_path / "reproduction-ch6" / f).stat().st_size > 10_000 for f in data["figures"])
    assert_renders_from_json(tmp_path, chapter6.NAME, chapter6.Chapter6Report)


def test_flown_mode_calls_fly_rendezvous(cli, tmp_path, monkeypatch):
    from quad_drake import rendezvous_flight
    from quad_drake.rendezvous import CircumcenterLaw, kinematic_run

    calls = []

    def fake(mission, *, centre="exact", law="ando", steps=None, seed=0, model="full", progress=None, **kwargs):
        calls.append({"mission": mission.id, "centre": centre, "law": law, "steps": steps, "seed": seed})
        progress(5.0, 10.0)
        spec = mission.rendezvous
        return kinematic_run(CircumcenterLaw(spec.visibility_m, spec.step_s, centre, law), spec.positions, steps or 1)

    monkeypatch.setattr(rendezvous_flight, "fly_rendezvous", fake)
    result = cli("rendezvous", "2", "--centre", "thesis", "--law", "unconstrained", "--steps", "2", "--seed", "7",
                 "--out", tmp_path / "run")
    assert result.returncode == 0, result.stderr
    assert calls == [{"mission": "rendezvous-2", "centre": "thesis", "law": "unconstrained", "steps": 2, "seed": 7}]
    assert summary(tmp_path / "run")["steps"] == 2


def test_one_flown_step_writes_the_output_set(cli, tmp_path):
    out = tmp_path / "run"
    result = cli("rendezvous", "1", "--steps", "1", "--html", "--out", out)
    assert result.returncode == 0, result.stderr
    s = summary(out)
    assert s["kinematic"] is False and s["seed"] == 0 and s["steps"] == 1
    assert len(s["total_distance"]["t_s"]) > 2  # dense paths, not only the steps
    assert all((out / f).exists() for f in ("paths3d.png", "total_distance.png", "replay.html"))


def test_a_swarm_flies_on_its_sensors(tmp_path):
    """Issue 22 item 4: every vehicle on its own EKF's estimate (chapter 7's sensors and motion
    capture); the step ends near the truth-fed swarm's, each estimate within millimetres."""
    from quad_drake import missions
    from quad_drake.rendezvous_flight import fly_rendezvous

    mission = missions.load("rendezvous-1")
    on_sensors = fly_rendezvous(mission, steps=1, feedback="sensors")
    on_truth = fly_rendezvous(mission, steps=1)
    assert on_sensors.extra["feedback"] == "sensors" and "position_estimate_rms_m" not in on_truth.extra
    assert len(on_sensors.extra["position_estimate_rms_m"]) == 5
    assert max(on_sensors.extra["position_estimate_rms_m"]) < 0.01
    assert max(on_sensors.extra["position_estimate_worst_m"]) < 0.05
    final = np.linalg.norm(on_sensors.positions[-1] - on_truth.positions[-1], axis=1)
    assert final.max() < 0.5 and not np.array_equal(on_sensors.positions, on_truth.positions)
