"""Issue 4's tracking target (its sweep targets are now ``benchmarks/bench_sweep.py``'s).

* ``fly_lqr_full_ii_b``: the LQR flight of mission ii-b on the full model with wind, 0.1 s delay
  and sensors (plan and diagram built in setup, not timed), compiled form: ≥ 100× real time
  (issue 12; it was ≥ 20× for issue 4).
* ``fly_sensors_ii_b``: the same flight on what the sensors measure (issue 22 item 4: motion
  capture + EKF through the Bluetooth link, ``feedback="sensors"``): ≥ 30× real time and ≤ 3×
  ``fly_lqr_full_ii_b``, timed alongside it (``over_fly_lqr_full_ii_b``).
"""

from dataclasses import replace


from quad_drake import missions
from quad_drake.benchmarks import benchmark, ratio_to, relative_to
from quad_drake.diagrams.lqr_tracking import build_lqr_diagram
from quad_drake.flight import lqr_config, plan_reference
from quad_drake.simulation import simulate

MISSION = missions.load("ii-b")


def tracking_setup(feedback: str = "truth"):
    plan = plan_reference(MISSION)
    return build_lqr_diagram(replace(lqr_config(MISSION, model="full", reference=plan.reference), feedback=feedback))


def realtime_check(results):
    median = results["fly_lqr_full_ii_b"]["median_s"]
    return {"realtime_factor": MISSION.duration_s / median,
            "ratio_to_drake_cpp": median / results["sim_drake_cpp_15s"]["median_s"]}, MISSION.duration_s / median >= 100.0


realtime_check.needs = ("sim_drake_cpp_15s",)


@benchmark("fly_lqr_full_ii_b", setup=tracking_setup, repeats=5, target="≥ 100× real time", check=realtime_check)
def _fly(built):
    simulate(built, MISSION.start.state(), MISSION.duration_s)



def sensors_check(results):
    median = results["fly_sensors_ii_b"]["median_s"]
    ratio = ratio_to(results, "fly_sensors_ii_b", "fly_lqr_full_ii_b")
    return {"realtime_factor": MISSION.duration_s / median}, MISSION.duration_s / median >= 30.0 and ratio <= 3.0


@benchmark("fly_sensors_ii_b", setup=lambda: tracking_setup("sensors"), repeats=5,
           target="≥ 30× real time, ≤ 3× fly_lqr_full_ii_b", check=relative_to("fly_lqr_full_ii_b", "fly_sensors_ii_b",
                                                                            sensors_check))
def _fly_sensors(built):
    simulate(built, MISSION.start.state(), MISSION.duration_s)
