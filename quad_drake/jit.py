"""Compiled kernels: numba for the scalar loops of the hot evaluations (issue 21, docs/decisions.md).

A kernel is a plain Python function over arrays, written in scalar arithmetic (one pass over
the points); :func:`compiled` gives it back compiled by numba on its first call, in each process,
with numpy's error model (a division by zero gives inf, as in numpy, instead of raising). The
machine code is cached in the user's cache folder (``$XDG_CACHE_HOME`` or ``~/.cache``, then
``quad_drake/numba``; ``NUMBA_CACHE_DIR`` when set), never beside the installed package, so a
process after the first loads it instead of compiling. The plain function stays callable as it
is, e.g. on arrays of Drake AutoDiffXd scalars.
"""

from __future__ import annotations

import os
from functools import cache


def _cache_dir() -> str:
    """Where the compiled kernels are kept (``NUMBA_CACHE_DIR`` takes precedence)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "quad_drake", "numba")


def compiled(kernel):
    """``kernel`` compiled on its first call (the compiled function is kept per process)."""

    @cache
    def build():
        import numba
        from numba.core import config

        own = config.CACHE_DIR  # the cache folder is chosen when the dispatcher is made
        config.CACHE_DIR = own or _cache_dir()
        try:
            return numba.njit(cache=True, error_model="numpy")(kernel)
        finally:
            config.CACHE_DIR = own

    def call(*args):
        return build()(*args)

    call.__doc__, call.__name__ = kernel.__doc__, kernel.__name__
    return call
