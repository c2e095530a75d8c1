"""NumPy backend: one module of vectorised evaluators (component-major arrays)."""

from __future__ import annotations

from .. import Backend
from .printer import NumpyPrinter

BACKEND = Backend(
    name="numpy",
    templates={"numpy/model.py.j2": "{name}_numpy.py"},
    printer=NumpyPrinter,
    comment="hash",
)
