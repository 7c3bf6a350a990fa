"""Running a parameter sweep of a flat, picklable function (e.g. robustness sweeps, section 4.2.4).

What runs is a spec's design (:mod:`quad_drake.analysis.sweep_spec`: the TOML spec, its checks
and the order of its runs) or a list of runs from :func:`~quad_drake.analysis.sweep_spec.design`.

:func:`run_sweep` runs the design and returns one row per run (sorted by ``run``): ``run``, the
parameters, ``ok``, ``error`` (``"Type: message"``, empty when ok), the function's returned
metrics and ``elapsed_s`` (time of the call, measured in the worker); the table's ``attrs``
(kept in its Parquet file) are ``function`` (``"module:function"``) and ``allowed_callable``
(True when it is not registered and ran by ``allow_callable``). Both back-ends are one
:class:`concurrent.futures.Executor` path, one run per task: a bounded number of runs is in
flight (two per local worker, two per Dask worker thread), the next ones submitted in design
order as others finish, so the futures held and the scheduler's tasks stay bounded however many
runs there are; a ``tqdm`` progress bar on stderr shows the runs done, their rate (runs per second),
and how many failed or were re-submitted. A run that raises becomes an error row. A run whose
worker died under it (``BrokenProcessPool``; on Dask ``KilledWorker``, once the scheduler's own
re-runs are used up) is re-submitted once, before the runs not yet submitted; lost a second time
it becomes an error row saying so (``"... (lost twice: its worker died while running it ...)"``),
so a run that kills its worker is never retried for ever and every other run keeps its row:

* ``backend="process"`` (default): a local :class:`concurrent.futures.ProcessPoolExecutor` with
  ``workers`` processes (default ``os.cpu_count()``; ``workers=1`` runs in-process, no pool).
  Its start method is ``"forkserver"`` on Linux and ``"spawn"`` elsewhere (``mp_context`` picks
  one of the two), never ``"fork"``: forking a process that has threads (numpy's BLAS, pydrake)
  may deadlock the child, and Python 3.12 warns about it. Workers therefore start cold: each
  imports the function once, and per-process caches (e.g. the plan of ``sweep_flight``) are
  made once per worker. A dead worker breaks the pool and fails every run in flight (its own and
  the other workers'): they are re-submitted to a fresh pool, each flying alone there, so a run
  whose worker dies again is the one that kills it.
* ``backend="dask"`` or ``scheduler="tcp://host:port"`` (or ``"host:port"``, or a
  :class:`distributed.Client`): the client's executor (``Client.get_executor(retries=2,
  pure=False)``). Without a scheduler a ``LocalCluster`` of ``workers`` single-threaded worker
  processes is started for the sweep, every server (scheduler, workers, nannies, dashboards) on
  127.0.0.1 at a free port; its scheduler sends a worker one task at a time and gives a task up
  after two deaths (``worker-saturation`` 1.0, ``allowed-failures`` 1). The scheduler itself
  re-runs the tasks of a dead worker on the others; a task that keeps killing workers fails with
  ``KilledWorker`` (after ``distributed.scheduler.allowed-failures`` deaths, the given
  scheduler's own setting; Dask's default is 3) and is re-submitted once.

The function runs inside the worker (it is imported there by its ``"module:function"`` path,
and builds its own Drake diagram there). A run that raises becomes an error row, never a lost
row. Seeded functions give identical tables on every backend (except ``elapsed_s`` and the
function's own timings such as ``wall_time_s``).

:func:`main_sweep` is the ``quad-drake sweep`` command (it checks its options and that the output
file can be written before the first run); :func:`write_parquet_atomic` writes the table without
ever leaving a partial file.
"""

from __future__ import annotations

import os
import sys
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quad_drake.analysis.sweep_limits import (
    DEFAULT_FUNCTION,
    REGISTERED_FUNCTIONS,
    SweepSpecError,
    check_scheduler,
    check_workers,
    function_name,
    is_int,
)
from quad_drake.analysis.sweep_spec import (
    RESERVED,
    design,
    import_function,
    load_spec,
    one_line,
    resolve_function,
    validate_spec,
)
from quad_drake.atomic import FILE, OutputPathError, check_writable, write_atomic

__all__ = [
    "run_sweep",
    "write_parquet_atomic",
    "main_sweep",
]

BACKENDS = ("process", "dask")


# --------------------------------------------------------------------------- running


def _execute(function: str | Callable, params: dict) -> dict:
    """Run one design point (inside the worker); never raises for an error of the function."""
    start = time.perf_counter()
    try:
        callable_ = import_function(function)  # checked by run_sweep; the import is not timed
        start = time.perf_counter()
        metrics = _as_metrics(callable_(**params))
        return {"ok": True, "error": "", "metrics": metrics, "elapsed_s": time.perf_counter() - start}
    except Exception as exc:  # noqa: BLE001 - every failure becomes a row
        return {"ok": False, "error": one_line(exc), "metrics": {}, "elapsed_s": time.perf_counter() - start}


def _error_result(message: str) -> dict:
    return {"ok": False, "error": message, "metrics": {}, "elapsed_s": float("nan")}


def run_sweep(spec_or_runs: Mapping | Sequence[Mapping] | str | os.PathLike, workers: int | None = None,
              scheduler: Any = None, progress: bool = True, function: str | Callable | None = None,
              backend: str = "process", mp_context: str | None = None, allow_callable: bool = False):
    """Run every design point and return the results as a :class:`pandas.DataFrame`.

    ``spec_or_runs`` is a spec (parsed dict or TOML path) or a list of runs from
    :func:`~quad_drake.analysis.sweep_spec.design`
    (dicts with ``run`` and the parameters). ``function`` overrides the spec's function (needed
    for a run list made for another function; default
    :data:`~quad_drake.analysis.sweep_limits.DEFAULT_FUNCTION`);
    ``allow_callable`` lets it be one that is not registered; ``mp_context`` (``"forkserver"`` or
    ``"spawn"``) is the local pool's start method. See the module docstring for the backends,
    failure handling and the table's columns.
    """
    import pandas as pd

    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if workers is not None:
        check_workers(workers)
    if isinstance(scheduler, str):
        check_scheduler(scheduler)
    if mp_context is not None:
        _pool_context(mp_context)  # refuses "fork"
    if isinstance(spec_or_runs, (str, os.PathLike, Mapping)):
        spec = (load_spec(spec_or_runs, allow_callable) if not isinstance(spec_or_runs, Mapping)
                else dict(spec_or_runs))
        if function is not None:
            spec["function"] = function
        spec = validate_spec(spec, allow_callable)  # imports the function: a bad one fails before any worker starts
        runs = design(spec, allow_callable)
        function = spec["function"]
    else:
        runs = _normalise_runs(spec_or_runs)
        function = DEFAULT_FUNCTION if function is None else function
        resolve_function(function, allow_callable)  # fail early

    results: dict[int, dict] = {}
    with _Progress(len(runs), progress) as bar:
        if not runs:
            pass
        elif scheduler is not None or backend == "dask":
            _run_dask(function, runs, workers, scheduler, results, bar)
        elif (workers or os.cpu_count() or 1) == 1:
            for run in runs:
                results[run["run"]] = _execute(function, _params(run))
                bar.done(results[run["run"]])
        else:
            _run_local(function, runs, workers or os.cpu_count() or 1, mp_context, results, bar)
    df = _frame(pd, runs, results)
    name = function_name(function)
    df.attrs.update(function=name, allowed_callable=name not in REGISTERED_FUNCTIONS)
    return df


class _Progress:
    """The sweep's progress bar on stderr: runs done of all, their rate (runs per second: flights
    per second for the flight function), and how many failed or were re-submitted."""

    def __init__(self, total: int, enabled: bool):
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc="sweep", unit="run", file=sys.stderr, disable=not enabled)
        self.failed = self.resubmitted = 0
        self._show()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.bar.close()

    def done(self, result: Mapping) -> None:
        self.failed += not result["ok"]
        self._show()
        self.bar.update(1)

    def lost(self) -> None:
        self.resubmitted += 1
        self._show()

    def _show(self) -> None:
        text = f"{self.failed} failed" + (f", {self.resubmitted} re-submitted" if self.resubmitted else "")
        self.bar.set_postfix_str(text, refresh=False)


def _pool_context(mp_context: str | None = None):
    """The local pool's multiprocessing context: ``"forkserver"`` on Linux, else ``"spawn"``.

    Never ``"fork"``: the parent has threads (numpy's BLAS, pydrake), and forking a multi-threaded
    process may deadlock the child (Python 3.12 warns). The workers import the function by its
    ``"module:function"`` path, so nothing of the parent's memory (caches, imports) is inherited.
    """
    import multiprocessing

    if mp_context is None:
        linux = sys.platform.startswith("linux") and "forkserver" in multiprocessing.get_all_start_methods()
        mp_context = "forkserver" if linux else "spawn"
    if mp_context not in ("forkserver", "spawn"):
        raise ValueError(f"mp_context: expected 'forkserver' or 'spawn' (fork may deadlock), got {mp_context!r}")
    return multiprocessing.get_context(mp_context)


LOCAL_RUNS_PER_WORKER = 2
"""Runs in flight per local worker: the next run waits in the pool's queue while one flies, so a
worker does not idle through the round trip of a result and the next submission (measured on
``sweep_1000_2workers``, flights of ~14 ms: see docs/decisions.md)."""


def _run_local(function, runs, workers, mp_context, results, bar) -> None:
    """A local ProcessPoolExecutor of ``workers`` processes with :data:`LOCAL_RUNS_PER_WORKER`
    runs in flight per worker (a fresh pool after a worker died: a broken pool cannot be reused)."""
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    context = _pool_context(mp_context)
    processes = min(workers, len(runs))
    _run_executor(function, runs, results, bar,
                  lambda: ProcessPoolExecutor(max_workers=processes, mp_context=context),
                  lost=(BrokenProcessPool,), slots=LOCAL_RUNS_PER_WORKER * processes, isolate=True)


DASK_RUNS_PER_THREAD = 2
"""Runs in flight per Dask worker thread (known when the sweep starts): enough to hide the
scheduler's round trip, few enough that the scheduler holds a bounded number of tasks."""


def _run_dask(function, runs, workers, scheduler, results, bar) -> None:
    """Dask distributed through its concurrent.futures executor (``Client.get_executor``)."""
    from distributed import Client, KilledWorker

    cluster = client = None
    try:
        if scheduler is None:
            cluster = _local_cluster(workers or os.cpu_count() or 1)
            client = Client(cluster, set_as_default=False)
        elif isinstance(scheduler, Client):
            client = scheduler
        else:
            client = Client(scheduler, set_as_default=False)
        slots = DASK_RUNS_PER_THREAD * max(1, sum(client.nthreads().values()))
        # the scheduler re-runs a dead worker's tasks itself; KilledWorker: it gave up on one
        _run_executor(function, runs, results, bar, lambda: client.get_executor(retries=2, pure=False),
                      lost=(KilledWorker,), slots=slots, isolate=False)
    finally:
        if client is not None and client is not scheduler:
            client.close()
        if cluster is not None:
            cluster.close()


def _local_cluster(workers: int):
    """The sweep's own Dask cluster: ``workers`` single-threaded processes, every server (scheduler,
    workers, nannies, dashboards) on 127.0.0.1 at free ports (docs/decisions.md, Sweeps). Its
    scheduler sends each worker one task at a time (``worker-saturation`` 1.0), so a worker's
    death suspects only the run it was flying, and gives a task up after two deaths
    (``allowed-failures`` 1)."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.scheduler.worker-saturation": 1.0}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address="127.0.0.1:0")


def _run_executor(function, runs, results, bar, open_executor, lost: tuple[type[BaseException], ...],
                  slots: int, isolate: bool) -> None:
    """Both back-ends: at most ``slots`` runs in flight, submitted in design order as others finish.

    ``open_executor()`` gives a :class:`concurrent.futures.Executor`. A run whose future raises one
    of ``lost`` (its worker died: ``BrokenProcessPool``, ``KilledWorker``) is re-submitted once,
    before the runs not yet submitted; lost a second time it becomes an error row, as does a run
    failing in any other way (e.g. an unpicklable result). With ``isolate`` (the local pool) a
    death breaks the executor and fails every run in flight, so the next executor is a fresh one
    and each re-submitted run flies alone in it: a run that kills its worker again is then
    known to be the one.
    """
    from concurrent.futures import FIRST_COMPLETED, wait

    todo = deque(runs)  # never submitted
    again: deque[dict] = deque()  # lost once, to be re-submitted
    lost_once: set[int] = set()
    while todo or again:
        executor = open_executor()
        running: dict = {}  # future -> run
        broken = False
        try:
            while True:
                while not broken and len(running) < slots and (todo or again):
                    if isolate and any(run["run"] in lost_once for run in running.values()):
                        break  # a re-submitted run flies alone
                    if again and isolate and running:
                        break
                    queue = again if again else todo
                    run = queue.popleft()
                    try:
                        running[executor.submit(_execute, function, _params(run))] = run
                    except lost:  # the pool broke before this run reached it: not its fault (a
                        queue.appendleft(run)  # fresh pool takes its first run, so this ends)
                        broken = True
                if not running:
                    break
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    run = running.pop(future)
                    try:
                        result = future.result()
                    except lost as exc:
                        broken = broken or isolate
                        if run["run"] not in lost_once:
                            lost_once.add(run["run"])
                            again.append(run)
                            bar.lost()
                            continue
                        alone = ", the second time alone in a fresh pool" if isolate else ""
                        result = _error_result(f"{one_line(exc)} (lost twice: its worker died while running it"
                                               f"{alone}; not re-submitted again)")
                    except Exception as exc:  # noqa: BLE001 - an unpicklable result, the scheduler went away, ...
                        result = _error_result(one_line(exc))
                    results[run["run"]] = result
                    bar.done(result)
        finally:
            for future in running:  # on an interrupt: do not wait for runs not started
                future.cancel()
            executor.shutdown(wait=True)


def _frame(pd, runs, results):
    """Rows sorted by run: run, parameters, ok, error, metrics, elapsed_s (deterministic dtypes)."""
    runs = sorted(runs, key=lambda run: run["run"])
    params: list[str] = []
    metrics: dict[str, str] = {}  # metric key -> column name
    for run in runs:
        for key in run:
            if key != "run" and key not in params:
                params.append(key)
    for run in runs:
        for key in results[run["run"]]["metrics"]:
            if key not in metrics:
                metrics[key] = key if key not in RESERVED and key not in params else f"result_{key}"
    columns: dict[str, list] = {"run": [run["run"] for run in runs]}
    for name in params:
        columns[name] = [run.get(name) for run in runs]
    columns["ok"] = [bool(results[run["run"]]["ok"]) for run in runs]
    columns["error"] = [str(results[run["run"]]["error"]) for run in runs]
    for key, name in metrics.items():
        columns[name] = [results[run["run"]]["metrics"].get(key) for run in runs]
    columns["elapsed_s"] = [float(results[run["run"]]["elapsed_s"]) for run in runs]
    df = pd.DataFrame(columns)
    for name in list(params) + list(metrics.values()):
        values = [v for v in columns[name] if v is not None]
        if values and len(values) < len(runs) and all(isinstance(v, (bool, np.bool_)) for v in values):
            df[name] = pd.array(columns[name], dtype="boolean")  # bools with missing entries
    df["run"] = df["run"].astype("int64")
    return df


# --------------------------------------------------------------------------- output and command


def write_parquet_atomic(df, path: str | os.PathLike) -> Path:
    """Write ``df`` to ``path`` as Parquet atomically (:func:`quad_drake.atomic.write_atomic`)."""
    return write_atomic(path, lambda tmp: df.to_parquet(tmp, index=False))


def main_sweep(spec_path: str | os.PathLike, workers: int | None = None, scheduler: str | None = None,
               out: str | os.PathLike = "sweep.parquet", backend: str = "process",
               allow_callable: bool = False) -> int:
    """``quad-drake sweep``: run a spec, write the table, print a one-line summary.

    Returns 0 when every run is ok, 1 when some runs failed (the file still has every row),
    2 for a bad option or spec, an output file that cannot be written (all found before the first
    run) or an unreachable scheduler (one-line message on stderr, nothing written).
    """
    try:
        if backend not in BACKENDS:
            raise SweepSpecError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
        if workers is not None:
            check_workers(workers)
        if scheduler is not None:
            check_scheduler(scheduler)
        spec = load_spec(spec_path, allow_callable)
        runs = design(spec, allow_callable)  # a normal draw outside its bounds is refused here
    except SweepSpecError as exc:
        print(f"quad-drake sweep: {exc}", file=sys.stderr)
        return 2
    try:
        check_writable(out, FILE, inputs=[spec_path])
    except OutputPathError as exc:
        print(f"quad-drake sweep: out: {exc}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    try:
        df = run_sweep(runs, workers=workers, scheduler=scheduler, progress=True, function=spec["function"],
                       backend=backend, allow_callable=allow_callable)
    except OSError as exc:  # e.g. no scheduler at that address
        print(f"quad-drake sweep: {one_line(exc)}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - start
    path = write_parquet_atomic(df, out)
    failed = int((~df["ok"]).sum())
    n_workers = workers or os.cpu_count() or 1
    where = (f"dask scheduler {scheduler}" if scheduler is not None
             else f"dask LocalCluster ({n_workers} workers)" if backend == "dask"
             else "in-process" if n_workers == 1 else f"process pool ({n_workers} workers)")
    print(f"sweep: {len(df)} runs of {df.attrs['function']}, {len(df) - failed} ok, {failed} failed, "
          f"{elapsed:.1f} s ({len(df) / elapsed:.2f} runs/s) on {where} -> {path}")
    return 1 if failed else 0


# --------------------------------------------------------------------------- helpers


def _as_metrics(out: Any) -> dict:
    if isinstance(out, Mapping):
        return {str(key): _plain(value) for key, value in out.items()}
    return {"value": _plain(out)}


def _plain(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value


def _params(run: Mapping) -> dict:
    return {key: value for key, value in run.items() if key != "run"}


def _normalise_runs(runs: Sequence[Mapping]) -> list[dict]:
    out, seen = [], set()
    for position, run in enumerate(runs):
        if not isinstance(run, Mapping):
            raise ValueError(f"runs[{position}]: expected a dict of parameters, got {type(run).__name__}")
        run = dict(run)
        run.setdefault("run", position)
        if not is_int(run["run"]) or run["run"] in seen:
            raise ValueError(f"runs[{position}].run: expected a unique integer, got {run['run']!r}")
        seen.add(run["run"])
        out.append(run)
    return out
