"""Sweep targets for tests/test_sweep.py, imported by the sweep workers as
``"sweep_functions:demo_function"`` (the tests put this directory on the workers' PYTHONPATH)."""

from __future__ import annotations

import os
import signal
import time

import numpy as np


def demo_function(x: float = 0.0, y: float = 0.0, seed: int = 0, fail_if: float | None = None,
                  sleep_s: float = 0.0, crash_if: float | None = None,
                  crash_marker: str | None = None) -> dict:
    """Cheap deterministic sweep target.

    Returns ``f = x**2 + y**2``, ``noisy = f + 0.1 * N(0, 1)`` drawn from ``default_rng(seed)``
    and ``positive = x > 0``. After sleeping ``sleep_s`` seconds it raises ``ValueError`` when
    ``x == fail_if``, and kills its own process (SIGKILL, as the kernel's out-of-memory killer or a
    user would) when ``x == crash_if`` — every time, or only the first time if ``crash_marker``
    names a file (created atomically on the crash; later calls see it and return normally).
    """
    noise = float(np.random.default_rng(int(seed)).normal())
    if sleep_s:
        time.sleep(float(sleep_s))
    if fail_if is not None and x == fail_if:
        raise ValueError(f"demo failure at x={x}")
    if crash_if is not None and x == crash_if:
        crash = True
        if crash_marker is not None:
            try:
                os.close(os.open(crash_marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            except FileExistsError:
                crash = False
        if crash:
            os.kill(os.getpid(), signal.SIGKILL)
    f = float(x) ** 2 + float(y) ** 2
    return {"f": f, "noisy": f + 0.1 * noise, "positive": bool(x > 0)}
