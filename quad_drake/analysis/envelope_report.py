"""The report of ``quad-drake envelope`` (section 4.2.2): the linearised envelope and its disks
(eq. 4.12–4.13, both readings; Fig. 4.5–4.6) and, on request, the nonlinear ring check and its
comparison with the linear answer, as one :class:`EnvelopeReport`; its ``to_json()`` is the
command's ``--json`` file.

In the analysis layer beside the analyses it assembles, not in ``reports/``: the two are sibling
layers that do not import each other (docs/architecture.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quad_drake.analysis.envelope import READINGS, EnvelopeResult, envelope
from quad_drake.analysis.ring_check import (
    DEFAULT_DURATION_S,
    LINEAR_ATTITUDE_DEG,
    VERDICT_MARGIN,
    Ring,
    RingComparison,
    compare,
    format_comparison,
    nonlinear_check,
)
from quad_drake.atomic import json_safe
from quad_drake.plots import plot_envelope, plot_nonlinear
from quad_drake.vehicle import DRAGANFLYER_V, Vehicle

COMPARED_READING = "worst"
"""The reading the ring check is compared with: eq. 4.12 as printed (stable for every u1)."""


@dataclass(frozen=True)
class NonlinearReport:
    """The ring check of a report (:func:`~quad_drake.analysis.ring_check.nonlinear_check`): its
    settings, its rings and their comparison with the linear answer."""

    model: str
    delay_s: float
    duration_s: float
    directions: int
    early_stop: bool
    rings: tuple[Ring, ...]
    comparison: tuple[RingComparison, ...]

    def early_stop_summary(self) -> dict:
        """How the ring flights ended: counts per ``stop`` and the simulated seconds flown."""
        runs = [run for ring in self.rings for run in ring.runs_detail]
        flights = list({run.flight: run for run in runs}.values())
        stops = [flight.stop for flight in flights]
        return {
            "enabled": self.early_stop,
            "rule": ("each flight stops once diverged (as the full flight would raise) or once the exact "
                     f"forecast of the linearised hover loop, trusted while the attitude stays within "
                     f"{LINEAR_ATTITUDE_DEG:g} deg, clears every verdict threshold by a factor "
                     f"{VERDICT_MARGIN:g} (docs/decisions.md)") if self.early_stop
                    else "every flight flies its full duration",
            "runs": len(runs),
            "flights": len(flights),
            "mirror_images": sum(run.mirror_image for run in runs),
            "stopped_early": sum(stop != "duration" for stop in stops),
            "by_stop": {name: stops.count(name) for name in ("diverged", "forecast", "duration")},
            "mean_flown_s": float(np.mean([flight.flown_s for flight in flights])) if flights else 0.0,
        }  # fmt: skip

    def to_json(self) -> dict:
        """The report's ``nonlinear`` section: settings, ``early_stop``, the ``rings`` (without their
        runs) and every run with its ring's ``radius_deg``."""
        rings = [ring.to_json() for ring in self.rings]
        return {
            "model": self.model, "delay_s": self.delay_s, "duration_s": self.duration_s,
            "directions": self.directions, "early_stop": self.early_stop_summary(),
            "rings": [{k: v for k, v in ring.items() if k != "runs_detail"} for ring in rings],
            "runs": [{"radius_deg": ring["radius_deg"], **run} for ring in rings for run in ring["runs_detail"]],
        }  # fmt: skip


@dataclass(frozen=True)
class EnvelopeReport:
    """What ``quad-drake envelope`` computed: the envelope, the figures written and, with
    ``--nonlinear``, the ring check."""

    envelope: EnvelopeResult
    figures: tuple[str, ...]
    nonlinear: NonlinearReport | None = None

    @property
    def checks(self) -> list[str]:
        """The checks that ran: ``["linear"]`` or ``["linear", "nonlinear"]``."""
        return ["linear"] if self.nonlinear is None else ["linear", "nonlinear"]

    @property
    def r_s_deg(self) -> dict:
        """Reading → r_s (deg)."""
        return {name: self.envelope.disks[name].r_s_deg for name in READINGS}

    @property
    def comparison_text(self) -> str | None:
        """The comparison as a plain-text table (None without the ring check)."""
        if self.nonlinear is None:
            return None
        return format_comparison(self.nonlinear.comparison, self.envelope.disks[COMPARED_READING].r_s_deg)

    def to_json(self) -> dict:
        """JSON-ready (non-finite numbers become ``None``): ``checks``, the envelope's summary
        (``r_s_deg`` for both readings, ``disks``, ...), ``figures`` and, with the ring check,
        ``nonlinear`` (its ``early_stop`` says how many flights stopped early and how long they
        flew), ``comparison``, ``differences`` and ``comparison_text``."""
        data = {"checks": self.checks, **self.envelope.to_json(), "figures": list(self.figures)}
        if self.nonlinear is not None:
            comparison = self.nonlinear.comparison
            data |= {
                "nonlinear": self.nonlinear.to_json(),
                "comparison": [{k: v for k, v in row.to_json().items() if k != "differences"} for row in comparison],
                "differences": [{"radius_deg": row.radius_deg, **d.to_json()} for row in comparison
                                for d in row.differences],
                "comparison_text": self.comparison_text,
            }  # fmt: skip
        return json_safe(data)


def envelope_report(
    weights: str = "thesis",
    path_prefix="envelope",
    vehicle: Vehicle = DRAGANFLYER_V,
    n: int = 61,
    radii_deg=(10, 20, 30, 40, 50, 60, 70, 80),
    directions: int = 8,
    duration: float | None = None,
    model: str = "control",
    delay_s: float = 0.0,
    nonlinear: bool = False,
    early_stop: bool = True,
    workers: int | None = 1,
    scheduler=None,
    progress: bool = False,
) -> EnvelopeReport:
    """The linearised envelope and its disk fits (eq. 4.12–4.13, both readings; Fig. 4.5–4.6,
    ``<path_prefix>_envelope.png``) and, with ``nonlinear``, the nonlinear ring check and the
    comparison (``<path_prefix>_nonlinear.png``, :func:`quad_drake.plots.plot_nonlinear`).

    ``duration=None`` uses :data:`~quad_drake.analysis.ring_check.DEFAULT_DURATION_S` for the
    weight set (20 s otherwise). The ring flights are a sweep (``workers``, ``scheduler``,
    ``progress``: :func:`~quad_drake.analysis.ring_check.nonlinear_check`), each stopped as soon
    as its verdict is clear unless ``early_stop`` is False.
    """
    result = envelope(weights, vehicle=vehicle, n=n)
    prefix = str(path_prefix)
    figures = [str(plot_envelope(f"{prefix}_envelope.png", **result.plot_data()))]
    if not nonlinear:
        return EnvelopeReport(result, tuple(figures))
    if duration is None:
        duration = DEFAULT_DURATION_S.get(weights, 20.0)
    rings = nonlinear_check(weights, radii_deg=radii_deg, directions=directions, duration=duration,
                            model=model, delay_s=delay_s, vehicle=vehicle, early_stop=early_stop,
                            workers=workers, scheduler=scheduler, progress=progress)  # fmt: skip
    comparison = compare(result, rings, COMPARED_READING)
    figures.append(str(plot_nonlinear(f"{prefix}_nonlinear.png", **result.plot_data(),
                                      rings=[ring.to_json() for ring in rings])))
    check = NonlinearReport(model=model, delay_s=delay_s, duration_s=duration, directions=directions,
                            early_stop=early_stop, rings=tuple(rings), comparison=tuple(comparison))
    return EnvelopeReport(result, tuple(figures), check)
