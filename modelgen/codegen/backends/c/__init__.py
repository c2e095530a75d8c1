"""C backend: a header and a source with the batch loops inside C (compiled on demand)."""

from __future__ import annotations

from .. import Backend
from .printer import CPrinter

BACKEND = Backend(
    name="c",
    templates={"c/model.h.j2": "{name}.h", "c/model.c.j2": "{name}.c"},
    printer=CPrinter,
    comment="c",
)
