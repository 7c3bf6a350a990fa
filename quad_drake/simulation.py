"""Running a built diagram with Drake's Simulator and collecting its logs."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from quad_drake.systems.noise import randomize

DIVERGENCE_LIMIT = 1e4
"""A state component beyond this (m, m/s, rad) means the flight diverged."""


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


def flight_simulator(built, x0, accuracy: float = 1e-4, seed: int | None = None) -> Simulator:
    """Drake's Simulator for ``built`` (a diagram from :mod:`quad_drake.diagrams`) in a new
    Context: realisation ``seed`` (None: ``built.config.seed``) of its random sources
    (``SetRandomContext``, :func:`~quad_drake.systems.noise.randomize`), then started from the
    state ``x0`` by ``built.set_initial_state``; error-controlled RK3 at ``accuracy``, steps of at
    most one control period. Not yet initialised."""
    simulator = Simulator(built.diagram)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.get_mutable_integrator().set_maximum_step_size(built.config.control_period_s)
    context = simulator.get_mutable_context()
    randomize(built.diagram, context, built.config.seed if seed is None else seed)
    built.set_initial_state(context, x0)
    return simulator


PROGRESS_S = 1.0
"""A flight's ``progress`` callback is called at most once per this much simulated time (s)."""


def simulate(built, x0, duration_s: float, accuracy: float = 1e-4, seed: int | None = None,
             progress=None) -> FlightLog:
    """Fly ``built`` (a diagram from :mod:`quad_drake.diagrams`) from the state ``x0``
    (docs/conventions.md) in realisation ``seed`` of its randomness (None: ``built.config.seed``;
    :func:`flight_simulator`).

    ``built.set_initial_state(context, x0)`` starts it (for an LQR diagram: the wind starts
    blowing at t = 0 on a vehicle at rest in still air; the delay line starts filled with ``x0``).
    Integration: Drake's error-controlled RK3 at ``accuracy``.
    ``progress(t_s, duration_s)`` (optional) is called as the simulation advances (from Drake's
    monitor: the integration is the same with or without it).
    Raises :class:`FlightDivergedError` if the state becomes non-finite or huge.
    """
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (12,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"initial state must be 12 finite numbers, got {x0!r}")
    if not duration_s > 0:
        raise ValueError(f"duration must be > 0 s, got {duration_s!r}")
    simulator = flight_simulator(built, x0, accuracy, seed)
    context = simulator.get_mutable_context()
    if progress is not None:
        simulator.set_monitor(_monitor(progress, duration_s))
    start = time.perf_counter()
    try:
        simulator.Initialize()
        simulator.AdvanceTo(duration_s)
    except RuntimeError as err:
        raise FlightDivergedError(f"simulation failed at t = {context.get_time():.3f} s: {err}") from None
    return flight_log(built, context, time.perf_counter() - start)


def flight_log(built, context, wall_time_s: float = 0.0) -> FlightLog:
    """The logs of ``built`` (a diagram from :mod:`quad_drake.diagrams`) in its root ``context``
    after a flight, as a :class:`FlightLog`. Raises :class:`FlightDivergedError` if the state
    became non-finite or huge."""
    t = built.loggers["x"].FindLog(context).sample_times().copy()
    signals, sample_times = {}, {}
    for name, logger in built.loggers.items():
        log = logger.FindLog(context)
        signals[name] = log.data().T.copy()
        if log.num_samples() != len(t) or not np.array_equal(log.sample_times(), t):
            sample_times[name] = log.sample_times().copy()
    for name, (times, values) in built.sensor_readings(context).items():
        signals[name] = values
        if len(times) != len(t) or not np.array_equal(times, t):
            sample_times[name] = times
    x = signals["x"]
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
