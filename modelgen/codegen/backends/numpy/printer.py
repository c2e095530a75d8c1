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

    def _print_DiracDelta(self, expr):
        # the derivative of sign() or abs(): zero wherever it is defined
        return "0.0"

    def _nested(self, function: str, args) -> str:
        # numpy.minimum(a, numpy.minimum(b, c)): needs no import beyond numpy
        printed = [self._print(arg) for arg in args]
        out = printed[-1]
        for arg in reversed(printed[:-1]):
            out = f"numpy.{function}({arg}, {out})"
        return out

    def _print_Min(self, expr):
        return self._nested("minimum", expr.args)

    def _print_Max(self, expr):
        return self._nested("maximum", expr.args)
