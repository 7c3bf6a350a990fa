"""Measurement latency (section 4.2.3) and the Bluetooth downlink of section 7.2.3.

* :func:`measurement_delay` is the fixed 0.1 s delay "between measurement and control" of
  section 4.2.3, built from Drake's own C++ primitives.
* :class:`BluetoothLink` is chapter 7's downlink: sensor data "streamed to the ground station with
  a transmission latency of 50 ms (+/-5 ms)" at the 20 Hz instrumentation rate, its jitter drawn
  from the Context.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import DiscreteTimeDelay, ZeroOrderHold

from quad_drake.leaf_systems import WithoutContinuousState
from quad_drake.systems.noise import noise_source


def measurement_delay(size: int, delay_s: float = 0.1, sample_period_s: float = 0.01):
    """A sampled pure delay of ``delay_s`` on a ``size``-vector (section 4.2.3).

    Returns a :class:`MeasurementDelay`, Drake's ``DiscreteTimeDelay(sample_period_s, n, size)``
    with ``n = delay_s / sample_period_s`` (ports ``u`` and ``delayed_u``): between samples
    ``t_k <= t < t_{k+1}`` the output is the input sampled at ``t_k - delay_s``. ``delay_s = 0``
    gives a :class:`MeasurementHold`, Drake's ``ZeroOrderHold`` at the period (ports ``u`` and
    ``y``). Both output zeros until their first samples arrive (Drake's default); their
    ``set_state(context, value)`` starts them from a known value instead.

    Raises ValueError unless ``sample_period_s > 0``, ``delay_s >= 0`` and ``delay_s`` is a whole
    number of periods.
    """
    if not (isinstance(size, (int, np.integer)) and size >= 1):
        raise ValueError(f"delay size must be a positive integer, got {size!r}")
    if not sample_period_s > 0:
        raise ValueError(f"sample_period_s must be > 0, got {sample_period_s!r}")
    if not delay_s >= 0:
        raise ValueError(f"delay_s must be >= 0, got {delay_s!r}")
    steps = round(delay_s / sample_period_s)
    if abs(steps * sample_period_s - delay_s) > 1e-9 * max(1.0, delay_s):
        raise ValueError(
            f"delay_s = {delay_s} s is not a whole number of sample periods ({sample_period_s} s)"
        )
    if steps == 0:
        return MeasurementHold(sample_period_s, int(size))
    return MeasurementDelay(sample_period_s, int(steps), int(size))


def fill_delay(delay, context, value) -> None:
    """Set every stored sample of a Drake ``DiscreteTimeDelay`` or ``ZeroOrderHold`` to ``value``.

    ``context`` is the delay's own context (e.g. ``delay.GetMyMutableContextFromRoot(root)``);
    afterwards the output reads ``value`` until the first real sample has passed through.
    A :func:`measurement_delay` system does the same with its ``set_state(context, value)``.
    """
    value = np.asarray(value, dtype=float).ravel()
    state = context.get_mutable_discrete_state_vector()
    if state.size() % value.size:
        raise ValueError(f"value of size {value.size} does not fit a delay state of size {state.size()}")
    state.SetFromVector(np.tile(value, state.size() // value.size))


class _Fillable:
    def set_state(self, context, value) -> None:
        """Set every stored sample in this system's ``context`` to ``value`` (:func:`fill_delay`):
        the output reads ``value`` until the first real sample has passed through."""
        fill_delay(self, context, value)


class MeasurementDelay(_Fillable, DiscreteTimeDelay):
    """Drake's ``DiscreteTimeDelay`` plus :meth:`set_state`; made by :func:`measurement_delay`."""


class MeasurementHold(_Fillable, ZeroOrderHold):
    """Drake's ``ZeroOrderHold`` plus :meth:`set_state`; :func:`measurement_delay` with no delay."""


class BluetoothLink(Diagram):
    """Chapter 7's Bluetooth downlink: sampled, delivered 50 +/- 5 ms later (section 7.2.3).

    Input ``measured_in`` (size), outputs ``delivered`` (size) and ``jitter`` (1, the draw of the
    sample being taken: for the record). The :class:`BluetoothSampler` fed by a Drake
    ``RandomSource`` of uniform draws ``u_k`` redrawn every ``sample_period_s`` (Context state:
    :func:`~quad_drake.systems.noise.randomize`); see the sampler for the timing.
    """

    def __init__(self, size: int, latency_s: float = 0.05, jitter_s: float = 0.005, sample_period_s: float = 0.05,
                 sample_offset_s: float = 0.0):
        super().__init__()
        builder = DiagramBuilder()
        self.sampler = builder.AddNamedSystem(
            "sampler", BluetoothSampler(size, latency_s, jitter_s, sample_period_s, sample_offset_s))
        draws = builder.AddNamedSystem("jitter_draws", noise_source(RandomDistribution.kUniform, 1, sample_period_s))
        builder.Connect(draws.get_output_port(0), self.sampler.GetInputPort("jitter"))
        builder.ExportInput(self.sampler.GetInputPort("measured_in"), "measured_in")
        builder.ExportOutput(self.sampler.GetOutputPort("delivered"), "delivered")
        builder.ExportOutput(draws.get_output_port(0), "jitter")
        builder.BuildInto(self)
        self.set_name("bluetooth_link")
        self.sample_period_s, self.sample_offset_s = self.sampler.sample_period_s, self.sampler.sample_offset_s
        self.slots = self.sampler.slots


class BluetoothSampler(WithoutContinuousState, LeafSystem):
    """The link of :class:`BluetoothLink` without its random source.

    Inputs ``measured_in`` (size) and ``jitter`` (1, uniform in [0, 1)); output ``delivered``
    (size). Sample k is taken at ``t_k = offset + k * sample_period_s`` by a periodic event (at
    the instants of the jitter's source, so it reads the draw made there: Drake applies the
    source's unrestricted update first) and delivered at ``t_k + latency_s + j_k``,
    ``j_k = (2 u_k - 1) jitter_s ~ U(-jitter_s, +jitter_s)`` from the ``jitter`` input at that
    instant (:meth:`delivery_time`). The output at time t is the newest sample delivered by t;
    before the first delivery, the initial input sample.

    The samples still in flight and their delivery times are discrete state (a buffer of
    ``ceil((latency + jitter) / period) + 1`` samples, newest first: the oldest is always already
    delivered). The output is computed from the context time, so no event marks a delivery: a
    sampled consumer (a controller) reads it exactly, while an error-controlled integrator of a
    continuous consumer sees the delivery instant as a step change inside a step (and shortens
    its step around it). A consumer sampling at the same instant as a delivery sees it (the test
    is ``delivery <= t``). A system feeding this one and updated at the same instants (e.g. the
    20 Hz ``SensorModel``) is read before its update; pass ``sample_offset_s`` (e.g. 1e-4 s) to
    sample just after it instead.
    """

    def __init__(
        self,
        size: int,
        latency_s: float = 0.05,
        jitter_s: float = 0.005,
        sample_period_s: float = 0.05,
        sample_offset_s: float = 0.0,
    ):
        super().__init__()
        if not (isinstance(size, (int, np.integer)) and size >= 1):
            raise ValueError(f"BluetoothLink size must be a positive integer, got {size!r}")
        if not sample_period_s > 0:
            raise ValueError(f"BluetoothLink sample_period_s must be > 0, got {sample_period_s!r}")
        if not latency_s >= 0:
            raise ValueError(f"BluetoothLink latency_s must be >= 0, got {latency_s!r}")
        if not jitter_s >= 0 or (jitter_s > 0 and jitter_s >= latency_s):
            raise ValueError(
                f"BluetoothLink jitter_s must be >= 0 and < latency_s, got jitter {jitter_s!r}, "
                f"latency {latency_s!r}"
            )
        if not 0 <= sample_offset_s < sample_period_s:
            raise ValueError(f"BluetoothLink sample_offset_s must be in [0, period), got {sample_offset_s!r}")
        self.size = int(size)
        self.latency_s, self.jitter_s = float(latency_s), float(jitter_s)
        self.sample_period_s, self.sample_offset_s = float(sample_period_s), float(sample_offset_s)
        self.slots = math.ceil((latency_s + jitter_s) / sample_period_s) + 1
        """Buffer length: samples in flight plus one surely delivered."""

        self._values = self.DeclareDiscreteState(self.slots * self.size)  # newest first
        self._deliveries = self.DeclareDiscreteState(self.slots)
        self._measured_in = self.DeclareVectorInputPort("measured_in", self.size)
        self._jitter = self.DeclareVectorInputPort("jitter", 1)
        self.DeclareVectorOutputPort(
            "delivered", self.size, self._calc_delivered,
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket()},
        )  # fmt: skip
        self.DeclareInitializationDiscreteUpdateEvent(self._initial_fill)
        self.DeclarePeriodicDiscreteUpdateEvent(sample_period_s, sample_offset_s, self._sample)

    def delivery_time(self, k: int, draw: float) -> float:
        """When sample k (taken at ``offset + k * period``) reaches the ground station (s), for
        its uniform ``draw`` in [0, 1)."""
        jitter = (2.0 * float(draw) - 1.0) * self.jitter_s
        return self.sample_offset_s + k * self.sample_period_s + self.latency_s + jitter

    def _delivery(self, context) -> float:
        return self.delivery_time(self._index(context), self._jitter.Eval(context)[0])

    def _initial_fill(self, context, discrete_state):
        """Fill the buffer with the input at start, delivered: the output until the first delivery."""
        discrete_state.set_value(self._values, np.tile(self._measured_in.Eval(context), self.slots))
        discrete_state.set_value(self._deliveries, np.full(self.slots, -np.inf))

    def _sample(self, context, discrete_state):
        """Take sample k: shift the buffer and insert it, newest first."""
        values = context.get_discrete_state(self._values).value()
        deliveries = context.get_discrete_state(self._deliveries).value()
        u = self._measured_in.Eval(context)
        discrete_state.set_value(self._values, np.concatenate([u, values[: -self.size]]))
        discrete_state.set_value(
            self._deliveries, np.concatenate([[self._delivery(context)], deliveries[:-1]])
        )

    def _index(self, context) -> int:
        return int(round((context.get_time() - self.sample_offset_s) / self.sample_period_s))

    def _calc_delivered(self, context, output):
        t = context.get_time()
        values = context.get_discrete_state(self._values).value().reshape(self.slots, self.size)
        deliveries = context.get_discrete_state(self._deliveries).value()
        arrived = np.flatnonzero(deliveries <= t)
        output.SetFromVector(values[arrived[0]] if arrived.size else values[-1])
