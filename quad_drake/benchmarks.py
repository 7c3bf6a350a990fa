"""Benchmark runner behind ``quad-drake bench`` (docs/architecture.md, Contracts; ``--json FILE`` writes
``{"results": {name: {"median_s", "min_s", "max_s", "runs", ...its figures}}}``).

Benchmarks live in the repository's ``benchmarks/`` folder, one module per topic; each registers
functions with :func:`benchmark`. Every benchmark is timed as the median of repeated runs, in the
same process as its baseline, so ratios hold on a noisy machine. A check names the baselines it
compares against in ``check.needs``; :func:`relative_to` adds such a ratio (every planning
benchmark reports ``over_snopt_floor``, its median over :data:`SNOPT_FLOOR`'s).
"""

from __future__ import annotations

import gc
import importlib.util
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from quad_drake.atomic import write_json_atomic
from quad_drake.simulation import frozen_heap

BENCHMARKS_DIR = Path(__file__).resolve().parents[1] / "benchmarks"
SNOPT_FLOOR = "snopt_floor"
"""The benchmark every planning benchmark is also reported against (``benchmarks/bench_snopt_floor.py``)."""


@dataclass
class Benchmark:
    """One timed workload: ``setup()`` returns the argument of ``run`` (setup is not timed)."""

    name: str
    run: Callable
    setup: Callable = lambda: None
    repeats: int = 5
    target: str = ""
    """Human-readable target, e.g. ``"≤ 0.75 s"``."""
    check: Callable | None = None
    """``check(results) -> (extra figures dict, met: bool | None)`` after all benchmarks ran."""
    warmup: bool = True
    """Run once untimed first (off for long workloads such as sweeps)."""
    extras: dict = field(default_factory=dict)


REGISTRY: dict[str, Benchmark] = {}


def benchmark(name, *, setup=lambda: None, repeats=5, target="", check=None, warmup=True):
    """Decorator registering ``run(setup_value)`` as benchmark ``name``."""

    def register(run):
        REGISTRY[name] = Benchmark(name, run, setup, repeats, target, check, warmup)
        return run

    return register


def time_split(result) -> dict:
    """Where a plan's solve time went (ms): set-up, solver (our evaluations included),
    evaluations and the dense check (``PlanResult.timing``)."""
    return {f"{key[:-2]}_ms": 1e3 * value for key, value in result.timing.items()}


REPLAN_FLOOR_FACTOR = 0.5
"""A warm re-plan's target: at most this many ``snopt_floor`` solves (issue 21; was 2.5, 10 Hz
with headroom)."""


def relative_to(baseline: str, name: str, check: Callable | None = None) -> Callable:
    """``check`` (or none) extended with ``over_<baseline>`` = median of ``name`` / median of
    ``baseline`` (and ``p99_over_<baseline>`` = ``name``'s ``p99_s`` / the same median, when
    ``name`` has one); the baseline joins the check's ``needs``, so it is timed in the same run."""

    def ratio_check(results):
        extra, met = check(results) if check is not None else ({}, None)
        extra = {**extra, f"over_{baseline}": ratio_to(results, name, baseline)}
        if "p99_s" in results[name]:
            extra[f"p99_over_{baseline}"] = ratio_to(results, name, baseline, "p99_s")
        return extra, met

    ratio_check.needs = (*getattr(check, "needs", ()), baseline)
    ratio_check.alongside = baseline
    return ratio_check


def ratio_to(results, name: str, baseline: str, figure: str = "median_s") -> float:
    """``name``'s median (or another ``figure`` of it, e.g. ``"p99_s"``) over ``baseline``'s median,
    the baseline as timed alongside ``name`` (interleaved run by run) when it was, else its own."""
    return results[name][figure] / results[name].get(f"{baseline}_alongside_s", results[baseline]["median_s"])


def load_benchmarks() -> dict[str, Benchmark]:
    """Import every ``benchmarks/*.py`` module (they register themselves)."""
    for path in sorted(BENCHMARKS_DIR.glob("bench_*.py")):
        spec = importlib.util.spec_from_file_location(f"quad_drake_benchmarks.{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    return REGISTRY


def _timed(bench: Benchmark) -> float:
    value = bench.setup()
    start = time.perf_counter()
    bench.run(value)
    return time.perf_counter() - start


P99_MIN_RUNS = 20
"""A benchmark with at least this many runs also reports ``p99_s``, the 99th percentile of its
run times (linear interpolation between order statistics, as numpy's default)."""


def time_benchmark(bench: Benchmark, alongside: Benchmark | None = None) -> dict:
    """Median, min and max wall time of ``bench`` over its repeats (after one warm-up run), and
    the 99th percentile ``p99_s`` with at least :data:`P99_MIN_RUNS` runs. The heap made before
    (the benchmarks run earlier in the process) is frozen for it (``simulation.frozen_heap``):
    measured, plan ii took 19 ms run after the MBPC and re-plan benchmarks, 10 ms alone.

    With ``alongside`` (its baseline), each run of ``bench`` follows one run of the baseline and
    the baseline's median over those runs is ``<baseline>_alongside_s``: the ratio of the two
    then holds while the machine's speed drifts."""
    gc.collect()  # the benchmarks before leave their garbage out of this one's collections
    with frozen_heap():
        if bench.warmup:
            bench.run(bench.setup())
        times, beside = [], []
        for _ in range(bench.repeats):
            if alongside is not None:
                beside.append(_timed(alongside))
            times.append(_timed(bench))
    out = {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times), "runs": len(times)}
    if len(times) >= P99_MIN_RUNS:
        out["p99_s"] = statistics.quantiles(times, n=100, method="inclusive")[98]
    if beside:
        out[f"{alongside.name}_alongside_s"] = statistics.median(beside)
    return out


def run_benchmarks(names=(), json_path=None) -> int:
    """Run the named benchmarks (all when empty), print a table, optionally write JSON."""
    registry = load_benchmarks()
    unknown = [n for n in names if n not in registry]
    if unknown:
        print(f"quad-drake: unknown benchmark(s) {', '.join(unknown)}; known: {', '.join(registry)}", file=sys.stderr)
        return 2
    selected = [registry[n] for n in (names or registry)]
    # Baselines a selected benchmark compares against run too (and theirs), in this same process.
    pending = list(selected)
    while pending:
        for dep in getattr(pending.pop().check, "needs", ()):
            if registry[dep] not in selected:
                selected.insert(0, registry[dep])
                pending.append(registry[dep])
    results = {}
    for bench in selected:
        print(f"running {bench.name} ...", file=sys.stderr, flush=True)
        alongside = getattr(bench.check, "alongside", None)
        results[bench.name] = time_benchmark(bench, registry[alongside] if alongside else None)
    verdicts = {}
    for bench in selected:
        met = None
        if bench.check is not None:
            extra, met = bench.check(results)
            results[bench.name].update(extra)
        verdicts[bench.name] = met
    print(f"{'benchmark':28s} {'median s':>10s} {'min s':>9s}  target                          met")
    for bench in selected:
        r = results[bench.name]
        met = {True: "yes", False: "NO", None: "-"}[verdicts[bench.name]]
        print(f"{bench.name:28s} {r['median_s']:10.4f} {r['min_s']:9.4f}  {bench.target:30s}  {met}")
        for key, value in r.items():
            if key not in ("median_s", "min_s", "max_s", "runs"):
                print(f"{'':30s}{key} = {value:.4g}" if isinstance(value, float) else f"{'':30s}{key} = {value}")
    if json_path:
        write_json_atomic(json_path, {"results": results}, indent=2)
    return 0
