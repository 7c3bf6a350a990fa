"""The failure contract of the quad-drake command (docs/decisions.md, Failure contract and
outputs): one line and an exit code for every ending, flights written as a whole set, outputs
checked before the work and mission ids that stay inside the output folder."""

import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from quad_drake import flight
from quad_drake.atomic import (
    FOLDER,
    MARKER,
    OutputPathError,
    check_writable,
    replaced_directory,
    signals_deferred,
)
from quad_drake.flatness import FlatnessSingularityError, flat_to_state_input
from quad_drake.missions import MISSIONS_DIR, MissionError, load

CLI = [sys.executable, "-m", "quad_drake.cli"]


def run_cli(*args, **kwargs):
    return subprocess.run([*CLI, *map(str, args)], check=False, capture_output=True, text=True, **kwargs)


def run_patched(patch: str, *args, env=None):
    """The command in a new process after ``patch`` (Python) ran: an unexpected error on demand."""
    code = f"import sys\n{textwrap.dedent(patch)}\nfrom quad_drake.cli import main\nsys.exit(main({list(map(str, args))!r}))"
    return subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, env=env)


def one_line(stderr: str) -> str:
    assert "Traceback" not in stderr and "Warning" not in stderr, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    return lines[0]


def mission_file(folder: Path, name: str, **changes) -> Path:
    """A copy of mission i-a named ``name``, with top-level ``changes`` and ``goal`` replaced."""
    text = (MISSIONS_DIR / "i-a.toml").read_text()
    for key, value in changes.items():
        text = text.replace(next(line for line in text.splitlines() if line.startswith(f"{key} =")),
                            f"{key} = {value}")
    path = folder / name
    path.write_text(text)
    return path


# --- unexpected errors ------------------------------------------------------------------------


def test_an_unexpected_error_is_one_line_with_its_traceback_in_the_output_directory(tmp_path):
    out = tmp_path / "plan"
    result = run_patched("""
        from quad_drake.planning import output_space
        def solve(self):
            raise RuntimeError("planner exploded\\non two lines")
        output_space.OutputSpacePlanner.solve = solve
    """, "plan", "i-a", "--out", out)
    assert result.returncode == 1
    line = one_line(result.stderr)
    (log,) = tmp_path.glob("plan.error-*.log")  # beside the output directory, never inside it
    assert line == f"quad-drake: internal error: RuntimeError: planner exploded on two lines (full traceback in {log})"
    text = log.read_text()
    assert text.startswith("quad-drake plan i-a --out") and "Traceback" in text and "planner exploded" in text


def test_an_unexpected_error_without_an_output_directory_logs_to_the_temp_dir(tmp_path):
    result = run_patched("""
        from quad_drake import missions
        missions.list_missions = lambda: 1 / 0
    """, "missions", env={**os.environ, "TMPDIR": str(tmp_path)})
    assert result.returncode == 1
    line = one_line(result.stderr)
    assert line.startswith("quad-drake: internal error: ZeroDivisionError: division by zero (full traceback in ")
    (log,) = tmp_path.glob("quad-drake-error-*.log")
    assert str(log) in line and "ZeroDivisionError" in log.read_text()


# --- interrupts and pipes ---------------------------------------------------------------------


@pytest.mark.parametrize("delay_s", [0.8, 1.5, 3.0])
def test_ctrl_c_during_start_up_is_one_line_and_exit_130(delay_s, tmp_path):
    # mission i-a flown for 600 s on the Python full model: 15 s here, so that a signal at 3 s
    # still falls before the outputs on a machine several times faster (i-a itself took 2.8 s)
    long = tmp_path / "long.toml"
    long.write_text((MISSIONS_DIR / "i-a.toml").read_text().replace("duration_s = 7.0", "duration_s = 600.0"))
    process = subprocess.Popen([*CLI, "fly", str(long), "--model", "full", "--form", "python",
                                "--out", str(tmp_path / "f")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    time.sleep(delay_s)  # importing Drake, scipy and matplotlib takes about a second; then the flight
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert (process.returncode, stderr) == (130, "quad-drake: interrupted\n")
    assert not (tmp_path / "f").exists()


@pytest.mark.parametrize(("signum", "expected"), [(signal.SIGINT, (130, "quad-drake: interrupted\n")),
                                                  (signal.SIGTERM, (143, "quad-drake: terminated\n"))])
def test_an_interrupt_inside_the_solvers_callback_is_still_an_interrupt(signum, expected, tmp_path):
    """SNOPT's callback turns the KeyboardInterrupt into a RuntimeError; it is still reported as one."""
    result = run_patched(f"""
        import signal
        from quad_drake.planning import program
        cached = program.NonlinearProgram._cached
        def interrupted(self, z):
            if self.evaluations == 3:
                signal.raise_signal({int(signum)})
            return cached(self, z)
        program.NonlinearProgram._cached = interrupted
    """, "plan", "i-a", "--out", tmp_path / "plan")
    assert (result.returncode, result.stderr) == expected


def test_output_into_a_closed_pipe_exits_0_silently():
    process = subprocess.Popen([*CLI, "missions"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.close()  # the reader went away before the first line
    assert process.wait(timeout=60) == 0
    assert process.stderr.read() == b""
    shell = subprocess.run(["bash", "-c", f"set -o pipefail; {' '.join(CLI)} missions | head -1"],
                           check=False, capture_output=True, text=True)
    assert (shell.returncode, shell.stderr) == (0, "")
    assert len(shell.stdout.splitlines()) == 1


# --- a flight's outputs are one set -----------------------------------------------------------


def flight_files(out: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


def assert_no_temporaries(out: Path):
    left = sorted(out.parent.glob(f".{out.name}.*")) + sorted(out.glob("*.tmp*")) + \
        sorted(p for p in out.glob(".*") if p.name != MARKER)
    assert not left, left


def test_sigterm_leaves_the_previous_set_or_the_new_one_and_no_temporaries(tmp_path):
    out = tmp_path / "ia"
    first = run_cli("fly", "i-a", "--seed", "1", "--out", out)
    assert first.returncode == 0, first.stderr
    previous, previous_seed = flight_files(out), 1
    early = random.Random(11).uniform(0.5, 6.0)
    for seed, when in ((2, "writing"), (3, early)):
        start = time.time() - 1.0  # file times are coarser than the clock
        process = subprocess.Popen([*CLI, "fly", "i-a", "--seed", str(seed), "--out", str(out)],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if when == "writing":  # as soon as the new set's temporary directory exists
            while not list(tmp_path.glob(".ia.tmp-*")) and process.poll() is None:
                time.sleep(0.005)
        else:
            time.sleep(when)
        process.send_signal(signal.SIGTERM)
        _, stderr = process.communicate(timeout=120)
        assert process.returncode in (143, 0), (when, stderr)
        if process.returncode == 143:
            assert stderr == "quad-drake: terminated\n"
        assert_no_temporaries(out)
        now = flight_files(out)
        assert set(now) == set(previous), when
        written_by = json.loads(now["summary.json"])["seed"]
        assert written_by in (previous_seed, seed), when
        if written_by == previous_seed:
            assert now == previous, f"{when}: the previous set was changed"
        else:  # the new set, whole: every file written by this run
            assert all((out / name).stat().st_mtime >= start for name in now), when
            previous, previous_seed = now, seed


def test_a_failed_write_keeps_the_previous_directory(tmp_path):
    out = tmp_path / "set"
    with replaced_directory(out) as tmp:
        (tmp / "summary.json").write_text("old")
    previous = flight_files(out)
    assert set(previous) == {"summary.json", MARKER}
    with pytest.raises(RuntimeError, match="a figure failed"), replaced_directory(out) as tmp:
        (tmp / "summary.json").write_text("new")
        raise RuntimeError("a figure failed")
    assert flight_files(out) == previous
    assert_no_temporaries(out)
    with replaced_directory(out) as tmp:
        (tmp / "log.npz").write_text("new")
    assert set(flight_files(out)) == {"log.npz", MARKER} and (out / "log.npz").read_text() == "new"
    assert_no_temporaries(out)


def test_a_symlinked_output_directory_is_replaced_at_its_target(tmp_path):
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    with replaced_directory(link) as tmp:
        (tmp / "summary.json").write_text("{}")
    assert link.is_symlink() and (target / "summary.json").exists()


def test_signals_are_held_while_temporary_files_are_made():
    with pytest.raises(KeyboardInterrupt), signals_deferred():
        signal.raise_signal(signal.SIGINT)
        reached_the_end = True
    assert reached_the_end


# --- outputs checked before the work ----------------------------------------------------------


@pytest.fixture
def no_work(monkeypatch):
    """Planning or simulating fails the test: the checks must come first."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the work started before the outputs were checked")

    monkeypatch.setattr(flight, "plan_reference", forbidden)
    monkeypatch.setattr(flight, "simulate", forbidden)
    monkeypatch.setattr("quad_drake.analysis.sweep_flight.plan_reference", forbidden)
    monkeypatch.setattr("quad_drake.analysis.sweep_flight.simulate", forbidden)
    monkeypatch.setattr("quad_drake.planning.output_space.OutputSpacePlanner.solve", forbidden)
    monkeypatch.setattr("quad_drake.analysis.envelope_report.envelope_report", forbidden)


def test_unwritable_outputs_exit_2_before_the_work(cli, no_work, tmp_path):
    a_file = tmp_path / "file"
    a_file.write_text("")
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    cases = [
        (["fly", "i-a", "--out", a_file], "exists and is not a directory"),
        (["fly", "step-north", "--out", a_file / "sub"], "is not a directory"),
        (["fly", "i-a", "--out", foreign], "was not written by quad-drake as a flight's outputs (notes.txt)"),
        (["plan", "i-a", "--json", tmp_path], "is a directory, not a file"),
        (["plan", "i-a", "--out", a_file], "exists and is not a directory"),
        (["envelope", "--out", a_file], "exists and is not a directory"),
        (["envelope", "--json", tmp_path], "is a directory, not a file"),
        (["sweep", "sweeps/wind_x.toml", "--out", tmp_path], "is a directory, not a file"),
        (["bench", "--json", tmp_path], "is a directory, not a file"),
    ]
    for args, expected in cases:
        result = cli(*args)
        assert result.returncode == 2, (args, result.stderr)
        assert expected in one_line(result.stderr), (args, result.stderr)
    assert (foreign / "notes.txt").read_text() == "keep me"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_a_read_only_directory_is_refused(tmp_path):
    tmp_path.chmod(0o555)
    try:
        with pytest.raises(OutputPathError, match="is not writable"):
            check_writable(tmp_path / "out", FOLDER)
    finally:
        tmp_path.chmod(0o755)


def test_the_unwritable_out_check_holds_in_a_real_process(tmp_path):
    (tmp_path / "file").write_text("")
    result = run_cli("fly", "i-a", "--out", tmp_path / "file")
    assert result.returncode == 2
    assert one_line(result.stderr) == f"quad-drake: {tmp_path / 'file'}: exists and is not a directory"


# --- mission ids ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["...toml", "..toml", ".hidden.toml", "-dash.toml", "with space.toml"])
def test_a_file_name_that_is_not_an_id_is_refused(name, cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = mission_file(tmp_path, name)
    result = cli("fly", f"./{name}")
    assert result.returncode == 2
    line = one_line(result.stderr)
    assert name in line and "not an id" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]  # nothing written beside it
    with pytest.raises(MissionError, match="not an id"):
        load(path)


def test_ids_with_dots_dashes_and_underscores_load(tmp_path):
    assert load(mission_file(tmp_path, "i-a_v2.1.toml")).id == "i-a_v2.1"


# --- numeric warnings -------------------------------------------------------------------------


def test_an_overflowing_flat_map_is_a_singularity_not_a_warning():
    sigma = np.zeros((5, 4, 3))
    sigma[2, 0, 1] = 1e200  # an acceleration whose square overflows
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(FlatnessSingularityError, match="overflows") as caught:
            flat_to_state_input(sigma)
    assert caught.value.condition == "non-finite" and caught.value.index == 1


@pytest.mark.parametrize("changes", [{"duration_s": "1e-6"}, {"position": "[1e308, 0.0, -5.0]"}],
                         ids=["microsecond", "huge-goal"])
def test_an_extreme_mission_ends_in_at_most_one_line_without_warnings(changes, tmp_path):
    """Planned (exit 1: no feasible plan, whose singular reference is not sampled) or, once the
    schema bounds such values, refused (exit 2)."""
    result = run_cli("plan", mission_file(tmp_path, "extreme.toml", **changes), "--out", tmp_path / "plan")
    assert result.returncode in (1, 2), result.stderr
    if result.stderr.strip():
        one_line(result.stderr)
    assert "Warning" not in result.stdout and "Traceback" not in result.stdout
