"""Matplotlib figures of flights, plans and the stability envelope, saved as PNG (the CLI runs
matplotlib headless: Agg). Presentation only: every figure takes arrays, mappings or results of
the layers below, never an analysis object (the layer contract, docs/architecture.md)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from quad_drake.atomic import write_atomic


def save_figure(fig, path: Path) -> Path:
    """Save ``fig`` as PNG at ``path`` atomically and close it."""
    try:
        return write_atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight"))
    finally:
        plt.close(fig)


def _plot_state_rows(log, path: Path, rows, title: str) -> Path:
    """One panel per ``(state index, label, scale)``: flown solid, reference dashed."""
    t, x, ref = log.t, log["x"], log["x_ref"]
    fig, axes = plt.subplots(len(rows), 1, sharex=True, figsize=(7, 6))
    for ax, (i, label, scale) in zip(axes, rows):
        ax.plot(t, scale * x[:, i], label="flown")
        ax.plot(t, scale * ref[:, i], "--", label="reference")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best")
    axes[0].set_title(title)
    axes[-1].set_xlabel("time (s)")
    return save_figure(fig, path)


def plot_position(log, path: Path, title: str = "") -> Path:
    """North, east and altitude (−z, docs/conventions.md) against time, with the reference dashed."""
    rows = ((0, "north x (m)", 1.0), (1, "east y (m)", 1.0), (2, "altitude −z (m)", -1.0))
    return _plot_state_rows(log, path, rows, title or "Position")


def plot_attitude(log, path: Path, title: str = "") -> Path:
    """Roll, pitch and yaw (deg) against time (control-model Euler set, eq. 2.21)."""
    deg = np.degrees(1.0)
    rows = ((6, "roll φ (deg)", deg), (7, "pitch θ (deg)", deg), (8, "yaw ψ (deg)", deg))
    return _plot_state_rows(log, path, rows, title or "Attitude")


def plot_inputs(log, path: Path, limits=None, title: str = "") -> Path:
    """Control inputs u1–u4 (eq. 2.26) with their limits (eq. 2.72–2.75)."""
    t, u = log.t, log["u"]
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(7, 7))
    labels = ("u1 thrust/mass (m/s²)", "u2 φ̈ (rad/s²)", "u3 θ̈ (rad/s²)", "u4 ψ̈ (rad/s²)")
    for i, (ax, label) in enumerate(zip(axes, labels)):
        ax.plot(t, u[:, i])
        if limits is not None:
            lo, hi = (limits.u1_min, limits.u1_max) if i == 0 else (-limits.angular_accel_max, limits.angular_accel_max)
            ax.axhline(lo, color="r", lw=0.8, ls=":")
            ax.axhline(hi, color="r", lw=0.8, ls=":")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title or "Control inputs")
    axes[-1].set_xlabel("time (s)")
    return save_figure(fig, path)


def plot_voltages(log, path: Path, max_voltage: float, title: str = "") -> Path:
    """The four rotor voltages (V) from the mixer, with the saturation limit."""
    t, v = log.t, log["voltages"]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for i in range(4):
        ax.plot(t, v[:, i], label=f"rotor {i + 1}")
    ax.axhline(max_voltage, color="r", lw=0.8, ls=":", label="limit")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("voltage (V)")
    ax.set_title(title or "Rotor voltages")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    return save_figure(fig, path)


def plot_sensors(log, path: Path, title: str = "") -> Path:
    """Chapter 7's measurements: gyro rates, accelerometer and ultrasonic altitude."""
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    for name, ax, label, scale in (("gyro", axes[0], "gyro (deg/s)", np.degrees(1.0)), ("accel", axes[1], "accel (m/s²)", 1.0)):
        ts = log.sample_times.get(name, log.t)
        for i, axis in enumerate("xyz"):
            ax.step(ts, scale * log[name][:, i], where="post", label=axis)
        ax.set_ylabel(label)
        ax.legend(loc="best", fontsize=8)
        ax.grid(True, alpha=0.3)
    ts = log.sample_times.get("altitude", log.t)
    valid = log["altitude_valid"][:, 0] > 0.5
    axes[2].step(ts, log["altitude"][:, 0], where="post", label="ultrasonic")
    axes[2].plot(log.t, -log["x"][:, 2], "--", label="true altitude")
    if not valid.all():
        axes[2].plot(ts[~valid], log["altitude"][~valid, 0], "rx", ms=3, label="invalid")
    axes[2].set_ylabel("altitude (m)")
    axes[2].legend(loc="best", fontsize=8)
    axes[2].grid(True, alpha=0.3)
    axes[0].set_title(title or "Sensors (chapter 7)")
    axes[-1].set_xlabel("time (s)")
    return save_figure(fig, path)


def _draw_obstacle(ax, obstacle):
    """Draw a planning obstacle in 3-D (north, east, altitude = −z)."""
    kind = type(obstacle).__name__
    if kind == "SphereObstacle":
        u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
        c, r = obstacle.centre, obstacle.radius
        ax.plot_wireframe(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                          -(c[2] + r * np.cos(v)), color="grey", lw=0.4)
    elif kind == "BuildingObstacle":
        (x0, y0), (ax_, ay) = obstacle.centre, obstacle.half_width
        for z in (0.0, -4.0):
            xs = [x0 - ax_, x0 + ax_, x0 + ax_, x0 - ax_, x0 - ax_]
            ys = [y0 - ay, y0 - ay, y0 + ay, y0 + ay, y0 - ay]
            ax.plot(xs, ys, [-z] * 5, color="grey", lw=0.8)
    elif kind == "MineshaftObstacle":
        theta = np.linspace(0, 2 * np.pi, 40)
        top, r = obstacle.top, obstacle.radius
        for depth in (0.0, obstacle.depth):
            ax.plot(top[0] + r * np.cos(theta), top[1] + r * np.sin(theta), np.full(40, -(top[2] + depth)),
                    color="grey", lw=0.8)


def plot_plan_3d(t, x, obstacles, goal, path: Path, title: str = "", reference=None) -> Path:
    """3-D path (Fig. 3.12–3.14, 4.10–4.13) with obstacles and the goal; altitude is −z.
    With ``reference``, ``x`` is a flown path and the reference is drawn dashed."""
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    if reference is not None:
        ax.plot(reference[:, 0], reference[:, 1], -reference[:, 2], "--", lw=1.2, label="reference")
    ax.plot(x[:, 0], x[:, 1], -x[:, 2], lw=2, label="plan" if reference is None else "flown")
    ax.scatter([x[0, 0]], [x[0, 1]], [-x[0, 2]], color="g", label="start")
    ax.scatter([goal[0]], [goal[1]], [-goal[2]], color="r", marker="x", label="goal")
    for obstacle in obstacles:
        _draw_obstacle(ax, obstacle)
    ax.set_xlabel("north x (m)")
    ax.set_ylabel("east y (m)")
    ax.set_zlabel("altitude −z (m)")
    limits = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    ax.set_box_aspect(np.maximum(limits[:, 1] - limits[:, 0], 1.0))  # equal metres on every axis
    ax.set_title(title or "Planned path")
    ax.legend(loc="upper left", fontsize=8)
    return save_figure(fig, path)


def plot_plan_states(t, x, u, limits, path: Path, title: str = "") -> Path:
    """Position, speed, attitude and inputs of a plan against their limits (section 3.4)."""
    fig, axes = plt.subplots(4, 2, sharex=True, figsize=(10, 9))
    for i, label, sign in ((0, "north x", 1), (1, "east y", 1), (2, "altitude −z", -1)):
        axes[0, 0].plot(t, sign * x[:, i], label=label)
    axes[0, 0].set_ylabel("position (m)")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].plot(t, np.linalg.norm(x[:, 3:6], axis=1))
    axes[1, 0].axhline(limits.speed_max, color="r", ls=":", lw=0.8)
    axes[1, 0].set_ylabel("speed (m/s)")
    for i, label in ((6, "roll φ"), (7, "pitch θ"), (8, "yaw ψ")):
        axes[2, 0].plot(t, np.degrees(x[:, i]), label=label)
    axes[2, 0].set_ylabel("attitude (deg)")
    axes[2, 0].legend(fontsize=8)
    for i, label in ((9, "φ̇"), (10, "θ̇"), (11, "ψ̇")):
        axes[3, 0].plot(t, np.degrees(x[:, i]), label=label)
    axes[3, 0].set_ylabel("rates (deg/s)")
    axes[3, 0].legend(fontsize=8)
    labels = ("u1 (m/s²)", "u2 φ̈ (rad/s²)", "u3 θ̈ (rad/s²)", "u4 ψ̈ (rad/s²)")
    for i, label in enumerate(labels):
        ax = axes[i, 1]
        ax.plot(t, u[:, i])
        lo, hi = (limits.u1_min, limits.u1_max) if i == 0 else (-limits.angular_accel_max, limits.angular_accel_max)
        ax.axhline(lo, color="r", ls=":", lw=0.8)
        ax.axhline(hi, color="r", ls=":", lw=0.8)
        ax.set_ylabel(label)
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    axes[-1, 1].set_xlabel("time (s)")
    fig.suptitle(title or "Plan: states and inputs against their limits")
    return save_figure(fig, path)


def plot_speed_profile(t, speed, t_ref, speed_ref, path: Path, title: str = "") -> Path:
    """Flown speed |v| against the reference's (Fig. 5.18, 5.20(d), 5.22), reference dashed."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, speed, label="flown")
    ax.plot(t_ref, speed_ref, "--", label="reference")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("speed |v| (m/s)")
    ax.set_title(title or "Speed profile")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    return save_figure(fig, path)


def plot_plan_speed(reference, limits, path: Path, title: str = "") -> Path:
    """Speed |v| against time with the speed limit, and the virtual argument s = τ/τ_f with the
    speed factor λ = dτ/dt (eq. 5.15), of a direct-method plan."""
    t = np.linspace(0.0, reference.duration, 501)
    s = reference.virtual(t)
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    top.plot(t, reference.speed(t), label="|v| (plan)")
    top.axhline(limits.speed_max, color="k", ls=":", lw=1, label="speed limit")
    top.set_ylabel("speed (m/s)")
    top.legend(loc="best")
    top.set_title(title)
    bottom.plot(t, s, label="s = τ/τ_f")
    bottom.plot(t, reference.plan.lam(s, 0)[0] * reference.plan.tau_f, label="λ = dτ/dt")
    bottom.set_xlabel("time (s)")
    bottom.legend(loc="best")
    return save_figure(fig, path)


def _draw_obstacle_2d(ax, obstacle, top: bool):
    """A planning obstacle in the top view (north, east) or the side view (north, altitude)."""
    kind = type(obstacle).__name__
    style = dict(fill=False, color="grey", lw=1.0)
    if kind == "SphereObstacle":
        c, r = obstacle.centre, obstacle.radius
        ax.add_patch(plt.Circle((c[0], c[1] if top else -c[2]), r, **style))
    elif kind == "BuildingObstacle" and top:
        (x0, y0), (a, b) = obstacle.centre, obstacle.half_width
        ax.add_patch(plt.Rectangle((x0 - a, y0 - b), 2 * a, 2 * b, **style))
    elif kind == "BuildingObstacle":
        (x0, _), (a, _) = obstacle.centre, obstacle.half_width
        ax.axvspan(x0 - a, x0 + a, color="grey", alpha=0.15)
    elif kind == "MineshaftObstacle":
        top_, r = obstacle.top, obstacle.radius
        if top:
            ax.add_patch(plt.Circle((top_[0], top_[1]), r, **style))
        else:
            ground = -top_[2]
            ax.plot([top_[0] - r, top_[0] - r, top_[0] + r, top_[0] + r],
                    [ground, ground - obstacle.depth, ground - obstacle.depth, ground], color="grey", lw=1.0)


def plot_replans(t, x, references, events, obstacles, goals, path: Path, title: str = "") -> Path:
    """Fig. 4.18–4.22, 5.23–5.24: top and side views of the flown path, every reference (the
    part flown solid, the part abandoned at a re-plan dotted) and each event where it happened.

    ``references``: ``(label, t_ref, x_ref, active_from_s, active_until_s)``; ``events``:
    ``(t_s, label)``; ``goals``: the goal positions in order (a moved target: several)."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 8))
    for ax, top in zip(axes, (True, False)):
        vertical = (lambda s: s[:, 1]) if top else (lambda s: -s[:, 2])
        for k, (label, t_ref, x_ref, start, end) in enumerate(references):
            colour = f"C{(k + 1) % 10}"
            flown = (t_ref >= start - 1e-9) & (t_ref <= end + 1e-9)
            ax.plot(x_ref[flown, 0], vertical(x_ref[flown]), "-", color=colour, lw=1.2, label=label)
            ax.plot(x_ref[t_ref >= end, 0], vertical(x_ref[t_ref >= end]), ":", color=colour, lw=1.0)
        ax.plot(x[:, 0], vertical(x), color="k", lw=1.8, label="flown")
        for t_event, label in events:
            k = min(int(np.searchsorted(t, t_event)), len(t) - 1)
            ax.plot(x[k, 0], vertical(x[k:k + 1])[0], "*", color="m", ms=12)
            ax.annotate(f"{label} ({t_event:g} s)", (x[k, 0], vertical(x[k:k + 1])[0]), fontsize=7,
                        xytext=(4, 6), textcoords="offset points")
        for goal in goals:
            g = np.asarray(goal, dtype=float)[None, :]
            ax.plot(g[0, 0], vertical(g)[0], "rx", ms=9)
        for obstacle in obstacles:
            _draw_obstacle_2d(ax, obstacle, top)
        ax.set_xlabel("north x (m)")
        ax.set_ylabel("east y (m)" if top else "altitude −z (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    axes[0].set_title(title or "References and re-plans")
    return save_figure(fig, path)


LABELLED_VEHICLES = 12
"""Rendezvous figures name each vehicle (v1, v2, ...) up to this many; beyond, colour only."""


def _vehicle_colours(n: int):
    """One colour per vehicle: the ten-colour cycle, or a continuous map for more vehicles."""
    return [f"C{k}" for k in range(n)] if n <= 10 else plt.cm.viridis(np.linspace(0.0, 1.0, n))


def plot_rendezvous_3d(positions, step_positions, path: Path, title: str = "", hovers=()) -> Path:
    """Fig. 6.8, 6.10, 6.14–6.15: each vehicle's path (``positions`` (K, N, 3); a kinematic run
    passes its steps, drawn as straight segments), a dot at each step (``step_positions``
    (S + 1, N, 3)), start ○ and end ■ labelled v1 … vN (up to :data:`LABELLED_VEHICLES`), and
    ``hovers`` ``(vehicle, position (3,))`` as ×. Earth axes: altitude is −z."""
    p, steps = np.asarray(positions, dtype=float), np.asarray(step_positions, dtype=float)
    n = p.shape[1]
    small = n <= LABELLED_VEHICLES
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for k, colour in enumerate(_vehicle_colours(n)):
        ax.plot(p[:, k, 0], p[:, k, 1], -p[:, k, 2], color=colour, lw=1.5 if small else 0.6)
        ax.scatter(steps[1:-1, k, 0], steps[1:-1, k, 1], -steps[1:-1, k, 2], color=colour, s=10 if small else 2)
        ax.scatter(*steps[0, k, :2], -steps[0, k, 2], edgecolors=[colour], facecolors="none", marker="o",
                   s=40 if small else 6)
        ax.scatter(*steps[-1, k, :2], -steps[-1, k, 2], color=colour, marker="s", s=30 if small else 4)
        if small:
            ax.text(*steps[0, k, :2], -steps[0, k, 2], f" v{k + 1}", color=colour, fontsize=8)
            ax.text(*steps[-1, k, :2], -steps[-1, k, 2], f" v{k + 1}", color=colour, fontsize=7, alpha=0.8)
    for k, at in hovers:
        ax.scatter(at[0], at[1], -at[2], color="m", marker="x", s=40)
    handles = [plt.Line2D([], [], color="k", marker=m, ls="", mfc=f, label=text) for m, f, text in
               (("o", "none", "start"), (".", "k", "each step"), ("s", "k", "end"))]
    if len(hovers):
        handles.append(plt.Line2D([], [], color="m", marker="x", ls="", label="hover (direct consequence)"))
    ax.legend(handles=handles, loc="upper left", fontsize=8)
    ax.set_xlabel("north x (m)")
    ax.set_ylabel("east y (m)")
    ax.set_zlabel("altitude −z (m)")
    limits = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    ax.set_box_aspect(np.maximum(limits[:, 1] - limits[:, 0], 1.0))  # equal metres on every axis
    ax.set_title(title or f"Rendezvous of {n} vehicles")
    return save_figure(fig, path)


def plot_total_distance(times, d_t, step_times, floor_m: float, path: Path, title: str = "") -> Path:
    """Fig. 6.9, 6.12, 6.16: D_t (eq. 6.3) against time, each step's start marked, and the
    theoretical minimum ``floor_m`` (section 6.5.1: n (n − 1) d for n vehicles d apart)."""
    t, d_t, steps = (np.asarray(a, dtype=float) for a in (times, d_t, step_times))
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, d_t, lw=1.5, label="D_t")
    ax.plot(steps, np.interp(steps, t, d_t), "o", ms=4, color="C0")
    for s in steps:
        ax.axvline(s, color="grey", lw=0.6, ls=":")
    ax.axhline(floor_m, color="r", lw=1.0, ls="--", label=f"theoretical minimum {floor_m:g} m")
    ax.set_xlabel("time (s); dotted: step times")
    ax.set_ylabel("total distance D_t (m)")
    ax.set_ylim(bottom=0.0)
    ax.set_title(title or "Total distance between vehicles")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    return save_figure(fig, path)


# --------------------------------------------------------------------------------------------
# Stability envelope, Fig. 4.5–4.6 (section 4.2.2)
# --------------------------------------------------------------------------------------------


def _disk_xy(r):
    a = np.linspace(0, 2 * math.pi, 361)
    return np.degrees(r * np.cos(a)), np.degrees(r * np.sin(a))


_RUN_STYLE = {
    "recovered": ("o", "tab:green", "recovered"),
    "returning": ("^", "tab:orange", "still returning"),
    "failed": ("x", "tab:red", "not recovered / diverged"),
}


def _contour_panel(ax, theta, phi, abscissa, r_s, rings=None):
    th, ph = np.degrees(theta), np.degrees(phi)
    stable = abscissa["worst"] < 0.0
    ax.contourf(th, ph, stable.T.astype(float), levels=[0.5, 1.5], colors=["#cde7cd"])
    styles = {"worst": ("k", "-"), "hover": ("tab:blue", "--")}
    for name, (colour, ls) in styles.items():
        ax.contour(th, ph, abscissa[name].T, levels=[0.0], colors=colour, linestyles=ls, linewidths=1.2)
        r = r_s[name]
        ax.plot(*_disk_xy(r), color="tab:red" if name == "worst" else "tab:orange", ls=ls,
                label=f"$S_c$ ({name}): $r_s$ = {math.degrees(r):.1f}°")  # fmt: skip
    ax.plot([], [], "k-", label="boundary of S (all u1)")
    ax.plot([], [], color="tab:blue", ls="--", label="boundary at u1 = g")
    if rings:
        for ring in rings:
            for run in ring["runs_detail"]:
                key = "recovered" if run["recovered"] else "returning" if run.get("returning") else "failed"
                marker, colour, _ = _RUN_STYLE[key]
                ax.plot(run["theta0_deg"], run["phi0_deg"], marker, color=colour, ms=4, mew=1.2)
        for marker, colour, label in _RUN_STYLE.values():
            ax.plot([], [], marker, color=colour, ms=4, label=f"nonlinear: {label}")
    ax.set_aspect("equal")
    ax.set_xlabel("pitch θ (deg)")
    ax.set_ylabel("roll φ (deg)")
    ax.legend(loc="lower left", fontsize=7, framealpha=0.85)


def plot_envelope(path, weights: str, theta, phi, abscissa, r_s, rings=None) -> Path:
    """One PNG: Fig. 4.5 (worst-case spectral abscissa over θ, φ as a heat map) and Fig. 4.6
    (the stable set's contour with the fitted disk r_s, both readings).

    ``theta``, ``phi``: the grid (rad); ``abscissa``: reading (``"worst"``, eq. 4.12, and
    ``"hover"``) → spectral abscissa of ``A − B K`` (1/s), ``[i, j]`` at ``theta[i]``, ``phi[j]``;
    ``r_s``: reading → disk radius (rad, eq. 4.13). With ``rings`` (the ring check's rows as JSON:
    ``radius_deg``, ``runs``, ... and ``runs_detail`` with each run's ``theta0_deg``,
    ``phi0_deg``, ``recovered``, ``returning``) the initial attitudes flown are marked on the
    contour. ``EnvelopeResult.plot_data()`` gives the arguments after ``path``."""
    from matplotlib.colors import TwoSlopeNorm

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    th, ph = np.degrees(theta), np.degrees(phi)
    a = abscissa["worst"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5.2))
    vmin, vmax = float(a.min()), float(a.max())
    norm = TwoSlopeNorm(vcenter=0.0, vmin=min(vmin, -1e-12), vmax=max(vmax, 1e-12))
    mesh = ax1.pcolormesh(th, ph, a.T, shading="auto", cmap="RdBu_r", norm=norm)
    ax1.contour(th, ph, a.T, levels=[0.0], colors="k", linewidths=1.0)
    ticks = np.unique(np.concatenate([np.linspace(norm.vmin, 0.0, 4), np.linspace(0.0, norm.vmax, 5)]))
    bar = fig.colorbar(mesh, ax=ax1, ticks=ticks, label="spectral abscissa α(A − BK) (1/s), worst over u1")
    bar.ax.set_yticklabels([f"{t:.2g}" for t in ticks])
    ax1.set_aspect("equal")
    ax1.set_xlabel("pitch θ (deg)")
    ax1.set_ylabel("roll φ (deg)")
    ax1.set_title(f"Fig. 4.5: stability surface ({weights} weights)")
    _contour_panel(ax2, theta, phi, abscissa, r_s, rings)
    ax2.set_title("Fig. 4.6: stability region S and disk $S_c$")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_nonlinear(path, weights: str, theta, phi, abscissa, r_s, rings) -> Path:
    """One PNG: the stable set with the nonlinear initial attitudes marked, and the recovery
    fraction per ring against radius with both r_s (arguments as :func:`plot_envelope`'s;
    ``rings`` also give ``recovery_fraction``, ``returning``, ``diverged``, ``flights``,
    ``stopped_early``, ``flown_s``, ``model``, ``delay_s`` and ``duration_s``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5.2))
    _contour_panel(ax1, theta, phi, abscissa, r_s, rings)
    ax1.set_title(f"Nonlinear recovery from tilted attitudes ({weights} weights)")
    radii = [ring["radius_deg"] for ring in rings]
    ax2.plot(radii, [ring["recovery_fraction"] for ring in rings], "o-", label="recovered")
    ax2.plot(radii, [ring["returning"] / ring["runs"] for ring in rings], "^-.", label="still returning")
    ax2.plot(radii, [ring["diverged"] / ring["runs"] for ring in rings], "s--", label="diverged")
    for name, colour in (("worst", "tab:red"), ("hover", "tab:orange")):
        ax2.axvline(math.degrees(r_s[name]), color=colour, ls=":", label=f"r_s ({name})")
    ax2.set_ylim(-0.05, 1.05)
    ax2.set_xlabel("initial tilt radius √(θ0² + φ0²) (deg)")
    ax2.set_ylabel("fraction of directions")
    if rings:
        r0 = rings[0]
        ax2.set_title(f"{r0['model']} model, delay {r0['delay_s']} s, {r0['duration_s']:g} s flights")
        runs = sum(ring["runs"] for ring in rings)
        flights = sum(ring["flights"] for ring in rings)
        stopped = sum(ring["stopped_early"] for ring in rings)
        mean = sum(ring["flown_s"] for ring in rings) / flights
        fig.suptitle(f"Checks: linear and nonlinear. Nonlinear check: {runs} runs, {flights} flights (mirror images "
                     f"share one),\n{stopped} stopped early once the verdict was clear (recovered, returning or "
                     f"diverged); mean {mean:.0f} s flown of {r0['duration_s']:g} s", fontsize=10)
    ax2.legend(loc="best", fontsize=8)
    ax2.grid(True, alpha=0.3)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return save_figure(fig, path)


def plot_latency_margin(path: Path, curves: dict, margins: dict, period_s: float) -> Path:
    """The sampled hover loop's spectral radius against the measurement delay, one curve per
    ``label: (delays, radii)``, each margin (``label: seconds``) marked."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, (delays, radii) in curves.items():
        line, = ax.plot(delays, radii, label=label)
        if margins.get(label) is not None:
            ax.axvline(margins[label], color=line.get_color(), ls=":", lw=1)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("measurement-to-control delay (s): of the true state, or of the estimate")
    ax.set_ylabel("spectral radius of the sampled loop")
    ax.set_title(f"LQR hover loop: latency margin (T = {period_s:g} s; dotted: the margins)")
    ax.legend()
    return save_figure(fig, path)


def plot_ground_effect(path: Path, heights, thrusts, curve_heights, curve_thrusts, clamp_m: float) -> Path:
    """Fig. 7.3 at hover: the commanded thrust over ``m g`` against the settled rotor height
    (points, flights) and the closed form (line); the clamp height dotted."""
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(curve_heights, curve_thrusts, color="C0", label="1 - (R/4h)^2 (Cheeseman-Bennett, clamped)")
    ax.plot(heights, thrusts, "o", color="C1", label="LQR hover flights, full model")
    ax.axvline(clamp_m, color="k", ls=":", lw=1)
    ax.set_xlabel("rotor height above the ground (m)")
    ax.set_ylabel("normalised thrust (thrust / m g)")
    ax.set_title("Ground effect at hover (after Fig. 7.3)")
    ax.legend(loc="lower right")
    return save_figure(fig, path)
