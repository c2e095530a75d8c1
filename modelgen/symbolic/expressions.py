"""Safe expressions for model files: parsed with :mod:`ast`, never evaluated.

A model-file expression is a Python-like arithmetic string such as
``"-(c1*dot(x1) + K11*x1 + K12*x2) - F_r"``. :func:`parse` turns it into a small
immutable tree of tuples after walking a whitelist of syntax; :func:`to_sympy` builds
the sympy expression from that tree directly. User text never reaches ``eval``,
``exec``, ``sympify`` or ``parse_expr``.

Allowed: int/float literals, declared names, ``+ - * / **``, unary ``-``/``+``, calls
to the functions in :data:`FUNCTIONS`, ``dot(x)`` for a declared coordinate ``x`` (its
velocity). Everything else (attributes, subscripts, lambdas, strings, comparisons
outside conditions, dunder names, unknown calls) raises :class:`ModelFileError` naming
the file, the key and the offending token.

Tree nodes::

    ("num", "0.5")            literal, kept as its decimal text (exact in sympy)
    ("name", "k1")
    ("dot", "x1")             velocity of coordinate x1
    ("neg", node)
    ("add" | "sub" | "mul" | "div" | "pow", left, right)
    ("call", "tanh", (node, ...))
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Container, Mapping

from ..errors import ModelFileError

#: function name in a model file -> (sympy constructor name, number of arguments; None = 2+)
FUNCTIONS: dict[str, tuple[str, int | None]] = {
    "abs": ("Abs", 1),
    "sign": ("sign", 1),
    "exp": ("exp", 1),
    "log": ("log", 1),
    "sqrt": ("sqrt", 1),
    "tanh": ("tanh", 1),
    "sin": ("sin", 1),
    "cos": ("cos", 1),
    "min": ("Min", None),
    "max": ("Max", None),
}

MAX_EXPONENT = 100

_BINARY = {ast.Add: "add", ast.Sub: "sub", ast.Mult: "mul", ast.Div: "div", ast.Pow: "pow"}
_HINTS = {ast.BitXor: " (use ** for powers)", ast.FloorDiv: " (use /)", ast.Mod: ""}
_COMPARE = {ast.Gt: ">", ast.Lt: "<", ast.GtE: ">=", ast.LtE: "<="}


class _Refuse(Exception):
    def __init__(self, what: str, node: ast.AST | None):
        self.what = what
        self.node = node


def _error(source: str, key: str, text: str, what: str, node: ast.AST | None = None) -> ModelFileError:
    token = ast.get_source_segment(text, node) if node is not None else None
    where = f" in {token!r}" if token else ""
    return ModelFileError(f"key {key!r}: {what}{where} (expression {text!r})", source=source)


def _syntax(text: str, source: str, key: str) -> ast.AST:
    if not isinstance(text, str):
        raise ModelFileError(f"key {key!r}: expected an expression string, got {type(text).__name__}", source=source)
    if not text.strip():
        raise ModelFileError(f"key {key!r}: empty expression", source=source)
    try:
        return ast.parse(text.strip(), mode="eval").body
    except SyntaxError as exc:
        raise ModelFileError(f"key {key!r}: not a valid expression: {exc.msg} (expression {text!r})",
                             source=source) from None


class _Walker:
    """Whitelist walk of one parsed expression into the tuple tree."""

    def __init__(self, declared: Callable[[str], str | None], coordinates: Container[str]):
        self.declared = declared
        self.coordinates = coordinates

    def walk(self, node: ast.AST):
        method = getattr(self, "_" + type(node).__name__, None)
        if method is None:
            raise _Refuse(f"{_describe(node)} is not allowed", node)
        return method(node)

    def _Constant(self, node: ast.Constant):
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _Refuse(f"literal of type {type(value).__name__} is not allowed", node)
        if value != value or value in (float("inf"), float("-inf")):
            raise _Refuse("non-finite literal is not allowed", node)
        return ("num", repr(value))

    def _Name(self, node: ast.Name):
        name = node.id
        if name.startswith("__"):
            raise _Refuse(f"dunder name {name!r} is not allowed", node)
        if name in FUNCTIONS or name == "dot":
            raise _Refuse(f"function {name!r} used without a call", node)
        problem = self.declared(name)
        if problem:
            raise _Refuse(problem, node)
        return ("name", name)

    def _UnaryOp(self, node: ast.UnaryOp):
        if isinstance(node.op, ast.USub):
            operand = self.walk(node.operand)
            if operand[0] == "num":
                text = operand[1]
                return ("num", text[1:] if text.startswith("-") else "-" + text)
            return ("neg", operand)
        if isinstance(node.op, ast.UAdd):
            return self.walk(node.operand)
        raise _Refuse(f"operator {type(node.op).__name__} is not allowed", node)

    def _BinOp(self, node: ast.BinOp):
        op = _BINARY.get(type(node.op))
        if op is None:
            raise _Refuse(f"operator {type(node.op).__name__} is not allowed{_HINTS.get(type(node.op), '')}", node)
        left, right = self.walk(node.left), self.walk(node.right)
        if op == "pow" and right[0] == "num":
            exponent = float(right[1])
            if abs(exponent) > MAX_EXPONENT:
                raise _Refuse(f"numeric exponent larger than {MAX_EXPONENT} is not allowed", node)
            if left[0] == "num":  # fold, so that 9**9**9 cannot make sympy build a huge integer
                try:
                    value = float(left[1]) ** exponent
                except (OverflowError, ZeroDivisionError):
                    raise _Refuse("number out of range", node) from None
                if isinstance(value, complex) or value != value or abs(value) > 1e300:
                    raise _Refuse("number out of range", node)
                return ("num", repr(int(value)) if value.is_integer() and abs(value) < 2**53 else repr(value))
        return (op, left, right)

    def _Call(self, node: ast.Call):
        if not isinstance(node.func, ast.Name):
            raise _Refuse(f"call of {_describe(node.func)} is not allowed", node)
        name = node.func.id
        if node.keywords:
            raise _Refuse(f"keyword arguments to {name!r} are not allowed", node)
        if any(isinstance(arg, ast.Starred) for arg in node.args):
            raise _Refuse(f"starred arguments to {name!r} are not allowed", node)
        if name == "dot":
            if len(node.args) != 1 or not isinstance(node.args[0], ast.Name):
                raise _Refuse("dot() takes exactly one coordinate name", node)
            coord = node.args[0].id
            if coord not in self.coordinates:
                raise _Refuse(f"dot({coord}) of something that is not a declared coordinate", node)
            return ("dot", coord)
        if name not in FUNCTIONS:
            allowed = ", ".join(sorted(FUNCTIONS) + ["dot"])
            raise _Refuse(f"unknown function {name!r} (allowed: {allowed})", node)
        arity = FUNCTIONS[name][1]
        if (arity is None and len(node.args) < 2) or (arity is not None and len(node.args) != arity):
            need = "at least 2 arguments" if arity is None else f"{arity} argument{'s' * (arity > 1)}"
            raise _Refuse(f"{name}() takes {need}", node)
        return ("call", name, tuple(self.walk(arg) for arg in node.args))


def _describe(node: ast.AST) -> str:
    kinds = {
        ast.Attribute: "attribute access", ast.Subscript: "subscript", ast.Lambda: "lambda",
        ast.Compare: "comparison", ast.BoolOp: "boolean operator", ast.IfExp: "conditional expression",
        ast.List: "list", ast.Tuple: "tuple", ast.Dict: "dict", ast.Set: "set",
        ast.ListComp: "comprehension", ast.GeneratorExp: "generator", ast.DictComp: "comprehension",
        ast.SetComp: "comprehension", ast.JoinedStr: "f-string", ast.NamedExpr: "assignment expression",
        ast.Await: "await", ast.Starred: "starred expression", ast.Call: "call",
    }
    return kinds.get(type(node), f"syntax {type(node).__name__}")


def _checker(names: Mapping[str, str] | Container[str], later: Mapping[str, str] | None):
    """A function name -> None (declared) or the reason it may not be used here."""

    def declared(name: str) -> str | None:
        if name in names:
            return None
        if later and name in later:
            return f"{name!r} is used before its declaration ({later[name]})"
        return f"unknown name {name!r}"

    return declared


def parse(text, *, source: str, key: str, names: Container[str], coordinates: Container[str] = (),
          later: Mapping[str, str] | None = None):
    """Parse one expression string into a tuple tree (see module doc).

    ``names``: the names that may appear; ``coordinates``: names allowed inside
    ``dot()``; ``later``: names declared further down the file (-> "used before its
    declaration" instead of "unknown name"), mapped to where they are declared.
    Raises :class:`ModelFileError` (file, key, offending token) for anything else.
    """
    node = _syntax(text, source, key)
    walker = _Walker(_checker(names, later), coordinates)
    try:
        return walker.walk(node)
    except _Refuse as refusal:
        raise _error(source, key, text.strip(), refusal.what, refusal.node) from None
    except RecursionError:
        raise _error(source, key, text.strip(), "expression nested too deeply") from None


def parse_condition(text, *, source: str, key: str, names: Container[str], coordinates: Container[str] = ()):
    """Parse ``"lhs > rhs"`` (or ``<``, ``>=``, ``<=``) into a tree that is positive iff it holds.

    ``a > b`` and ``a >= b`` give ``a - b``; ``a < b`` and ``a <= b`` give ``b - a``
    (the boundary itself counts as invalid in both cases).
    """
    node = _syntax(text, source, key)
    if not (isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _COMPARE):
        raise _error(source, key, text.strip(), "a condition must be one comparison 'lhs > rhs' or 'lhs < rhs'")
    walker = _Walker(_checker(names, None), coordinates)
    try:
        left, right = walker.walk(node.left), walker.walk(node.comparators[0])
    except _Refuse as refusal:
        raise _error(source, key, text.strip(), refusal.what, refusal.node) from None
    greater = isinstance(node.ops[0], (ast.Gt, ast.GtE))
    tree = ("sub", left, right) if greater else ("sub", right, left)
    return _simplify_zero(tree)


def _simplify_zero(tree):
    if tree[0] == "sub" and tree[2] == ("num", "0"):
        return tree[1]
    if tree[0] == "sub" and tree[1] == ("num", "0"):
        return ("neg", tree[2])
    return tree


def _collect(tree, kind: str) -> set[str]:
    """The names carried by every node of ``kind`` ("name" or "dot") in a tree."""
    if tree[0] == kind:
        return {tree[1]}
    if tree[0] in ("num", "name", "dot"):
        return set()
    children = tree[2] if tree[0] == "call" else tree[1:]
    return set().union(*(_collect(child, kind) for child in children))


def names_in(tree) -> set[str]:
    """Every ``name`` (not ``dot``) referenced by a tree."""
    return _collect(tree, "name")


def dots_in(tree) -> set[str]:
    """Coordinates whose velocity ``dot(x)`` a tree references."""
    return _collect(tree, "dot")


def to_sympy(tree, namespace: Mapping, velocities: Mapping | None = None):
    """Build the sympy expression of a tree.

    ``namespace`` maps every name to a sympy object (symbol or expression);
    ``velocities`` maps coordinate names to their velocity symbols (for ``dot``).
    """
    import sympy as sp

    def build(node):
        kind = node[0]
        if kind == "num":
            return sp.Rational(node[1]) if "e" not in node[1].lower() else sp.Float(node[1])
        if kind == "name":
            return namespace[node[1]]
        if kind == "dot":
            return velocities[node[1]]
        if kind == "neg":
            return -build(node[1])
        if kind == "call":
            return getattr(sp, FUNCTIONS[node[1]][0])(*(build(arg) for arg in node[2]))
        left, right = build(node[1]), build(node[2])
        if kind == "add":
            return left + right
        if kind == "sub":
            return left - right
        if kind == "mul":
            return left * right
        if kind == "div":
            return left / right
        return left**right

    return build(tree)
