"""Running a built diagram with Drake's Simulator and collecting its logs."""

from __future__ import annotations

import gc
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, EventStatus
from pydrake.systems.primitives import VectorLogSink

from quad_drake.limits import DIVERGENCE_LIMIT
from quad_drake.schema import Range, number, numbers_of
from quad_drake.systems.noise import randomize



class FlightDivergedError(RuntimeError):
    """The simulated flight left any physical range (non-finite or huge state)."""


@dataclass
class FlightLog:
    """Logged signals of one flight: ``t`` (N,) and one (N, n) array per logged port."""

    t: np.ndarray
    signals: dict
    wall_time_s: float
    sample_times: dict = field(default_factory=dict)
    history: object = None
    """An on-line flight's generator record (its references and re-plans), else None."""

    def __getitem__(self, name) -> np.ndarray:
        return self.signals[name]

    def to_npz_dict(self) -> dict:
        """Arrays for ``np.savez``: ``t`` plus every signal (sampled signals with ``<name>_t``)."""
        out = {"t": self.t}
        for name, values in self.signals.items():
            out[name] = values
            if name in self.sample_times:
                out[f"{name}_t"] = self.sample_times[name]
        return out


def flight_simulator(built, x0, accuracy: float = 1e-4, seed: int | None = None, context=None) -> Simulator:
    """Drake's Simulator for ``built`` (a diagram from :mod:`quad_drake.diagrams`, or a user's as
    :func:`simulate` sees it), started from the state ``x0`` by ``built.set_initial_state``:
    error-controlled RK3 at ``accuracy``, steps of at most one control period. Not yet initialised.

    The Context is ``context`` as the caller prepared it (its realisation and parameters kept:
    draw the realisation first, ``randomize``, since ``SetRandomContext`` resets the parameters),
    or a new one in realisation ``seed`` of the diagram's random sources (``SetRandomContext``,
    :func:`~quad_drake.systems.noise.randomize`; None: ``built.config.seed``, or for a user's
    diagram its default Context)."""
    if context is not None and seed is not None:
        raise ValueError("seed: give a seed or a prepared context, not both (drawing a realisation would reset "
                         "the context's parameters)")
    simulator = Simulator(built.diagram) if context is None else Simulator(built.diagram, context)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.get_mutable_integrator().set_maximum_step_size(built.config.control_period_s)
    root = simulator.get_mutable_context()
    if context is None:
        seed = getattr(built.config, "seed", None) if seed is None else seed
        if seed is not None:
            randomize(built.diagram, root, seed)
    built.set_initial_state(root, x0)
    return simulator


PROGRESS_S = 1.0
"""A flight's ``progress`` callback is called at most once per this much simulated time (s)."""


def simulate(system, x0, duration_s: float, accuracy: float = 1e-4, seed: int | None = None, context=None,
             state: str = "x", period_s: float = 0.05, progress=None) -> FlightLog:
    """Fly ``system`` from the state ``x0`` (docs/conventions.md) for ``duration_s`` and return its
    :class:`FlightLog`. Integration: Drake's error-controlled RK3 at ``accuracy``; the Context:
    realisation ``seed``, or the prepared ``context`` (:func:`flight_simulator`).

    ``system`` is a diagram from :mod:`quad_drake.diagrams` (``built.set_initial_state(context,
    x0)`` starts it: for an LQR diagram the wind starts blowing at t = 0 on a vehicle at rest in
    still air; the delay line starts filled with ``x0``), or any Drake Diagram: then ``x0`` (or
    None: the Context as given) is set on its one plant (the subsystem with continuous state and
    ``set_state``), every
    ``VectorLogSink`` in it is a signal named after the output port it logs, and without one
    logging the output port ``state`` that port is sampled every ``period_s``; steps are at most
    ``period_s``. ``progress(t_s, duration_s)`` (optional) is called as the simulation advances
    (from Drake's monitor: the integration is the same with or without it). Raises
    :class:`FlightDivergedError` if the state becomes non-finite or huge.
    """
    number(duration_s, "duration_s", Range(0.0, None, lo_open=True))
    number(accuracy, "accuracy", Range(0.0, 1.0, lo_open=True))
    number(period_s, "period_s", Range(0.0, None, lo_open=True))
    if isinstance(system, Diagram):
        flight = _AnyDiagram(system, state, period_s)
    else:  # a library diagram: it logs its state as "x"
        flight, x0 = system, np.array(numbers_of(x0, "x0", 12))
    simulator = flight_simulator(flight, x0, accuracy, seed, context)
    root = simulator.get_mutable_context()
    if progress is not None:
        simulator.set_monitor(_monitor(progress, duration_s))
    start = time.perf_counter()
    try:
        with frozen_heap():
            simulator.Initialize()
            sampled = flight.advance(simulator, duration_s) if flight is not system else simulator.AdvanceTo(duration_s)
    except RuntimeError as err:
        raise FlightDivergedError(f"simulation failed at t = {root.get_time():.3f} s: {err}") from None
    return flight_log(flight, root, time.perf_counter() - start, sampled)


@contextmanager
def frozen_heap():
    """Python's garbage collector leaves the objects made before the flight alone during it
    (``gc.freeze``, undone after): a full collection then scans the flight's own objects only, not
    a report's or a notebook's whole heap. Measured: one full collection inside an MBPC tick of
    ``report --chapter 4`` (mission v, t = 2.1 s) took 174 ms of a tick that takes 5 ms alone."""
    if gc.get_freeze_count():  # a caller froze it (a flight inside a flight): theirs to undo
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def flight_log(built, context, wall_time_s: float = 0.0, sampled=None) -> FlightLog:
    """The logs of ``built`` (a diagram from :mod:`quad_drake.diagrams`, or a user's as
    :func:`simulate` sees it, with its ``sampled`` state) in its root ``context`` after a flight,
    as a :class:`FlightLog`. Raises :class:`FlightDivergedError` if the state became non-finite or
    huge."""
    state = getattr(built, "state", "x")
    signals, sample_times = {}, {}
    for name, logger in built.loggers.items():
        log = logger.FindLog(context)
        signals[name], sample_times[name] = log.data().T.copy(), log.sample_times().copy()
    if state not in signals:  # sampled by _AnyDiagram.advance
        sample_times[state], signals[state] = sampled
    t = sample_times[state]
    for name, (times, values) in built.sensor_readings(context).items():
        signals[name], sample_times[name] = values, times
    sample_times = {name: times for name, times in sample_times.items()
                    if len(times) != len(t) or not np.array_equal(times, t)}
    x = signals[state]
    if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > DIVERGENCE_LIMIT:
        bad = int(np.argmax(~np.isfinite(x).all(axis=1) | (np.abs(x) > DIVERGENCE_LIMIT).any(axis=1)))
        raise FlightDivergedError(f"flight diverged: state out of range at t = {t[bad]:.2f} s")
    return FlightLog(t=t, signals=signals, wall_time_s=wall_time_s, sample_times=sample_times,
                     history=built.history(context))


def _monitor(progress, duration_s: float):
    """A Simulator monitor calling ``progress(t, duration_s)`` every :data:`PROGRESS_S`."""
    reported = [-PROGRESS_S]

    def monitor(context):
        t = context.get_time()
        if t - reported[0] >= PROGRESS_S or t >= duration_s:
            reported[0] = t
            progress(t, duration_s)
        return EventStatus.Succeeded()

    return monitor


@dataclass
class _Config:
    control_period_s: float


class _AnyDiagram:
    """A user's Diagram seen as the library's built diagrams are by :func:`simulate`."""

    def __init__(self, diagram, state: str, period_s: float):
        self.diagram, self.state, self.config = diagram, state, _Config(period_s)
        self.loggers = {}
        for (sink, _), (source, port) in diagram.connection_map().items():
            if isinstance(sink, VectorLogSink):
                self.loggers[source.get_output_port(port).get_name()] = sink
        # the plant: continuous state and set_state (a delay line has set_state too, but discrete state)
        self.plants = [s for s in diagram.GetSystems() if hasattr(s, "set_state") and s.num_continuous_states()]
        if state not in self.loggers and not diagram.HasOutputPort(state):
            raise ValueError(f"state: the diagram has no logger of a port {state!r} and no output port "
                             f"{state!r}; its outputs: {[diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())]}")

    def set_initial_state(self, context, x0) -> None:
        if x0 is None:
            return
        x0 = np.array(numbers_of(x0, "x0", 12))
        if len(self.plants) != 1:
            raise ValueError(f"x0: the diagram must hold exactly one plant with set_state to start from x0, "
                             f"it holds {len(self.plants)}; pass x0=None and set the Context yourself")
        plant = self.plants[0]
        plant.set_state(plant.GetMyMutableContextFromRoot(context), x0)

    def advance(self, simulator, duration_s):
        """Fly to ``duration_s``; without a logger of the state, sample it every period and return
        ``(t, values)``."""
        if self.state in self.loggers:
            simulator.AdvanceTo(duration_s)
            return None
        context, port = simulator.get_context(), self.diagram.GetOutputPort(self.state)
        n = int(np.floor(duration_s / self.config.control_period_s + 1e-9))
        times = [k * self.config.control_period_s for k in range(n + 1)]
        if times[-1] < duration_s:
            times.append(duration_s)
        values = []
        for t in times:
            simulator.AdvanceTo(t)
            values.append(np.array(port.Eval(context), dtype=float))
        return np.array(times), np.array(values)

    def sensor_readings(self, context) -> dict:
        return {}

    def history(self, context):
        return None
