"""C99 printer of IR expressions: slot symbols become array reads, everything in double."""

from __future__ import annotations

from sympy.printing.c import C99CodePrinter

from ...ir import SLOT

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

    def _print_DiracDelta(self, expr):
        # the derivative of sign() or abs(): zero wherever it is defined
        return "0.0"
