"""NumPy printer of IR expressions: slot ``k_j`` becomes ``k[j]`` (a row of a component-major array)."""

from __future__ import annotations

from sympy.printing.numpy import NumPyPrinter as _SympyNumPyPrinter

from ...ir import SLOT


class NumpyPrinter(_SympyNumPyPrinter):
    """NumPy printer: slot ``k_j`` becomes ``k[j]`` (a row of a component-major array)."""

    def _print_Symbol(self, expr):
        match = SLOT.match(expr.name)
        if match:
            return f"{match.group(1)}[{match.group(2)}]"
        return super()._print_Symbol(expr)
