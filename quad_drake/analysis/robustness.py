"""Section 4.2.4's robustness studies, each a packaged sweep spec (``quad_drake/data/sweeps/``) with a plot and a table.

* ``wind_x``: steady wind along ±x (Fig. 4.14) — the largest recoverable wind;
* ``gusts``: gust variance 0.01 and 0.1 (m/s)² on every axis over 20 seeds (Fig. 4.14);
* ``initial_errors``: starts away from the plan in position, velocity and roll (Fig. 4.15);
* ``mass``: true mass 0.40–0.50 kg against the 0.444 kg model (Fig. 4.16).

All fly mission ii-b on the full model under LQR through :func:`quad_drake.analysis.sweep_flight.sweep_flight`.
A run *recovers* when it ends in the goal box without touching the obstacle.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quad_drake.analysis.sweep import run_sweep, write_parquet_atomic
from quad_drake.analysis.sweep_spec import design, packaged_spec
from quad_drake.plots import plt, save_figure

STUDIES = {
    "wind_x": ("wind_x", "steady wind along x (m/s)"),
    "gusts": ("gust_variance", "gust variance ((m/s)²)"),
    "initial_errors": ("dx", "initial north error (m)"),
    "mass": ("mass_kg", "true mass (kg)"),
}
"""Study name → (the swept parameter plotted on the x axis, its label)."""


def recovered(df) -> np.ndarray:
    """Runs that ended in the goal box without touching the obstacle (and did not fail)."""
    return (df["ok"] & (df["reached_goal"] == True) & (df["collided"] == False)).to_numpy()  # noqa: E712


def run_study(name: str, workers: int | None = None, quick: bool = False, backend: str = "process"):
    """The study's table (one row per flight); ``quick`` flies every fourth design point."""
    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; known: {', '.join(STUDIES)}")
    runs = design(packaged_spec(name))
    if quick:
        runs = runs[::4]
    df = run_sweep(runs, workers=workers, progress=True, backend=backend)
    df["recovered"] = recovered(df)
    return df


def largest_recoverable_wind(df) -> dict:
    """Largest |wind| along +x and −x such that every smaller wind on that side recovered."""
    out = {}
    for side, sign in (("+x", 1.0), ("-x", -1.0)):
        rows = df[np.sign(df["wind_x"]) * sign >= 0].copy()
        rows["speed"] = rows["wind_x"].abs()
        rows = rows.sort_values("speed")
        good = rows["recovered"].to_numpy()
        first_bad = int(np.argmin(good)) if not good.all() else len(good)
        out[side] = float(rows["speed"].iloc[first_bad - 1]) if first_bad > 0 else None
    return out


def summary_table(name: str, df) -> str:
    """A markdown table of the study: per swept value, recovery and error statistics."""
    column, label = STUDIES[name]
    lines = [f"| {label} | runs | recovered | final error (m, median) | max tracking error (m, max) | min clearance (m) |",
             "|---|---|---|---|---|---|"]
    key = df[column].round(3) if name != "initial_errors" else (df["dx"].abs() > 0.5).map({True: "|dx| > 0.5", False: "|dx| ≤ 0.5"})
    for value, group in df.groupby(key, sort=True):
        lines.append(f"| {value} | {len(group)} | {int(group['recovered'].sum())} | "
                     f"{group['final_position_error_m'].median():.3f} | {group['max_tracking_error_m'].max():.3f} | "
                     f"{group['min_clearance_m'].min():.3f} |")
    if name == "wind_x":
        wind = largest_recoverable_wind(df)
        lines.append(f"\nLargest recoverable steady wind: {wind['+x']} m/s along +x, {wind['-x']} m/s along −x "
                     "(thesis: 2 m/s).")
    return "\n".join(lines)


def plot_study(name: str, df, path: Path) -> Path:
    """Recovery and errors against the swept parameter."""
    column, label = STUDIES[name]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), layout="constrained")
    ok = df["recovered"].to_numpy()
    for ax, metric, title in zip(axes, ("final_position_error_m", "max_tracking_error_m", "min_clearance_m"),
                                 ("final position error (m)", "max tracking error (m)", "min clearance (m)")):
        x = df[column].to_numpy(dtype=float)
        y = df[metric].to_numpy(dtype=float)
        ax.scatter(x[ok], y[ok], s=14, label="recovered")
        ax.scatter(x[~ok], y[~ok], s=14, marker="x", color="r", label="not recovered")
        ax.set_xlabel(label)
        ax.set_ylabel(title)
        ax.grid(True, alpha=0.3)
    axes[2].axhline(0.0, color="k", lw=0.8)
    axes[0].axhline(0.25 * np.sqrt(3), color="grey", ls=":", lw=0.8)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Robustness study '{name}' (mission ii-b, full model, LQR)")
    return save_figure(fig, path)


def write_study(name: str, out: Path, workers: int | None = None, quick: bool = False) -> dict:
    """Run a study and write ``<name>.parquet``, ``<name>.png`` and ``<name>.md`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    df = run_study(name, workers=workers, quick=quick)
    write_parquet_atomic(df, out / f"{name}.parquet")
    plot_study(name, df, out / f"{name}.png")
    table = summary_table(name, df)
    (out / f"{name}.md").write_text(f"# Robustness study: {name}\n\n{table}\n")
    return {"runs": len(df), "recovered": int(df["recovered"].sum()), "failed": int((~df["ok"]).sum()),
            "table": table}
