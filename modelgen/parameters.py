"""Parameter sets as the evaluators take them: a mapping name -> scalar or 1-D array.

Every evaluator (reference, NumPy, C) accepts the same input and turns it into one
component-major float64 array of shape ``(n_parameters, N)`` with :func:`broadcast`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .errors import UserError


def broadcast(names: Sequence[str], defaults: Mapping[str, float], params: Mapping | None) -> np.ndarray:
    """Stack parameter values into a contiguous ``(len(names), N)`` float64 array.

    ``params`` maps a parameter name to a float or a 1-D array; names left out take their
    default. All arrays must share one length ``N`` (scalars broadcast to it; with only
    scalars ``N = 1``). An unknown name, a value that is not a real number (a string, a
    complex number), a 2-D array or a length mismatch raises
    :class:`UserError` naming the parameter.
    """
    params = {} if params is None else params
    if not isinstance(params, Mapping):
        raise UserError(f"parameters must be a mapping name -> value, got {type(params).__name__}")
    unknown = [name for name in params if name not in defaults]
    if unknown:
        raise UserError(
            f"unknown parameter {unknown[0]!r}; this model has: {', '.join(names)}", source="parameters"
        )
    n = None
    columns = []
    for name in names:
        given = params.get(name, defaults[name])
        try:
            value = np.asarray(given, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise UserError(f"parameter {name!r} must be a real number or a 1-D array of them "
                            f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})",
                            source="parameters") from None
        if value.ndim > 1:
            raise UserError(f"parameter {name!r} must be a scalar or 1-D array, got shape {value.shape}")
        if value.ndim == 1:
            if n is None:
                n = value.shape[0]
            elif value.shape[0] != n:
                raise UserError(
                    f"parameter {name!r} has length {value.shape[0]} but other parameters have length {n}"
                )
        columns.append(value)
    n = 1 if n is None else n
    out = np.empty((len(names), n), dtype=np.float64)
    for row, value in zip(out, columns):
        row[...] = value
    return out
