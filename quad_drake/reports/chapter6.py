"""Chapter 6 reproduction: the rendezvous test cases beside the thesis's tables (section 6.5).

``quad-drake report --chapter 6`` runs the three test cases and writes ``reproduction-ch6.md``,
``reproduction-ch6.json`` (every number) and the figures (``reproduction-ch6/``) into the
repository's ``docs/`` (or ``--out``):

1. Table 6.6, test case 2 by the law alone (straight to each centre, no collision avoidance),
   with both enclosing balls;
2. Tables 6.2, 6.4, 6.5 and 6.7 by the law alone (:func:`~quad_drake.rendezvous.kinematic_run`);
3. the same tables flown (section 6.4: each step planned by the direct method and flown on the
   full model, hovering on the direct consequence measurement, section 6.4.1) by
   :func:`quad_drake.rendezvous_flight.fly_rendezvous`, first with the thesis's centre and
   settings, then with the exact minimum ball; Table 6.7 A without collision avoidance, B with.

The thesis's settings: its greatest-distances centre (sections 6.2.2, 6.3), each vehicle sent
straight to its centre (``unconstrained``: the thesis applies no connectivity constraint), 20 m
visibility, 10 s steps, 2 m direct-consequence distance (the mission files), seed 0.
``--quick`` is the law alone (sections 1 and 2, milliseconds), into ``out/report`` by default.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from quad_drake import missions
from quad_drake.atomic import json_safe
from quad_drake.rendezvous import CircumcenterLaw, kinematic_run
from quad_drake.rendezvous.law import SEPARATION_M
from quad_drake.rendezvous_flight import fly_rendezvous
from quad_drake.reports import Record, report_command, write_report_files
from quad_drake.reports.rendezvous_files import run_title, write_rendezvous_figures

NAME = "reproduction-ch6"
"""File name of the markdown and JSON, and of the figures' folder beside them."""
THESIS_LAW = "unconstrained"
"""The thesis's vehicles fly to their centres (section 6.4); Ando's constraint is ours."""
CENTRE_ORDER = ("thesis", "exact")
"""The thesis's centre first, then the exact ball (:data:`~quad_drake.rendezvous.CENTRES`)."""

THESIS = {  # copied from the thesis, m
    "6.2": [[16.4554, 13.3915, 9.4396], [19.0220, 12.4534, 10.9103], [19.3220, 12.4868, 11.1195],
            [20.2634, 12.0541, 11.7497], [17.2330, 13.6866, 9.9507]],
    "6.4": [[20.0753, 10.0000, 9.9751], [27.0802, 10.0002, 9.9849], [38.0444, 10.0000, 9.9727],
            [49.0208, 10.0000, 9.9713], [55.9254, 9.9999, 9.9646]],
    "6.5": [[26.4626, 10.0020, 9.9476], [29.0051, 10.0000, 9.9799], [38.0038, 10.0067, 9.9701],
            [47.1428, 9.9999, 9.9675], [49.4763, 10.0000, 9.9427]],
    "6.6": [[0, 9.5, 14.25, 19, 28.5, 38], [19, 19, 23.75, 26.125, 28.5, 38], [38, 38, 38, 38, 38, 38],
            [57, 57, 52.25, 49.875, 47.5, 38], [76, 66.5, 61.75, 57, 47.5, 38]],  # x of v1..v5 at J = 0..5
    "6.7": {  # t0..t3, v1..v5
        "A": [[[0, 0, 0], [20, 0, 0], [20, 20, 0], [20, 20, 20], [40, 20, 20]],
              [[6.8, 0, 0], [14, 5.97, 0], [20, 13.65, 5.99], [23.68, 20, 13.8], [33.09, 20, 19.98]],
              [[11.27, 4.72, 2], [13.4, 6.85, 2.86], [16.1, 10.58, 6.73], [26.28, 17.14, 13.06], [29.21, 20, 17.34]],
              [[13.44, 7.48, 4.13], [17.32, 10.03, 6.31], [19.64, 12.18, 9.25], [22.44, 14.22, 10.65],
               [24.94, 16.77, 13.53]]],
        "B": [[[0, 0, 0], [20, 0, 0], [20, 20, 0], [20, 20, 20], [40, 20, 20]],
              [[6.8, 0, 0], [14, 5.97, 0], [20, 13.65, 5.99], [23.68, 20, 13.8], [33.09, 20, 19.98]],
              [[10.88, 4.2, 1.85], [13.4, 6.85, 2.86], [16.1, 10.58, 6.73], [26.28, 17.14, 13.06], [29.21, 20, 17.34]],
              [[13.19, 7.16, 4.01], [17.25, 9.89, 6.31], [19.53, 11.98, 9.22], [22.44, 14.22, 10.65],
               [24.94, 16.77, 13.53]]],
    },
}


@dataclass(frozen=True)
class TableEntry(Record):
    """One thesis table (or Table 6.7's A or B) beside ours: positions ``[step][vehicle]`` (x, y, z,
    m) at ``steps``, and the distance between each pair (m)."""

    steps: tuple[int, ...]
    thesis: list
    ours: list
    distance_m: list

    def cells(self, k: int, v: int) -> str:
        """Thesis, ours and Δ of vehicle ``v`` at the ``k``-th step."""
        return f"{_p(self.thesis[k][v])} | {_p(self.ours[k][v])} | {self.distance_m[k][v]:.2f} m"


@dataclass(frozen=True)
class Table:
    """A thesis table of positions: ``case``'s run at ``steps`` (one step: the final coordinates)."""

    name: str
    case: str
    steps: tuple[int, ...]
    caption: str

    @property
    def variants(self) -> tuple[str, ...]:
        """Table 6.7's A and B (without, with collision avoidance); one for the others."""
        return tuple("AB") if self.name == "6.7" else ("",)

    def markdown(self, tables: dict[str, TableEntry]) -> list[str]:
        """This table beside ours (``tables``: of one mode and centre, by table and variant)."""
        entries = {v: tables[self.name + v] for v in self.variants}
        head = " | ".join(f"thesis{' ' + v if v else ''} | ours{' ' + v if v else ''} | Δ" for v in entries)
        L = [f"**Table {self.name}** — {self.caption}.", "", f"| step | vehicle | {head} |",
             "|---|---|" + "---|---|---|" * len(entries)]
        for k, step in enumerate(self.steps):
            for v in range(len(entries[self.variants[0]].ours[k])):
                cells = " | ".join(e.cells(k, v) for e in entries.values())
                L.append(f"| {'t' if len(self.steps) > 1 else 'J = '}{step} | v{v + 1} | {cells} |")
        return L + [""]


TABLES = (
    Table("6.2", "rendezvous-1", (5,), "final coordinates, test case 1 (after 5 steps)"),
    Table("6.4", "rendezvous-2", (5,), "final coordinates, test case 2 (after 5 steps)"),
    Table("6.5", "rendezvous-2", (6,), "test case 2 with the additional step (after 6 steps)"),
    Table("6.7", "rendezvous-3", (0, 1, 2, 3), "test case 3 at t0 … t3: A without, B with collision avoidance"),
)
CASES = ("rendezvous-1", "rendezvous-2", "rendezvous-3")


def kinematic(case: str, centre: str):
    """``case`` by the law alone with ``centre`` and the thesis's law."""
    spec = missions.load(case).rendezvous
    law = CircumcenterLaw(spec.visibility_m, spec.step_s, centre=centre, constraint=THESIS_LAW)
    return kinematic_run(law, spec.positions, spec.steps)


def flown(case: str, centre: str, collision_avoidance: bool = True):
    """``case`` flown with ``centre`` and the thesis's settings (full model, seed 0)."""
    return fly_rendezvous(missions.load(case), centre=centre, law=THESIS_LAW, seed=0, model="full",
                          collision_avoidance=collision_avoidance)


def _runs(quick: bool) -> dict[str, object]:
    """Every run the report needs, by key ``mode/case/centre[/A|B]``."""
    jobs = {f"kinematic/{case}/{centre}": (kinematic, case, centre) for centre in CENTRE_ORDER for case in CASES}
    if not quick:
        for centre in CENTRE_ORDER:
            jobs |= {f"flown/{case}/{centre}": (flown, case, centre, True) for case in CASES[:2]}
            jobs |= {f"flown/rendezvous-3/{centre}/{variant}": (flown, "rendezvous-3", centre, variant == "B")
                     for variant in "AB"}
    bar = tqdm(jobs.items(), desc="chapter 6 report", unit="run", disable=quick)
    runs = {}
    for key, (function, *args) in bar:
        bar.set_postfix_str(key)
        runs[key] = function(*args)
    return runs


@dataclass(frozen=True)
class RunRow(Record):
    """One run of the report (``mode/case/centre[/A|B]``): the total distance D_t (eq. 6.4) at the
    start and end and its floor, the closest approach, hovers, lost links, groups, and the
    positions at every step."""

    run: str
    steps: int
    d_t_start_m: float
    d_t_end_m: float
    d_t_floor_m: float
    min_separation_m: float
    min_separation_t_s: float
    min_separation_vehicles: tuple[int, int]
    hover_events: int
    links_lost: int
    groups_at_end: int
    positions: list

    @classmethod
    def of(cls, key: str, run) -> RunRow:
        d_t = run.total_distance()
        distance, t, i, j = run.min_separation()
        return cls(run=key, steps=run.steps, d_t_start_m=d_t[0], d_t_end_m=d_t[-1],
                   d_t_floor_m=run.total_distance_floor(SEPARATION_M), min_separation_m=distance,
                   min_separation_t_s=t, min_separation_vehicles=(i + 1, j + 1), hover_events=len(run.hover_events),
                   links_lost=len(run.links_lost()), groups_at_end=len(run.groups(run.steps)),
                   positions=run.step_positions.tolist())  # fmt: skip

    def markdown(self) -> str:
        i, j = self.min_separation_vehicles
        return (f"| {self.run} | {self.steps} | {self.d_t_start_m:.1f} m | {self.d_t_end_m:.1f} m | "
                f"{self.d_t_floor_m:g} m | {self.min_separation_m:.2f} m ({self.min_separation_t_s:g} s, "
                f"v{i}–v{j}) | {self.hover_events} | {self.links_lost} | {self.groups_at_end} |")


def _runs_markdown(rows) -> list[str]:
    return [("| run | steps | D_t start | D_t end | D_t floor | min separation (when, vehicles) | hovers | links lost "
             "| groups at end |"), "|---|---|---|---|---|---|---|---|---|", *[r.markdown() for r in rows], ""]


def _tables(runs: dict, mode: str, centre: str) -> dict[str, TableEntry]:
    """Ours beside the thesis for each of :data:`TABLES` (``mode``: kinematic or flown)."""
    out = {}
    for table in TABLES:
        for variant in table.variants:
            key = f"{mode}/{table.case}/{centre}" + (f"/{variant}" if mode == "flown" and variant else "")
            thesis = np.array(THESIS[table.name][variant] if variant else [THESIS[table.name]])
            ours = runs[key].step_positions[list(table.steps)]
            out[table.name + variant] = TableEntry(steps=table.steps, thesis=thesis.tolist(), ours=ours.tolist(),
                                                   distance_m=np.linalg.norm(ours - thesis, axis=2).tolist())
    return out


def _tables_markdown(tables: dict[str, TableEntry]) -> list[str]:
    return [line for table in TABLES for line in table.markdown(tables)]


@dataclass(frozen=True)
class Table66(Record):
    """Table 6.6, test case 2 by the law alone: x of v1..v5 at J = 0..5, ours per centre and the
    thesis's, and the largest difference per centre (m)."""

    thesis: list
    ours: dict[str, list]
    max_difference_m: dict[str, float]

    @classmethod
    def of(cls, runs: dict) -> Table66:
        ours = {c: runs[f"kinematic/rendezvous-2/{c}"].step_positions[:6, :, 0].T for c in CENTRE_ORDER}
        thesis = np.array(THESIS["6.6"], dtype=float)
        return cls(thesis=thesis.tolist(), ours={c: v.tolist() for c, v in ours.items()},
                   max_difference_m={c: float(np.max(np.abs(ours[c] - thesis))) for c in CENTRE_ORDER})

    def markdown(self) -> list[str]:
        L = ["## Table 6.6 — analytical solution, test case 2 (the law alone)", "",
             "x of each vehicle at step J, ours (thesis centre / exact centre) and the thesis's:", "",
             "| | " + " | ".join(f"J = {j}" for j in range(6)) + " |", "|---|" + "---|" * 6]
        for v in range(5):
            L.append(f"| v{v + 1} | " + " | ".join(
                f"{self.ours['thesis'][v][j]:g} / {self.ours['exact'][v][j]:g} ({self.thesis[v][j]:g})"
                for j in range(6)) + " |")
        return L + ["", ("Largest difference from the thesis: " + ", ".join(
            f"{d:g} m ({c} centre)" for c, d in self.max_difference_m.items())
            + ". On a straight line both centres are the midpoint of the two vehicles furthest apart."), ""]


def _p(p) -> str:
    """A position to 0.01 m (no "-0.00")."""
    return ", ".join(f"{c:.2f}" if abs(c) >= 0.005 else "0.00" for c in p)


@dataclass(frozen=True)
class Chapter6Report(Record):
    """Every table of the report (its JSON adds the thesis's, :data:`THESIS`, after ``runtime_s``):
    Table 6.6, the kinematic and flown (None in quick mode) tables by centre, the runs and the
    figures in ``reproduction-ch6/``."""

    mode: str
    runtime_s: float
    table_6_6: Table66
    kinematic: dict[str, dict[str, TableEntry]]
    flown: dict[str, dict[str, TableEntry]] | None
    runs: tuple[RunRow, ...]
    figures: tuple[str, ...]

    def to_json(self) -> dict:
        data = super().to_json()
        return {"mode": data.pop("mode"), "runtime_s": data.pop("runtime_s"), "thesis": json_safe(THESIS), **data}

    def markdown(self) -> str:
        quick = self.mode == "quick"
        L = [f"# Chapter 6 reproduction: rendezvous by the circumcentre law (generated by `{report_command(6, self.mode)}`)", "",
             ("Section 6.5's three test cases (missions `rendezvous-1..3`, Tables 6.1, 6.3, 6.7: five vehicles, "
              "20 m visibility, 10 s steps, 2 m direct-consequence distance) beside the thesis's tables. Positions "
              "are (x, y, z) in the thesis's coordinates (the mission files copy them; our z points down, so the "
              "figures plot altitude −z); Δ is the distance between ours and the thesis's position. Every number "
              f"comes from the run that wrote this file ({self.runtime_s:.1f} s in all). One command reruns "
              "every table: `quad-drake report --chapter 6` (also `quad-drake rendezvous CASE` for one run, with "
              "its figures and replay)."), "",
             ("Thesis settings: the thesis's greatest-distances centre (sections 6.2.2, 6.3), each vehicle sent "
              "straight to its centre (no connectivity constraint), seed 0. The exact centre is the minimum "
              "enclosing ball, everything else the same (docs/decisions.md, Rendezvous)."), ""]
        L += self.table_6_6.markdown()
        L += ["## The law alone against Tables 6.2, 6.4, 6.5, 6.7", "",
              ("Each vehicle jumps to its centre every step (`quad-drake rendezvous CASE --kinematic --law "
               "unconstrained`). This is not what the thesis tabulates — its vehicles fly, hover on the direct "
               "consequence measurement and may not reach their centres in 10 s — so the differences measure what "
               "flight adds to the law. Without collision avoidance the law gathers every vehicle on one point "
               "(minimum separation 0): Table 6.7's A and B are both compared with the same kinematic run."), ""]
        for centre in CENTRE_ORDER:
            L += [f"### {centre.capitalize()} centre", ""]
            L += _tables_markdown(self.kinematic[centre])
        L += ["### Runs", "", *_runs_markdown([r for r in self.runs if r.run.startswith("kinematic")])]
        L += ["## Flown (section 6.4: direct method, LQR, full model, hovering on the direct consequence measurement)", ""]
        if quick:
            L += [("Not in this copy: the flown tables are written by the full `quad-drake report --chapter 6`, "
                   "which flies every test case with `quad_drake.rendezvous_flight.fly_rendezvous` (thesis centre, "
                   "then the exact centre; Table 6.7 A with collision avoidance off)."), ""]
        else:
            for centre, heading in zip(CENTRE_ORDER, ("Thesis centre and settings", "Exact centre")):
                L += [f"### {heading}", ""]
                L += _tables_markdown(self.flown[centre])
            L += ["### Runs", "", *_runs_markdown([r for r in self.runs if r.run.startswith("flown")])]
        L += ["## Figures", "", "Paths (Fig. 6.8, 6.10, 6.14–6.15) and D_t (Fig. 6.9, 6.12, 6.16): the law alone with the "
              "thesis's centre" + (", then every flown run" if not quick else "") + ".", ""]
        L += [f"![{f.removesuffix('.png')}]({NAME}/{f})" for f in self.figures] + [""]
        return "\n".join(L)


def write_report(out: Path, quick: bool = False) -> Path:
    """Run every test case and write ``reproduction-ch6.md``, its ``.json`` and the figures (in
    ``reproduction-ch6/``) into ``out`` (the repository's copy: ``--out docs``).
    ``quick``: the law alone."""
    out = Path(out)
    figures_dir = out / NAME
    figures_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    runs = _runs(quick)
    figures = []
    for key, run in runs.items():
        mode, case, centre, *variant = key.split("/")
        if mode == "flown" or centre == "thesis":  # the thesis's figures are of flown runs
            prefix = "-".join([mode, case.removeprefix("rendezvous-"), centre, *variant]) + "-"
            figures += [p.name for p in write_rendezvous_figures(figures_dir, run, run_title(case, run), SEPARATION_M,
                                                                 prefix=prefix)]
    report = Chapter6Report(
        mode="quick" if quick else "full", runtime_s=time.perf_counter() - start, table_6_6=Table66.of(runs),
        kinematic={c: _tables(runs, "kinematic", c) for c in CENTRE_ORDER},
        flown=None if quick else {c: _tables(runs, "flown", c) for c in CENTRE_ORDER},
        runs=tuple(RunRow.of(key, run) for key, run in runs.items()), figures=tuple(figures))  # fmt: skip
    return write_report_files(out, NAME, report, figures)
