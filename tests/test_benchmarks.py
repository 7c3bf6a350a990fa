"""Benchmark registry: the snopt_floor program solves, and every planning benchmark reports its
ratio to it through the runner's baseline mechanism (``check.needs``)."""

import numpy as np
import pytest

from quad_drake.benchmarks import SNOPT_FLOOR, load_benchmarks, relative_to


@pytest.fixture(scope="module")
def registry():
    return load_benchmarks()


def test_snopt_floor_solves_the_same_way_every_time(registry):
    problem = registry[SNOPT_FLOOR].setup()
    assert len(problem.z) == 24 and problem.binding.evaluator().num_constraints() == 112
    runs = [problem.solve() for _ in range(2)]
    counts = []
    for start in (problem.x0, 0.1 * np.random.default_rng(7).normal(size=24)):
        result = problem.solve(start)
        counts.append(problem.evaluations)
        assert result.is_success()
        assert problem.rows(result.GetSolution(problem.z))[0].max() <= 1 + 1e-6
    assert all(r.is_success() for r in runs)
    np.testing.assert_array_equal(runs[0].GetSolution(problem.z), runs[1].GetSolution(problem.z))
    assert max(counts) <= 20


def test_snopt_floor_jacobian_matches_central_differences(registry):
    problem = registry[SNOPT_FLOOR].setup()
    z = 0.3 * np.random.default_rng(3).normal(size=24)
    _, jacobian = problem.rows(z)
    h = 1e-6
    numeric = np.array([(problem.rows(z + h * e)[0] - problem.rows(z - h * e)[0]) / (2 * h) for e in np.eye(24)]).T
    np.testing.assert_allclose(jacobian, numeric, atol=1e-7)


def test_every_planning_benchmark_is_reported_against_the_floor(registry):
    planning = [name for name in registry if name.startswith(("plan_", "replan_"))]
    assert {"plan_output_space_ii", "replan_warm_ii", "plan_direct_ii", "replan_direct_moving"} <= set(planning)
    for name in planning:
        assert SNOPT_FLOOR in getattr(registry[name].check, "needs", ()), name


def test_relative_to_keeps_the_check_and_its_needs():
    def check(results):
        return {"figure": 1.0}, True

    check.needs = ("other",)
    results = {"a": {"median_s": 0.3}, "floor": {"median_s": 0.1}}
    combined = relative_to("floor", "a", check)
    extra, met = combined(results)
    assert met is True and extra["figure"] == 1.0 and extra["over_floor"] == pytest.approx(3.0)
    assert combined.needs == ("other", "floor")
    assert relative_to("floor", "a")(results) == ({"over_floor": pytest.approx(3.0)}, None)


def test_a_ratio_uses_the_baseline_timed_alongside(registry):
    """Each run of a planning benchmark follows a run of snopt_floor, so a machine that slows
    down mid-run does not skew the ratio."""
    from quad_drake.benchmarks import Benchmark, ratio_to, time_benchmark

    clock = {"t": 0}
    baseline = Benchmark("floor", lambda _: clock.update(t=clock["t"] + 1), repeats=3, warmup=False)
    bench = Benchmark("a", lambda _: None, repeats=3, warmup=False)
    timed = time_benchmark(bench, alongside=baseline)
    assert timed["runs"] == 3 and "floor_alongside_s" in timed and clock["t"] == 3
    results = {"a": {"median_s": 0.3, "floor_alongside_s": 0.15}, "floor": {"median_s": 0.1}}
    assert ratio_to(results, "a", "floor") == pytest.approx(2.0)
    assert all(getattr(registry[n].check, "alongside", None) == SNOPT_FLOOR
               for n in registry if n.startswith(("plan_", "replan_")))


def test_p99_is_reported_from_twenty_runs_and_rated_against_the_floor(monkeypatch):
    import quad_drake.benchmarks as runner

    durations = list(np.random.default_rng(5).exponential(size=100))
    clock = {"t": 0.0, "i": 0}

    def run(_):
        clock["t"] += durations[clock["i"] % len(durations)]
        clock["i"] += 1

    monkeypatch.setattr(runner.time, "perf_counter", lambda: clock["t"])
    timed = runner.time_benchmark(runner.Benchmark("a", run, repeats=100, warmup=False))
    assert timed["p99_s"] == pytest.approx(np.percentile(durations, 99))
    assert timed["median_s"] == pytest.approx(np.median(durations))
    fewer = runner.time_benchmark(runner.Benchmark("b", run, repeats=runner.P99_MIN_RUNS - 1, warmup=False))
    assert "p99_s" not in fewer
    results = {"a": {"median_s": 0.3, "p99_s": 0.9, "floor_alongside_s": 0.15}, "floor": {"median_s": 0.1}}
    extra, _ = relative_to("floor", "a")(results)
    assert extra == {"over_floor": pytest.approx(2.0), "p99_over_floor": pytest.approx(6.0)}
