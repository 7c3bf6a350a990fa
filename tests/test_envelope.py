"""Stability envelope (section 4.2.2, eq. 4.12–4.13): closed form against Drake, r_s against an
independent eigenvalue computation, and the nonlinear ring check (early-stopped flights against
full-length ones, through the sweep engine)."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from quad_drake.analysis.envelope import (
    READINGS,
    closed_form_ab,
    envelope,
    fit_disk,
    mirror_symmetric,
    operating_point,
    spectral_abscissa,
)
from quad_drake.analysis.envelope_report import envelope_report
from quad_drake.analysis.ring_check import RING_FUNCTION, compare, nonlinear_check, ring_flight
from quad_drake.analysis.sweep import run_sweep
from quad_drake.diagrams.lqr_tracking import LqrConfig, build_lqr_diagram
from quad_drake.dynamics.linear import linearize
from quad_drake.plots import plot_envelope
from quad_drake.simulation import FlightDivergedError, simulate
from quad_drake.systems.lqr import lqr_gain
from quad_drake.vehicle import DRAGANFLYER_V, G

N_TEST = 21
"""Small grid for the tests: r_s is refined along rays, so it does not depend on the grid."""


@pytest.fixture(scope="module")
def results():
    return {w: envelope(w, n=N_TEST) for w in ("thesis", "identity")}


def drake_abscissa(theta, phi, u1, K):
    """max Re eig(A − B K) with A, B from Drake's AutoDiff ``linearize`` (not the closed form)."""
    lin = linearize(*operating_point(theta, phi, u1))
    return float(np.max(np.linalg.eigvals(lin.A - lin.B @ K).real))


def test_closed_form_matches_drake_linearize():
    rng = np.random.default_rng(42)
    lim = DRAGANFLYER_V.limits
    for _ in range(12):
        theta, phi = rng.uniform(-math.pi / 2, math.pi / 2, 2)
        u1 = rng.uniform(lim.u1_min, lim.u1_max)
        x0, u0 = operating_point(theta, phi, u1)
        x0[[0, 1, 2, 3, 4, 5, 8, 9, 10, 11]] = rng.normal(size=10)  # A, B do not depend on these
        u0[1:] = rng.normal(size=3)
        lin = linearize(x0, u0)
        A, B = closed_form_ab(theta, phi, u1)
        np.testing.assert_allclose(A, lin.A, rtol=0, atol=1e-10)
        np.testing.assert_allclose(B, lin.B, rtol=0, atol=1e-10)


def test_closed_form_is_vectorised():
    theta = np.array([[0.1, -0.4], [1.2, 0.0]])
    A, B = closed_form_ab(theta, 0.3, np.array([2.0, 9.81]))
    assert A.shape == (2, 2, 12, 12) and B.shape == (2, 2, 12, 4)
    A01, B01 = closed_form_ab(-0.4, 0.3, 9.81)
    np.testing.assert_array_equal(A[0, 1], A01)
    np.testing.assert_array_equal(B[0, 1], B01)


@pytest.mark.parametrize("weights", ["thesis", "identity"])
def test_hover_is_stable_and_both_readings_have_a_disk(results, weights):
    result = results[weights]
    K = lqr_gain(DRAGANFLYER_V, weights)
    assert spectral_abscissa(0.0, 0.0, G, K) < 0
    centre = N_TEST // 2
    assert result.theta[centre] == 0 and result.phi[centre] == 0
    for name in READINGS:
        assert result.abscissa[name][centre, centre] < 0
        assert 0 < result.r_s(name) <= result.disks[name].r_grid
    # Stable for all u1 is the stricter reading.
    assert result.r_s("worst") <= result.r_s("hover")
    assert np.all(result.abscissa["worst"] >= result.abscissa["hover"] - 1e-12)
    json.dumps(result.to_json())


def test_thesis_weights_reproduce_the_thesis_disk(results):
    """Eq. 4.13: r_s = 60° (fitted "by inspection") for the thesis's weights."""
    assert abs(results["thesis"].disks["worst"].r_s_deg - 60.0) < 2.0


R_S_DEG = {"thesis": {"worst": 58.98, "hover": 65.46}, "identity": {"worst": 48.64, "hover": 50.41}}
"""r_s of both readings as docs/reproduction-ch4.md reports them (computed before issue 12's speed-up)."""


@pytest.mark.parametrize("weights", ["thesis", "identity"])
def test_r_s_keeps_its_reported_values(results, weights):
    for reading, value in R_S_DEG[weights].items():
        assert results[weights].disks[reading].r_s_deg == pytest.approx(value, abs=0.05), reading


def test_the_loop_is_mirror_symmetric_and_an_asymmetric_gain_is_refused(results):
    """The envelope computes one quadrant: (±theta, ±phi) must give one spectrum. Checked on the
    unfolded closed form (``_closed_form_abscissa``), and a gain coupling pitch to roll is refused."""
    rng = np.random.default_rng(3)
    theta, phi = rng.uniform(0, math.pi / 2, (2, 50))
    u1 = rng.uniform(DRAGANFLYER_V.limits.u1_min, DRAGANFLYER_V.limits.u1_max, 50)
    for weights in ("thesis", "identity"):
        K = results[weights].K
        assert mirror_symmetric(K)
        base = _closed_form_abscissa(theta, phi, u1, K)
        for s_theta, s_phi in ((-1, 1), (1, -1), (-1, -1)):
            np.testing.assert_allclose(_closed_form_abscissa(s_theta * theta, s_phi * phi, u1, K), base,
                                       rtol=0, atol=1e-12)
    coupled = results["identity"].K.copy()
    coupled[2, 6] = 0.1  # pitch torque from roll
    assert not mirror_symmetric(coupled)
    result = results["identity"]
    with pytest.raises(ValueError, match="mirror symmetries"):
        fit_disk(result.theta, result.phi, result.abscissa["worst"], result.u1_values, coupled)


def test_r_s_does_not_depend_on_the_grid(results):
    finer = envelope("identity", n=2 * N_TEST + 3)
    for name in READINGS:
        assert finer.r_s(name) == pytest.approx(results["identity"].r_s(name), abs=1e-7)


def test_worst_u1_is_an_end_of_the_interval(results):
    """The sampled reading loses nothing: a dense u1 sweep gives the same worst abscissa."""
    result = results["identity"]
    TH, PH = np.meshgrid(result.theta, result.phi, indexing="ij")
    dense = np.linspace(DRAGANFLYER_V.limits.u1_min, DRAGANFLYER_V.limits.u1_max, 40)
    dense_worst = np.max([_closed_form_abscissa(TH, PH, u1, result.K) for u1 in dense], axis=0)
    np.testing.assert_allclose(result.abscissa["worst"], np.maximum(dense_worst, result.abscissa["hover"]), atol=1e-12)


def _closed_form_abscissa(theta, phi, u1, K):
    A, B = closed_form_ab(theta, phi, u1)
    return np.linalg.eigvals(A - B @ K).real.max(axis=-1)


@pytest.mark.parametrize("reading", READINGS)
def test_identity_r_s_against_independent_eigenvalues(results, reading):
    """Just inside r_s (several rays, every sampled u1) the Drake-linearised loop is stable; just
    outside along the limiting ray, at the limiting u1, it is not."""
    result = results["identity"]
    K = result.K
    disk = result.disks[reading]
    u1_values = result.u1_values if reading == "worst" else [G]
    inside = disk.r_s * (1 - 1e-4)
    rays = [disk.direction, *np.linspace(0, 2 * math.pi, 6, endpoint=False)]
    for alpha in rays:
        for u1 in u1_values:
            theta, phi = inside * math.cos(alpha), inside * math.sin(alpha)
            assert drake_abscissa(theta, phi, u1, K) < 0, (alpha, u1)
    outside = disk.r_s * (1 + 1e-4)
    theta, phi = outside * math.cos(disk.direction), outside * math.sin(disk.direction)
    assert drake_abscissa(theta, phi, disk.u1, K) >= 0


def full_length_verdict(weights, theta0, phi0, duration, delay_s=0.0, final=None):
    """The verdict as the ring check gave it before flights stopped early: ``simulate`` the whole
    flight, then judge its last sample (0.25 m, 2°, returning below 1 % of the largest excursion).
    ``final`` (a dict), if given, receives the last sample's position error."""
    built = build_lqr_diagram(LqrConfig(model="control", weights=weights, delay_s=delay_s, sensors=None,
                                        control_period_s=0.05))
    try:
        log = simulate(built, operating_point(theta0, phi0, G)[0], duration)
    except FlightDivergedError:
        return "diverged"
    x = log["x"]
    position, excursion = np.linalg.norm(x[-1, :3]), np.max(np.linalg.norm(x[:, :3], axis=1))
    attitude = np.degrees(np.max(np.abs(x[-1, 6:9])))
    if final is not None:
        final["position_error_m"] = float(position)
    if position < 0.25 and attitude < 2.0:
        return "recovered"
    return "returning" if attitude < 2.0 and position < 0.01 * excursion else "not recovered"


def verdict(run):
    """The verdict of a :func:`ring_flight` result, as :attr:`RingRun.verdict` gives a ring's run's."""
    return ("diverged" if run["diverged"] else "recovered" if run["recovered"]
            else "returning" if run["returning"] else "not recovered")  # fmt: skip


def tilt(radius_deg, alpha_deg):
    r, a = math.radians(radius_deg), math.radians(alpha_deg)
    return r * math.cos(a), r * math.sin(a)


@pytest.mark.parametrize(("weights", "radius_deg", "alpha_deg", "duration", "delay_s", "stop"), [
    ("identity", 60, 0, 20.0, 0.0, "forecast"),  # recovered, outside the linear set S
    ("identity", 60, 30, 20.0, 0.1, "forecast"),  # the forecast with the 0.1 s delay line
    ("thesis", 80, 0, 40.0, 0.0, "diverged"),  # the state leaves its range at 29.6 s
    ("thesis", 20, 0, 200.0, 0.0, "forecast"),  # still returning at 200 s (12 m from 2 km away)
    ("thesis", 10, 45, 120.0, 0.0, "duration"),  # attitude 1.95° at the end: too close to 2° to forecast
])  # fmt: skip
def test_early_stopped_verdict_is_the_full_length_one(weights, radius_deg, alpha_deg, duration, delay_s, stop):
    theta0, phi0 = tilt(radius_deg, alpha_deg)
    early = ring_flight(theta0, phi0, weights, duration, delay_s=delay_s)
    assert early["stop"] == stop
    assert (early["flown_s"] < duration) == (stop != "duration")
    final = {}
    assert verdict(early) == full_length_verdict(weights, theta0, phi0, duration, delay_s, final)
    if stop == "duration":  # flown in 5 s chunks: the one-shot flight, bit for bit
        assert early["final_position_error_m"] == final["position_error_m"]
    if stop == "forecast":  # the forecast end point is close to the flown one
        full = ring_flight(theta0, phi0, weights, duration, delay_s=delay_s, early_stop=False)
        assert full["stop"] == "duration" and verdict(full) == verdict(early)
        assert early["final_position_error_m"] == pytest.approx(full["final_position_error_m"], rel=0.05, abs=1e-6)
        assert early["max_excursion_m"] == pytest.approx(full["max_excursion_m"], rel=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize(("radius_deg", "alpha_deg", "expected"), [
    (10, 0, "recovered"),  # 1 km away, back within 4 cm at 600 s
    (50, 0, "recovered"),  # the largest forecast error of the 64 default runs (2 %)
    (50, 45, "recovered"),
    (70, 0, "returning"),  # 2.3 m short at 600 s, after a 9.6 km excursion
    (80, 45, "returning"),
])  # fmt: skip
def test_early_stopped_verdicts_of_the_default_thesis_check(radius_deg, alpha_deg, expected):
    """The thesis weights at the default 600 s: early stops against full-length flights (a minute
    or two; divergence, 80° on the axes, is the fast test's: once out of range a log stays so)."""
    theta0, phi0 = tilt(radius_deg, alpha_deg)
    early = ring_flight(theta0, phi0, "thesis", 600.0)
    assert early["stop"] != "duration" and early["flown_s"] < 400.0
    assert verdict(early) == full_length_verdict("thesis", theta0, phi0, 600.0) == expected


@pytest.mark.parametrize("weights", ["thesis", "identity"])
def test_a_mirrored_tilt_flies_the_mirror_image_of_the_flight(weights):
    """Why mirror images share one flight: (±theta0, ±phi0) fly the same flight, to round-off (the
    gain's cross terms are zero only to ~1e-17)."""
    theta0, phi0 = tilt(30, 30)
    first, *others = [ring_flight(a * theta0, b * phi0, weights, 30.0) for a in (1, -1) for b in (1, -1)]
    numbers = ("final_position_error_m", "final_attitude_deg", "max_excursion_m")
    for other in others:
        assert {k: v for k, v in other.items() if k not in numbers} == {k: v for k, v in first.items() if k not in numbers}
        for key in numbers:
            assert other[key] == pytest.approx(first[key], rel=1e-12), key


def test_only_the_control_model_shares_flights_between_mirror_images():
    control = nonlinear_check("identity", radii_deg=(20,), directions=4, duration=5.0)[0]
    full = nonlinear_check("identity", radii_deg=(20,), directions=2, duration=5.0, model="full")[0]
    assert (control.runs, control.flights) == (4, 2)
    assert [run.mirror_image for run in control.runs_detail] == [False, False, True, True]
    assert [run.flight for run in control.runs_detail] == [0, 1, 0, 1]
    assert (full.runs, full.flights) == (2, 2) and not any(run.mirror_image for run in full.runs_detail)


def test_nonlinear_small_ring_recovers_for_identity_weights(results):
    rows = nonlinear_check("identity", radii_deg=(10,), directions=4, duration=20.0)
    assert len(rows) == 1 and rows[0].runs == 4
    assert rows[0].recovery_fraction == 1.0 and rows[0].diverged == 0
    assert rows[0].flights == 2  # (±10°, 0) and (0, ±10°)
    assert rows[0].stopped_early == 2 and rows[0].flown_s < 2 * 20.0
    table = compare(results["identity"], rows)
    assert table[0].linear_disk == "stable" and table[0].agree


def test_nonlinear_check_runs_on_the_sweep_engine():
    """Two local workers give the in-process verdicts and numbers; the ring flight is a registered
    sweep function (no allow_callable) and each run's verdict is its full-length flight's."""
    args = dict(radii_deg=(20, 80), directions=2, duration=35.0)
    pooled = nonlinear_check("thesis", workers=2, **args)
    local = nonlinear_check("thesis", workers=1, **args)
    assert pooled == local
    runs = [run for row in local for run in row.runs_detail]
    assert [run.verdict for run in runs] == [
        full_length_verdict("thesis", math.radians(run.theta0_deg), math.radians(run.phi0_deg), 35.0)
        for run in runs]
    assert [row.diverged for row in local] == [0, 2]
    table = run_sweep([{"theta0_rad": 0.1, "phi0_rad": 0.0, "weights": "identity", "duration_s": 5.0}],
                      workers=1, progress=False, function=RING_FUNCTION)
    assert table.attrs["allowed_callable"] is False and bool(table["ok"].iloc[0]) and table["recovered"].iloc[0]


def test_ring_flight_refuses_bad_input():
    with pytest.raises(ValueError, match="duration_s must be"):
        ring_flight(0.1, 0.0, "identity", duration_s=0.0)
    with pytest.raises(ValueError, match="unknown LQR weights"):
        ring_flight(0.1, 0.0, "none", duration_s=5.0)
    with pytest.raises(ValueError, match="registered vehicles"):
        nonlinear_check("identity", radii_deg=(10,), directions=1, vehicle=replace(DRAGANFLYER_V, mass=1.0))


def test_plot_and_report(results, tmp_path):
    path = plot_envelope(tmp_path / "fig.png", **results["thesis"].plot_data())
    assert path.exists() and path.stat().st_size > 1000
    linear = envelope_report("identity", tmp_path / "lin" / "id", n=N_TEST).to_json()
    assert linear["checks"] == ["linear"] and "nonlinear" not in linear and len(linear["figures"]) == 1
    report = envelope_report("identity", tmp_path / "sub" / "id", n=N_TEST, radii_deg=(10, 60),
                             directions=2, duration=10.0, nonlinear=True).to_json()  # fmt: skip
    json.dumps(report)
    assert report["checks"] == ["linear", "nonlinear"] and len(report["figures"]) == 2
    assert report["r_s_deg"] == linear["r_s_deg"]
    early = report["nonlinear"]["early_stop"]
    assert early["enabled"] and early["runs"] == 4 and early["flights"] == 2 == sum(early["by_stop"].values())
    assert early["mirror_images"] == 2
    assert early["stopped_early"] == early["by_stop"]["forecast"] + early["by_stop"]["diverged"]
    assert 0 < early["mean_flown_s"] <= 10.0
    assert [run["flown_s"] for run in report["nonlinear"]["runs"]] and all(
        run["stop"] in ("forecast", "diverged", "duration") for run in report["nonlinear"]["runs"])
    assert set(report["r_s_deg"]) == set(READINGS)
    assert [row["radius_deg"] for row in report["comparison"]] == [10.0, 60.0]
    for figure in report["figures"]:
        assert (tmp_path / "sub").joinpath(figure.rsplit("/", 1)[-1]).exists()


REPORT_KEYS = {
    "": ["checks", "weights", "grid_points", "max_angle_deg", "u1_values", "readings", "r_s_deg", "disks",
         "stable_fraction", "figures", "nonlinear", "comparison", "differences", "comparison_text"],
    "disks": ["r_s_deg", "r_grid_deg", "direction_deg", "limiting_theta_deg", "limiting_phi_deg", "u1"],
    "nonlinear": ["model", "delay_s", "duration_s", "directions", "early_stop", "rings", "runs"],
    "early_stop": ["enabled", "rule", "runs", "flights", "mirror_images", "stopped_early", "by_stop", "mean_flown_s"],
    "rings": ["radius_deg", "runs", "recovered", "returning", "diverged", "recovery_fraction",
              "worst_final_position_error_m", "worst_final_attitude_deg", "max_excursion_m", "flights",
              "stopped_early", "flown_s", "model", "delay_s", "duration_s"],
    "runs": ["radius_deg", "alpha_deg", "theta0_deg", "phi0_deg", "flight", "mirror_image", "diverged", "recovered",
             "returning", "final_position_error_m", "final_attitude_deg", "max_excursion_m", "flown_s", "stop",
             "divergence"],
    "comparison": ["radius_deg", "linear_disk", "linear_set_stable_fraction", "recovery_fraction", "returning",
                   "diverged", "agree"],
    "differences": ["radius_deg", "alpha_deg", "theta0_deg", "phi0_deg", "kind", "nonlinear"],
}
"""The keys, in order, of ``quad-drake envelope --nonlinear --json`` as the nested dicts gave them
before the results became dataclasses (issue 23)."""


def test_the_report_json_keeps_its_keys_and_rebuilds_from_the_dataclasses(tmp_path):
    report = envelope_report("identity", tmp_path / "id", n=N_TEST, radii_deg=(10, 60), directions=2,
                             duration=5.0, nonlinear=True)  # fmt: skip
    data = report.to_json()
    assert json.loads(json.dumps(data)) == data
    nonlinear = data["nonlinear"]
    assert list(data) == REPORT_KEYS[""]
    assert all(list(disk) == REPORT_KEYS["disks"] for disk in data["disks"].values())
    assert list(nonlinear) == REPORT_KEYS["nonlinear"] and list(nonlinear["early_stop"]) == REPORT_KEYS["early_stop"]
    for key in ("rings", "runs", "comparison", "differences"):
        rows = nonlinear[key] if key in nonlinear else data[key]
        assert rows and all(list(row) == REPORT_KEYS[key] for row in rows), key
    # every number comes from the dataclasses: the rings' runs, the comparison's differences
    rings, comparison = report.nonlinear.rings, report.nonlinear.comparison
    assert nonlinear["runs"] == [{"radius_deg": ring.radius_deg, **run.to_json()}
                                 for ring in rings for run in ring.runs_detail]
    assert data["differences"] == [{"radius_deg": row.radius_deg, **d.to_json()}
                                   for row in comparison for d in row.differences]
    assert data["r_s_deg"] == report.r_s_deg and data["checks"] == report.checks == ["linear", "nonlinear"]
    assert data["comparison_text"] == report.comparison_text


def test_the_envelope_and_the_ring_check_draw_nothing():
    """The figures are presentation (``quad_drake.plots``): the linear envelope and the ring check
    import no matplotlib (issue 23 split them from the figures and the report)."""
    import subprocess
    import sys

    code = ("import sys, quad_drake.analysis.envelope, quad_drake.analysis.ring_check; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
