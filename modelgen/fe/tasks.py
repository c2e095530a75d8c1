"""Picklable executor tasks for matrix models (full solves spread over processes or Dask).

A task carries the model file's path and its own parameter columns; the worker loads the
model once per process (matrices read once) and returns plain results.
"""

from __future__ import annotations

def model_at(path: str):
    """The matrix model at ``path``, loaded once per process (:mod:`modelgen.registry`)."""
    from .. import registry

    return registry.model(path)


def solve_chunk(task):
    """``(model path, P (n_params, m), region, CEAOptions, vectors)`` -> list of m CEAResult."""
    path, P, region, options, vectors = task
    from .evaluator import SparseEvaluator

    evaluator = SparseEvaluator(model_at(path), options)
    return evaluator._solve(P, region, vectors)
