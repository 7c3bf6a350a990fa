"""Issue 4's tracking and sweep targets.

* ``fly_lqr_full_ii_b``: the LQR flight of mission ii-b on the full model with wind, 0.1 s delay
  and sensors (plan and diagram built in setup, not timed), compiled form: ≥ 100× real time
  (issue 12; it was ≥ 20× for issue 4).
* ``sweep_200_1worker`` / ``sweep_200_2workers``: a 200-run robustness sweep (mission ii-b,
  steady wind along x × gust seeds) on 1 and 2 local worker processes: 2 workers ≥ 1.7× faster.
"""

from quad_drake import missions
from quad_drake.benchmarks import benchmark
from quad_drake.diagrams.lqr_tracking import build_lqr_diagram
from quad_drake.flight import lqr_config, plan_reference
from quad_drake.simulation import simulate

MISSION = missions.load("ii-b")


def tracking_setup():
    plan = plan_reference(MISSION)
    return build_lqr_diagram(lqr_config(MISSION, model="full", reference=plan.reference))


def realtime_check(results):
    median = results["fly_lqr_full_ii_b"]["median_s"]
    return {"realtime_factor": MISSION.duration_s / median,
            "ratio_to_drake_cpp": median / results["sim_drake_cpp_15s"]["median_s"]}, MISSION.duration_s / median >= 100.0


realtime_check.needs = ("sim_drake_cpp_15s",)


@benchmark("fly_lqr_full_ii_b", setup=tracking_setup, repeats=5, target="≥ 100× real time", check=realtime_check)
def _fly(built):
    simulate(built, MISSION.start.state(), MISSION.duration_s)


SWEEP_SPEC = {
    "function": "quad_drake.flight:sweep_flight",
    "fixed": {"mission": "i-b", "model": "full", "gust_variance": 0.01},
    "grid": {"wind_x": [-2.0, -1.5, -1.0, -0.5, 0.0, 0.25, 0.5, 1.0, 1.5, 2.0]},
    "seeds": {"count": 20},
}
"""200 flights of mission i-b (7 s each) in wind and gusts."""


def sweep_runs():
    from quad_drake.analysis.sweep import design, validate_spec

    return design(validate_spec(SWEEP_SPEC))


def sweep_with(workers):
    def run(runs):
        from quad_drake.analysis.sweep import run_sweep

        table = run_sweep(runs, workers=workers, progress=False)
        assert len(table) == 200 and table["ok"].all()

    return run


def speedup_check(results):
    ratio = results["sweep_200_1worker"]["median_s"] / results["sweep_200_2workers"]["median_s"]
    return {"speedup_2_vs_1": ratio}, ratio >= 1.7


speedup_check.needs = ("sweep_200_1worker",)

benchmark("sweep_200_1worker", setup=sweep_runs, repeats=1, target="reference", warmup=False)(sweep_with(1))
benchmark("sweep_200_2workers", setup=sweep_runs, repeats=1, target="≥ 1.7× faster than 1 worker",
          check=speedup_check, warmup=False)(sweep_with(2))
