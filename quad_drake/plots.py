"""Matplotlib figures of a flight (Fig. 4.7–4.9 style): one PNG per signal group."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _save(fig, path: Path) -> Path:
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)
    return path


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
    return _save(fig, path)


def plot_position(log, path: Path, title: str = "") -> Path:
    """North, east and altitude (−z, SPEC §1) against time, with the reference dashed."""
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
    return _save(fig, path)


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
    return _save(fig, path)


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
    return _save(fig, path)
