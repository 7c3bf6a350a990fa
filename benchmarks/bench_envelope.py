"""The stability envelope (section 4.2.2, eq. 4.12–4.13), issue 12's "an envelope in seconds":

* ``envelope_linear_thesis`` and ``envelope_linear_identity`` time
  :func:`~quad_drake.analysis.envelope.envelope` on the command's 61 × 61 grid (both readings and
  the disk fit; no figures, no nonlinear check). Target ≤ 5 s each.
* ``envelope_nonlinear_thesis`` times the ring check
  (:func:`~quad_drake.analysis.ring_check.nonlinear_check`) of ``quad-drake envelope --nonlinear`` for the
  thesis weights (rings 10..80° × 8 directions, 600 s flights) on 2 local workers: 64 runs, of
  which mirror images share a flight (24 flights), each stopped once its verdict is clear. Target
  ≤ 2 min; it reports the flights, how many stopped early, the mean simulated seconds per flight
  and the runs' verdicts.

Each reports its ratio to ``sim_drake_cpp_15s``, timed alongside it in the same run.
"""

from quad_drake.analysis.envelope import envelope
from quad_drake.analysis.ring_check import DEFAULT_DURATION_S, nonlinear_check
from quad_drake.benchmarks import benchmark, relative_to

GRID = 61
TARGET_S = 5.0
NONLINEAR_TARGET_S = 120.0
NONLINEAR_WORKERS = 2
_last: dict = {}


def _linear_check(name):
    def check(results):
        extra = {f"r_s_{reading}_deg": disk.r_s_deg for reading, disk in _last[name].disks.items()}
        return extra, results[name]["median_s"] <= TARGET_S

    return relative_to("sim_drake_cpp_15s", name, check)


for _weights in ("thesis", "identity"):
    _name = f"envelope_linear_{_weights}"

    def _run(_state, weights=_weights, name=_name):
        _last[name] = envelope(weights, n=GRID)

    benchmark(_name, repeats=3, warmup=False, target=f"≤ {TARGET_S:g} s", check=_linear_check(_name))(_run)


def _nonlinear_check(results):
    rings = _last["envelope_nonlinear_thesis"]
    flights = sum(ring.flights for ring in rings)
    extra = {
        "ring_runs": sum(ring.runs for ring in rings),
        "flights": flights,
        "stopped_early": sum(ring.stopped_early for ring in rings),
        "mean_flown_s": sum(ring.flown_s for ring in rings) / flights,
        **{verdict: sum(getattr(ring, verdict) for ring in rings)
           for verdict in ("recovered", "returning", "diverged")},
    }
    return extra, results["envelope_nonlinear_thesis"]["median_s"] <= NONLINEAR_TARGET_S


@benchmark("envelope_nonlinear_thesis", repeats=1, warmup=False,
           target=f"≤ {NONLINEAR_TARGET_S:g} s on {NONLINEAR_WORKERS} workers",
           check=relative_to("sim_drake_cpp_15s", "envelope_nonlinear_thesis", _nonlinear_check))
def _run_nonlinear(_state):
    _last["envelope_nonlinear_thesis"] = nonlinear_check("thesis", duration=DEFAULT_DURATION_S["thesis"],
                                                         workers=NONLINEAR_WORKERS)
