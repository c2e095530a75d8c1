"""NumPy backend: one module of vectorised evaluators (component-major arrays)."""

from __future__ import annotations

from ...backend import Backend
from .printer import NumpyPrinter

BACKEND = Backend(
    name="numpy",
    templates={"model.py.j2": "{name}_numpy.py"},
    printer=NumpyPrinter,
    comment="hash",
    order=0,
    evaluator=True,
)
