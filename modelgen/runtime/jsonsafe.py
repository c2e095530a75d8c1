"""A copy of a result that standard JSON can hold (``json.dumps(..., allow_nan=False)``)."""

from __future__ import annotations

import math

import numpy as np


def json_safe(obj):
    """JSON-safe copy: NaN/inf -> None, numpy scalars and arrays -> Python numbers and lists,
    tuples -> lists, keys -> text, anything else (paths, ...) -> its text."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if obj is None or isinstance(obj, (str, int)):
        return obj
    return str(obj)
