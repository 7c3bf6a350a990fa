"""The quad-drake command: exit codes, one-line errors, the flight output contract."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quad_drake.cli import main
from quad_drake.missions import mission_ids

BAD = sorted((Path(__file__).parent / "bad_missions").glob("*.toml"))


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "quad_drake.cli", *args], capture_output=True, text=True)


def test_missions_lists_every_mission(capsys):
    assert main(["missions"]) == 0
    out = capsys.readouterr().out
    listed = {line.split()[0] for line in out.splitlines()}
    assert listed == set(mission_ids())


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_bad_mission_file_exits_2_with_one_line_naming_the_field(path, capsys):
    expected = re.fullmatch(r"# expect: (.+)", path.read_text().splitlines()[0]).group(1).strip()
    assert main(["fly", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert path.name in err and expected in err


BAD_INPUT = (["fly", str(BAD[0])], ["fly", "no-such-mission"], ["fly", "hover-xpro", "--model", "x"],
             ["fly", "rendezvous-1"], ["bench", "no_such_benchmark"], ["frobnicate"])


@pytest.mark.parametrize("args", BAD_INPUT, ids=lambda a: "-".join(a)[:40])
def test_bad_input_exits_2_with_one_line(args, cli):
    result = cli(*args)
    assert result.returncode == 2, (args, result.stderr)
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, (args, result.stderr)


def test_bad_input_from_a_real_process_has_no_traceback():
    for args in (BAD_INPUT[0], BAD_INPUT[-1]):
        result = run_cli(*args)
        assert result.returncode == 2, (args, result.stderr)
        assert "Traceback" not in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1, (args, result.stderr)


def test_fly_writes_the_flight_output_contract(tmp_path):
    out = tmp_path / "flight"
    result = run_cli("fly", "step-north", "--model", "control", "--seed", "3", "--out", str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    for key in ("mission", "controller", "model", "seed", "reached_goal", "final_position_error_m",
                "min_clearance_m", "max_tracking_error_m", "replans", "sim_time_s", "wall_time_s"):
        assert key in summary
    assert summary["mission"] == "step-north" and summary["seed"] == 3 and summary["model"] == "control"
    log = np.load(out / "log.npz")
    for key in ("t", "x", "x_ref", "u_ref", "u", "wind"):
        assert key in log.files
    assert log["x"].shape == (len(log["t"]), 12) and log["u"].shape == (len(log["t"]), 4)
    for figure in ("position", "attitude", "inputs", "sensors"):
        assert (out / f"{figure}.png").stat().st_size > 10_000
    assert not list(out.glob("*.tmp*"))  # atomic writes leave nothing behind


def test_full_model_flight_plots_voltages(tmp_path):
    assert main(["fly", "hover-xpro", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "voltages.png").exists()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["reached_goal"] is True and summary["saturation_fraction"] == 0.0
