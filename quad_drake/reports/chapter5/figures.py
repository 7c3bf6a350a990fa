"""The chapter 5 report's figures, drawn from its planner runs (:class:`~quad_drake.reports.chapter5.studies.Run`:
a label, the result and the reference sampled as ``t, x, u``) and their rows. A run that did not
converge is drawn dotted and labelled so."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quad_drake.plots import plt, save_figure
from quad_drake.reports.chapter5.analytic import bang_bang_profile
from quad_drake.reports.chapter5.results import num


def _label(run, text: str) -> str:
    return text if run.result.success else f"{text} (NOT converged)"


def _style(run) -> dict:
    return {} if run.result.success else {"ls": ":", "alpha": 0.8}


def plot_min_time(path: Path, run, bb: dict, limits) -> Path:
    """Fig. 5.7–5.8: altitude and u1 of the minimum-time plan beside the bang-bang climb ``bb``."""
    t_end = max(run.result.t_final, bb["t_final_s"]) * 1.05
    tb = np.linspace(0.0, t_end, 600)
    hb, ub = bang_bang_profile(bb, tb)
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    axes[0].plot(run.t, -run.x[:, 2], label=_label(run, f"direct method, t_f = {run.result.t_final:.3f} s"), **_style(run))
    axes[0].plot(tb, hb, "--", label=f"bang-bang, t_f = {bb['t_final_s']:.3f} s")
    axes[0].set_ylabel("altitude −z (m)")
    axes[0].set_title("Minimum-time 5 m climb (Fig. 5.7–5.8)")
    axes[1].plot(run.t, run.u[:, 0], label="direct method", **_style(run))
    axes[1].step(tb, ub, "--", where="post", label="bang-bang")
    for v in (limits.u1_min, limits.u1_max):
        axes[1].axhline(v, color="r", ls=":", lw=0.8)
    axes[1].set_ylabel("u1 (m/s²)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    return save_figure(fig, path)


def plot_arrival(path: Path, runs, rows) -> Path:
    """Fig. 5.10–5.12: speed and u1 of the fixed-arrival plans."""
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for run, row in zip(runs, rows):
        if not run.sampled:
            continue
        text = _label(run, f"{row.key}: w = {row.w:g}, T = {row.arrival_s:g} s, t_f = {row.t_final_s:.2f} s")
        axes[0].plot(run.t, np.linalg.norm(run.x[:, 3:6], axis=1), label=text, **_style(run))
        axes[1].plot(run.t, run.u[:, 0], **_style(run))
    axes[0].set_ylabel("speed (m/s)")
    axes[0].set_title("Vertical 5 m climb, fixed arrival (Fig. 5.10–5.12)")
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_ylabel("u1 (m/s²)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return save_figure(fig, path)


def plot_w_sweep(out: Path, runs, rows, T: float, quick: bool) -> list[str]:
    """Fig. 5.13–5.16 of the sweep of w: profiles, max |u1| and t_f against w, the Pareto frontier."""
    figures = []
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    shown = runs if quick else runs[::2]
    for run in shown:
        if run.sampled:
            axes[0].plot(run.t, -run.x[:, 2], label=_label(run, run.label), **_style(run))
            axes[1].plot(run.t, run.u[:, 0], **_style(run))
    axes[0].set_ylabel("altitude −z (m)")
    axes[0].set_title(f"5 m climb, T = {T:g} s, varying w (Fig. 5.13)")
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_ylabel("u1 (m/s²)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    figures.append(save_figure(fig, out / "w_profiles.png").name)
    w = np.array([r.w for r in rows])
    ok = np.array([r.success for r in rows])
    umax = np.array([np.nan if r.max_abs_u1 is None else r.max_abs_u1 for r in rows])
    tf = np.array([r.t_final_s for r in rows], dtype=float)
    t_opt = np.array([r.eq549_optimum_s for r in rows], dtype=float)

    def scatter(ax, xs, ys):
        ax.plot(xs[ok], ys[ok], "o-", label="converged")
        if (~ok).any():
            ax.plot(xs[~ok], ys[~ok], "rx", ms=9, mew=2, label="NOT converged")

    for name, ys, ylabel, title in (("w_max_u1.png", umax, "max |u1| (m/s²)", "Fig. 5.14: max |u1| against w"),
                                     ("w_t_final.png", tf, "t_f (s)", "Fig. 5.15: t_f against w")):
        fig, ax = plt.subplots(figsize=(6, 4))
        scatter(ax, w, ys)
        if name == "w_t_final.png":
            ax.plot(w, t_opt, "k--", lw=0.8, label="eq. 5.49 optimum for the plan's L (no limits)")
        ax.set_xlabel("w")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        figures.append(save_figure(fig, out / name).name)
    fig, ax = plt.subplots(figsize=(6, 4))
    scatter(ax, tf, umax)
    for wi, ti, ui in zip(w, tf, umax):
        if np.isfinite(ti) and np.isfinite(ui):
            ax.annotate(f"{wi:g}", (ti, ui), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel("t_f (s)")
    ax.set_ylabel("max |u1| (m/s²)")
    ax.set_title("Fig. 5.16: Pareto frontier (labels: w)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    figures.append(save_figure(fig, out / "pareto.png").name)
    return figures


def _sphere_disc(ax, mission, plane: str):
    """The sphere's projection on the x-y or x-altitude plane (a disc of its radius)."""
    for obstacle in mission.obstacles:
        if hasattr(obstacle, "radius") and len(getattr(obstacle, "centre", ())) == 3:  # a sphere
            a = np.linspace(0.0, 2 * np.pi, 200)
            c, r = obstacle.centre, obstacle.radius
            v = c[1] if plane == "xy" else -c[2]
            ax.fill(c[0] + r * np.cos(a), v + r * np.sin(a), color="grey", alpha=0.35, lw=0)


def _plot_paths(ax_xy, ax_xz, runs, labels, mission, title: str):
    """Paths of ``runs`` projected on x-y and x-altitude, over the sphere's projection."""
    for ax, plane in ((ax_xy, "xy"), (ax_xz, "xz")):
        _sphere_disc(ax, mission, plane)
        for run, text in zip(runs, labels):
            if run.sampled:
                v = run.x[:, 1] if plane == "xy" else -run.x[:, 2]
                ax.plot(run.x[:, 0], v, label=_label(run, text), **_style(run))
        ax.set_aspect("equal")
        ax.set_xlabel("north x (m)")
        ax.set_ylabel("east y (m)" if plane == "xy" else "altitude −z (m)")
        ax.set_title(f"{title}: {'top view' if plane == 'xy' else 'side view'}", fontsize=9)


def plot_table_5_1(path: Path, runs: dict, rows: dict) -> Path:
    """Fig. 5.3: both Table 5.1 paths (top and side) and their u1 profiles."""
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    keys = list(runs)
    _plot_paths(axes[0], axes[1], [runs[k] for k in keys],
                [f"{runs[k].label}: t_f = {runs[k].result.t_final:.2f} s, L = {num(rows[k].path_length_m)} m" for k in keys],
                runs[keys[0]].mission, "(a) reference flight path (Fig. 5.3)")
    for run in runs.values():
        if run.sampled:
            axes[2].plot(run.t, run.u[:, 0], label=run.label, **_style(run))
    axes[2].set_xlabel("time (s)")
    axes[2].set_ylabel("u1 (m/s²)")
    axes[2].set_title("(b) control profile", fontsize=9)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    return save_figure(fig, path)


def plot_radial(path: Path, runs, rows) -> Path:
    """Fig. 5.21–5.22: the radial-speed and eq. 5.49 paths over the sphere and their speeds, T = 0
    (left) and T = 15 s (right)."""
    fig, axes = plt.subplots(3, 2, figsize=(12, 11))
    for col, T in enumerate((0.0, 15.0)):
        pair = [(run, row) for run, row in zip(runs, rows) if row.arrival_s == T]
        _plot_paths(axes[0, col], axes[1, col], [run for run, _ in pair],
                    [f"{run.label}: clearance {num(row.min_clearance_m)} m, t_f = {row.t_final_s:.2f} s"
                     for run, row in pair], runs[0].mission, f"w = 0.1, T = {T:g} s (Fig. 5.21)")
        for run, row in pair:
            if run.sampled:
                axes[2, col].plot(run.t, np.linalg.norm(run.x[:, 3:6], axis=1), label=_label(run, run.label), **_style(run))
        axes[2, col].set_xlabel("time (s)")
        axes[2, col].set_ylabel("speed (m/s)")
        axes[2, col].set_title(f"speed profile, T = {T:g} s (Fig. 5.22)", fontsize=9)
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=7)
    return save_figure(fig, path)


def plot_topology(out: Path, grids, speed_max: float) -> list[str]:
    """Fig. 5.4–5.6: cost, max node speed and min node clearance over each grid, singular points
    marked; the speed limit and zero clearance as red contours."""
    figures = []
    for key, title, fig_no, level in (("cost", "cost eq. 5.49 (w = 0, m/s)", "5.4", None),
                                      ("max_speed", "max node speed (m/s)", "5.5", speed_max),
                                      ("min_clearance", "min node clearance (m)", "5.6", 0.0)):
        fig, axes = plt.subplots(1, len(grids), figsize=(5 * len(grids), 4), layout="constrained")
        for ax, g in zip(np.atleast_1d(axes), grids):
            xa, yb = np.asarray(g.b.offsets), np.asarray(g.a.offsets)
            values = np.ma.masked_invalid(np.asarray(getattr(g, key), dtype=float))
            if values.count() >= 4:
                contour = ax.contourf(xa, yb, values, levels=25, cmap="viridis")
                fig.colorbar(contour, ax=ax)
                if level is not None and values.min() < level < values.max():
                    ax.contour(xa, yb, values, levels=[level], colors="r", linewidths=1.2)
            bad = np.argwhere(values.mask) if np.ma.is_masked(values) else np.empty((0, 2), int)
            if len(bad):
                ax.plot(xa[bad[:, 1]], yb[bad[:, 0]], "x", color="grey", ms=4, label="singular (masked)")
                ax.legend(loc="upper right", fontsize=7)
            ax.plot(0, 0, "r+", ms=10)
            ax.set_xlabel(f"Δ {g.b.name}")
            ax.set_ylabel(f"Δ {g.a.name}")
        fig.suptitle(f"Fig. {fig_no}: mission ii-b {title} around the optimum"
                     + ("" if level is None else f" (red: limit {level:g})"))
        figures.append(save_figure(fig, out / f"topology_{key}.png").name)
    return figures
