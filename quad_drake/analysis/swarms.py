"""The random-swarm rendezvous study (beyond chapter 6, issue 13): a sweep with plots and a table,
as the robustness studies are (:mod:`quad_drake.analysis.robustness`).

``sweeps/rendezvous_swarms.toml`` runs :func:`quad_drake.rendezvous.swarm.swarm_rendezvous` on
random connected swarms of 5–200 vehicles for each law (centre × constraint); this module plots
rounds to the 0.5 m ball, links lost and the closest approach against the swarm size, per law.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quad_drake.analysis.sweep import run_sweep, write_parquet_atomic
from quad_drake.analysis.sweep_spec import load_spec, packaged_spec
from quad_drake.plots import plt, save_figure

NAME = "rendezvous_swarms"
SPEC = packaged_spec(NAME)


def law_names(df) -> np.ndarray:
    """Each row's law, ``centre + constraint`` (``+ hold <m>`` under the hold rule)."""
    names = df["centre"] + " + " + df["constraint"]
    if "hold_m" in df:
        names = names.where(df["hold_m"] == 0, names + " + hold " + df["hold_m"].astype(str) + " m")
    return names.to_numpy()


def run_study(workers: int | None = None, quick: bool = False):
    """The study's table (one row per swarm); ``quick`` runs the first two seeds only."""
    spec = SPEC if not quick else {**load_spec(SPEC), "seeds": {"count": 2, "start": 0}}
    return run_sweep(spec, workers=workers, progress=True)


def summary_table(df) -> str:
    """A markdown table: per law and swarm size, how many converged, rounds, links, separation."""
    lines = ["| law | vehicles | runs | converged | rounds (median, min–max) | links lost (mean, max) | "
             "stayed connected | min separation (m, min) | hold events (mean) |",
             "|---|---|---|---|---|---|---|---|---|"]
    df = df.assign(law=law_names(df))
    for (law, vehicles), group in df[df["ok"]].groupby(["law", "vehicles"], sort=True):
        done = group[group["converged"]]
        rounds = (f"{done['rounds'].median():g} ({done['rounds'].min()}–{done['rounds'].max()})"
                  if len(done) else "none converged")
        lines.append(f"| {law} | {vehicles} | {len(group)} | {int(group['converged'].sum())} | {rounds} | "
                     f"{group['links_lost'].mean():.1f}, {group['links_lost'].max()} | "
                     f"{int(group['stayed_connected'].sum())} | {group['min_separation_m'].min():.3f} | "
                     f"{group['hold_events'].mean():.1f} |")
    failed = int((~df["ok"]).sum())
    return "\n".join(lines) + (f"\n\n{failed} runs failed (see the table's error column)." if failed else "")


def plot_study(df, path: Path) -> Path:
    """Rounds to the ball (converged swarms: median, min–max band), links lost and the closest
    approach (median, min–max band) against the swarm size, one line per law."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), layout="constrained")
    df = df[df["ok"]].assign(law=law_names(df[df["ok"]]))
    panels = (("rounds", "rounds to the 0.5 m ball (converged)", True),
              ("links_lost", "links lost", False), ("min_separation_m", "closest approach (m)", False))
    for ax, (column, title, converged_only) in zip(axes, panels):
        for law, rows in df.groupby("law", sort=True):
            rows = rows[rows["converged"]] if converged_only else rows
            by_size = rows.groupby("vehicles")[column]
            sizes = np.array(sorted(by_size.groups))
            if not len(sizes):
                continue
            line, = ax.plot(sizes, by_size.median().to_numpy(), marker="o", label=law)
            ax.fill_between(sizes, by_size.min().to_numpy(), by_size.max().to_numpy(), color=line.get_color(),
                            alpha=0.15)
        ax.set_xscale("log")
        ax.set_xlabel("vehicles")
        ax.set_ylabel(title)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Random connected swarms, kinematic circumcentre law (visibility 20 m)")
    return save_figure(fig, path)


COLUMNS = ("ok", "centre", "constraint", "vehicles", "converged", "rounds", "links_lost", "stayed_connected",
           "min_separation_m", "hold_events")
"""The columns of a study table (a ``quad-drake sweep`` of :data:`SPEC`)."""


def write_figures(df, out: Path) -> str:
    """``<NAME>.png`` and ``<NAME>.md`` into ``out``; returns the table. A table without the
    study's :data:`COLUMNS` is a ``ValueError`` naming them."""
    missing = [c for c in COLUMNS if c not in df]
    if missing:
        raise ValueError(f"not a random-swarm study table: no column {', '.join(missing)}")
    plot_study(df, Path(out) / f"{NAME}.png")
    table = summary_table(df)
    (Path(out) / f"{NAME}.md").write_text(f"# Random swarm rendezvous\n\n{table}\n")
    return table


def write_study(out: Path, workers: int | None = None, quick: bool = False) -> dict:
    """Run the study and write ``<NAME>.parquet``, ``.png`` and ``.md`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    df = run_study(workers=workers, quick=quick)
    write_parquet_atomic(df, out / f"{NAME}.parquet")
    return {"runs": len(df), "converged": int(df["converged"].fillna(False).sum()),
            "failed": int((~df["ok"]).sum()), "table": write_figures(df, out)}
