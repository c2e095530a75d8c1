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

Identifiers are compared after the NFKC normalisation Python's parser applies (a
full-width ``ｍ`` reads as ``m``); :mod:`.spec` normalises declared names the same way.

Limits (each refused with one line naming the file and the key; the numbers are in
``docs/model-files.md``): :data:`MAX_LENGTH` characters per expression,
:data:`MAX_OPERANDS` numbers and names per expression, :data:`MAX_DEPTH` levels of
nesting of the tree below, numeric exponents of at most :data:`MAX_EXPONENT` in
magnitude and numbers within [:data:`MIN_MAGNITUDE`, :data:`MAX_MAGNITUDE`] (or 0)
after constant folding. Every walk over a tree is iterative, so no input reaches
Python's recursion limit, and the work is linear in the length of the text.

Constant folding: every all-numeric subexpression is evaluated while parsing, exactly
(rationals) for ``+ - * /`` and integer powers, and range-checked in floating point for
the rest (``sqrt(2)``, ``2**0.5``, ``exp(1)`` are checked and kept symbolic, so sympy
keeps them exact). A complex value (``sqrt(-1)``, ``(-2)**0.5``), a division by zero
(``1/0``, ``x/(2-2)``), ``log`` of a non-positive number and a number out of range are
refused.

Tree nodes (chains of ``+ -`` and of ``* /`` are flattened, so a sum of many terms is
one node, not a deep tree)::

    ("num", "0.5" | "1/3" | "1e-05")   number: exact decimal or fraction text, or a float
                                       whose repr has an exponent (a sympy Float)
    ("name", "k1")
    ("dot", "x1")                      velocity of coordinate x1
    ("neg", node)
    ("add", (node, node, ...))         sum of two or more terms
    ("mul", (node, node, ...))         product of two or more factors
    ("inv", node)                      1/node (a divisor inside a product)
    ("pow", base, exponent)
    ("call", "tanh", (node, ...))
"""

from __future__ import annotations

import ast
import io
import math
import tokenize
import warnings
from collections.abc import Callable, Container, Mapping
from fractions import Fraction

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

#: characters of one expression
MAX_LENGTH = 10_000
#: numbers, names and dot(...) in one expression
MAX_OPERANDS = 2_000
#: nesting depth of the tree (brackets and nested operators; a flat chain of + or * is one level)
MAX_DEPTH = 50
#: largest magnitude of a numeric exponent (after folding); larger ones make sympy build huge expansions
MAX_EXPONENT = 100
#: numbers after folding: 0 or a magnitude in [MIN_MAGNITUDE, MAX_MAGNITUDE]
MAX_MAGNITUDE = 1e300
MIN_MAGNITUDE = 1e-300
#: longest exact fraction kept exact while folding (bits of numerator or denominator)
_EXACT_BITS = 4096
_BIG = Fraction(10) ** 300
_SMALL = Fraction(1, 10**300)

_CHAIN_ADD = (ast.Add, ast.Sub)
_CHAIN_MUL = (ast.Mult, ast.Div)
_HINTS = {ast.BitXor: " (use ** for powers)", ast.FloorDiv: " (use /)", ast.Mod: ""}
_COMPARE = {ast.Gt: ">", ast.Lt: "<", ast.GtE: ">=", ast.LtE: "<="}
_OPERATOR_TOKENS = {"+", "-", "*", "/", "**", "//", "%", "^", "@", "&", "|", "<<", ">>", "~", ","}


class _Refuse(Exception):
    def __init__(self, what: str, node: ast.AST | None = None):
        self.what = what
        self.node = node


def _shorten(text: str, limit: int = 120) -> str:
    return text if len(text) <= limit else text[:limit - 1] + "…"


def _error(source: str, key: str, text: str, what: str, node: ast.AST | None = None) -> ModelFileError:
    token = ast.get_source_segment(text, node) if node is not None else None
    where = f" in {_shorten(token, 80)!r}" if token else ""
    return ModelFileError(f"key {key!r}: {what}{where} (expression {_shorten(text)!r})", source=source)


def _precheck(text: str, source: str, key: str) -> None:
    """Length, operand count and bracket depth, from the tokens (before ``ast`` builds a tree)."""
    if len(text) > MAX_LENGTH:
        raise ModelFileError(f"key {key!r}: expression longer than {MAX_LENGTH} characters ({len(text)})",
                             source=source)
    counts = _token_counts(text)
    if counts is None:
        return  # ast.parse gives the precise syntax error
    operands, operators, deepest, comment = counts
    if comment is not None:
        raise ModelFileError(f"key {key!r}: '#' inside an expression starts a comment, so "
                             f"{_shorten(comment, 80)!r} would be ignored (a TOML comment goes after the "
                             f"closing quote) (expression {_shorten(text)!r})", source=source)
    if operands > MAX_OPERANDS or operators > 2 * MAX_OPERANDS:
        raise ModelFileError(f"key {key!r}: expression has more than {MAX_OPERANDS} terms "
                             f"({operands} numbers and names) (expression {_shorten(text)!r})", source=source)
    if deepest > MAX_DEPTH:
        raise ModelFileError(f"key {key!r}: expression nested more than {MAX_DEPTH} levels deep "
                             f"(expression {_shorten(text)!r})", source=source)


def _token_counts(text: str) -> tuple[int, int, int, str | None] | None:
    """(operands, operators, deepest bracket nesting, the first comment or None) of ``text``'s
    tokens; None if it does not tokenize."""
    operands = operators = depth = deepest = 0
    comment = None
    try:
        for token in tokenize.generate_tokens(io.StringIO(text).readline):
            if token.type == tokenize.COMMENT and comment is None:
                comment = token.string
            elif token.type in (tokenize.NAME, tokenize.NUMBER):
                operands += 1
            elif token.type == tokenize.OP:
                if token.string in "([{":
                    depth += 1
                    deepest = max(deepest, depth)
                elif token.string in ")]}":
                    depth -= 1
                elif token.string in _OPERATOR_TOKENS:
                    operators += 1
    except (tokenize.TokenError, SyntaxError):
        return None
    return operands, operators, deepest, comment


def _syntax(text, source: str, key: str) -> tuple[ast.AST, str]:
    if not isinstance(text, str):
        raise ModelFileError(f"key {key!r}: expected an expression string, got {type(text).__name__}", source=source)
    text = text.strip()
    if not text:
        raise ModelFileError(f"key {key!r}: empty expression", source=source)
    _precheck(text, source, key)
    try:
        with warnings.catch_warnings():  # e.g. "invalid decimal literal": the refusal says it
            warnings.simplefilter("ignore")
            return ast.parse(text, mode="eval").body, text
    except SyntaxError as exc:
        raise ModelFileError(f"key {key!r}: not a valid expression: {exc.msg} (expression {_shorten(text)!r})",
                             source=source) from None
    except ValueError as exc:  # e.g. a NUL character
        raise ModelFileError(f"key {key!r}: not a valid expression: {exc}", source=source) from None
    except (RecursionError, MemoryError):
        raise ModelFileError(f"key {key!r}: expression nested more than {MAX_DEPTH} levels deep "
                             f"(expression {_shorten(text)!r})", source=source) from None


# --------------------------------------------------------------------------- numbers


class _Number:
    """A folded constant: exact :class:`Fraction` plus whether it came from a float literal."""

    __slots__ = ("value", "exact")

    def __init__(self, value: Fraction, exact: bool):
        self.value = value
        self.exact = exact

    def tree(self) -> tuple:
        v = self.value
        if self.exact and v.numerator.bit_length() <= _EXACT_BITS and v.denominator.bit_length() <= _EXACT_BITS:
            return ("num", str(v.numerator) if v.denominator == 1 else f"{v.numerator}/{v.denominator}")
        text = repr(float(v))
        return ("num", text)


def _checked(value: Fraction, exact: bool, node) -> _Number:
    if value != 0 and not _SMALL <= abs(value) <= _BIG:
        raise _Refuse(f"number out of range (|value| must be 0 or within [{MIN_MAGNITUDE:g}, {MAX_MAGNITUDE:g}])",
                      node)
    return _Number(value, exact)


def _literal(value, node) -> _Number:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Refuse(f"literal of type {type(value).__name__} is not allowed", node)
    if isinstance(value, float) and not math.isfinite(value):
        raise _Refuse("non-finite literal is not allowed", node)
    if isinstance(value, int) and abs(value) > MAX_MAGNITUDE:
        raise _Refuse(f"number out of range (|value| must be 0 or within [{MIN_MAGNITUDE:g}, {MAX_MAGNITUDE:g}])",
                      node)
    exact = isinstance(value, int) or "e" not in repr(value).lower()
    return _checked(Fraction(repr(value)) if isinstance(value, float) else Fraction(value), exact, node)


def _number_of(tree) -> _Number | None:
    if tree[0] != "num":
        return None
    text = tree[1]
    return _Number(Fraction(text), "e" not in text.lower())


def _float_value(tree, values: dict) -> float | None:
    """Floating-point value of an all-numeric tree (folded number or checked numeric call/power)."""
    number = _number_of(tree)
    if number is not None:
        return float(number.value)
    return values.get(id(tree))


# --------------------------------------------------------------------------- building nodes


class _Builder:
    """Builds tree nodes from already-built children, folding constants with range checks.

    ``values`` remembers the float value of numeric subtrees that stay symbolic
    (``sqrt(2)``), so that an enclosing exponent or function is checked too.
    """

    def __init__(self):
        self.values: dict[int, float] = {}
        self._keep: list = []  # keeps trees in ``values`` alive (ids stay unique)

    def _numeric(self, tree, value: float, node):
        if not math.isfinite(value) or (value != 0 and not MIN_MAGNITUDE <= abs(value) <= MAX_MAGNITUDE):
            raise _Refuse("number out of range or not finite", node)
        self.values[id(tree)] = value
        self._keep.append(tree)
        return tree

    def neg(self, child, node):
        number = _number_of(child)
        if number is not None:
            return _Number(-number.value, number.exact).tree()
        if child[0] == "neg":
            return child[1]
        value = _float_value(child, self.values)
        tree = ("neg", child)
        return self._numeric(tree, -value, node) if value is not None else tree

    def add(self, terms, node):
        """``terms``: list of (sign, tree) with sign +1 or -1."""
        total, exact, out = Fraction(0), True, []
        for sign, term in terms:
            number = _number_of(term)
            if number is not None:
                total += number.value if sign > 0 else -number.value
                exact &= number.exact
                continue
            out.append(term if sign > 0 else self.neg(term, node))
        return self._join("add", _checked(total, exact, node), total == 0, out, math.fsum, node)

    def mul(self, factors, node):
        """``factors``: list of (power, tree) with power +1 (factor) or -1 (divisor)."""
        product, exact, out = Fraction(1), True, []
        for power, factor in factors:
            number = _number_of(factor)
            if number is not None:
                if power < 0:
                    if number.value == 0:
                        raise _Refuse("division by zero", node)
                    product /= number.value
                else:
                    product *= number.value
                exact &= number.exact
                product = _checked(product, exact, node).value
                continue
            if power < 0:
                value = _float_value(factor, self.values)
                if value == 0:
                    raise _Refuse("division by zero", node)
                inverse = ("inv", factor)
                out.append(self._numeric(inverse, 1.0 / value, node) if value is not None else inverse)
            else:
                out.append(factor)
        return self._join("mul", _Number(product, exact), product == 1, out, math.prod, node)

    def _join(self, kind: str, folded: _Number, neutral: bool, parts: list, combine, node):
        """The n-ary node ``(kind, parts)`` of a sum or product: the folded constant leads
        unless it is ``neutral`` (0 of a sum, 1 of a product), a lone part stands for itself,
        and an all-numeric node is checked and remembered with the value ``combine(floats)``."""
        if not parts:
            return folded.tree()
        if not neutral:
            parts.insert(0, folded.tree())
        if len(parts) == 1:
            return parts[0]
        tree = (kind, tuple(parts))
        values = [_float_value(part, self.values) for part in parts]
        if all(v is not None for v in values):
            return self._numeric(tree, combine(values), node)
        return tree

    def pow(self, base, exponent, node):
        exponent_value = _float_value(exponent, self.values)
        if exponent_value is not None and abs(exponent_value) > MAX_EXPONENT:
            raise _Refuse(f"numeric exponent larger than {MAX_EXPONENT} in magnitude is not allowed", node)
        base_value = _float_value(base, self.values)
        tree = ("pow", base, exponent)
        if exponent_value is None or base_value is None:
            return tree
        if base_value == 0 and exponent_value < 0:
            raise _Refuse("division by zero (0 to a negative power)", node)
        base_number, exponent_number = _number_of(base), _number_of(exponent)
        integral = exponent_number is not None and exponent_number.value.denominator == 1
        if base_number is not None and integral:
            e = int(exponent_number.value)
            if base_number.value != 0 and abs(math.log10(abs(float(base_number.value))) * e) > 300.5:
                raise _Refuse("number out of range", node)
            return _checked(base_number.value ** e, base_number.exact and exponent_number.exact, node).tree()
        if base_value < 0 and not float(exponent_value).is_integer():
            raise _Refuse("complex value: a negative number to a fractional power", node)
        try:
            value = math.pow(base_value, exponent_value)
        except (OverflowError, ValueError):
            raise _Refuse("number out of range", node) from None
        return self._numeric(tree, value, node)

    def call(self, name: str, args: tuple, node):
        values = [_float_value(arg, self.values) for arg in args]
        tree = ("call", name, args)
        if any(v is None for v in values):
            return tree
        numbers = [_number_of(arg) for arg in args]
        if name in ("min", "max", "abs", "sign") and all(n is not None for n in numbers):
            pick = {"min": min, "max": max}
            if name in pick:
                chosen = pick[name](numbers, key=lambda n: n.value)
                return _Number(chosen.value, all(n.exact for n in numbers)).tree()
            v = numbers[0]
            result = abs(v.value) if name == "abs" else Fraction((v.value > 0) - (v.value < 0))
            return _Number(result, v.exact).tree()
        x = values[0]
        if name == "sqrt" and x < 0:
            raise _Refuse("complex value: sqrt of a negative number", node)
        if name == "log" and x <= 0:
            raise _Refuse("log of a number <= 0 is not finite or not real", node)
        functions = {"exp": math.exp, "log": math.log, "sqrt": math.sqrt, "tanh": math.tanh, "sin": math.sin,
                     "cos": math.cos, "abs": abs, "sign": lambda v: float((v > 0) - (v < 0)),
                     "min": lambda *v: min(v), "max": lambda *v: max(v)}
        try:
            value = functions[name](*values)
        except (OverflowError, ValueError):
            raise _Refuse(f"number out of range in {name}()", node) from None
        return self._numeric(tree, value, node)


# --------------------------------------------------------------------------- the walk


class _Walker:
    """Iterative whitelist walk of one parsed expression into the tuple tree."""

    def __init__(self, declared: Callable[[str], str | None], coordinates: Container[str]):
        self.declared = declared
        self.coordinates = coordinates
        self.build = _Builder()
        self.operands = 0

    def walk(self, root: ast.AST):
        """Post-order walk with an explicit stack: ``(ast node, children)`` frames."""
        results: list = []
        stack: list = [(root, None)]
        while stack:
            node, children = stack.pop()
            if children is None:
                children = self._children(node)
                if children:
                    stack.append((node, children))
                    stack.extend((child, None) for child in reversed(children))
                    continue
                children = []
            built = [results.pop() for _ in children][::-1]
            results.append(self._node(node, built))
        tree = results[0]
        depth = _depth(tree)
        if depth > MAX_DEPTH:
            raise _Refuse(f"expression nested more than {MAX_DEPTH} levels deep ({depth})")
        return tree

    # which sub-expressions a node has (checked before descending)
    def _children(self, node: ast.AST) -> list:
        if isinstance(node, ast.Constant):
            return []
        if isinstance(node, ast.Name):
            return []
        if isinstance(node, ast.UnaryOp):
            if not isinstance(node.op, (ast.USub, ast.UAdd)):
                raise _Refuse(f"operator {type(node.op).__name__} is not allowed", node)
            return [node.operand]
        if isinstance(node, ast.BinOp):
            chain = self._chain(node)
            if chain is not None:
                return [operand for _, operand in chain]
            if not isinstance(node.op, ast.Pow):
                raise _Refuse(f"operator {type(node.op).__name__} is not allowed{_HINTS.get(type(node.op), '')}",
                              node)
            return [node.left, node.right]
        if isinstance(node, ast.Call):
            self._check_call(node)
            return [] if node.func.id == "dot" else list(node.args)
        raise _Refuse(f"{_describe(node)} is not allowed", node)

    @staticmethod
    def _chain(node: ast.BinOp):
        """Operands of a left-associative chain of ``+ -`` (or ``* /``) with their signs, or None."""
        family = _CHAIN_ADD if isinstance(node.op, _CHAIN_ADD) else _CHAIN_MUL if isinstance(node.op, _CHAIN_MUL) \
            else None
        if family is None:
            return None
        pairs = []
        while isinstance(node, ast.BinOp) and isinstance(node.op, family):
            pairs.append((-1 if isinstance(node.op, (ast.Sub, ast.Div)) else 1, node.right))
            node = node.left
        pairs.append((1, node))
        return pairs[::-1]

    def _check_call(self, node: ast.Call) -> None:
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
            return
        if name not in FUNCTIONS:
            allowed = ", ".join(sorted(FUNCTIONS) + ["dot"])
            raise _Refuse(f"unknown function {name!r} (allowed: {allowed})", node)
        arity = FUNCTIONS[name][1]
        if (arity is None and len(node.args) < 2) or (arity is not None and len(node.args) != arity):
            need = "at least 2 arguments" if arity is None else f"{arity} argument{'s' * (arity > 1)}"
            raise _Refuse(f"{name}() takes {need}", node)

    def _count(self, node) -> None:
        self.operands += 1
        if self.operands > MAX_OPERANDS:
            raise _Refuse(f"expression has more than {MAX_OPERANDS} terms", node)

    # the tree node of an ast node whose children are built
    def _node(self, node: ast.AST, built: list):
        if isinstance(node, ast.Constant):
            self._count(node)
            return _literal(node.value, node).tree()
        if isinstance(node, ast.Name):
            self._count(node)
            return self._name(node)
        if isinstance(node, ast.UnaryOp):
            return self.build.neg(built[0], node) if isinstance(node.op, ast.USub) else built[0]
        if isinstance(node, ast.BinOp):
            chain = self._chain(node)
            if chain is None:
                return self.build.pow(built[0], built[1], node)
            signs = [sign for sign, _ in chain]
            if isinstance(node.op, _CHAIN_ADD):
                return self.build.add(list(zip(signs, built)), node)
            return self.build.mul(list(zip(signs, built)), node)
        name = node.func.id
        if name == "dot":
            self._count(node)
            return ("dot", node.args[0].id)
        return self.build.call(name, tuple(built), node)

    def _name(self, node: ast.Name):
        name = node.id
        if name.startswith("__"):
            raise _Refuse(f"dunder name {name!r} is not allowed", node)
        if name in FUNCTIONS or name == "dot":
            raise _Refuse(f"function {name!r} used without a call", node)
        problem = self.declared(name)
        if problem:
            raise _Refuse(problem, node)
        return ("name", name)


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
    node, text = _syntax(text, source, key)
    walker = _Walker(_checker(names, later), coordinates)
    try:
        return walker.walk(node)
    except _Refuse as refusal:
        raise _error(source, key, text, refusal.what, refusal.node) from None


def parse_condition(text, *, source: str, key: str, names: Container[str], coordinates: Container[str] = ()):
    """Parse ``"lhs > rhs"`` (or ``<``, ``>=``, ``<=``) into a tree that is positive iff it holds.

    ``a > b`` gives ``a - b`` and ``a < b`` gives ``b - a`` (every consumer tests
    ``tree > 0``: the boundary itself is invalid). ``a >= b`` gives ``1 + sign(a - b)`` (0 below
    the boundary, 1 on it, 2 above; NaN where ``a - b`` is), ``a <= b`` gives ``1 + sign(b - a)``:
    the boundary is valid. (Both used to be read as the strict comparison: ``c1 >= 0`` called the
    undamped set ``c1 = 0`` invalid.)
    """
    node, text = _syntax(text, source, key)
    if not (isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _COMPARE):
        raise _error(source, key, text, "a condition must be one comparison 'lhs > rhs' or 'lhs < rhs'")
    walker = _Walker(_checker(names, None), coordinates)
    try:
        left, right = walker.walk(node.left), walker.walk(node.comparators[0])
        greater = isinstance(node.ops[0], (ast.Gt, ast.GtE))
        margin = walker.build.add([(1, left), (-1, right)] if greater else [(1, right), (-1, left)], node)
        if isinstance(node.ops[0], (ast.Gt, ast.Lt)):
            return margin
        one = _Number(Fraction(1), True).tree()
        return walker.build.add([(1, one), (1, walker.build.call("sign", (margin,), node))], node)
    except _Refuse as refusal:
        raise _error(source, key, text, refusal.what, refusal.node) from None


# --------------------------------------------------------------------------- consumers (iterative)


def children(tree) -> tuple:
    """The sub-trees of one node (none for ``num``, ``name``, ``dot``)."""
    kind = tree[0]
    if kind in ("num", "name", "dot"):
        return ()
    if kind in ("neg", "inv"):
        return (tree[1],)
    if kind in ("add", "mul"):
        return tree[1]
    if kind == "call":
        return tree[2]
    return (tree[1], tree[2])  # pow


def _depth(tree) -> int:
    deepest, stack = 0, [(tree, 1)]
    while stack:
        node, level = stack.pop()
        deepest = max(deepest, level)
        stack.extend((child, level + 1) for child in children(node))
    return deepest


def _collect(tree, kind: str) -> set[str]:
    """The names carried by every node of ``kind`` ("name" or "dot") in a tree."""
    found, stack = set(), [tree]
    while stack:
        node = stack.pop()
        if node[0] == kind:
            found.add(node[1])
        stack.extend(children(node))
    return found


def names_in(tree) -> set[str]:
    """Every ``name`` (not ``dot``) referenced by a tree."""
    return _collect(tree, "name")


def dots_in(tree) -> set[str]:
    """Coordinates whose velocity ``dot(x)`` a tree references."""
    return _collect(tree, "dot")


def _leaf(node, namespace: Mapping, velocities: Mapping | None):
    import sympy as sp

    kind = node[0]
    if kind == "num":
        return sp.Rational(node[1]) if "e" not in node[1].lower() else sp.Float(node[1])
    if kind == "name":
        return namespace[node[1]]
    return velocities[node[1]]


def _combine(node, args: list):
    import sympy as sp

    kind = node[0]
    if kind == "neg":
        return -args[0]
    if kind == "inv":
        return 1 / args[0]
    if kind == "add":
        return sp.Add(*args)
    if kind == "mul":
        return sp.Mul(*args)
    if kind == "pow":
        return args[0] ** args[1]
    from .functions import OVERRIDES

    function = OVERRIDES.get(node[1]) or getattr(sp, FUNCTIONS[node[1]][0])
    return function(*args)


def to_sympy(tree, namespace: Mapping, velocities: Mapping | None = None):
    """Build the sympy expression of a tree (post-order, iterative).

    ``namespace`` maps every name to a sympy object (symbol or expression);
    ``velocities`` maps coordinate names to their velocity symbols (for ``dot``).
    """
    results: list = []
    stack: list = [(tree, False)]
    while stack:
        node, expanded = stack.pop()
        subtrees = children(node)
        if not subtrees:
            results.append(_leaf(node, namespace, velocities))
        elif not expanded:
            stack.append((node, True))
            stack.extend((child, False) for child in reversed(subtrees))
        else:
            args = results[len(results) - len(subtrees):]
            del results[len(results) - len(subtrees):]
            results.append(_combine(node, args))
    return results[0]
