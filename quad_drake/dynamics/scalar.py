"""Branches written once for every scalar type: floats, ``AutoDiffXd`` and symbolic ``Expression``.

The vehicle's equations are plain Python functions of their arguments, evaluated on floats by the
readable ``LeafSystem`` forms, on AutoDiffXd by Drake's linearisation and on symbolic variables to
build the compiled forms (:mod:`quad_drake.dynamics.compiled`). Arithmetic and NumPy's ufuncs
dispatch to each type on their own; only branches need care, because a symbolic comparison is a
``Formula``, not a bool. These helpers keep the float path a plain ``if``.
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Expression, Variable, if_then_else
from pydrake.symbolic import max as symbolic_max
from pydrake.symbolic import min as symbolic_min


def is_symbolic(value) -> bool:
    """Whether ``value`` is a Drake symbolic ``Expression`` or ``Variable``."""
    return isinstance(value, (Expression, Variable))


def positive(value):
    """``max(value, 0)``."""
    if is_symbolic(value):
        return symbolic_max(value, 0.0)
    return value if value > 0 else 0.0 * value


def clip(value, low: float, high: float):
    """``value`` limited to ``[low, high]``."""
    if is_symbolic(value):
        return symbolic_min(symbolic_max(value, low), high)
    return high + 0.0 * value if value > high else (low + 0.0 * value if value < low else value)


def maximum(value, low):
    """``max(value, low)`` for a bound ``low`` of any scalar type (a Context parameter)."""
    if is_symbolic(value) or is_symbolic(low):
        return symbolic_max(value, low)
    return value if value > low else low + 0.0 * value


def where_negative(value, if_negative, otherwise):
    """``if_negative`` where ``value < 0``, else ``otherwise``."""
    if is_symbolic(value):
        return if_then_else(value < 0.0, if_negative, otherwise)
    return if_negative if value < 0 else otherwise


def sqrt_positive(value):
    """``sqrt(value)`` for ``value > 0``, else 0 (with a zero derivative there)."""
    if is_symbolic(value):
        return if_then_else(value > 0.0, np.sqrt(symbolic_max(value, 0.0)), 0.0)
    return np.sqrt(value) if value > 0 else 0.0 * value


def outside(value, low: float, high: float):
    """1.0 if ``value`` lies outside ``[low, high]``, else 0.0."""
    if is_symbolic(value):  # two branches, not one `or`: Drake differentiates these (AutoDiff conversion)
        return if_then_else(value > high, 1.0, 0.0) + if_then_else(value < low, 1.0, 0.0)
    return 1.0 if (value > high or value < low) else 0.0
