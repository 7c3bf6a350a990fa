"""The latency margin of the LQR hover loop (issue 22 item 5), checked by independent routes:
python-control's discretisation and phase margins, the separation principle for the estimator
in the loop, and nonlinear flights either side."""

import json
from dataclasses import replace
import subprocess
import sys

import control as ct
import numpy as np
import pytest

from quad_drake.analysis.latency_margin import (
    GyroChain,
    HoverLoop,
    estimate_periods,
    filter_error_radius,
    latency_margin,
    margin_case,
    plant_linearization,
    settles,
    spectral_radius,
)
from quad_drake.systems.lqr import lqr_gain

T = 0.05


@pytest.fixture(scope="module")
def plant():
    return plant_linearization("control")


def test_the_full_model_behind_the_mixer_linearises_to_the_control_model_at_hover(plant):
    full = plant_linearization("full")
    np.testing.assert_allclose(full.A, plant.A, atol=1e-12)
    np.testing.assert_allclose(full.B, plant.B, atol=1e-12)
    assert np.abs(full.B[:, 4:]).max() < 1e-12  # the mixer's measured state does not enter


@pytest.mark.parametrize("weights", ["thesis", "identity"])
def test_with_no_delay_the_loop_is_python_controls_sampled_loop(plant, weights):
    K = lqr_gain(weights=weights)
    sampled = ct.c2d(ct.ss(plant.A, plant.B[:, :4], np.eye(12), 0), T, method="zoh")
    expected = np.abs(np.linalg.eigvals(sampled.A - sampled.B @ K)).max()
    assert spectral_radius(plant, K, T, 0.0) == pytest.approx(expected, rel=1e-9)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # python-control's gain margin of a channel with no phase crossover
@pytest.mark.parametrize("weights", ["thesis", "identity"])
def test_a_fast_loops_margin_is_the_continuous_delay_margin_less_half_a_period(plant, weights):
    """At hover the channels decouple: the continuous delay margin is the smallest phase margin
    over its crossover frequency; sampling and holding add half a period of lag."""
    K = lqr_gain(weights=weights)
    delays = []
    for i in range(4):
        _, pm, _, wc = ct.margin(ct.ss(plant.A, plant.B[:, [i]], K[[i], :], 0))
        delays.append(np.deg2rad(pm) / wc)
    period = 0.01
    margin, _ = latency_margin(weights, "control", period)
    assert margin == pytest.approx(min(delays) - period / 2, abs=1e-3)
    assert latency_margin(weights, "control", T)[0] < margin  # a slower loop tolerates less


def test_the_margin_separates_stable_from_unstable_delays(plant):
    K = lqr_gain(weights="identity")
    margin, _ = latency_margin("identity", "control", T)
    assert spectral_radius(plant, K, T, margin - 1e-3) < 1.0 < spectral_radius(plant, K, T, margin + 1e-3)


def test_flights_either_side_bracket_it():
    case = margin_case("identity", "control")
    assert (case.below_s, case.above_s) == (0.15, 0.2)
    assert case.bracketed and case.below_settled and case.above_settled is False
    mode = HoverLoop("identity", "control", "truth", T).mode(case.margin_s + 1e-3)
    assert not settles("identity", "control", T, 0.25, mode)


def test_the_command_writes_the_margin_and_refuses_a_period_it_cannot_solve(tmp_path):
    cli = [sys.executable, "-m", "quad_drake.cli", "latency"]
    done = subprocess.run([*cli, "--weights", "identity", "--model", "control", "--feedback", "truth",
                           "--json", str(tmp_path / "m.json"), "--out", str(tmp_path / "fig")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    (case,) = json.loads((tmp_path / "m.json").read_text())["cases"]
    assert case["margin_s"] == pytest.approx(0.1796, abs=1e-3) and case["below_settled"] is True
    assert (tmp_path / "fig" / "latency_margin.png").stat().st_size > 0
    assert "| identity | control | truth | 0.05 |" in done.stdout
    bad = subprocess.run([*cli, "--period", "0.001"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--period" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize("weights", ["thesis", "identity"])
def test_with_ideal_gyros_the_estimator_loop_separates_into_the_truth_loop_and_the_filter(weights):
    """Separation: the EKF's model is the plant's linearisation, so the loop's spectrum is the
    truth-fed loop's at the estimate's whole age (2 T - o + j T) and the filter error's."""
    loop = HoverLoop(weights, "control", "sensors", T)
    loop.estimator = replace(loop.estimator, gyro=GyroChain.ideal())
    truth = HoverLoop(weights, "control", "truth", T)
    age = loop.estimator.age_s
    assert age == pytest.approx(2 * T - 0.056)
    for j in range(5):
        d = age + j * T
        expected = max(truth.radius(d), filter_error_radius(loop.estimator))
        assert loop.radius(d) == pytest.approx(expected, rel=1e-9)


def test_the_gyros_rc_filter_and_notch_cost_the_estimator_loop_a_period():
    """The readings lag the rates (the 5 Hz RC filter, held a sample, and the notch), which the
    EKF does not model: the margin drops from the ideal gyros' to a period less."""
    loop = HoverLoop("identity", "control", "sensors", T)
    flown, _ = loop.margin()
    loop.estimator = replace(loop.estimator, gyro=GyroChain.ideal())
    ideal, _ = loop.margin()
    assert ideal == pytest.approx(0.144) and flown == pytest.approx(0.094)


def test_an_estimate_delay_counts_in_the_periods_past_its_age():
    age = 0.044
    assert [estimate_periods(d, age, T) for d in (0.0, 0.044, 0.045, 0.094, 0.095, 0.15)] == [0, 0, 1, 1, 2, 3]


def test_flights_on_the_estimate_bracket_its_margin():
    case = margin_case("identity", "control", feedback="sensors")
    assert case.margin_s == pytest.approx(0.094)
    assert (case.below_s, case.above_s) == (0.05, 0.1) and case.bracketed


def test_the_command_refuses_the_estimator_at_a_period_it_does_not_run():
    cli = [sys.executable, "-m", "quad_drake.cli", "latency", "--feedback", "sensors", "--period", "0.1"]
    bad = subprocess.run(cli, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "0.05 s updates" in bad.stderr and "Traceback" not in bad.stderr
