"""Print IR expressions as C99 or NumPy code, with slots rendered as array reads.

``statements(function, printer)`` returns the temporaries as ``(name, code)`` pairs and
the outputs as code strings; the templates decide where they go.
"""

from __future__ import annotations

from sympy.printing.c import C99CodePrinter
from sympy.printing.numpy import NumPyPrinter

from .ir import SLOT, Function

#: C expression for each slot kind (``j`` = component); ``n`` and ``i`` are the batch
#: size and the set index inside the generated loop
C_SLOTS = {
    "p": "p[{j}*n + i]",
    "y": "y[{j}*n + i]",
    "e": "e[{j}]",
    "q": "q[{j}]",
    "s": "s[{j}]",
    "u": "u[{j}]",
}


class CPrinter(C99CodePrinter):
    """C99 printer: slot symbols become array reads, everything in double precision."""

    def _print_Symbol(self, expr):
        match = SLOT.match(expr.name)
        if match:
            return C_SLOTS[match.group(1)].format(j=match.group(2))
        return super()._print_Symbol(expr)

    def _print_sign(self, expr):
        arg = self._print(expr.args[0])
        return f"((double)(({arg}) > 0) - (double)(({arg}) < 0))"


class NumpyPrinter(NumPyPrinter):
    """NumPy printer: slot ``k_j`` becomes ``k[j]`` (a row of a component-major array)."""

    def _print_Symbol(self, expr):
        match = SLOT.match(expr.name)
        if match:
            return f"{match.group(1)}[{match.group(2)}]"
        return super()._print_Symbol(expr)


def statements(function: Function, printer) -> tuple[list[tuple[str, str]], list[str]]:
    """``(temps, outputs)`` of ``function`` printed by ``printer``."""
    temps = [(str(sym), printer.doprint(value)) for sym, value in function.temps]
    outputs = [printer.doprint(expr) for expr in function.outputs]
    return temps, outputs
