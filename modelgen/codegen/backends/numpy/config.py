"""NumPy backend: one module of vectorised evaluators (component-major arrays)."""

from __future__ import annotations

from ...backend import Backend


def _printer():
    """A new NumpyPrinter (its module, and sympy, imported only when code is generated)."""
    from .printer import NumpyPrinter

    return NumpyPrinter()


BACKEND = Backend(
    name="numpy",
    templates={"model.py.j2": "{name}_numpy.py"},
    printer=_printer,
    comment="hash",
    order=0,
    evaluator=True,
)
