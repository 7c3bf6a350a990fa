"""Report results as JSON values: the one conversion both written reports use."""

from __future__ import annotations

import math

import numpy as np


def json_safe(value):
    """JSON-safe: numpy to Python, NaN/inf to None (recursively through dicts, lists, tuples)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    return value
