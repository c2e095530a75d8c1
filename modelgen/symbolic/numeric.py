"""Sympy expressions as vectorised NumPy functions over parameter sets.

:func:`vector_function` is the one way the project lambdifies a list of expressions for
N parameter sets at once: the reference evaluator (:mod:`modelgen.reference`) and the
scalar side of matrix models (:mod:`modelgen.fe.scalars`, :mod:`modelgen.fe.law`) use it.
"""

from __future__ import annotations

import numpy as np
import sympy as sp


def vector_function(exprs, args):
    """Lambdify a list of expressions into ``f(columns, n) -> (len(exprs), n)`` float64.

    ``args``: the symbols, in the order of ``columns`` (a sequence of (n,) arrays or
    scalars); common subexpressions are shared; a value that is complex only by round-off
    is taken as real; floating-point warnings are silenced (NaN/inf flow through). A
    ``DiracDelta`` (the derivative of ``sign()``, or of ``abs()`` twice) is zero wherever it
    is defined, as in the generated code (``codegen/backends``).
    """
    exprs = [_without_delta(expr) for expr in exprs]
    if not exprs:
        return lambda columns, n: np.empty((0, n))
    fn = sp.lambdify(args, exprs, modules="numpy", cse=True)

    def call(columns, n):
        with np.errstate(all="ignore"):
            values = fn(*columns)
        out = np.empty((len(exprs), n))
        for row, value in zip(out, values):
            row[...] = np.real_if_close(np.asarray(value))
        return out

    return call


def _without_delta(expr):
    expr = sp.sympify(expr)
    if not expr.has(sp.DiracDelta):
        return expr
    return expr.replace(lambda node: isinstance(node, sp.DiracDelta), lambda node: sp.S.Zero)
