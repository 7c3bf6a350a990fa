"""Where a flight's time goes: integrator steps, events and each system's cost (``quad-drake bench``).

:func:`flight_breakdown` flies a built diagram once with Drake's Simulator and reports

* the integrator's work: steps, derivative evaluations, and the time those evaluations take (their
  count times the measured cost of one evaluation of the whole diagram's derivatives);
* the events: discrete and unrestricted updates and publishes (loggers), and the rest of the time;
* each leaf system's cost per evaluation (its derivatives and all its outputs, inputs held) and
  whether it is evaluated in C++ or calls back into Python;
* the seconds spent inside Python callbacks (``cProfile`` over the flight).
"""

from __future__ import annotations

import cProfile
import pstats
import time

import numpy as np
from pydrake.systems.framework import Diagram, LeafSystem

from quad_drake.simulation import flight_simulator

REPEATS = 200
"""Evaluations per timing of one system (a median of a few batches)."""


def _leaves(system, path=""):
    """``(path, leaf)`` for every leaf system inside ``system``."""
    name = f"{path}/{system.get_name()}" if path else system.get_name()
    if isinstance(system, Diagram):
        for child in system.GetSystems():
            yield from _leaves(child, name)
    else:
        yield name, system


def _per_call_us(evaluate, context) -> float:
    """Median µs of ``evaluate()`` with ``context``'s time nudged each call (invalidating caches),
    less the cost of the nudge and the Python loop themselves."""
    return max(_loop_us(evaluate, context) - _loop_us(lambda: None, context), 0.0)


def _loop_us(evaluate, context) -> float:
    batches = []
    t0 = context.get_time()
    for _ in range(3):
        start = time.perf_counter()
        for i in range(REPEATS):
            context.SetTime(t0 + (i + 1) * 1e-9)
            evaluate()
        batches.append((time.perf_counter() - start) / REPEATS)
    context.SetTime(t0)
    return 1e6 * float(np.median(batches))


def _calls_python(leaf) -> bool:
    """Whether ``leaf`` is a LeafSystem written in Python (a Python subclass of a C++ system, such
    as :class:`~quad_drake.systems.latency.MeasurementDelay`, still runs in C++)."""
    return any(base is LeafSystem or base.__name__.startswith("LeafSystem_")
               for klass in type(leaf).__mro__ if not klass.__module__.startswith("pydrake")
               for base in klass.__bases__)  # fmt: skip


def system_costs(diagram, root_context) -> list[dict]:
    """Each leaf's cost per evaluation (µs) at ``root_context``: its time derivatives (if it has
    continuous states) and every output, with its inputs fixed at their values there."""
    rows = []
    for name, leaf in _leaves(diagram):
        own = leaf.GetMyContextFromRoot(root_context)
        context = leaf.CreateDefaultContext()
        context.SetTimeStateAndParametersFrom(own)
        for i in range(leaf.num_input_ports()):
            port = leaf.get_input_port(i)
            if port.HasValue(own):
                port.FixValue(context, port.Eval(own))

        def evaluate(leaf=leaf, context=context):
            if leaf.num_continuous_states():
                leaf.EvalTimeDerivatives(context)
            for j in range(leaf.num_output_ports()):
                leaf.get_output_port(j).Eval(context)

        rows.append({"system": name, "kind": "Python" if _calls_python(leaf) else "C++",
                     "us_per_evaluation": round(_per_call_us(evaluate, context), 2)})  # fmt: skip
    return sorted(rows, key=lambda row: -row["us_per_evaluation"])


def flight_breakdown(built, x0, duration_s: float, accuracy: float = 1e-4) -> dict:
    """Fly ``built`` (an :class:`~quad_drake.diagrams.lqr_tracking.LqrDiagram`) from ``x0`` for
    ``duration_s`` as :func:`~quad_drake.simulation.simulate` does (:func:`~quad_drake.simulation.flight_simulator`), and report where the time went
    (module doc). Seconds are wall time of this one flight, under ``cProfile`` for the Python share
    (which slows Python callbacks a little)."""
    simulator = flight_simulator(built, np.asarray(x0, dtype=float), accuracy)
    integrator, context = simulator.get_integrator(), simulator.get_mutable_context()
    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(duration_s)
    wall = time.perf_counter() - start

    profiled = flight_simulator(built, np.asarray(x0, dtype=float), accuracy)
    profile = cProfile.Profile()
    profile.enable()
    profiled.Initialize()
    profiled.AdvanceTo(duration_s)
    profile.disable()
    stats = pstats.Stats(profile).stats
    python_s = sum(tottime for (filename, _, _), (_, _, tottime, _, _) in stats.items()
                   if "quad_drake" in filename)  # fmt: skip

    derivative_us = _per_call_us(lambda: built.diagram.EvalTimeDerivatives(context), context)
    evaluations = integrator.get_num_derivative_evaluations()
    in_derivatives = min(wall, evaluations * derivative_us * 1e-6)
    return {
        "wall_s": wall,
        "realtime_factor": duration_s / wall,
        "integrator": {
            "steps": integrator.get_num_steps_taken(),
            "derivative_evaluations": evaluations,
            "us_per_derivative_evaluation": derivative_us,
            "seconds_in_derivatives": in_derivatives,
        },
        "events": {
            "discrete_updates": simulator.get_num_discrete_updates(),
            "unrestricted_updates": simulator.get_num_unrestricted_updates(),
            "publishes": simulator.get_num_publishes(),
            "seconds_outside_derivatives": wall - in_derivatives,
        },
        "python_callback_seconds": python_s,
        "systems": system_costs(built.diagram, context),
    }


def format_breakdown(breakdown: dict) -> str:
    """A few lines of text for the bench output."""
    integ, events = breakdown["integrator"], breakdown["events"]
    wall = breakdown["wall_s"]
    lines = [
        f"{wall:.3f} s ({breakdown['realtime_factor']:.0f}× real time): "
        f"{integ['steps']} steps, {integ['derivative_evaluations']} derivative evaluations × "
        f"{integ['us_per_derivative_evaluation']:.0f} µs = {integ['seconds_in_derivatives']:.3f} s "
        f"({100 * integ['seconds_in_derivatives'] / wall:.0f}%)",
        f"events: {events['discrete_updates']} discrete and {events['unrestricted_updates']} unrestricted "
        f"updates, {events['publishes']} publishes; {events['seconds_outside_derivatives']:.3f} s outside "
        f"derivatives; Python callbacks {breakdown['python_callback_seconds']:.3f} s (profiled)",
        "costliest systems (µs per evaluation): " + ", ".join(
            f"{row['system'].split('/', 1)[-1]} {row['us_per_evaluation']:.1f} ({row['kind']})"
            for row in breakdown["systems"][:6]),
    ]  # fmt: skip
    return "\n".join(lines)
