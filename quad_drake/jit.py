"""Compiled kernels: numba for the scalar loops of the hot evaluations (issue 21, docs/decisions.md).

A kernel is a plain Python function over arrays, written in scalar arithmetic (one pass over
the points); :func:`compiled` gives it back compiled by numba on its first call, in each process
(cached on disk beside the source, so a process after the first loads it in ~0.1 s), with
numpy's error model (a division by zero gives inf, as in numpy, instead of raising). The plain
function stays callable as it is, e.g. on arrays of Drake AutoDiffXd scalars.
"""

from __future__ import annotations

from functools import cache


def compiled(kernel):
    """``kernel`` compiled on its first call (the compiled function is kept per process)."""

    @cache
    def build():
        import numba

        return numba.njit(cache=True, error_model="numpy")(kernel)

    def call(*args):
        return build()(*args)

    call.__doc__, call.__name__ = kernel.__doc__, kernel.__name__
    return call
