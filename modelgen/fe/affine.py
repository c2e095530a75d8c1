"""Affine matrix expressions: ``"K1 + (mu/mu_ref)*KR + ((Omega/Omega_ref)**2 - 1)*KG"``.

An assembly expression is parsed by :func:`modelgen.symbolic.expressions.parse` (never evaluated)
and must be **affine in the matrices**: a sum of terms ``coefficient * matrix`` whose
coefficients are scalar expressions (parameters, definitions, the friction coefficient,
numbers, functions of those). :func:`decompose` turns the tree into
``{matrix name: coefficient tree}`` and refuses, naming the offending piece,

* a product of two matrices (``K1*M1``),
* a matrix inside a function call, a denominator or a power (``exp(K1)``, ``1/K1``, ``K1**2``),
* a bare scalar added to a matrix (``K1 + 1``): the sum would need an identity matrix.

A term may appear several times (``K1 + 2*K1``): its coefficients are added.
"""

from __future__ import annotations

from ..errors import ModelFileError
from ..symbolic.expressions import children

ONE = ("num", "1")


def text(tree) -> str:
    """Render a tree back to expression text (for messages)."""
    kind = tree[0]
    if kind in ("num", "name"):
        return tree[1]
    if kind == "dot":
        return f"dot({tree[1]})"
    if kind == "call":
        return f"{tree[1]}({', '.join(text(arg) for arg in tree[2])})"
    if kind == "neg":
        return f"-({text(tree[1])})"
    if kind == "inv":
        return f"1/({text(tree[1])})"
    if kind == "pow":
        return f"({text(tree[1])})**({text(tree[2])})"
    joined = " + ".join if kind == "add" else "*".join
    return joined(f"({text(child)})" if child[0] in ("add", "neg") else text(child) for child in tree[1])


class _NotAffine(Exception):
    def __init__(self, what: str, tree):
        self.what = what
        self.tree = tree


def _matrices_in(tree, matrices) -> list[str]:
    found, stack = [], [tree]
    while stack:
        node = stack.pop()
        if node[0] == "name" and node[1] in matrices:
            found.append(node[1])
        stack.extend(reversed(children(node)))
    return found


def _sum(tree, matrices) -> dict:
    out: dict = {}
    for child in tree[1]:
        terms, scalar = _decompose(child, matrices)
        if scalar is not None:
            shown = scalar[1] if scalar[0] == "neg" else scalar  # a - b is a + (-b): name b
            raise _NotAffine(f"the scalar {text(shown)!r} is added to a matrix (a sum of matrices needs a "
                             "matrix in every term; write the identity as a matrix file)", tree)
        for name, coef in terms.items():
            out[name] = ("add", (out[name], coef)) if name in out else coef
    return out


def _product(tree, matrices) -> dict:
    with_matrix = [child for child in tree[1] if _matrices_in(child, matrices)]
    if len(with_matrix) > 1:
        raise _NotAffine(f"product of two matrix expressions {text(tree)!r}", tree)
    factor = with_matrix[0]
    if factor[0] == "inv":
        raise _NotAffine(f"matrix {_matrices_in(factor, matrices)[0]!r} in a denominator", tree)
    terms, _ = _decompose(factor, matrices)
    scalars = tuple(child for child in tree[1] if child is not factor)
    return {name: ("mul", (*scalars, coef)) for name, coef in terms.items()}


def _decompose(tree, matrices) -> tuple[dict, object]:
    """``(matrix terms, scalar part or None)`` of one node."""
    kind = tree[0]
    if kind == "name" and tree[1] in matrices:
        return {tree[1]: ONE}, None
    if not _matrices_in(tree, matrices):
        return {}, tree
    if kind == "neg":
        terms, _ = _decompose(tree[1], matrices)
        return {name: ("neg", coef) for name, coef in terms.items()}, None
    if kind == "add":
        return _sum(tree, matrices), None
    if kind == "mul":
        return _product(tree, matrices), None
    if kind == "inv":
        raise _NotAffine(f"matrix {_matrices_in(tree, matrices)[0]!r} in a denominator", tree)
    if kind == "pow":
        raise _NotAffine(f"matrix {_matrices_in(tree, matrices)[0]!r} in a power", tree)
    if kind == "call":
        raise _NotAffine(f"matrix {_matrices_in(tree, matrices)[0]!r} inside {tree[1]}()", tree)
    raise _NotAffine(f"unexpected {kind!r}", tree)


def decompose(tree, matrices, *, source: str, key: str, expression: str) -> dict:
    """``{matrix name: coefficient tree}`` of an affine expression (see module doc).

    ``matrices``: the names that denote matrices. An expression without matrices is
    refused unless it is the number 0 (no terms).
    """
    try:
        terms, scalar = _decompose(tree, matrices)
    except _NotAffine as refusal:
        raise ModelFileError(f"key {key!r}: not affine in the matrices: {refusal.what} "
                             f"(expression {expression!r})", source=source) from None
    if scalar is not None:
        if scalar[0] == "num" and float(scalar[1]) == 0.0:
            return {}
        raise ModelFileError(f"key {key!r}: {expression!r} names no matrix (write a sum of "
                             "coefficient*matrix terms, or 0)", source=source)
    return terms
