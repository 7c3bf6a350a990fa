"""Issue 12's sweep targets: the 1000-flight study ``sweeps/i-b_gusts_1000.toml`` (mission i-b,
steady wind along x × 100 gust seeds) through the sweep engine.

* ``sweep_1000_1worker``: in-process, the reference;
* ``sweep_1000_2workers``: the local pool of 2 worker processes: ≥ 1.8× faster.

Each reports ``flights_per_s`` and ``overhead_ms_per_run``, the worker time not spent inside the
flights (process start, imports, submission, collection, idle workers at the end) per flight.
They replace issue 4's ``sweep_200_*``, the same flights fewer times.
"""

from pathlib import Path

from quad_drake.benchmarks import benchmark

SPEC = Path(__file__).resolve().parents[1] / "sweeps" / "i-b_gusts_1000.toml"
FLIGHTS: dict[str, tuple[int, float]] = {}
"""Benchmark name → its last run's flights and the sum of their own times (``elapsed_s``)."""


def sweep_runs():
    from quad_drake.analysis.sweep_spec import design

    return design(SPEC)


def sweep_with(name, workers):
    def run(runs):
        from quad_drake.analysis.sweep import run_sweep

        table = run_sweep(runs, workers=workers, progress=False)
        assert len(table) == len(runs) and table["ok"].all(), table.loc[~table["ok"], "error"].head().tolist()
        FLIGHTS[name] = len(table), float(table["elapsed_s"].sum())

    def figures(results):
        wall, (flights, flight_time) = results[name]["median_s"], FLIGHTS[name]
        return {"flights_per_s": flights / wall, "overhead_ms_per_run": 1e3 * (wall * workers - flight_time) / flights}

    return run, figures


_run_1, _figures_1 = sweep_with("sweep_1000_1worker", 1)
_run_2, _figures_2 = sweep_with("sweep_1000_2workers", 2)


def reference_check(results):
    return _figures_1(results), None


def speedup_check(results):
    ratio = results["sweep_1000_1worker"]["median_s"] / results["sweep_1000_2workers"]["median_s"]
    return {**_figures_2(results), "speedup_2_vs_1": ratio}, ratio >= 1.8


speedup_check.needs = ("sweep_1000_1worker",)

benchmark("sweep_1000_1worker", setup=sweep_runs, repeats=1, target="reference", check=reference_check,
          warmup=False)(_run_1)
benchmark("sweep_1000_2workers", setup=sweep_runs, repeats=1, target="≥ 1.8× faster than 1 worker",
          check=speedup_check, warmup=False)(_run_2)


# Issue 20 item 3: section 4.2.4's mass study (``sweeps/mass.toml``: mission ii-b, full model, 11
# true masses) in-process, one worker: since issue 20 one diagram, the true mass set on each
# flight's Context. Reported as flights per second and as seconds per flight over the same run's
# ``sim_drake_cpp_15s`` (before/after figures: docs/decisions.md, "Vehicle parameters").
MASS_SPEC = SPEC.parent / "mass.toml"


def mass_study_runs():
    from quad_drake.analysis.sweep_spec import design
    from quad_drake.analysis.sweep_flight import sweep_flight

    sweep_flight(mission="ii-b")  # the process's plan and first diagram, as a worker's first run makes them
    return design(MASS_SPEC)


def _mass_study(runs):
    from quad_drake.analysis.sweep import run_sweep

    table = run_sweep(runs, workers=1, progress=False)
    assert len(table) == len(runs) and table["ok"].all(), table.loc[~table["ok"], "error"].head().tolist()
    FLIGHTS["sweep_mass_study"] = len(table), float(table["elapsed_s"].sum())


def mass_study_check(results):
    wall, (flights, _) = results["sweep_mass_study"]["median_s"], FLIGHTS["sweep_mass_study"]
    per_flight = wall / flights
    return {"flights_per_s": flights / wall,
            "s_per_flight_over_sim_drake_cpp_15s": per_flight / results["sim_drake_cpp_15s"]["median_s"]}, None


mass_study_check.needs = ("sim_drake_cpp_15s",)

benchmark("sweep_mass_study", setup=mass_study_runs, repeats=1, target="(flights per second, reported)",
          check=mass_study_check, warmup=False)(_mass_study)
