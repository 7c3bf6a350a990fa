"""The latency margin of the LQR hover loop (issue 22 item 5), checked by independent routes:
python-control's discretisation and phase margins, and nonlinear flights either side."""

import json
import subprocess
import sys

import control as ct
import numpy as np
import pytest

from quad_drake.analysis.latency_margin import (
    critical_mode,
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
    mode = critical_mode(plant_linearization("control"), lqr_gain(weights="identity"), T, case.margin_s + 1e-3)
    assert not settles("identity", "control", T, 0.25, mode)


def test_the_command_writes_the_margin_and_refuses_a_period_it_cannot_solve(tmp_path):
    cli = [sys.executable, "-m", "quad_drake.cli", "latency"]
    done = subprocess.run([*cli, "--weights", "identity", "--model", "control", "--json", str(tmp_path / "m.json"),
                           "--out", str(tmp_path / "fig")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    (case,) = json.loads((tmp_path / "m.json").read_text())["cases"]
    assert case["margin_s"] == pytest.approx(0.1796, abs=1e-3) and case["below_settled"] is True
    assert (tmp_path / "fig" / "latency_margin.png").stat().st_size > 0
    assert "| identity | control | 0.05 |" in done.stdout
    bad = subprocess.run([*cli, "--period", "0.001"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--period" in bad.stderr and "Traceback" not in bad.stderr
