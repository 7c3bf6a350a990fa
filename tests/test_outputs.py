"""The output rule (quad_drake.atomic; docs/decisions.md, Failure contract and outputs): nothing a
user owns is ever replaced or deleted — foreign files, devices, FIFOs, symbolic links, the run's
own inputs — and a signal in the last instant of a command still gives its exit code and line."""

import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quad_drake import flight
from quad_drake.atomic import (
    FILE,
    MARKER,
    SET,
    OutputPathError,
    listed_outputs,
    output_target,
    prune_outputs,
    replaced_directory,
    write_atomic,
)
from quad_drake.missions import MISSIONS_DIR


@pytest.fixture
def no_work(monkeypatch):
    """Planning or simulating fails the test: refusals come before the work."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the work started before the outputs were checked")

    monkeypatch.setattr(flight, "plan_reference", forbidden)
    monkeypatch.setattr(flight, "simulate", forbidden)
    monkeypatch.setattr("quad_drake.planning.output_space.OutputSpacePlanner.solve", forbidden)


def one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def a_set(out: Path, **files) -> Path:
    with replaced_directory(out, "a flight") as tmp:
        for name, text in files.items():
            (tmp / name).write_text(text)
    return out


# --- sets replace only what they wrote ---------------------------------------------------------


def test_a_users_folder_of_pictures_is_refused_and_kept(cli, no_work, tmp_path):
    pics = tmp_path / "pics"
    pics.mkdir()
    (pics / "holiday.png").write_bytes(b"\x89PNG mine")
    result = cli("fly", "i-a", "--out", pics)
    assert result.returncode == 2
    assert "was not written by quad-drake as a flight's outputs (holiday.png)" in one_line(result.stderr)
    assert (pics / "holiday.png").read_bytes() == b"\x89PNG mine"
    assert sorted(p.name for p in pics.iterdir()) == ["holiday.png"]


def test_a_file_added_to_an_earlier_set_stops_the_next_one(cli, no_work, tmp_path):
    out = a_set(tmp_path / "ia", **{"summary.json": "{}", "position.png": "old"})
    assert listed_outputs(out) == {"summary.json", "position.png"}
    (out / "holiday.png").write_text("mine")
    result = cli("fly", "i-a", "--out", out)
    assert result.returncode == 2 and "holds files that are not a flight's outputs (holiday.png)" in result.stderr
    assert (out / "holiday.png").read_text() == "mine"


def test_an_own_set_and_an_empty_folder_are_replaced(tmp_path):
    out = a_set(tmp_path / "ia", **{"summary.json": "1"})
    a_set(out, **{"log.npz": "2"})
    assert sorted(p.name for p in out.iterdir()) == sorted([MARKER, "log.npz"])
    empty = tmp_path / "empty"
    empty.mkdir()
    a_set(empty, **{"summary.json": "3"})
    assert (empty / "summary.json").read_text() == "3"


def test_a_file_arriving_during_the_work_stops_the_swap(tmp_path):
    out = a_set(tmp_path / "ia", **{"summary.json": "old"})
    with pytest.raises(OutputPathError, match="holiday.png"), replaced_directory(out, "a flight") as tmp:
        (tmp / "summary.json").write_text("new")
        (out / "holiday.png").write_text("mine")  # the user saves a file while the flight runs
    assert (out / "holiday.png").read_text() == "mine" and (out / "summary.json").read_text() == "old"
    assert not list(tmp_path.glob(".ia.*"))


def test_a_forged_or_broken_marker_proves_nothing(tmp_path):
    out = tmp_path / "ia"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    for text in ("not json", '{"files": ["notes.txt"]}', '{"written_by": "quad-drake", "files": [1]}'):
        (out / MARKER).write_text(text)
        with pytest.raises(OutputPathError, match="was not written by quad-drake"):
            output_target(out, SET, what="a flight")


def test_a_set_may_not_hold_an_input_of_its_run(cli, no_work, tmp_path):
    out = a_set(tmp_path / "ia", **{"summary.json": "{}"})
    mission = out / "summary.json"  # listed, so only the input rule can refuse it
    with pytest.raises(OutputPathError, match=r"holds an input of this run \(summary.json\)"):
        output_target(out, SET, inputs=[mission], what="a flight")
    folder = tmp_path / "mine"
    folder.mkdir()
    own = folder / "i-a.toml"
    own.write_text((MISSIONS_DIR / "i-a.toml").read_text())
    result = cli("fly", own, "--out", folder)
    assert result.returncode == 2 and own.exists()


def test_stale_report_figures_are_pruned_but_a_users_files_are_kept(tmp_path):
    folder = tmp_path / "report"
    folder.mkdir()
    for name in ("a.png", "b.png", "mine.png"):
        (folder / name).write_text(name)
    prune_outputs(folder, ["a.png", "b.png"], "a report")  # the first report: mine.png is not listed
    prune_outputs(folder, ["a.png"], "a report")
    assert sorted(p.name for p in folder.iterdir()) == sorted([MARKER, "a.png", "mine.png"])


# --- files: regular or new, never an input -----------------------------------------------------


def test_devices_and_fifos_are_refused_and_stay_what_they_are(cli, no_work, tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for target in (fifo, Path(os.devnull)):
        result = cli("plan", "i-a", "--json", target)
        assert result.returncode == 2 and "is not a regular file" in one_line(result.stderr), result.stderr
        with pytest.raises(OutputPathError, match="is not a regular file"):
            write_atomic(target, lambda tmp: Path(tmp).write_text("x"))
    assert stat.S_ISFIFO(fifo.stat().st_mode) and stat.S_ISCHR(os.stat(os.devnull).st_mode)
    link = tmp_path / "to-null"
    link.symlink_to(os.devnull)
    with pytest.raises(OutputPathError, match="is not a regular file"):
        output_target(link, FILE)


def test_a_symbolic_link_is_written_at_its_target_by_every_writer(tmp_path):
    target = tmp_path / "target.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_atomic(link, lambda tmp: Path(tmp).write_text("new"))
    assert link.is_symlink() and target.read_text() == "new"
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "later.json")
    write_atomic(dangling, lambda tmp: Path(tmp).write_text("made"))
    assert dangling.is_symlink() and (tmp_path / "later.json").read_text() == "made"
    set_target = tmp_path / "set"
    set_link = tmp_path / "set-link"
    set_link.symlink_to(set_target, target_is_directory=True)
    a_set(set_link, **{"summary.json": "{}"})
    assert set_link.is_symlink() and (set_target / "summary.json").exists()


def test_an_input_is_never_overwritten(cli, no_work, tmp_path):
    spec = tmp_path / "S.toml"
    spec.write_text((MISSIONS_DIR.parent / "sweeps" / "wind_x.toml").read_text())
    before = spec.read_bytes()
    link = tmp_path / "also-S.toml"
    link.symlink_to(spec)
    for out in (spec, link):
        result = cli("sweep", spec, "--out", out)
        assert result.returncode == 2 and "is an input of this run" in one_line(result.stderr), result.stderr
    mission = tmp_path / "m.toml"
    mission.write_text((MISSIONS_DIR / "i-a.toml").read_text())
    result = cli("plan", mission, "--json", mission)
    assert result.returncode == 2 and "is an input of this run" in one_line(result.stderr)
    assert spec.read_bytes() == before and mission.read_text() == (MISSIONS_DIR / "i-a.toml").read_text()


# --- the last instant --------------------------------------------------------------------------


@pytest.mark.parametrize(("signum", "delay_s"), [(signal.SIGINT, 0.02), (signal.SIGTERM, 0.1)])
def test_a_signal_after_the_last_line_still_exits_by_the_contract(signum, delay_s, tmp_path):
    """Before, the interpreter's shutdown (~0.25 s) died by the signal: -2 / -15 and no line."""
    process = subprocess.Popen([sys.executable, "-m", "quad_drake.cli", "fly", "step-north", "--out",
                                str(tmp_path / "f")], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    line = ""
    while not line.startswith("wrote") and process.poll() is None:
        line = process.stderr.readline()
    time.sleep(delay_s)
    process.send_signal(signum)
    rest = process.stderr.read()
    code = process.wait(timeout=60)
    expected = {signal.SIGINT: (130, "quad-drake: interrupted\n"), signal.SIGTERM: (143, "quad-drake: terminated\n")}
    assert (code, rest) in ((0, ""), expected[signum]), (code, rest)
    assert (tmp_path / "f" / "summary.json").exists()
