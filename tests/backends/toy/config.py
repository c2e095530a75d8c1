"""The toy backend's configuration: one template, one file per model."""

from modelgen.codegen.backend import Backend

from .printer import ReferencePrinter

BACKEND = Backend(
    name="toy",
    templates={"model.py.j2": "{name}_toy.py"},
    printer=ReferencePrinter,
    comment="hash",
    order=50,
)
