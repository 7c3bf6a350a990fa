"""Chapter 7 in numbers: flying on what the sensors measure (issue 22 items 4–7).

``quad-drake report --chapter 7`` writes ``reproduction-ch7.md``, ``reproduction-ch7.json`` (every
number) and the figures (``reproduction-ch7/``) into ``--out`` (the repository's copy: ``--out
docs``):

1. every mission i-a…vii and iii-retarget flown twice on the full model, on the true state
   (``--feedback truth``: delayed 0.1 s) and on the EKF's estimate from the sensors and motion
   capture (``--feedback sensors``: section 7.2's instruments, the Bluetooth link), each with its
   own controller (:func:`~quad_drake.analysis.estimation.feedback_flight`, flown as a sweep on
   ``workers`` processes): goal, clearance, tracking error, estimation error per state group;
2. the EM-noise notch beside the RC low-pass alone (section 7.2.1,
   :func:`~quad_drake.analysis.estimation.notch_comparison`);
3. the LQR hover loop's latency margin, bracketed by flights (section 7.2.2,
   :func:`~quad_drake.analysis.latency_margin.latency_study`);
4. ground effect (section 7.3): Fig. 7.3 at hover (:func:`~quad_drake.analysis.ground_effect.hover_curve`)
   and the take-offs of the missions that start on the ground, with and without it, on each feedback.

``--quick`` flies five missions (:data:`QUICK_MISSIONS`), mission iii-a's take-off, six hover
heights, the notch at hover and the control model's margins.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quad_drake import flight, missions, plots
from quad_drake.analysis.estimation import FLIGHT_FUNCTION, notch_comparison
from quad_drake.analysis.ground_effect import (
    GROUND_MISSIONS,
    HEIGHTS_M,
    HoverPoint,
    hover_curve,
    normalised_hover_thrust,
)
from quad_drake.analysis.latency_margin import MarginCase, latency_study, margin_table, radius_curve
from quad_drake.analysis.sweep import run_sweep
from quad_drake.names import FEEDBACKS, MODELS
from quad_drake.plots import plt, save_figure
from quad_drake.reports import Record, report_command, flat, write_report_files
from quad_drake.systems.estimator import STATE_GROUPS
from quad_drake.vehicle import DRAGANFLYER_V

NAME = "reproduction-ch7"
"""File name of the markdown and JSON, and of the figures' folder beside them."""
MISSIONS = ("i-a", "i-b", "i-c", "i-d", "i-e", "ii-a", "ii-b", "ii-c", "iii-a", "iii-b", "iii-c", "iv", "v", "vi",
            "vii", "iii-retarget")
QUICK_MISSIONS = ("i-a", "ii-b", "iii-a", "iv", "vi")
QUICK_HEIGHTS = (-0.4, -0.2, 0.0, 0.2, 0.5, 1.0)
TAKEOFF_S = 5.0
"""Length of the take-off figure (s)."""
FIGURES = ("latency_margin.png", "ground_effect.png", "takeoff.png")
"""The report's figures, in its folder."""


def _flight_runs(quick: bool) -> list[dict]:
    ids = QUICK_MISSIONS if quick else MISSIONS
    runs = [{"mission": m, "feedback": f, "ground_effect": False} for m in ids for f in FEEDBACKS]
    ground = GROUND_MISSIONS[:1] if quick else GROUND_MISSIONS
    return runs + [{"mission": m, "feedback": f, "ground_effect": True} for m in ground for f in FEEDBACKS]


def fly_all(quick: bool, workers: int | None) -> list[FeedbackFlight]:
    """Every flight of the report, one sweep of
    :func:`~quad_drake.analysis.estimation.feedback_flight` on ``workers`` processes."""
    table = run_sweep(_flight_runs(quick), workers=workers, progress=not quick, function=FLIGHT_FUNCTION)
    return [FeedbackFlight.from_json(row) for row in table.to_dict("records")]


def _f(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    return f"{value:.{digits}f}"


def _yes(value) -> str:
    return "yes" if value else "no"


@dataclass(frozen=True)
class FeedbackFlight(Record):
    """One flight of :func:`fly_all`, a row of its sweep: the run's parameters, ``ok``, ``error``,
    :func:`~quad_drake.analysis.estimation.feedback_flight`'s flat ``metrics`` and ``elapsed_s``
    (in the JSON: one flat row, as the sweep's table has it)."""

    run: int
    mission: str
    feedback: str
    ground_effect: bool
    ok: bool
    error: str
    metrics: dict = flat()
    elapsed_s: float

    def get(self, key: str):
        """A metric of the flight (None if it has none)."""
        return self.metrics.get(key)

    def cells(self) -> str:
        """Its goal, clearance and tracking cells (the failure when it failed)."""
        if not self.ok:
            return f"failed: {self.error} | | | "
        return (f"{_yes(self.get('reached_goal'))} ({_f(self.get('final_position_error_m'))}) | "
                f"{_f(self.get('min_clearance_m'))} | {_f(self.get('max_tracking_error_m'))} | ")


@dataclass(frozen=True)
class NotchRow(Record):
    """One row of :func:`~quad_drake.analysis.estimation.notch_comparison` (section 7.2.1)."""

    scenario: str
    signal: str
    rc_rms: float
    rc_notch_rms: float

    @property
    def ratio(self) -> float:
        """RMS error with the notch over without it."""
        return self.rc_notch_rms / self.rc_rms

    def markdown(self) -> str:
        return f"| {self.scenario} | {self.signal} | {self.rc_rms:.4g} | {self.rc_notch_rms:.4g} | {self.ratio:.2f} |"


def _twins(flights, ground_effect: bool) -> dict:
    """``{mission: {feedback: flight}}`` of the flights with or without ground effect."""
    out: dict = {}
    for f in flights:
        if bool(f.ground_effect) == ground_effect:
            out.setdefault(f.mission, {})[f.feedback] = f
    return out


def _curve_row(p: HoverPoint) -> str:
    return (f"| {p.setpoint_m:g} | {p.height_m:.4f} | {p.thrust:.5f} | {p.closed_form:.5f} | "
            f"{p.thrust - p.closed_form:.1e} |")


def _takeoff_figure(path: Path) -> Path:
    """Mission iii-a's first seconds on the truth, without and with ground effect (altitude)."""
    mission = missions.load(GROUND_MISSIONS[0])
    fig, ax = plt.subplots(figsize=(7, 4))
    for on, colour in ((False, "C0"), (True, "C1")):
        _, log = flight.fly(mission, model="full", overrides=flight.FlightOverrides(ground_effect=on))
        keep = log.t <= TAKEOFF_S
        ax.plot(log.t[keep], -log["x"][keep, 2], color=colour, label=f"flown, ground effect {'on' if on else 'off'}")
    ax.plot(log.t[keep], -log["x_ref"][keep, 2], "k--", lw=1, label="reference")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("altitude −z (m)")
    ax.set_title(f"Take-off of mission {mission.id} (full model, LQR on the true state)")
    ax.legend()
    return save_figure(fig, path)


@dataclass(frozen=True)
class Chapter7Report(Record):
    """Every study of the report; its JSON adds ``flight_count``, ``latency_table`` (the margins
    as :func:`~quad_drake.analysis.latency_margin.margin_table` writes them), ``cushion_m`` (the
    height a set-point at ground level settles at) and ``figures``."""

    mode: str
    runtime_s: float
    flights: tuple[FeedbackFlight, ...]
    notch: tuple[NotchRow, ...]
    latency: tuple[MarginCase, ...]
    hover_curve: tuple[HoverPoint, ...]

    @property
    def cushion_m(self) -> float:
        return next(p.height_m for p in self.hover_curve if p.setpoint_m == 0.0)

    def to_json(self) -> dict:
        data = super().to_json()
        return {"mode": self.mode, "runtime_s": data["runtime_s"], "flight_count": len(self.flights),
                "flights": data["flights"], "notch": data["notch"], "latency": data["latency"],
                "latency_table": margin_table(self.latency), "hover_curve": data["hover_curve"],
                "cushion_m": self.cushion_m, "figures": list(FIGURES)}  # fmt: skip

    def _missions(self) -> list[str]:
        """Section 1: every mission on the truth and on the estimate."""
        head = " | ".join(f"{g} RMS / worst" for g in STATE_GROUPS)
        L = ["## Every mission flown on the truth and on the estimate", "",
             ("Full model (Appendix A), each mission's own controller and planner (LQR for i–iii, the combined "
              "controller for iv–vii and iii-retarget), seed 0. *truth*: the true state delayed 0.1 s. *sensors*: the "
              "EKF's estimate from gyros, accelerometer, ranger and motion capture through the Bluetooth link "
              "(`fly MISSION --feedback sensors`). Reached: inside the goal's ±0.25 m box at the end; clearance: "
              "the smallest exact distance to every obstacle where it really is, over the whole flight (the shaft "
              "missions start on the ground: 0); tracking: the largest distance from the reference; estimation "
              "error: the estimate against the true state at the instant it describes (m, m/s, rad, rad/s)."), "",
             "| mission | controller | truth: reached (final error m) | clearance m | tracking m | sensors: reached "
             f"(final error m) | clearance m | tracking m | {head} |",
             "|---|---|---|---|---|---|---|---|" + "---|" * len(STATE_GROUPS)]
        twins = _twins(self.flights, False)
        for mission, twin in twins.items():
            truth, sensors = twin["truth"], twin["sensors"]
            errors = " | ".join(f"{_f(sensors.get(f'{g}_rms'), 4)} / {_f(sensors.get(f'{g}_worst'), 4)}"
                                for g in STATE_GROUPS) if sensors.ok else " | ".join("—" for _ in STATE_GROUPS)
            L.append(f"| {mission} | {truth.get('controller') or '—'} | {truth.cells()}{sensors.cells()}{errors} |")
        reached = [m for m, t in twins.items() if t["sensors"].ok and t["sensors"].get("reached_goal")]
        missed = [m for m in twins if m not in reached]
        return L + ["", f"On the estimate {len(reached)} of {len(reached) + len(missed)} missions reach their goals"
                    + (f"; not: {', '.join(missed)}." if missed else "."), ""]

    def _notch(self) -> list[str]:
        """Section 2: the EM-noise notch (section 7.2.1)."""
        return ["## The EM-noise notch (section 7.2.1)", "",
                ("The RC low-pass alone against the RC low-pass followed by a notch that tracks the rotor frequency "
                 "(known from the commanded voltages): RMS error of each gyro and accelerometer channel against the "
                 "truth, and the EKF's RMS error fed each way (the same noise; 10 s, LQR on the control model, "
                 "motion capture)."), "",
                "| scenario | signal | RC low-pass alone (RMS) | RC + tracking notch (RMS) | ratio |", "|---|---|---|---|---|",
                *[row.markdown() for row in self.notch], ""]

    def _latency(self) -> list[str]:
        """Section 3: the latency margin (section 7.2.2)."""
        return ["## The latency margin (section 7.2.2)", "",
                ("The largest measurement-to-control delay that keeps the sampled LQR hover loop stable (the delay "
                 "as discrete state), and the nonlinear flights at the whole control periods on either side. On the "
                 "truth the delay is the true state's; on the sensors it is the EKF's estimate's after the EKF "
                 "(the groundstation's computation and uplink: `fly --feedback sensors --delay`), the EKF "
                 "having predicted through the downlink's 50 + 5 ms. The EKF fuses each sample at its stamp, "
                 "but its gyros read through the 5 Hz RC filter (held a sample) and the notch, which it does "
                 "not model: with ideal gyros the loop would stay stable while the estimate's age (44 ms plus the "
                 "whole periods the delay passes) is below the truth-fed margin (separation), and the filters' lag "
                 "costs another period. On the sensors rows the margin and the flights' delays are the delay after "
                 "the EKF; \"no delay\" means none added (docs/decisions.md, The latency margin)."), "",
                margin_table(self.latency), "", f"![latency margin]({NAME}/latency_margin.png)", ""]

    def _ground_effect(self) -> list[str]:
        """Section 4: ground effect at hover (Fig. 7.3) and the take-offs, each ground mission without
        and with it, on each feedback."""
        R = DRAGANFLYER_V.rotor_radius
        L = ["## Ground effect (section 7.3, Fig. 7.3)", "",
             (f"Cheeseman–Bennett, rotor by rotor: T_IGE/T_OGE = 1/(1 − (R/4h)²), R = {R} m, h clamped at R/2 "
              f"= {R / 2:g} m (factor at most 4/3). Fig. 7.3 plots the normalised thrust commanded against the "
              "measured height near the floor; here the LQR hover loop of the full model (no integral action) is "
              "set to hover at each height and settles where the commanded thrust times the factor carries the "
              "weight. The ground cushions it: a set-point at ground level settles "
              f"{self.cushion_m:.2f} m up, so lower set-points (below the floor, a landing command) reach the "
              "low heights."), "",
             "| set-point height (m) | settled rotor height (m) | thrust / m g (flight) | 1 − (R/4h)² | difference |",
             "|---|---|---|---|---|", *[_curve_row(p) for p in self.hover_curve], "",
             f"![ground effect]({NAME}/ground_effect.png)", "",
             "### Take-offs from the ground", "",
             ("The missions whose start lies on their ground (the mineshaft's ground level, z = 0: iii-* and vi; the "
              "other missions start in free air), flown with and without ground effect, on each feedback "
              "(`fly MISSION --ground-effect [--feedback sensors]`). The climb column is the take-off's kick: the "
              "largest height above the reference in the first 3 s. The landing on the shaft's floor floats too: "
              "the LQR has no integral action to take the cushion out."), "",
             "| mission | ground effect | feedback | reached (final error m) | clearance m | tracking m | climb above "
             "the reference, first 3 s (m) | position estimate RMS (m) |", "|---|---|---|---|---|---|---|---|"]
        ground, free = _twins(self.flights, True), _twins(self.flights, False)
        for mission in ground:
            for on, twins in ((False, free[mission]), (True, ground[mission])):
                for feedback, f in twins.items():
                    climb = _f(f.get("climb_overshoot_m")) if f.ok else "—"
                    L.append(f"| {mission} | {'on' if on else 'off'} | {feedback} | {f.cells()}{climb} | "
                             f"{_f(f.get('position_rms'), 4)} |")
        return L + ["", f"![take-off]({NAME}/takeoff.png)", ""]

    def markdown(self) -> str:
        L = [f"# Chapter 7 in numbers: flying on what the sensors measure (generated by `{report_command(7, self.mode)}`)", "",
             ("Chapter 7 describes the Cranfield instrumentation (gyros, ADXL330 accelerometer, ultrasonic ranger "
              "sampled at 20 Hz by 12-bit PICs, a 50 ± 5 ms Bluetooth downlink), the electromagnetic noise at the "
              "rotor frequency, and ground effect (Fig. 7.3), but closes no loop on them. This report closes it in "
              "simulation: every number comes from the run that wrote this file "
              f"({self.runtime_s:.0f} s in all, {len(self.flights)} flights). Choices: docs/decisions.md (Sensors, "
              "Estimation, Flying on estimates, The latency margin, Ground effect)."), "",
             *self._missions(), *self._notch(), *self._latency(), *self._ground_effect()]
        if self.mode == "quick":
            L += [("This is the quick copy: five missions, one take-off, six heights, the notch at hover, the control "
                   "model's margins. The full `quad-drake report --chapter 7` flies all."), ""]
        return "\n".join(L)


def write_report(out: Path, quick: bool = False, workers: int | None = None) -> Path:
    """Run every study and write ``reproduction-ch7.md``, its ``.json`` and the figures (in
    ``reproduction-ch7/``) into ``out``; the flights on ``workers`` processes (None: one per CPU)."""
    out = Path(out)
    figures_dir = out / NAME
    figures_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    flights = fly_all(quick, workers)
    notch = notch_comparison(None if quick else {"hover": None, "ii-b": flight.plan_reference(missions.load("ii-b")).reference})
    models = ("control",) if quick else MODELS
    cases = latency_study(models=models)
    curves = {c.label: radius_curve(c) for c in cases if c.model == models[0]}
    plots.plot_latency_margin(figures_dir / "latency_margin.png", curves, {c.label: c.margin_s for c in cases}, 0.05)
    points = hover_curve(QUICK_HEIGHTS if quick else HEIGHTS_M)
    heights = np.linspace(0.02, 1.2, 300)
    plots.plot_ground_effect(figures_dir / "ground_effect.png", [p.height_m for p in points],
                             [p.thrust for p in points], heights, normalised_hover_thrust(heights),
                             0.5 * DRAGANFLYER_V.rotor_radius)
    _takeoff_figure(figures_dir / "takeoff.png")
    report = Chapter7Report(mode="quick" if quick else "full", runtime_s=time.perf_counter() - start,
                            flights=tuple(flights),
                            notch=tuple(NotchRow(**row) for row in notch), latency=tuple(cases),
                            hover_curve=tuple(points))  # fmt: skip
    return write_report_files(out, NAME, report, list(FIGURES))
