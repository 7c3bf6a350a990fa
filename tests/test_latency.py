"""measurement_delay (section 4.2.3) and BluetoothLink (section 7.2.3)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import DiscreteTimeDelay, LogVectorOutput, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

from quad_drake.systems.latency import BluetoothLink, fill_delay, measurement_delay
from quad_drake.systems.noise import randomize


def _ramp(t_end, offset=0.0):
    """A 2-vector source [t + offset, 2 t]: its value says when it was sampled."""
    return TrajectorySource(PiecewisePolynomial.FirstOrderHold(
        [0.0, t_end], np.array([[offset, t_end + offset], [0.0, 2 * t_end]])))  # fmt: skip


def simulate(system, t_end, publish_period, offset=0.0, before_run=None, seed=None, draws=None):
    """``(times, data)`` of ``system``'s first output; with ``seed``, realisation ``seed`` of its
    randomness, and with ``draws`` (a dict) ``draws["jitter"]``: a link's draw of each sample k."""
    builder = DiagramBuilder()
    builder.AddSystem(system)
    source = builder.AddSystem(_ramp(t_end + 1.0, offset))
    builder.Connect(source.get_output_port(), system.get_input_port(0))
    logger = LogVectorOutput(system.get_output_port(0), builder, publish_period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    if seed is not None:
        randomize(diagram, simulator.get_mutable_context(), seed)
    if before_run is not None:
        before_run(system.GetMyMutableContextFromRoot(simulator.get_mutable_context()))
    jitter = []
    if draws is not None:  # the draw of sample k, read just after its instant
        port = system.GetOutputPort("jitter")
        for k in range(round(t_end / system.sample_period_s)):
            simulator.AdvanceTo(system.sample_offset_s + k * system.sample_period_s + 1e-4)
            jitter.append(port.Eval(system.GetMyContextFromRoot(simulator.get_context()))[0])
        draws["jitter"] = jitter
    simulator.AdvanceTo(t_end)
    log = logger.FindLog(simulator.get_context())
    return log.sample_times(), log.data()


# -- measurement_delay ------------------------------------------------------------------------


def test_delay_output_is_input_sampled_exactly_delay_earlier():
    delay = measurement_delay(2, delay_s=0.1, sample_period_s=0.01)
    assert isinstance(delay, DiscreteTimeDelay)
    times, data = simulate(delay, 1.0, 0.001)
    inside = np.abs(times / 0.01 - np.round(times / 0.01)) > 1e-3  # strictly between samples
    sampled = np.floor(times / 0.01 + 1e-9) * 0.01  # last sample instant <= t
    late = inside & (times > 0.1 + 1e-6)
    np.testing.assert_allclose(data[0, late], sampled[late] - 0.1, atol=1e-9)
    np.testing.assert_allclose(data[1, late], 2 * (sampled[late] - 0.1), atol=1e-9)
    np.testing.assert_array_equal(data[:, inside & (times < 0.1 - 1e-6)], 0.0)  # Drake's zero start


def test_fill_delay_sets_the_initial_output():
    delay = measurement_delay(2, delay_s=0.05, sample_period_s=0.01)
    times, data = simulate(delay, 0.2, 0.001, before_run=lambda c: fill_delay(delay, c, [7.0, -1.0]))
    early = times < 0.05 - 1e-6
    np.testing.assert_array_equal(data[:, early], np.array([[7.0], [-1.0]]) * np.ones(early.sum()))


@pytest.mark.parametrize("delay_s", [0.05, 0.0], ids=["delay", "hold"])
def test_delay_sets_its_own_state_like_fill_delay(delay_s):
    delay = measurement_delay(2, delay_s=delay_s, sample_period_s=0.01)
    times, data = simulate(delay, 0.2, 0.001, before_run=lambda c: delay.set_state(c, [7.0, -1.0]))
    early = times <= max(delay_s - 1e-6, 0.0)  # before the first real sample comes through
    np.testing.assert_array_equal(data[:, early], np.array([[7.0], [-1.0]]) * np.ones(early.sum()))
    assert data[0, -1] != 7.0


def test_zero_delay_is_a_zero_order_hold():
    hold = measurement_delay(3, delay_s=0.0, sample_period_s=0.02)
    assert isinstance(hold, ZeroOrderHold)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [(dict(delay_s=0.105, sample_period_s=0.01), r"delay_s = 0.105 s is not a whole number of sample periods"),
     (dict(delay_s=-0.1), "delay_s must be >= 0"), (dict(sample_period_s=0.0), "sample_period_s must be > 0"),
     (dict(sample_period_s=-0.01), "sample_period_s must be > 0"),
     (dict(delay_s=0.1, sample_period_s=0.03), r"delay_s = 0.1 s is not a whole number .*\(0.03 s\)")],
)  # fmt: skip
def test_bad_delays_raise(kwargs, message):
    with pytest.raises(ValueError, match=message):
        measurement_delay(2, **kwargs)


# -- BluetoothLink ----------------------------------------------------------------------------


def delivery_delays(link, t_end=10.0, resolution=2.5e-4, seed=0, draws=None):
    """Measured delay of each sample: first log time showing it, minus its sample time."""
    times, data = simulate(link, t_end, resolution, seed=seed, draws=draws)
    sampled = data[0]  # the ramp's value is the sample time
    ks = np.round((sampled - link.sample_offset_s) / link.sample_period_s).astype(int)
    delays = {}
    for t, k, value in zip(times, ks, sampled):
        if k not in delays and (k > 0 or t > 0.1):
            delays[k] = t - value
    return times, data, delays


def test_bluetooth_delivery_delay_is_50_plus_minus_5_ms():
    link = BluetoothLink(2)
    assert link.get_input_port(0).get_name() == "measured_in"
    assert link.get_output_port(0).get_name() == "delivered"
    assert not link.HasAnyDirectFeedthrough()
    draws = {}
    _, _, delays = delivery_delays(link, seed=3, draws=draws)
    ks = sorted(k for k in delays if k >= 1)
    assert len(ks) >= 190  # every sample got through, none overtaken
    measured = np.array([delays[k] for k in ks])
    assert np.all(measured >= 0.045 - 1e-9)
    assert np.all(measured <= 0.055 + 2.5e-4)
    assert abs(measured.mean() - 0.050) < 1.0e-3
    assert measured.std() > 0.002  # jitter is present (uniform +/-5 ms has std 2.9 ms)
    # Each sample appears at its declared delivery time (to the log resolution).
    exact = np.array([link.sampler.delivery_time(k, draws["jitter"][k]) - k * link.sample_period_s for k in ks])
    assert np.all((measured - exact >= -1e-9) & (measured - exact <= 2.5e-4 + 1e-9))


def test_bluetooth_initial_output_is_initial_input_until_first_delivery():
    link = BluetoothLink(2)
    draws = {}
    times, data = simulate(link, 0.2, 0.001, offset=5.0, seed=1, draws=draws)
    delivery = [link.sampler.delivery_time(k, draws["jitter"][k]) for k in range(3)]
    first = delivery[0]
    np.testing.assert_array_equal(data[:, times < first], np.array([[5.0], [0.0]]) * np.ones((times < first).sum()))
    # Sample 1 (t = 0.05) replaces it at its delivery.
    after = (times >= delivery[1]) & (times < delivery[2])
    np.testing.assert_allclose(data[0, after], 5.05)


def test_bluetooth_is_reproducible_with_seed():
    a = simulate(BluetoothLink(2), 3.0, 0.001, seed=5)[1]
    b = simulate(BluetoothLink(2), 3.0, 0.001, seed=5)[1]
    c = simulate(BluetoothLink(2), 3.0, 0.001, seed=6)[1]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_bluetooth_long_latency_sizes_its_buffer():
    link = BluetoothLink(2, latency_s=0.12, jitter_s=0.02, sample_period_s=0.05)
    assert link.slots == 4
    _, _, delays = delivery_delays(link, t_end=5.0)
    measured = np.array([delays[k] for k in sorted(delays) if k >= 1])
    assert len(measured) >= 90
    assert np.all((measured >= 0.10 - 1e-9) & (measured <= 0.14 + 2.5e-4))


def test_bluetooth_sample_offset_samples_after_the_instant():
    link = BluetoothLink(2, sample_offset_s=1e-3)
    draws = {}
    _, _, delays = delivery_delays(link, t_end=2.0, seed=4, draws=draws)
    sample_time = 1e-3 + 10 * 0.05
    assert delays[10] == pytest.approx(link.sampler.delivery_time(10, draws["jitter"][10]) - sample_time, abs=3e-4)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [(dict(latency_s=-0.01), "latency_s must be >= 0"),
     (dict(jitter_s=0.06), "jitter_s must be >= 0 and < latency_s, got jitter 0.06"),
     (dict(jitter_s=0.05), "jitter_s must be >= 0 and < latency_s, got jitter 0.05"),
     (dict(jitter_s=-0.001), "jitter_s must be >= 0 and < latency_s, got jitter -0.001"),
     (dict(sample_period_s=0.0), "sample_period_s must be > 0"), (dict(sample_period_s=-1.0), "sample_period_s must be > 0"),
     (dict(sample_offset_s=0.05), r"sample_offset_s must be in \[0, period\)")],
)  # fmt: skip
def test_bluetooth_bad_arguments_raise(kwargs, message):
    with pytest.raises(ValueError, match=message):
        BluetoothLink(2, **kwargs)


def test_bluetooth_zero_latency_is_allowed():
    link = BluetoothLink(1, latency_s=0.0, jitter_s=0.0)
    assert link.slots == 1
