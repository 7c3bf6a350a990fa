"""The linearised stability envelope (section 4.2.2, eq. 4.12–4.13): ``envelope_linear_thesis`` and
``envelope_linear_identity`` time :func:`~quad_drake.analysis.envelope.envelope` on the command's
61 × 61 grid (both readings and the disk fit; no figures, no nonlinear check). Target ≤ 5 s each
(issue 12); each also reports its ratio to ``sim_drake_cpp_15s`` in the same run and the r_s found.
"""

from quad_drake.analysis.envelope import envelope
from quad_drake.benchmarks import benchmark

GRID = 61
TARGET_S = 5.0
_last: dict = {}


def _check(name):
    def check(results):
        extra = {f"r_s_{reading}_deg": disk.r_s_deg for reading, disk in _last[name].disks.items()}
        if "sim_drake_cpp_15s" in results:
            extra["over_sim_drake_cpp_15s"] = results[name]["median_s"] / results["sim_drake_cpp_15s"]["median_s"]
        return extra, results[name]["median_s"] <= TARGET_S

    check.needs = ("sim_drake_cpp_15s",)
    return check


for _weights in ("thesis", "identity"):
    _name = f"envelope_linear_{_weights}"

    def _run(_state, weights=_weights, name=_name):
        _last[name] = envelope(weights, n=GRID)

    benchmark(_name, repeats=3, warmup=False, target=f"≤ {TARGET_S:g} s", check=_check(_name))(_run)
