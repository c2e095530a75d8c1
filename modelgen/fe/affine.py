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

ONE = ("num", "1")
_OPERATORS = {"add": "+", "sub": "-", "mul": "*", "div": "/", "pow": "**"}
_PRECEDENCE = {"add": 1, "sub": 1, "mul": 2, "div": 2, "neg": 3, "pow": 4}


def text(tree) -> str:
    """Render a tree back to expression text (for messages and docs)."""
    kind = tree[0]
    if kind in ("num", "name"):
        return tree[1]
    if kind == "dot":
        return f"dot({tree[1]})"
    if kind == "call":
        return f"{tree[1]}({', '.join(text(arg) for arg in tree[2])})"
    if kind == "neg":
        inner = text(tree[1])
        return f"-({inner})" if _PRECEDENCE.get(tree[1][0], 9) <= 2 else f"-{inner}"
    left, right = text(tree[1]), text(tree[2])
    mine = _PRECEDENCE[kind]
    if _PRECEDENCE.get(tree[1][0], 9) < mine or (kind == "pow" and tree[1][0] == "pow"):
        left = f"({left})"
    right_kind = tree[2][0]
    if _PRECEDENCE.get(right_kind, 9) < mine or (_PRECEDENCE.get(right_kind, 9) == mine and kind in ("sub", "div")):
        right = f"({right})"
    return f"{left} {_OPERATORS[kind]} {right}" if kind in ("add", "sub") else f"{left}{_OPERATORS[kind]}{right}"


class _NotAffine(Exception):
    def __init__(self, what: str, tree):
        self.what = what
        self.tree = tree


def _matrices_in(tree, matrices) -> list[str]:
    if tree[0] == "name":
        return [tree[1]] if tree[1] in matrices else []
    if tree[0] in ("num", "dot"):
        return []
    children = tree[2] if tree[0] == "call" else tree[1:]
    return [name for child in children for name in _matrices_in(child, matrices)]


def _scale(terms: dict, factor, right: bool = False) -> dict:
    return {name: (("mul", coef, factor) if right else ("mul", factor, coef)) for name, coef in terms.items()}


def _sum(tree, matrices) -> dict:
    (lt, ls), (rt, rs) = _decompose(tree[1], matrices), _decompose(tree[2], matrices)
    scalar = ls if ls is not None else rs
    if scalar is not None:
        raise _NotAffine(f"the scalar {text(scalar)!r} is added to a matrix (a sum of matrices needs a "
                         "matrix in every term; write the identity as a matrix file)", tree)
    out = dict(lt)
    for name, coef in rt.items():
        coef = ("neg", coef) if tree[0] == "sub" else coef
        out[name] = ("add", out[name], coef) if name in out else coef
    return out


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
    if kind in ("add", "sub"):
        return _sum(tree, matrices), None
    if kind == "mul":
        (lt, ls), (rt, rs) = _decompose(tree[1], matrices), _decompose(tree[2], matrices)
        if lt and rt:
            raise _NotAffine(f"product of two matrix expressions {text(tree)!r}", tree)
        return (_scale(rt, ls) if ls is not None else _scale(lt, rs, right=True)), None
    if kind == "div":
        if _matrices_in(tree[2], matrices):
            raise _NotAffine(f"matrix {_matrices_in(tree[2], matrices)[0]!r} in a denominator", tree)
        terms, _ = _decompose(tree[1], matrices)
        return {name: ("div", coef, tree[2]) for name, coef in terms.items()}, None
    if kind == "pow":
        raise _NotAffine(f"matrix {_matrices_in(tree, matrices)[0]!r} in a power", tree)
    if kind == "call":
        raise _NotAffine(f"matrix {_matrices_in(tree, matrices)[0]!r} inside {tree[1]}()", tree)
    raise _NotAffine(f"unexpected {kind!r}", tree)


def decompose(tree, matrices, *, source: str, key: str, expression: str, allow_scalar: bool = False) -> dict:
    """``{matrix name: coefficient tree}`` of an affine expression (see module doc).

    ``matrices``: the names that denote matrices. An expression without matrices is
    refused unless it is the number 0 (no terms) or ``allow_scalar``.
    """
    try:
        terms, scalar = _decompose(tree, matrices)
    except _NotAffine as refusal:
        raise ModelFileError(f"key {key!r}: not affine in the matrices: {refusal.what} "
                             f"(expression {expression!r})", source=source) from None
    if scalar is not None and not allow_scalar:
        if scalar[0] == "num" and float(scalar[1]) == 0.0:
            return {}
        raise ModelFileError(f"key {key!r}: {expression!r} names no matrix (write a sum of "
                             "coefficient*matrix terms, or 0)", source=source)
    return terms
