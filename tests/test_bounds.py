"""Work bounded by its inputs (issue 24, "Hangs, memory and time"; docs/decisions.md, "Work
bounded by its inputs"): sweep parameters bounded as the mission fields they replace, rendezvous
sizes refused before anything is built, and the largest accepted inputs run under a 4 GB
address-space cap."""

from __future__ import annotations

import math
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quad_drake import limits
from quad_drake.analysis.sweep_spec import SweepSpecError, design, load_spec
from quad_drake.analysis.sweep_flight import SweepFlightParameters, sweep_flight
from quad_drake.missions import ControlSpec, MissionError, StartState, load
from quad_drake.schema import settings
from quad_drake.systems.wind_spec import WindSpec

REPO = Path(__file__).resolve().parent.parent
CAP = 4 << 30


def _capped():
    resource.setrlimit(resource.RLIMIT_AS, (CAP, CAP))


def quad_drake(*args, cwd=None, timeout=60, env=None) -> subprocess.CompletedProcess:
    """The command in a subprocess under the 4 GB address-space cap."""
    return subprocess.run([sys.executable, "-m", "quad_drake.cli", *map(str, args)], preexec_fn=_capped,
                          capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env)


def refused(done: subprocess.CompletedProcess, *words: str) -> None:
    """Exit 2 with one line on stderr holding ``words``."""
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr[-2000:]
    assert all(word in lines[0] for word in words), lines[0]


def spec(tmp_path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# -- sweep parameters: the mission schema's bounds, one definition -----------------------------


def _setting(cls, name):
    return next(s for f, s in settings(cls) if f.name == name)


def test_sweep_flight_parameters_share_the_mission_fields_bounds():
    shared = {"delay_s": (ControlSpec, "delay_s"), "weights": (ControlSpec, "weights"),
              "model": (ControlSpec, "model"), "wind_x": (WindSpec, "constant"),
              "gust_variance": (WindSpec, "gust_variance"), "dx": (StartState, "position"),
              "dvz": (StartState, "velocity"), "droll_deg": (StartState, "attitude")}
    for name, (cls, field) in shared.items():
        ours, theirs = _setting(SweepFlightParameters, name), _setting(cls, field)
        assert ours.range is theirs.range and ours.choices == theirs.choices, name
    assert _setting(SweepFlightParameters, "mass_kg").range is limits.PLANT_MASS
    import inspect
    assert list(inspect.signature(sweep_flight).parameters) == [f.name for f, _ in settings(SweepFlightParameters)]


@pytest.mark.parametrize("body, words", [
    ('[fixed]\nmission = "ii-b"\ndelay_s = 1e6\n', ("fixed.delay_s", "[0, 1] s", "line 3")),
    ('[fixed]\nmission = "ii-b"\n[grid]\nmass_kg = [0.44, -0.4]\n', ("grid.mass_kg[1]", "kg", "line 4")),
    ('[fixed]\nmission = "rendezvous-1"\n', ("fixed.mission", "rendezvous mission")),
    ('[fixed]\nmission = "no-such-mission"\n', ("fixed.mission", "unknown mission")),
    ('[fixed]\nmission = "ii-b"\n[random]\nruns = 3\nwind_x = {uniform = [0, 31]}\n', ("random.wind_x.uniform[1]",)),
    ('[fixed]\nmission = "ii-b"\n[random]\nruns = 3\nweights = {choice = ["thesis", "bold"]}\n',
     ("random.weights.choice[1]", "allowed: thesis, identity")),
])
def test_sweep_values_outside_the_mission_bounds_are_refused(tmp_path, body, words):
    with pytest.raises(SweepSpecError) as err:
        load_spec(spec(tmp_path, body))
    assert "\n" not in str(err.value) and all(word in str(err.value) for word in words), str(err.value)


def test_normal_draws_outside_the_bounds_are_refused_before_any_run(tmp_path):
    path = spec(tmp_path, '[fixed]\nmission = "ii-b"\n[random]\nruns = 50\ndelay_s = {normal = [0.1, 0.5]}\n')
    with pytest.raises(SweepSpecError, match=r"random\.delay_s\.normal\[\d+\]: must be in \[0, 1\] s"):
        design(path)
    done = quad_drake("sweep", path, "--out", tmp_path / "t.parquet", "--workers", "1", cwd=tmp_path)
    refused(done, "random.delay_s.normal")
    assert not (tmp_path / "t.parquet").exists()


def test_the_delay_sweep_is_refused_at_once_with_one_line(tmp_path):
    path = spec(tmp_path, '[fixed]\nmission = "ii-b"\ndelay_s = 1e6\n')
    refused(quad_drake("sweep", path, "--out", tmp_path / "t.parquet", timeout=30), "fixed.delay_s", "got 1000000")


@pytest.mark.parametrize("values, name", [
    (dict(mission="ii-b", delay_s=1e6), "delay_s"), (dict(mission="ii-b", mass_kg=-0.4), "mass_kg"),
    (dict(mission="rendezvous-1"), "mission"), (dict(mission="ii-b", droll_deg=math.nan), "droll_deg"),
])
def test_sweep_flight_refuses_its_own_arguments_before_flying(values, name):
    with pytest.raises(ValueError, match=f"^{name}: "):
        sweep_flight(**values)


def test_the_repository_sweeps_are_within_the_bounds():
    for path in sorted((REPO / "sweeps").glob("*.toml")):
        design(path)


# -- rendezvous: steps and sizes ---------------------------------------------------------------


def rendezvous_file(tmp_path, vehicles: int, steps: int = 1, step_s: float = 10.0, duration_s: float | None = None,
                    name: str = "swarm.toml") -> Path:
    """A rendezvous of ``vehicles`` vehicles on a 4 m cubic grid (every one sees several others)."""
    side = math.ceil(vehicles ** (1 / 3))
    rows = "".join(f"  [{4.0 * (k % side)}, {4.0 * (k // side % side)}, {-10 - 4.0 * (k // side // side)}],\n"
                   for k in range(vehicles))
    duration = steps * step_s if duration_s is None else duration_s
    return spec(tmp_path, f'description = "{vehicles} vehicles"\nkind = "rendezvous"\nduration_s = {duration}\n'
                          f'[rendezvous]\npositions = [\n{rows}]\nsteps = {steps}\nstep_s = {step_s}\n'
                          f'[planner]\nmethod = "direct"\narrival_s = {step_s}\n', name)


def test_steps_beyond_the_duration_are_refused():
    refused(quad_drake("rendezvous", "1", "--steps", "1000", timeout=30), "1000 steps x 10 s", "duration_s (50 s)")
    with pytest.raises(MissionError, match="60 s, longer than duration_s"):
        load("rendezvous-1").rendezvous_steps(6)
    assert load("rendezvous-1").rendezvous_steps(None) == 5


def test_a_swarm_too_large_to_fly_is_refused_before_it_is_built(tmp_path):
    path = rendezvous_file(tmp_path, limits.MAX_VEHICLES)
    refused(quad_drake("rendezvous", path, "--out", tmp_path / "out", timeout=30), "1000 vehicles",
            f"at most {limits.MAX_FLOWN_VEHICLES}")
    long = rendezvous_file(tmp_path, 6, steps=60, name="long.toml")
    refused(quad_drake("rendezvous", long, "--out", tmp_path / "out", timeout=30), "3600 vehicle-seconds")
    assert not (tmp_path / "out").exists()


def test_vehicle_steps_are_bounded_in_the_file_and_by_steps(tmp_path):
    with pytest.raises(MissionError, match=r"rendezvous\.steps: 1000 vehicles x 21 steps = 21000"):
        load(rendezvous_file(tmp_path, 1000, steps=21, step_s=1.0))
    mission = load(rendezvous_file(tmp_path, 1000, steps=20, step_s=1.0, duration_s=600.0, name="ok.toml"))
    with pytest.raises(MissionError, match="more than 20000 vehicle-steps"):
        mission.rendezvous_steps(21)


def test_min_separation_needs_no_times_x_vehicles_squared_memory():
    """200 instants of 1000 vehicles: 4.8 GB as one array, a few MB in chunks."""
    code = ("import numpy as np\n"
            "from quad_drake.rendezvous import CircumcenterLaw\n"
            "from quad_drake.rendezvous.run import RendezvousRun\n"
            "p = np.random.default_rng(3).uniform(0, 1000, (200, 1000, 3)); p[137, 5] = p[137, 801] + 1e-3\n"
            "run = RendezvousRun(CircumcenterLaw(20.0, 10.0), False, np.arange(2.0), p[:2], p[:1], np.arange(200.0), p)\n"
            "print(run.min_separation())\n")
    done = subprocess.run([sys.executable, "-c", code], preexec_fn=_capped, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    distance, t, i, j = eval(done.stdout)
    assert (round(distance, 6), t, i, j) == (round(math.sqrt(3) * 1e-3, 6), 137.0, 5, 801)


def test_min_separation_is_the_closest_pair_over_time():
    from quad_drake.rendezvous import CircumcenterLaw
    from quad_drake.rendezvous import run as run_module

    p = np.random.default_rng(1).normal(size=(300, 7, 3)) * 5
    run = run_module.RendezvousRun(CircumcenterLaw(20.0, 10.0), False, np.arange(2.0), p[:2], p[:1],
                                   np.arange(300.0) * 0.1, p)
    gaps = np.linalg.norm(p[:, :, None] - p[:, None], axis=3)
    gaps[:, range(7), range(7)] = np.inf
    k, i, j = np.unravel_index(gaps.argmin(), gaps.shape)
    assert run.min_separation() == (gaps.min(), k * 0.1, min(i, j), max(i, j))


# -- buildings ---------------------------------------------------------------------------------


def test_building_exponents_start_at_4(tmp_path):
    text = (REPO / "missions" / "vii.toml").read_text()
    with pytest.raises(MissionError, match=r"obstacles\[0\]\.exponent: must be in \[4, 32\], got 2"):
        load(spec(tmp_path, text.replace("exponent = 12", "exponent = 2"), "vii2.toml"))
    assert load(spec(tmp_path, text.replace("exponent = 12", "exponent = 4"), "vii4.toml")).obstacles[0].exponent == 4


# -- progress ----------------------------------------------------------------------------------


def test_a_flight_reports_progress_without_changing_it():
    from quad_drake.diagrams.lqr_tracking import build_lqr_diagram
    from quad_drake.flight import lqr_config
    from quad_drake.simulation import simulate

    mission = load("step-north")
    config = lqr_config(mission)
    seen = []
    quiet = simulate(build_lqr_diagram(config), mission.start.state(), 5.0)
    shown = simulate(build_lqr_diagram(config), mission.start.state(), 5.0, progress=lambda t, total: seen.append((t, total)))
    assert np.array_equal(quiet["x"], shown["x"]) and np.array_equal(quiet.t, shown.t)
    times = [t for t, _ in seen]
    assert times == sorted(times) and times[-1] == 5.0 and {total for _, total in seen} == {5.0}
    assert 5 <= len(seen) <= 7  # about once a simulated second


# -- the largest accepted inputs under a 4 GB cap (docs/mission-files.md, "Cost") --------------

LONGEST = ('description = "the longest flight accepted"\nkind = "trajectory"\nduration_s = 600.0\n'
           '[goal]\nposition = [100.0, 0.0, -5.0]\n')


def test_the_longest_mission_flies_under_4_gb(tmp_path):
    done = quad_drake("fly", spec(tmp_path, LONGEST, "longest.toml"), "--out", tmp_path / "out", timeout=300)
    assert done.returncode in (0, 1) and "Traceback" not in done.stderr, done.stderr[-2000:]
    assert (tmp_path / "out" / "summary.json").exists()


def test_the_largest_sweep_is_designed_under_4_gb(tmp_path):
    """100000 runs (the most a sweep may have), every value checked, in a capped process."""
    path = spec(tmp_path, '[fixed]\nmission = "ii-b"\n[grid]\ndelay_s = [0.0, 0.5, 1.0, 0.1]\n'
                          '[random]\nruns = 250\nseed = 1\nmass_kg = {uniform = [0.4, 0.5]}\n'
                          'wind_x = {normal = [0.0, 1.0]}\n[seeds]\ncount = 100\n')
    code = f"from quad_drake.analysis.sweep_spec import design; print(len(design({str(path)!r})))"
    done = subprocess.run([sys.executable, "-c", code], preexec_fn=_capped, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == str(limits.MAX_RUNS), done.stderr[-2000:]


@pytest.mark.slow
def test_the_largest_kinematic_swarm_runs_under_4_gb(tmp_path):
    path = rendezvous_file(tmp_path, limits.MAX_VEHICLES, steps=20, step_s=1.0)
    done = quad_drake("rendezvous", path, "--kinematic", "--out", tmp_path / "out", timeout=600)
    assert done.returncode in (0, 1) and "Traceback" not in done.stderr, done.stderr[-2000:]
    assert "20 steps" in done.stdout


@pytest.mark.slow
def test_the_largest_flown_swarm_flies_under_4_gb(tmp_path):
    path = rendezvous_file(tmp_path, limits.MAX_FLOWN_VEHICLES, steps=6, step_s=10.0)
    done = quad_drake("rendezvous", path, "--out", tmp_path / "out", timeout=1800)
    assert done.returncode in (0, 1) and "Traceback" not in done.stderr, done.stderr[-2000:]
