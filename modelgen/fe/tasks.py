"""Picklable executor tasks for matrix models (full solves spread over processes or Dask).

A task carries the model file's path and its own parameter columns; the worker loads the
model once per process (matrices read once) and returns plain results.
"""

from __future__ import annotations

_MODELS: dict = {}


def model_at(path: str):
    """The matrix model at ``path``, loaded once per process."""
    if path not in _MODELS:
        from ..model import load_model

        _MODELS[path] = load_model(path)
    return _MODELS[path]


def solve_chunk(task):
    """``(model path, P (n_params, m), region, CEAOptions, vectors)`` -> list of m CEAResult."""
    path, P, region, options, vectors = task
    from .evaluator import SparseEvaluator

    evaluator = SparseEvaluator(model_at(path), options)
    return evaluator._solve(P, region, vectors)
