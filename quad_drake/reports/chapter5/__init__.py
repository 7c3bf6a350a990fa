"""Chapter 5 reproduction report: Taranenko's direct method beside the thesis (section 5.4–5.5).

``quad-drake report --chapter 5 [--out DIR] [--quick]`` runs seven studies and writes
``report.md`` (ours beside the thesis's), ``report.json`` (every number) and the PNG figures:

1. minimum-time 5 m climb against the analytic bang-bang optimum (Fig. 5.7–5.8, eq. 5.51–5.52 corrected);
2. fixed arrival T = 5 / 10 s with w = 1 and w = 0.75 (Fig. 5.9–5.12);
3. a sweep of eq. 5.49's weight w at T = 5 s (Fig. 5.13–5.16, the Pareto frontier);
4. Table 5.1: mission ii planned for minimum fuel (eq. 5.50) and minimum distance (eq. 5.49,
   w = 0), both costs evaluated on both plans (Fig. 5.3);
5. the radial-speed cost eq. 5.53 against eq. 5.49 on mission ii-c (Fig. 5.21–5.22);
6. topology of the cost, the maximum speed and the obstacle clearance over pairs of free
   variables around mission ii-b's optimum (Fig. 5.4–5.6).
7. missions i-d, i-c and i-e planned by the direct method and flown with LQR on the full model
   in their wind (Fig. 5.17–5.20).

Every number comes from a run made by :func:`write_report`; runs that do not converge are kept
and flagged (never dropped). Costs of Table 5.1 are evaluated here on a dense time grid of the
reference, independently of the planner's node quadrature.

The package by concern: :mod:`.analytic` (the thesis's values and the closed forms),
:mod:`.studies` (the planner runs and what is computed from them), :mod:`.figures` (the PNGs) and
:mod:`.results` (the typed results, each rendering its section, and :class:`Chapter5Report`).
"""

from __future__ import annotations

import time
from pathlib import Path

from tqdm import tqdm

from quad_drake.reports import write_report_files
from quad_drake.reports.chapter5 import studies
from quad_drake.reports.chapter5.analytic import bang_bang, eq549_optimum, equivalent_w
from quad_drake.reports.chapter5.results import Chapter5Report

__all__ = ["STUDIES", "Chapter5Report", "bang_bang", "eq549_optimum", "equivalent_w", "write_report"]

STUDIES = {name: getattr(studies, f"study_{name}") for name in Chapter5Report.studies()}
"""The report's studies in its order (:class:`Chapter5Report`'s fields), each run by
``studies.study_<name>(out, quick)``."""


def write_report(out: Path, quick: bool = False) -> Path:
    """Run every study and write ``report.md``, ``report.json`` and the figures into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results, times = {}, {}
    start = time.perf_counter()
    bar = tqdm(STUDIES.items(), desc="chapter 5 report", unit="study")
    for name, run in bar:
        bar.set_postfix_str(name)
        t0 = time.perf_counter()
        results[name] = run(out, quick)
        times[name] = time.perf_counter() - t0
    bar.close()
    report = Chapter5Report(mode="quick" if quick else "full", study_time_s=times, **results,
                            runtime_s=time.perf_counter() - start)
    return write_report_files(out, "report", report)
