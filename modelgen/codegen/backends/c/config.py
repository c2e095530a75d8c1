"""C backend: a header and a source with the batch loops inside C (compiled on demand).

:data:`INTERFACE` is the one description of the entry points: the header template
declares them from it and the ctypes calls (:class:`modelgen.codegen.evaluators.CLibrary`)
take their argument types from it.
"""

from __future__ import annotations

from ...backend import Backend, CFunction

_P = ("const double *", "p")
_N = ("long", "n")

INTERFACE = (
    CFunction("validity", (_P, ("int *", "code"), _N)),
    CFunction("equilibrium", (_P, ("double *", "out"), _N)),
    CFunction("matrices", (_P, ("double *", "out"), _N)),
    CFunction("state_matrix", (_P, ("double *", "out"), _N)),
    CFunction("char_poly", (_P, ("double *", "out"), _N)),
    CFunction("eigenvalues", (_P, ("double *", "wr"), ("double *", "wi"), _N)),
    CFunction("max_real", (_P, ("double *", "out"), _N)),
    CFunction("is_stable", (_P, ("signed char *", "out"), _N)),
    CFunction("rhs", (("const double *", "y"), _P, ("double *", "out"), _N)),
    CFunction("jacobian", (("const double *", "y"), _P, ("double *", "out"), _N)),
    CFunction("set_threads", (("int", "n_threads"),)),
)

def _printer():
    """A new CPrinter (its module, and sympy, imported only when code is generated)."""
    from .printer import CPrinter

    return CPrinter()


BACKEND = Backend(
    name="c",
    templates={"model.h.j2": "{name}.h", "model.c.j2": "{name}.c"},
    printer=_printer,
    comment="c",
    order=1,
    evaluator=True,
    interface=INTERFACE,
)
