"""Parameter sweeps: spec validation, design, local pool and Dask backends, worker loss, Parquet,
and the inputs a sweep refuses (unregistered functions, sizes, options, outputs)."""

import os
import re
import signal
import sys
import threading
import time
import warnings
from pathlib import Path
from urllib.parse import urlparse

import dask
import numpy as np
import pandas as pd
import pytest
from sweep_functions import demo_function

from quad_drake.analysis import sweep, sweep_spec
from quad_drake.analysis.sweep import main_sweep, run_sweep, write_parquet_atomic
from quad_drake.analysis.sweep_spec import SweepSpecError, design, load_spec, validate_spec
from quad_drake.analysis.sweep_limits import MAX_WORKERS, check_scheduler, check_workers
from quad_drake.limits import MAX_RUNS

DEMO = "sweep_functions:demo_function"
TESTS_DIR = str(Path(__file__).resolve().parent)
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module", autouse=True)
def workers_import_the_demo():
    """Sweep workers import ``sweep_functions`` from this directory. Forked and spawned workers
    inherit pytest's ``sys.path``; the PYTHONPATH also covers any process started afresh."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PYTHONPATH", os.pathsep.join(p for p in (TESTS_DIR, os.environ.get("PYTHONPATH")) if p))
        yield


def demo_spec(xs=range(6), **fixed):
    return {"function": DEMO, "fixed": dict(fixed), "grid": {"x": list(xs)}}


def without_timings(df):
    return df.drop(columns=[c for c in ("elapsed_s", "wall_time_s") if c in df.columns])


def assert_every_row(df, n):
    assert df["run"].tolist() == list(range(n))


# --------------------------------------------------------------------------- design


def test_grid_is_full_factorial_in_written_order_last_key_fastest():
    runs = design({"function": DEMO, "fixed": {"y": 0.5},
                   "grid": {"x": [1.0, 2.0], "fail_if": [7, 8, 9]}}, allow_callable=True)
    assert len(runs) == 6
    assert [(r["x"], r["fail_if"]) for r in runs] == [(1.0, 7), (1.0, 8), (1.0, 9), (2.0, 7), (2.0, 8), (2.0, 9)]
    assert [r["run"] for r in runs] == list(range(6))
    assert all(r["y"] == 0.5 for r in runs)


def test_random_design_is_reproducible_from_its_seed():
    spec = {"function": DEMO, "random": {"runs": 50, "seed": 11, "x": {"uniform": [-1.0, 2.0]},
                                         "y": {"normal": [10.0, 0.5]}, "fail_if": {"choice": [1, 2.5, 4]}}}
    runs = design(spec, allow_callable=True)
    assert runs == design(spec, allow_callable=True)
    assert len(runs) == 50
    xs = np.array([r["x"] for r in runs])
    assert xs.min() >= -1.0 and xs.max() <= 2.0
    assert abs(np.mean([r["y"] for r in runs]) - 10.0) < 0.3
    assert {r["fail_if"] for r in runs} == {1, 2.5, 4}
    other = design({**spec, "random": {**spec["random"], "seed": 12}}, allow_callable=True)
    assert [r["x"] for r in other] != [r["x"] for r in runs]
    rng = np.random.default_rng(11)  # documented: one vector per parameter, in written order
    assert xs.tolist() == rng.uniform(-1.0, 2.0, size=50).tolist()


def test_seeds_replicate_every_design_point_innermost():
    runs = design({"function": DEMO, "grid": {"x": [0.0, 1.0]}, "seeds": {"count": 3, "start": 5}},
                  allow_callable=True)
    assert [(r["x"], r["seed"]) for r in runs] == [(0.0, 5), (0.0, 6), (0.0, 7), (1.0, 5), (1.0, 6), (1.0, 7)]


def test_grid_crossed_with_random_and_no_design_is_one_point():
    runs = design({"function": DEMO, "grid": {"x": [0.0, 1.0]}, "random": {"runs": 3, "y": {"uniform": [0, 1]}}},
                  allow_callable=True)
    assert len(runs) == 6 and [r["y"] for r in runs[:3]] == [r["y"] for r in runs[3:]]
    assert design({"function": DEMO, "fixed": {"x": 2.0}}, allow_callable=True) == [{"run": 0, "x": 2.0}]


def test_spec_file_defaults_to_the_flight_function(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text('[fixed]\nmission = "ii-b"\n[grid]\nwind_x = [0.0, 1.0]\n[seeds]\ncount = 2\n')
    spec = load_spec(path)
    assert spec["function"] == "quad_drake.analysis.sweep_flight:sweep_flight"
    assert len(design(path)) == 4


@pytest.mark.parametrize("spec, field", [
    ({"function": DEMO, "grdi": {"x": [1]}}, "grdi"),
    ({"function": DEMO, "grid": {"z": [1]}}, "grid.z"),
    ({"function": DEMO, "grid": {"x": 1.0}}, "grid.x"),
    ({"function": DEMO, "grid": {"x": []}}, "grid.x"),
    ({"function": DEMO, "grid": {}}, "grid"),
    ({"function": DEMO, "grid": {"x": [[1, 2]]}}, "grid.x[0]"),
    ({"function": DEMO, "grid": {"x": [1, "a"]}}, "grid.x"),
    ({"function": DEMO, "random": {"runs": 2, "x": {"choice": [1.0, True]}}}, "random.x.choice"),
    ({"function": DEMO, "fixed": {"x": 1}, "grid": {"x": [1]}}, "grid.x"),
    ({"function": DEMO, "random": {"runs": "10", "x": {"uniform": [0, 1]}}}, "random.runs"),
    ({"function": DEMO, "random": {"x": {"uniform": [0, 1]}}}, "random.runs"),
    ({"function": DEMO, "random": {"runs": 2, "x": {"uniform": [0]}}}, "random.x.uniform"),
    ({"function": DEMO, "random": {"runs": 2, "x": {"normal": [0, -1]}}}, "random.x.normal"),
    ({"function": DEMO, "random": {"runs": 2, "x": {"beta": [0, 1]}}}, "random.x"),
    ({"function": DEMO, "seeds": {"count": 0}}, "seeds.count"),
    ({"function": DEMO, "seeds": {"count": 2, "stride": 1}}, "seeds.stride"),
    ({"function": DEMO, "fixed": {"seed": 1}, "seeds": {"count": 2}}, "seeds"),
    ({"function": DEMO, "fixed": {"run": 1}}, "fixed.run"),
    ({"function": "quad_drake.no_such_module:f"}, "function"),
    ({"function": "quad_drake.analysis.sweep:no_such_function"}, "function"),
    ({"function": "not-a-path"}, "function"),
    ({"function": 3}, "function"),
    ({"fixed": {"wind_x": 1.0}}, "fixed.mission"),  # required parameter of sweep_flight
])
def test_bad_spec_raises_one_line_naming_the_field(spec, field):
    with pytest.raises(SweepSpecError) as info:
        design(spec, allow_callable=True)  # the functions are imported: an unknown one fails there
    message = str(info.value)
    assert message.startswith(f"{field}:") and "\n" not in message, message


def test_bad_toml_is_a_spec_error(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[grid\nx = [1]\n")
    with pytest.raises(SweepSpecError, match="syntax error.*line 1"):
        load_spec(path)
    with pytest.raises(SweepSpecError, match="missing.toml: <file>: no such file"):
        load_spec(tmp_path / "missing.toml")


# --------------------------------------------------------------------------- local backends


def test_local_pool_returns_every_row_and_failures_are_rows():
    df = run_sweep(demo_spec(range(8), fail_if=3), workers=2, progress=False, allow_callable=True)
    assert_every_row(df, 8)
    assert list(df.columns) == ["run", "fail_if", "x", "ok", "error", "f", "noisy", "positive", "elapsed_s"]
    assert df["ok"].tolist() == [x != 3 for x in range(8)]
    assert df.loc[3, "error"] == "ValueError: demo failure at x=3"
    assert (df.loc[df["ok"], "error"] == "").all()
    assert np.isnan(df.loc[3, "f"]) and df.loc[5, "f"] == 25.0
    assert pd.isna(df.loc[3, "positive"]) and bool(df.loc[5, "positive"])
    assert (df["elapsed_s"].dropna() >= 0).all()


def test_in_process_equals_pool_and_accepts_a_run_list():
    spec = {**demo_spec(range(4), y=1.0), "seeds": {"count": 2}}
    serial = run_sweep(spec, workers=1, progress=False, allow_callable=True)
    pool = run_sweep(design(spec, allow_callable=True), workers=2, progress=False, function=DEMO, allow_callable=True)
    pd.testing.assert_frame_equal(without_timings(serial), without_timings(pool))
    assert serial.loc[0, "noisy"] != serial.loc[1, "noisy"]  # the seed reaches the function


PARENT_STATE = {"set_in_parent": False}
"""Changed by the test process at run time: a forked worker would inherit the change."""


def probe_worker(x: float = 0.0) -> dict:
    """Sweep target reporting what the worker process inherited from the test process."""
    return {"inherited": PARENT_STATE["set_in_parent"], "pid": os.getpid()}


def test_local_pool_never_forks_the_parent(monkeypatch):
    assert sweep._pool_context().get_start_method() in ("forkserver", "spawn")
    with pytest.raises(ValueError, match="mp_context"):
        run_sweep(demo_spec(range(2)), workers=2, progress=False, mp_context="fork", allow_callable=True)
    monkeypatch.setitem(PARENT_STATE, "set_in_parent", True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        df = run_sweep({"function": probe_worker, "grid": {"x": [0.0, 1.0, 2.0]}}, workers=2, progress=False,
                       allow_callable=True)
    assert df["ok"].all(), df["error"].tolist()
    assert not df["inherited"].any()  # a fresh interpreter state, not a copy of this process
    assert os.getpid() not in df["pid"].tolist()
    assert not [w for w in caught if "fork" in str(w.message)]  # no "multi-threaded ... fork()" warning


def test_local_pool_resubmits_after_a_worker_dies(tmp_path):
    marker = tmp_path / "crashed"
    df = run_sweep(demo_spec(range(8), crash_if=2, crash_marker=str(marker), sleep_s=0.05), workers=2,
                   progress=False, allow_callable=True)
    assert marker.exists()  # a worker really died (once) ...
    assert_every_row(df, 8)
    assert df["ok"].all()  # ... and the fresh pool ran the unfinished runs


def test_local_pool_keeps_every_row_when_a_run_always_kills_its_worker():
    df = run_sweep(demo_spec(range(8), crash_if=2, sleep_s=0.2), workers=2, progress=False, allow_callable=True)
    assert_every_row(df, 8)
    assert not df.loc[2, "ok"] and df.loc[2, "error"].startswith("BrokenProcessPool: ")
    assert "lost twice" in df.loc[2, "error"] and "alone" in df.loc[2, "error"]
    others = df.drop(index=2)  # run 3 was beside run 2 when its worker died: re-run alone, fine
    assert others["ok"].all() and others["f"].tolist() == [float(x * x) for x in others["x"]]


def test_local_pool_gives_up_on_every_run_that_kills_its_worker_and_only_those():
    spec = {"function": DEMO, "grid": {"x": list(range(10)), "crash_if": [3.0]}}
    spec["grid"]["x"][7] = 3.0  # two runs kill their worker every time
    df = run_sweep(spec, workers=2, progress=False, allow_callable=True)
    assert_every_row(df, 10)
    assert df.index[~df["ok"]].tolist() == [3, 7]
    assert df.loc[df["ok"], "f"].tolist() == [float(x * x) for x in df.loc[df["ok"], "x"]]


def test_progress_shows_runs_done_failed_resubmitted_and_rate(tmp_path, capsys):
    spec = demo_spec(range(8), fail_if=3, crash_if=5, crash_marker=str(tmp_path / "crashed"))
    run_sweep(spec, workers=2, progress=True, allow_callable=True)
    err = capsys.readouterr().err
    final = err.replace("\r", "\n").strip().splitlines()[-1]
    assert final.startswith("sweep: 100%") and " 8/8 " in final, final
    assert "run/s" in final and "1 failed" in final, final  # run 3 raised
    assert re.search(r", [1-4] re-submitted", final), final  # run 5 and the runs in flight beside it (two a worker)
    run_sweep(spec, workers=2, progress=False, allow_callable=True)
    assert capsys.readouterr().err == ""


# --------------------------------------------------------------------------- Dask


@pytest.fixture(scope="module")
def cluster():
    pytest.importorskip("distributed")
    # KilledWorker after 2 deaths; one task at a time per worker, so a death suspects only that task
    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = sweep._local_cluster(2)
    yield cluster
    cluster.close()


def test_both_backends_return_identical_rows_on_their_own_workers():
    """The same spec on a local pool and on the sweep's own LocalCluster (backend="dask")."""
    pytest.importorskip("distributed")
    spec = {**demo_spec(range(5), fail_if=2), "seeds": {"count": 2}}
    on_pool = run_sweep(spec, workers=2, progress=False, backend="process", allow_callable=True)
    on_dask = run_sweep(spec, workers=2, progress=False, backend="dask", allow_callable=True)
    assert_every_row(on_pool, 10)
    assert on_pool["ok"].sum() == 8
    pd.testing.assert_frame_equal(without_timings(on_dask), without_timings(on_pool))


def test_dask_returns_every_row_identical_to_the_local_pool(cluster):
    spec = {**demo_spec(range(6), fail_if=4), "random": {"runs": 2, "seed": 3, "y": {"normal": [0, 1]}},
            "seeds": {"count": 2}}
    on_dask = run_sweep(spec, scheduler=cluster.scheduler_address, progress=False, allow_callable=True)
    on_pool = run_sweep(spec, workers=2, progress=False, allow_callable=True)
    assert_every_row(on_dask, 24)
    assert on_dask["ok"].sum() == 20
    pd.testing.assert_frame_equal(without_timings(on_dask), without_timings(on_pool))


def test_dask_reruns_the_tasks_of_a_killed_worker(cluster):
    distributed = pytest.importorskip("distributed")
    out = {}
    sweep = threading.Thread(target=lambda: out.update(df=run_sweep(
        demo_spec(range(12), sleep_s=0.3), scheduler=cluster.scheduler_address, progress=False,
        allow_callable=True)))
    with distributed.Client(cluster, set_as_default=False) as client:
        client.wait_for_workers(2, timeout=30)
        victim = sorted(client.scheduler_info()["workers"])[0]
        sweep.start()
        time.sleep(1.0)  # a few results in, both workers busy
        try:
            client.run(os._exit, 1, workers=[victim])
        except Exception:  # noqa: BLE001 - the worker dies before it can answer
            pass
        sweep.join(60)
        assert victim not in client.scheduler_info()["workers"]  # it really died (and was replaced)
    assert not sweep.is_alive()
    df = out["df"]
    assert_every_row(df, 12)
    assert df["ok"].all()
    assert df["f"].tolist() == [float(x * x) for x in range(12)]


def test_dask_run_that_always_kills_its_worker_is_an_error_row(cluster):
    df = run_sweep(demo_spec(range(5), crash_if=1), scheduler=cluster.scheduler_address, progress=False,
                   allow_callable=True)
    assert_every_row(df, 5)
    assert not df.loc[1, "ok"] and df.loc[1, "error"].startswith("KilledWorker:")
    assert df.loc[1, "error"].endswith("(lost twice: its worker died while running it; not re-submitted again)")
    for row in df.drop(index=1).itertuples():  # other runs: ok, or (rarely) collateral KilledWorker rows
        assert (row.ok and row.f == row.x ** 2) or row.error.startswith("KilledWorker:")


# --------------------------------------------------------------------------- at scale


@pytest.mark.parametrize("backend", ["process", "dask"])
def test_a_1000_run_sweep_with_a_worker_killed_mid_run_yields_1000_rows(backend, tmp_path, cluster):
    marker = tmp_path / "crashed"
    spec = {**demo_spec(range(1000), crash_if=500, crash_marker=str(marker)), "seeds": {"count": 1, "start": 3}}
    where = {"workers": 2} if backend == "process" else {"scheduler": cluster.scheduler_address}
    df = run_sweep(spec, progress=False, allow_callable=True, **where)
    assert marker.exists()  # run 500 killed its worker (SIGKILL) once ...
    assert_every_row(df, 1000)  # ... and every run still has its row, in design order
    assert df["ok"].all(), df.loc[~df["ok"], "error"].tolist()
    expected = run_sweep(spec, workers=1, progress=False, allow_callable=True)
    pd.testing.assert_frame_equal(without_timings(df), without_timings(expected))


def test_runs_in_flight_stay_bounded_and_are_submitted_in_design_order():
    from concurrent.futures import ThreadPoolExecutor

    submitted, futures, most = [], [], [0]

    class Counting(ThreadPoolExecutor):
        def submit(self, fn, *args):
            most[0] = max(most[0], 1 + sum(not f.done() for f in futures))
            submitted.append(args[1]["x"])
            futures.append(super().submit(fn, *args))
            return futures[-1]

    results = {}
    with sweep._Progress(300, False) as bar:
        sweep._run_executor(DEMO, design(demo_spec(range(300)), allow_callable=True), results, bar,
                            lambda: Counting(3), lost=(), slots=3, isolate=True)
    assert sorted(results) == list(range(300)) and all(r["ok"] for r in results.values())
    assert submitted == [float(x) for x in range(300)] and most[0] == 3


# --------------------------------------------------------------------------- real flights


def test_a_real_flight_sweep_gives_identical_rows_on_the_local_pool_and_on_dask():
    """Mission i-b in steady wind and seeded gusts (the 1000-flight study's flights, a few of them)."""
    pytest.importorskip("distributed")
    runs = design(REPO / "sweeps" / "i-b_gusts_1000.toml")
    runs = [runs[i] for i in (0, 1, 901, 902)]  # wind -2 and 2 m/s, two gust seeds each
    on_pool = run_sweep(runs, workers=2, progress=False)
    on_dask = run_sweep(runs, workers=2, backend="dask", progress=False)
    assert on_pool["ok"].all(), on_pool["error"].tolist()
    assert on_pool["run"].tolist() == [0, 1, 901, 902]
    pd.testing.assert_frame_equal(without_timings(on_dask), without_timings(on_pool))
    errors = on_pool["max_tracking_error_m"].tolist()
    assert errors[0] != errors[1] and errors[2] != errors[3]  # the gust seed reaches the flight


def test_real_flight_sweep_on_the_local_pool():
    spec = {"fixed": {"mission": "ii-b"}, "grid": {"wind_x": [0.0, 0.5]}}
    df = run_sweep(spec, workers=2, progress=False)
    assert_every_row(df, 2)
    assert df["ok"].all(), df["error"].tolist()
    for column in ("mission", "wind_x", "ok", "error", "reached_goal", "final_position_error_m",
                   "min_clearance_m", "collided", "max_tracking_error_m", "max_tilt_deg",
                   "saturation_fraction", "wall_time_s", "elapsed_s"):
        assert column in df.columns
    assert (df["final_position_error_m"] >= 0).all() and (df["elapsed_s"] > 0).all()
    assert df.attrs == {"function": "quad_drake.analysis.sweep_flight:sweep_flight", "allowed_callable": False}


@pytest.mark.slow
def test_the_1000_flight_study_with_a_worker_killed_mid_run_yields_1000_rows():
    """``sweeps/i-b_gusts_1000.toml`` on 2 local workers; one is SIGKILLed from outside mid-run."""
    psutil = pytest.importorskip("psutil")
    killed = []

    def kill_a_worker():
        """Kill the first worker (not the forkserver) that has worked two CPU seconds (its imports
        and its first flights): mid-run on any machine, the 1000 flights taking each worker ten
        CPU seconds or more here (a fixed 90 s wait outlived the whole sweep once it got faster)."""
        me = os.getpid()
        for _ in range(3000):
            for worker in (p for p in psutil.Process(me).children(recursive=True) if p.ppid() != me):
                try:
                    busy = sum(worker.cpu_times()[:2]) >= 2.0
                except psutil.NoSuchProcess:
                    continue
                if busy:
                    worker.send_signal(signal.SIGKILL)
                    killed.append(worker.pid)
                    return
            time.sleep(0.1)

    killer = threading.Thread(target=kill_a_worker, daemon=True)
    killer.start()
    df = run_sweep(REPO / "sweeps" / "i-b_gusts_1000.toml", workers=2, progress=False)
    killer.join()
    assert killed  # a worker really was killed mid-run
    assert_every_row(df, 1000)
    assert df["ok"].all(), df.loc[~df["ok"], "error"].head().tolist()
    assert (df["final_position_error_m"] >= 0).all()


# --------------------------------------------------------------------------- output and command


def test_parquet_round_trip_and_atomic_write(tmp_path):
    df = run_sweep(demo_spec(range(4), fail_if=1), workers=1, progress=False, allow_callable=True)
    path = write_parquet_atomic(df, tmp_path / "out" / "sweep.parquet")
    pd.testing.assert_frame_equal(pd.read_parquet(path), df)
    assert os.listdir(path.parent) == ["sweep.parquet"]
    bad = pd.DataFrame({"x": [object()]})  # cannot be written: the old file stays, no temp file left
    with pytest.raises(ValueError, match="Conversion failed for column x"):  # pyarrow's ArrowInvalid
        write_parquet_atomic(bad, path)
    assert os.listdir(path.parent) == ["sweep.parquet"]
    pd.testing.assert_frame_equal(pd.read_parquet(path), df)


def test_main_sweep_exit_codes_and_summary(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'function = "{DEMO}"\n[grid]\nx = [0.0, 1.0, 2.0]\n')
    assert main_sweep(spec, workers=1, out=tmp_path / "ok.parquet", allow_callable=True) == 0
    summary = capsys.readouterr().out.strip()
    assert len(summary.splitlines()) == 1 and "3 ok, 0 failed" in summary and "runs/s) on in-process" in summary
    spec.write_text(f'function = "{DEMO}"\n[fixed]\nfail_if = 1.0\n[grid]\nx = [0.0, 1.0, 2.0]\n')
    assert main_sweep(spec, workers=2, out=tmp_path / "some.parquet", allow_callable=True) == 1
    assert "2 ok, 1 failed" in capsys.readouterr().out
    assert pd.read_parquet(tmp_path / "some.parquet")["run"].tolist() == [0, 1, 2]
    spec.write_text(f'function = "{DEMO}"\n[grid]\nw = [0.0]\n')
    assert main_sweep(spec, out=tmp_path / "bad.parquet", allow_callable=True) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "grid.w" in err
    assert not (tmp_path / "bad.parquet").exists()


def test_demo_function_is_deterministic():
    assert demo_function(2.0, 1.0, seed=4) == demo_function(2.0, 1.0, seed=4)
    assert demo_function(2.0, 1.0)["f"] == 5.0
    with pytest.raises(ValueError, match="demo failure"):
        demo_function(1.0, fail_if=1.0)


# --------------------------------------------------------------------------- what a sweep refuses


def refuse(*args, **kwargs):
    raise AssertionError("reached, but the input should have been refused before")


def one_line(result):
    assert result.returncode == 2, result
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
    return result.stderr.strip()


def test_a_spec_naming_os_system_is_refused_and_nothing_runs(tmp_path, cli):
    marker = tmp_path / "ran"
    spec = tmp_path / "spec.toml"
    spec.write_text(f'function = "os:system"\n[fixed]\ncommand = "touch {marker}"\n')
    for call in (lambda: load_spec(spec), lambda: design(spec), lambda: run_sweep(spec, workers=1, progress=False)):
        with pytest.raises(SweepSpecError) as info:
            call()
        message = str(info.value)
        assert message.startswith("function: 'os:system' is not a registered sweep function"), message
        assert "quad_drake.analysis.sweep_flight:sweep_flight" in message and "\n" not in message
    err = one_line(cli("sweep", spec, "--out", tmp_path / "out.parquet", "--workers", 1))
    assert "function: 'os:system'" in err and "--allow-callable" in err
    assert not marker.exists() and not (tmp_path / "out.parquet").exists()


def test_an_unregistered_module_is_not_even_imported(tmp_path, monkeypatch):
    marker = tmp_path / "imported"
    (tmp_path / "sweep_import_probe.py").write_text(f"open({str(marker)!r}, 'w').close()\n"
                                                    "def f(x=0.0):\n    return {'x2': x * x}\n")
    monkeypatch.syspath_prepend(tmp_path)
    spec = {"function": "sweep_import_probe:f", "grid": {"x": [1.0, 2.0]}}
    with pytest.raises(SweepSpecError, match="not a registered sweep function"):
        validate_spec(spec)
    assert not marker.exists() and "sweep_import_probe" not in sys.modules
    df = run_sweep(spec, workers=1, progress=False, allow_callable=True)
    assert marker.exists() and df["x2"].tolist() == [1.0, 4.0]
    sys.modules.pop("sweep_import_probe")


def test_an_allowed_callable_runs_and_is_named_in_the_tables_metadata(tmp_path, cli):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'function = "{DEMO}"\n[grid]\nx = [0.0, 1.0]\n')
    out = tmp_path / "new" / "folder" / "sweep.parquet"  # missing parents are made
    assert "--allow-callable" in one_line(cli("sweep", spec, "--out", out, "--workers", 1))
    result = cli("sweep", spec, "--out", out, "--workers", 1, "--allow-callable")
    assert result.returncode == 0, result.stderr
    assert pd.read_parquet(out).attrs == {"function": DEMO, "allowed_callable": True}


@pytest.mark.parametrize("spec, message", [
    ({"random": {"runs": 10**12, "dx": {"uniform": [0, 1]}}},
     f"random.runs: must be in [1, {MAX_RUNS}], got 1000000000000"),
    ({"seeds": {"count": 10**12}}, f"seeds.count: must be in [1, {MAX_RUNS}], got 1000000000000"),
    ({"grid": {"wind_x": [0.0] * 1000}, "random": {"runs": 10, "dx": {"uniform": [0, 1]}}, "seeds": {"count": 11}},
     f"spec: 1000 grid points x 10 random draws x 11 seeds = 110000 runs, more than the limit of {MAX_RUNS}"),
    ({"grid": {"wind_x": [0.0] * 1000, "wind_y": [0.0] * 1000, "dx": [0.0] * 1000}},
     f"spec: 1000000000 grid points = 1000000000 runs, more than the limit of {MAX_RUNS}"),
], ids=["random-runs", "seeds-count", "product", "grid"])
def test_sweep_size_is_bounded_before_anything_is_imported_or_drawn(spec, message, monkeypatch):
    monkeypatch.setattr(sweep_spec, "import_function", refuse)
    monkeypatch.setattr(np.random, "default_rng", refuse)
    with pytest.raises(SweepSpecError) as info:
        design({"fixed": {"mission": "ii-b"}, **spec})
    assert str(info.value) == message


def test_the_size_bound_is_inclusive():
    spec = {"function": DEMO, "grid": {"x": list(range(1000))}, "seeds": {"count": MAX_RUNS // 1000}}
    assert validate_spec(spec, allow_callable=True)["seeds"]["count"] == MAX_RUNS // 1000
    with pytest.raises(SweepSpecError, match="more than the limit"):
        validate_spec({**spec, "seeds": {"count": MAX_RUNS // 1000 + 1}}, allow_callable=True)


def test_a_huge_random_count_exits_2_at_once_from_the_command(tmp_path, cli, monkeypatch):
    monkeypatch.setattr(sweep_spec, "import_function", refuse)
    spec = tmp_path / "spec.toml"
    spec.write_text('[fixed]\nmission = "ii-b"\n[random]\nruns = 1000000000000\ndx = {uniform = [0, 1]}\n')
    err = one_line(cli("sweep", spec, "--out", tmp_path / "out.parquet"))
    assert err.endswith(f"random.runs: must be in [1, {MAX_RUNS}], got 1000000000000 (line 4)"), err


@pytest.mark.parametrize("option, field", [
    (["--workers", "0"], "workers"), (["--workers", str(MAX_WORKERS + 1)], "workers"),
    (["--scheduler", "not an address"], "scheduler"), (["--scheduler", "tcp://host:0"], "scheduler"),
    (["--scheduler", "tcp://host:65536"], "scheduler"), (["--scheduler", "http://host:8786"], "scheduler"),
    (["--scheduler", "host"], "scheduler"), (["--scheduler", "tcp://:8786"], "scheduler"),
])
def test_bad_workers_or_scheduler_exit_2_before_the_spec_is_read(option, field, tmp_path, cli, monkeypatch):
    monkeypatch.setattr(sweep, "load_spec", refuse)  # so before any cluster starts, too
    err = one_line(cli("sweep", "sweeps/wind_x.toml", "--out", tmp_path / "out.parquet", *option))
    assert err.startswith(f"quad-drake sweep: {field}: expected "), err


def test_workers_and_scheduler_bounds_in_the_python_api():
    assert [check_workers(n) for n in (1, np.int64(4), MAX_WORKERS)] == [1, 4, MAX_WORKERS]
    for address in ("tcp://127.0.0.1:8786", "localhost:8786", "tcp://[::1]:1", "scheduler.example.org:65535"):
        assert check_scheduler(address) == address
    for bad in ({"workers": 0}, {"workers": True}, {"workers": 2.0}, {"scheduler": "tcp://127.0.0.1"}):
        with pytest.raises(SweepSpecError, match=f"^{next(iter(bad))}: expected"):
            run_sweep(demo_spec(range(2)), progress=False, allow_callable=True, **bad)


def test_sweep_help_names_the_bounds(cli):
    result = cli("sweep", "--help")
    assert result.returncode == 0
    text = " ".join(result.stdout.split())
    for bound in (f"at most {MAX_RUNS} runs", f"1..{MAX_WORKERS}", "(port 1..65535)", "--allow-callable",
                  "quad_drake.analysis.sweep_flight:sweep_flight"):
        assert bound in text, bound


@pytest.mark.parametrize("case", ["a directory", "parent is a file", "grandparent is a file",
                                  "read-only folder", "parent in a read-only folder"])
def test_a_bad_out_exits_2_before_the_first_run(case, tmp_path, cli, monkeypatch):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'function = "{DEMO}"\n[grid]\nx = [0.0, 1.0]\n')
    blocker, locked = tmp_path / "file", tmp_path / "locked"
    blocker.write_text("")
    locked.mkdir(mode=0o500)
    if case.endswith("read-only folder") and os.access(locked, os.W_OK):
        pytest.skip("permissions do not stop this user (root) from writing")
    out = {"a directory": tmp_path, "parent is a file": blocker / "sweep.parquet",
           "grandparent is a file": blocker / "sub" / "sweep.parquet", "read-only folder": locked / "sweep.parquet",
           "parent in a read-only folder": locked / "sub" / "sweep.parquet"}[case]
    monkeypatch.setattr(sweep, "run_sweep", refuse)
    err = one_line(cli("sweep", spec, "--out", out, "--allow-callable"))
    assert err.startswith("quad-drake sweep: out: "), err
    assert os.listdir(locked) == []


def listening_ips(ports):
    """The address each of ``ports`` listens on, among this process's and its children's sockets."""
    import psutil

    found = {}
    for process in [psutil.Process(), *psutil.Process().children(recursive=True)]:
        try:
            connections = process.net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        found.update({c.laddr.port: c.laddr.ip for c in connections
                      if c.status == psutil.CONN_LISTEN and c.laddr.port in ports})
    return found


def test_the_sweeps_own_dask_cluster_listens_on_loopback_only():
    """Scheduler, workers, nannies and dashboards of the cluster run_sweep starts (issue 11)."""
    distributed = pytest.importorskip("distributed")
    pytest.importorskip("psutil")
    with sweep._local_cluster(1) as cluster, distributed.Client(cluster, set_as_default=False) as client:
        client.wait_for_workers(1, timeout=30)
        info = client.scheduler_info()
        workers = info["workers"]  # worker address -> its nanny's address, its services' ports, ...
        addresses = [info["address"], client.dashboard_link, *workers, *(w["nanny"] for w in workers.values())]
        assert len(workers) == 1 and {urlparse(a).hostname for a in addresses} == {"127.0.0.1"}, addresses
        ports = {urlparse(a).port for a in addresses} | {p for w in workers.values() for p in w["services"].values()}
        assert len(ports) == 5 and listening_ips(ports) == dict.fromkeys(ports, "127.0.0.1")
        df = run_sweep(demo_spec(range(2)), scheduler=client, progress=False, allow_callable=True)
    assert df["ok"].all() and df["f"].tolist() == [0.0, 1.0]
