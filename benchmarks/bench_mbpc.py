"""MBPC ticks of mission ii-a (section 4.1): ``mbpc_step_ii_a`` (real-time iteration,
``quad_drake.online.rti``, the default) and ``mbpc_step_ii_a_snopt`` (SNOPT re-solves,
``OnlineConfig(rti=False)``), each against ``snopt_floor`` timed in the same run.

Each timed run is ONE tick: :meth:`FlightPlanner.replan` of ii-a (output-space planner,
``FLIGHT_PLAN``) from a "measured" state at ``t_k = 0.1 k`` s (k = 1..100), warm-started from the
previous tick's result. The ticks form a chain like a real MBPC flight, prepared once (untimed,
deterministic): the measured state of tick k is the reference being flown (the last feasible
tick's) at ``t_k``, perturbed by ``default_rng(SEED)`` noise of :data:`NOISE_POSITION_M` per
position axis and :data:`NOISE_VELOCITY_M_S` per velocity axis. ``setup()`` hands the next tick's
inputs to a fresh planner, which replays the chain in order (the warm-up run takes tick 1, which
is timed again last), so the p99 over the 100 runs is that of 100 distinct ticks.

``mbpc_step_ii_a`` also reports, from a plain SNOPT re-plan of every one of its inputs (untimed),
the fraction of ticks with the same dense-check verdict (and the ticks feasible by one only), and
the cost gap (RTI over SNOPT, minus one). Its target asks, besides the times, that no tick SNOPT
plans is lost by RTI (MBPC's RTI ticks have no SNOPT fallback: a failed tick flies the last plan).
"""

import numpy as np

from quad_drake import missions
from quad_drake.benchmarks import SNOPT_FLOOR, benchmark, relative_to
from quad_drake.online.planners import mbpc_planner
from quad_drake.online.world import world_at

MISSION = "ii-a"
TICKS = 100
PERIOD_S = 0.1
SEED = 0
NOISE_POSITION_M = 0.02
NOISE_VELOCITY_M_S = 0.02
TARGETS = {"mbpc_step_ii_a": (0.25, 0.6), "mbpc_step_ii_a_snopt": (3.0, 10.0)}
"""Targets: a tick's median at most the first many ``snopt_floor`` medians and its 99th
percentile at most the second many (real-time iteration: issue 21's; SNOPT ticks: issue 10's)."""

_chains: dict = {}


class TickChain:
    """The prepared ticks of one planner (``rti``): ``ticks[k] = (t_k, previous, measured)`` and
    the prepared results; :meth:`next` gives the timed runs their inputs in order."""

    def __init__(self, rti: bool):
        mission = missions.load(MISSION)
        self.mission, self.rti, self.world = mission, rti, world_at(mission, 0.0)
        planner = mbpc_planner(mission, rti=rti)
        previous = planner.plan(self.world)
        rng = np.random.default_rng(SEED)
        self.ticks, self.prepared = [], []
        for k in range(1, TICKS + 1):
            t = PERIOD_S * k
            measured = previous.reference.states_inputs([t - previous.start_time])[0][0].copy()
            measured[:3] += rng.normal(0.0, NOISE_POSITION_M, 3)
            measured[3:6] += rng.normal(0.0, NOISE_VELOCITY_M_S, 3)
            result = planner.replan(self.world, t, previous, measured=measured)
            self.ticks.append((t, previous, measured))
            self.prepared.append(result)
            if result.feasible:  # MBPC flies the last feasible reference
                previous = result
        self.timed = mbpc_planner(mission, rti=rti)
        self.results: dict = {}
        self._next = 0

    def next(self):
        k = self._next % TICKS
        self._next += 1
        return k

    def run(self, k):
        t, previous, measured = self.ticks[k]
        self.results[k] = self.timed.replan(self.world, t, previous, measured=measured)

    def snopt_verdicts(self) -> list:
        """A plain SNOPT re-plan of every tick's inputs, in order (one planner, as a flight's)."""
        if not hasattr(self, "_snopt"):
            planner = mbpc_planner(self.mission)
            self._snopt = [planner.replan(self.world, t, previous, measured=x) for t, previous, x in self.ticks]
        return self._snopt


def chain(rti: bool) -> TickChain:
    if rti not in _chains:
        _chains[rti] = TickChain(rti)
    return _chains[rti]


def _setup(rti):
    def setup():
        c = chain(rti)
        return c, c.next()

    return setup


def _run(value):
    c, k = value
    c.run(k)


def _figures(c: TickChain) -> dict:
    results = [c.results.get(k, c.prepared[k]) for k in range(TICKS)]
    evaluations = np.array([r.evaluations for r in results])
    return {
        "ticks": len(results),
        "feasible_ticks": sum(bool(r.feasible) for r in results),
        "evaluations_median": float(np.median(evaluations)),
        "evaluations_max": int(evaluations.max()),
    }, results


def _met(results, name):
    timed, (median, p99) = results[name], TARGETS[name]
    floor = timed.get(f"{SNOPT_FLOOR}_alongside_s", results[SNOPT_FLOOR]["median_s"])
    return timed["median_s"] <= median * floor and timed["p99_s"] <= p99 * floor


def snopt_check(results):
    extra, _ = _figures(chain(False))
    return extra, _met(results, "mbpc_step_ii_a_snopt")


def rti_check(results):
    c = chain(True)
    extra, ticks = _figures(c)
    snopt = c.snopt_verdicts()
    agree = [bool(r.feasible) == bool(s.feasible) for r, s in zip(ticks, snopt)]
    gaps = np.array([r.cost / s.cost - 1.0 for r, s in zip(ticks, snopt) if r.feasible and s.feasible])
    extra.update({
        "qp_steps_median": float(np.median([r.qp_steps for r in ticks])),
        "verdict_agreement": float(np.mean(agree)),
        "snopt_feasible_ticks": sum(bool(s.feasible) for s in snopt),
        "feasible_only_by_snopt": sum(bool(s.feasible) and not r.feasible for r, s in zip(ticks, snopt)),
        "feasible_only_by_rti": sum(bool(r.feasible) and not s.feasible for r, s in zip(ticks, snopt)),
        "cost_gap_median": float(np.median(gaps)) if gaps.size else float("nan"),
        "cost_gap_max": float(gaps.max()) if gaps.size else float("nan"),
    })
    # "Same verdicts": RTI never loses a tick that SNOPT plans (a tick that only RTI plans passed
    # the same dense check, so it is reported, not held against it).
    return extra, _met(results, "mbpc_step_ii_a") and extra["feasible_only_by_snopt"] == 0


def _target(name):
    median, p99 = TARGETS[name]
    return f"median ≤ {median:g}×, p99 ≤ {p99:g}× snopt_floor"


benchmark("mbpc_step_ii_a", setup=_setup(True), repeats=TICKS, target=_target("mbpc_step_ii_a") + ", same verdicts",
          check=relative_to(SNOPT_FLOOR, "mbpc_step_ii_a", rti_check))(_run)
benchmark("mbpc_step_ii_a_snopt", setup=_setup(False), repeats=TICKS, target=_target("mbpc_step_ii_a_snopt"),
          check=relative_to(SNOPT_FLOOR, "mbpc_step_ii_a_snopt", snopt_check))(_run)
