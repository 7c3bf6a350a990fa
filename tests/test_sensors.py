"""SensorModel (section 7.2.1): filters, scale error, range, quantisation, EM aliasing, seeding."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from quad_drake.dynamics.kinematics import body_rates_zxy
from quad_drake.systems.noise import randomize
from quad_drake.systems.sensors import SensorConfig, SensorModel, quantise
from quad_drake.vehicle import G

T = 0.05
QUIET = SensorConfig(gyro_noise_std=0.0, accel_noise_density_g=(0.0, 0.0, 0.0), em_gyro_amplitude=0.0,
                     em_accel_amplitude=0.0, altitude_accuracy=0.0)  # fmt: skip
HOVER = np.zeros(12)
HOVER[2] = -2.0  # 2 m above the ground


def _source(builder, value):
    """A ConstantVectorSource for an array, a TrajectorySource for a PiecewisePolynomial."""
    if isinstance(value, PiecewisePolynomial):
        return builder.AddSystem(TrajectorySource(value)).get_output_port()
    return builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float))).get_output_port()


def run(config=SensorConfig(), seed=0, x=HOVER, force=(0.0, 0.0, -G), rotors=(150.0,) * 4, t_end=5.0,
        publish_period=0.001):  # fmt: skip
    """Simulate the sensors on given inputs.

    Returns ((accel_scale, em_phase), samples, logs): the realisation ``seed``'s calibration,
    ``samples[port]`` has one row per sample k = 0, 1, ... read
    half a period after ``k T`` (so it never depends on event ordering at ``k T``);
    ``logs[port]`` is a dense ``(times, rows)`` log.
    """
    builder = DiagramBuilder()
    model = builder.AddSystem(SensorModel(config))
    builder.Connect(_source(builder, x), model.GetInputPort("x"))
    builder.Connect(_source(builder, force), model.GetInputPort("specific_force"))
    builder.Connect(_source(builder, rotors), model.GetInputPort("rotor_speeds"))
    names = ("gyro", "accel", "altitude", "altitude_valid")
    loggers = {n: LogVectorOutput(model.GetOutputPort(n), builder, publish_period) for n in names}
    diagram = builder.Build()
    simulator = Simulator(diagram)
    randomize(diagram, simulator.get_mutable_context(), seed)  # every draw is Context state
    context = model.GetMyContextFromRoot(simulator.get_context())
    rows = {n: [] for n in names}
    for k in range(round(t_end / T)):
        simulator.AdvanceTo((k + 0.5) * T)
        for n in names:
            rows[n].append(model.GetOutputPort(n).Eval(context))
    simulator.AdvanceTo(t_end)
    root = simulator.get_context()
    logs = {n: (lg.FindLog(root).sample_times(), lg.FindLog(root).data().T) for n, lg in loggers.items()}
    return model.calibration(root), {n: np.array(r) for n, r in rows.items()}, logs


def test_config_validates():
    with pytest.raises(ValueError, match="sample_rate_hz must be > 0"):
        SensorConfig(sample_rate_hz=0.0)
    with pytest.raises(ValueError, match="gyro_noise_std must be >= 0"):
        SensorConfig(gyro_noise_std=-1.0)
    with pytest.raises(ValueError, match="filter_hold must be 'zoh' or 'foh', got 'linear'"):
        SensorConfig(filter_hold="linear")
    assert SensorConfig().sample_period_s == pytest.approx(0.05)


def test_model_has_no_continuous_state_and_no_feedthrough():
    model = SensorModel()
    context = model.CreateDefaultContext()
    assert context.num_continuous_states() == 0
    assert not model.HasAnyDirectFeedthrough()


def test_gyro_converges_to_true_body_rate_within_noise():
    x = HOVER.copy()
    x[6], x[8] = 0.2, 0.5  # phi, psi: the Euler rates mix into p, q, r
    x[9], x[10], x[11] = 0.3, -0.2, 0.1
    true = np.array(body_rates_zxy(x[6], x[8], x[9], x[10], x[11]))
    config = replace(SensorConfig(), em_gyro_amplitude=0.0)
    _, got, _ = run(config, x=x, t_end=20.0)
    gyro = got["gyro"]
    step = 2 * config.gyro_range / 4096
    np.testing.assert_array_less(np.abs(gyro - true).max(axis=0), 5 * config.gyro_noise_std + step)
    # The mean of 400 samples (correlation 0.2): within 4 standard errors plus half a step.
    np.testing.assert_allclose(gyro.mean(axis=0), true, atol=4 * config.gyro_noise_std / math.sqrt(200) + step / 2)
    assert np.std(gyro[:, 0]) == pytest.approx(config.gyro_noise_std, rel=0.3)


def test_gyro_low_pass_responds_to_a_step_like_the_exact_discrete_filter():
    before, after = np.zeros(12), np.zeros(12)
    after[9] = 1.0  # phid steps to 1 rad/s at t = 1 s (phi = psi = 0: p = phid)
    rate = PiecewisePolynomial.ZeroOrderHold([0.0, 1.0, 3.0], np.column_stack([before, after, after]))
    _, got, _ = run(QUIET, x=rate, t_end=2.0)
    p = got["gyro"][:, 0]
    a = math.exp(-2 * math.pi * QUIET.gyro_cutoff_hz * T)
    # ZOH discretisation: sample 20 (t = 1) still holds the old input; then 1 - a^(k - 20).
    k = np.arange(len(p))
    expected = np.where(k <= 20, 0.0, 1.0 - a ** np.maximum(k - 20, 0))
    step = 2 * QUIET.gyro_range / 4096
    np.testing.assert_allclose(p, expected, atol=step / 2 + 1e-12)


def test_first_order_hold_option_is_exact_for_a_ramp():
    c = 2.0  # phid = c t (rad/s)
    t = np.array([0.0, 3.0])
    states = np.zeros((12, 2))
    states[9] = c * t
    _, got, _ = run(replace(QUIET, filter_hold="foh"), x=PiecewisePolynomial.FirstOrderHold(t, states), t_end=2.0)
    p = got["gyro"][:, 0]
    tk = np.arange(len(p)) * T
    tau = 1 / (2 * math.pi * QUIET.gyro_cutoff_hz)
    exact = c * (tk - tau * (1 - np.exp(-tk / tau)))  # RC filter on a ramp, from rest
    np.testing.assert_allclose(p, exact, atol=2 * QUIET.gyro_range / 4096 / 2 + 1e-9)


def test_accel_reads_scaled_specific_force_saturates_and_is_quantised():
    force = np.array([1.5, -2.0, -G])
    config = replace(SensorConfig(), em_accel_amplitude=0.0)
    (scale, _), got, _ = run(config, seed=7, force=force, t_end=10.0)
    accel = got["accel"]
    assert np.all(np.abs(scale - 1.0) <= 0.10)
    assert np.any(np.abs(scale - 1.0) > 0.01)  # a real error was drawn
    step = 2 * 3 * G / 4096
    np.testing.assert_allclose(accel.mean(axis=0), scale * force, atol=step)
    codes = (accel + 3 * G) / step
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-6)  # every reading is a 12-bit code

    _, got, _ = run(config, seed=7, force=(40.0, -40.0, 0.0), t_end=1.0)
    accel = got["accel"]
    np.testing.assert_allclose(accel[:, 0], 3 * G - step)  # the top code
    np.testing.assert_allclose(accel[:, 1], -3 * G)


def test_scale_factors_are_drawn_per_realisation_of_one_model():
    model = SensorModel()
    context = model.CreateDefaultContext()

    def scale(seed):
        randomize(model, context, seed)
        return model.calibration(context)[0]

    assert np.array_equal(scale(4), scale(4))
    assert not np.array_equal(scale(4), scale(5))


def test_quantise_clips_and_rounds_to_codes():
    step = 10.0 / 4096
    assert quantise(0.0, -5.0, 5.0, 12) == 0.0
    assert quantise(100.0, -5.0, 5.0, 12) == pytest.approx(5.0 - step)
    assert quantise(-100.0, -5.0, 5.0, 12) == -5.0
    assert quantise(0.4 * step, -5.0, 5.0, 12) == 0.0


def _altitude_mission():
    """z and tilt over time: 2 m level, 6 m (too far), 2 cm (too close), 2 m tilted 50 deg, 40 deg."""
    times = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    states = []
    for z, phi in [(-2.0, 0.0), (-6.0, 0.0), (-0.02, 0.0), (-2.0, math.radians(50)), (-3.0, 0.0),
                   (-2.0, math.radians(40)), (-2.0, math.radians(40))]:  # fmt: skip
        x = np.zeros(12)
        x[2], x[6] = z, phi
        states.append(x)
    return PiecewisePolynomial.ZeroOrderHold(times, np.array(states).T)


def test_altitude_accuracy_validity_and_hold():
    _, got, _ = run(SensorConfig(), seed=2, x=_altitude_mission(), t_end=6.0)
    altitude, valid = got["altitude"][:, 0], got["altitude_valid"][:, 0]
    t = np.arange(len(altitude)) * T  # sample k's time
    assert np.all(np.isfinite(altitude))
    assert set(np.unique(valid)) == {0.0, 1.0}
    tol = 0.01 + 5.0 / 4096 / 2

    def phase(lo, hi):
        return (t > lo + 1e-9) & (t < hi - 1e-9)

    level = phase(0.0, 1.0)
    assert np.all(valid[level] == 1.0)
    assert np.all(np.abs(altitude[level] - 2.0) <= tol)
    assert np.std(altitude[level]) > 0.002  # the +/-1 cm error is really drawn
    last_valid = altitude[level][-1]
    for lo, hi in [(1.0, 2.0), (2.0, 3.0), (3.0, 4.0)]:  # beyond 5 m, below 3 cm, tilted 50 deg
        assert np.all(valid[phase(lo, hi)] == 0.0)
        np.testing.assert_array_equal(altitude[phase(lo, hi)], last_valid)  # held, not NaN
    assert np.all(valid[phase(4.0, 5.0)] == 1.0)
    assert np.all(np.abs(altitude[phase(4.0, 5.0)] - 3.0) <= tol)
    tilted = phase(5.0, 6.0)  # 40 deg: valid, the ranger reads the slant range
    assert np.all(valid[tilted] == 1.0)
    assert np.all(np.abs(altitude[tilted] - 2.0 / math.cos(math.radians(40))) <= tol)


def test_tilt_compensation_gives_height():
    x = HOVER.copy()
    x[7] = math.radians(30)
    config = replace(QUIET, tilt_compensation=True)
    _, got, _ = run(config, x=x, t_end=0.5)
    np.testing.assert_allclose(got["altitude"][:, 0], 2.0, atol=5.0 / 4096)


@pytest.mark.parametrize("channel", ["gyro", "accel"])
def test_em_noise_at_40_hz_is_attenuated_by_the_low_pass_and_aliases_to_dc(channel):
    f, amplitude = 40.0, 1.0
    config = replace(QUIET, em_gyro_amplitude=amplitude, em_accel_amplitude=amplitude)
    (_, phase), got, _ = run(config, force=(0.0, 0.0, 0.0), rotors=(2 * math.pi * f,) * 4, t_end=2.0)
    readings = got[channel]
    gain, lag = 1 / math.sqrt(1 + (f / 5.0) ** 2), math.atan(f / 5.0)
    # 40 Hz sampled at 20 Hz: every sample sees the same phase of the wave.
    phases = phase[:3] if channel == "gyro" else phase[3:]
    high = config.gyro_range if channel == "gyro" else 3 * G
    step = 2 * high / 4096
    np.testing.assert_allclose(readings, np.tile(amplitude * gain * np.sin(phases - lag), (len(readings), 1)),
                               atol=step / 2 + 1e-12)  # fmt: skip


def test_em_noise_amplitude_after_sampling_matches_low_pass_gain():
    f, amplitude = 41.0, 1.0  # aliases to 1 Hz at 20 Hz sampling
    config = replace(QUIET, em_gyro_amplitude=amplitude)
    _, got, _ = run(config, rotors=(2 * math.pi * f,) * 4, t_end=4.0)
    gyro = got["gyro"]
    t = np.arange(len(gyro)) * T
    basis = np.column_stack([np.sin(2 * math.pi * t), np.cos(2 * math.pi * t), np.ones_like(t)])
    coeffs, *_ = np.linalg.lstsq(basis, gyro, rcond=None)
    fitted = np.hypot(coeffs[0], coeffs[1])
    gain = 1 / math.sqrt(1 + (f / 5.0) ** 2)
    np.testing.assert_allclose(fitted, amplitude * gain, rtol=0.02)


def test_outputs_change_only_at_sample_times():
    t = np.linspace(0.0, 2.0, 201)
    force = PiecewisePolynomial.FirstOrderHold(t, np.vstack([np.sin(3 * t), np.cos(2 * t), -G + t]))
    _, _, logs = run(SensorConfig(), force=force, t_end=2.0)
    times, accel = logs["accel"]
    _, altitude = logs["altitude"]
    changes = np.flatnonzero(np.any(np.diff(accel, axis=0) != 0, axis=1))
    assert changes.size >= 30
    for i in changes:  # a change between two log times must straddle a sample time k T
        k = math.ceil(times[i] / T - 1e-9)
        assert times[i] - 1e-9 <= k * T <= times[i + 1] + 1e-9
    for start in np.arange(0.0, 2.0, T):  # constant strictly between sample times
        inside = (times > start + 1e-6) & (times < start + T - 1e-6)
        assert np.all(accel[inside] == accel[inside][0])
        assert np.all(altitude[inside] == altitude[inside][0])


def test_same_seed_same_logs_different_seed_different():
    first = run(seed=11, t_end=3.0)[2]
    again = run(seed=11, t_end=3.0)[2]
    other = run(seed=12, t_end=3.0)[2]
    for name in ("gyro", "accel", "altitude"):
        np.testing.assert_array_equal(first[name][0], again[name][0])
        np.testing.assert_array_equal(first[name][1], again[name][1])
        assert not np.array_equal(first[name][1], other[name][1])
