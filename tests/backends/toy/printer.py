"""Pure-Python printer: slot ``k_j`` becomes ``k[j]`` (an entry of a list of floats)."""

from sympy.printing.pycode import PythonCodePrinter

from modelgen.codegen.ir import SLOT


class ReferencePrinter(PythonCodePrinter):
    def _print_Symbol(self, expr):
        match = SLOT.match(expr.name)
        if match:
            return f"{match.group(1)}[{match.group(2)}]"
        return super()._print_Symbol(expr)
