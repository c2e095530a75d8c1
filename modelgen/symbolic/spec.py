"""Model-definition files (TOML) -> :class:`ModelSpec`, checked but not yet symbolic.

Three kinds of file (see ``docs/model-files.md``):

* a **mechanics** file (``[mechanics]``): parameters, definitions, coordinates with a
  mass and a force expression, the contact quantities it provides (``[contact]``), the
  friction coefficient it needs from a law (``[friction] coefficient``), algebraic
  coordinates with a residual, validity conditions and the operating point the study
  evaluates (``[operating_point]``);
* a **friction-law** file (``[law]``): parameters, definitions, first-order states with
  rate expressions, the contact quantities it uses (``inputs``), the coefficient it
  supplies, the measurement-column mapping (``[measured]``), the tribometer -> model
  similarity (``[similarity]``), identification settings (``[fit]``) and the outputs
  that carry model-error bands (``[uncertainty]``);
* a **composed model** (``[model]``): name, title, ``mechanics`` and ``friction`` paths
  (relative to the composed file) and optional ``[defaults]`` overrides.

Every expression is parsed by :mod:`modelgen.symbolic.expressions` (never evaluated); every
mistake is a one-line :class:`ModelFileError` naming the file and the key. No sympy is
imported here, so loading a model is fast.

Names are compared after the NFKC normalisation Python's parser applies to identifiers
(``ｍ`` is ``m``): every table key and every name given as a value is normalised, and two
spellings of one name in a table are an error, never a silent merge. Names are at most
:data:`MAX_NAME` characters; model, mechanics and law names (they become file names and
C symbols) are ASCII. Names the derivation creates (:func:`reserved_names`: the velocity
``<coordinate>_dot`` and the steady-state value ``<coordinate>_0`` of every MAD
coordinate) may not be declared. A model file is at most :data:`MAX_FILE_BYTES` bytes.
"""

from __future__ import annotations

import hashlib
import keyword
import math
import re
import tomllib
import unicodedata
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from . import expressions
from ..errors import ModelFileError
from ..paths import models_dir

_IDENT_HINT = "letters, digits and '_', not starting with a digit or '_', not a Python keyword"
#: longest name (parameter, coordinate, state, ..., model) in characters
MAX_NAME = 64
#: largest model-definition file read
MAX_FILE_BYTES = 1_000_000
_ASCII_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
#: model names whose generated files would shadow the eigen kernel's (csrc/mg_eig.h)
RESERVED_MODEL_NAMES = frozenset({"mg_eig"})


@dataclass(frozen=True)
class Parameter:
    """One model parameter: default value, unit (text) and a one-line description."""

    name: str
    default: float
    unit: str
    description: str
    source: str = ""
    #: declared sign: +1 ("positive"), -1 ("negative") or 0 (either; the default)
    sign: int = 0


#: the values of a parameter's ``sign`` key and the sign each declares
PARAMETER_SIGNS = {"positive": 1, "negative": -1, "any": 0}


@dataclass(frozen=True)
class Coordinate:
    """A mechanical degree of freedom ``mass * x'' = force``; trees from :mod:`expressions`."""

    name: str
    mass: tuple
    force: tuple
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class Algebraic:
    """An algebraic coordinate (e.g. the friction force ``F_r``) fixed by ``residual = 0``."""

    name: str
    residual: tuple
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class State:
    """A first-order friction state ``state' = rate``."""

    name: str
    rate: tuple
    unit: str = ""
    description: str = ""
    pause: str = "frozen"     # in pauses between applications: "frozen" or "law" (follows its rate at rest)


#: what a state does in the pauses between applications of a generated procedure
PAUSE_MODES = ("frozen", "law")


@dataclass(frozen=True)
class Condition:
    """A validity condition ``tree > 0`` as written (``text``) with its failure reason."""

    text: str
    tree: tuple
    reason: str
    source: str = ""


@dataclass(frozen=True)
class Quantity:
    """A named expression (definition or contact quantity)."""

    name: str
    tree: tuple
    text: str
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class OperatingPoint:
    """Where the study evaluates the model (mechanics ``[operating_point]``).

    quantities: contact quantities whose values at the model's steady state (velocities
    zero, default parameters) are the friction law's inputs at the operating point;
    description: one line for the report.
    """

    quantities: tuple[str, ...]
    description: str = ""


@dataclass(frozen=True)
class Similarity:
    """Tribometer -> model similarity of a friction law (law ``[similarity]``).

    quantity: tree of the matched law-level quantity (an expression of the inputs and of
    definitions that use only inputs), ``text`` as written. The scale factor is
    ``s = quantity(model operating point) / quantity(tribometer reference)``.
    exponents: law parameter or state -> {dimension -> exponent}; dimensions ``quantity``
    (the model value is ``p * s**e``) and ``time`` (the parameter's dimension in seconds
    with the inputs held fixed: making the law's rates ``f`` times faster maps
    ``p -> p * f**(-e)``).
    """

    quantity: tuple
    text: str
    exponents: dict[str, dict[str, float]]


@dataclass(frozen=True)
class FitSpec:
    """Identification settings of a law (law ``[fit]``).

    fixed: parameters held at their defaults; shared: parameters with one value for the
    whole procedure (fitted jointly across applications); bounds: parameter -> (lo, hi);
    strategy: "auto" or a strategy name; initial_state: unmeasured state -> "steady"
    (its steady state at the first input) or "free" (an extra unknown per application);
    ranges: ``"coefficient"`` or a measured state -> (lo, hi), the values its measured
    column may take (a sample outside fails the application); the coefficient's default is
    :data:`COEFFICIENT_RANGE` whichever column it is compared with.
    """

    fixed: tuple[str, ...] = ()
    shared: tuple[str, ...] = ()
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    strategy: str = "auto"
    initial_state: dict[str, str] = field(default_factory=dict)
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class AdmissibleSpec:
    """Where a law is physical (law ``[admissible]``).

    bounds: parameter -> (lo, hi), closed, either end may be infinite (``inf`` in TOML);
    conditions: :class:`Condition` on the parameters alone (``tree > 0`` holds);
    relax: the law's own dynamics must relax (every eigenvalue of the Jacobian of its rates
    with respect to its states negative at the operating point).
    """

    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    conditions: tuple[Condition, ...] = ()
    relax: bool = False

    @property
    def declared(self) -> bool:
        return bool(self.bounds or self.conditions or self.relax)


SIMILARITY_DIMENSIONS = ("quantity", "time")
#: largest |exponent| of ``[similarity.exponents]``: physical dimensions have small powers, and the
#: time-scale sweep reaches f = 1e3, so 1e3**10 = 1e30 stays far from overflow
MAX_SIMILARITY_EXPONENT = 10.0
FIT_STRATEGIES = ("auto", "equation-error", "algebraic", "output-error", "output-error-trend")
INITIAL_STATES = ("steady", "free")
#: reserved ``[measured]`` key: the column the law's coefficient is compared with
COEFFICIENT_KEY = "coefficient"
#: the column the coefficient is compared with unless ``[measured]`` says otherwise
DEFAULT_COEFFICIENT_COLUMN = "mu"
#: smallest and largest magnitude of a (non-zero) parameter value in a model file
PARAMETER_MAGNITUDE = (1e-100, 1e100)
#: the values a measured coefficient of friction may take unless ``[fit] ranges`` says otherwise
COEFFICIENT_RANGE = (0.0, 2.0)


@dataclass(frozen=True)
class MechanicsSpec:
    name: str
    title: str
    path: Path
    parameters: dict[str, Parameter]
    definitions: dict[str, Quantity]
    coordinates: tuple[Coordinate, ...]
    contact: dict[str, Quantity]
    coefficient: str
    algebraic: tuple[Algebraic, ...]
    validity: tuple[Condition, ...]
    document: dict = field(repr=False, default_factory=dict)
    operating_point: OperatingPoint | None = None


@dataclass(frozen=True)
class LawSpec:
    name: str
    title: str
    path: Path
    parameters: dict[str, Parameter]
    inputs: tuple[str, ...]
    definitions: dict[str, Quantity]
    states: tuple[State, ...]
    coefficient: tuple
    coefficient_text: str
    measured: dict[str, str]
    validity: tuple[Condition, ...]
    document: dict = field(repr=False, default_factory=dict)
    similarity: Similarity | None = None
    fit: FitSpec = field(default_factory=FitSpec)
    bands: tuple[str, ...] = ()
    admissible: AdmissibleSpec = field(default_factory=AdmissibleSpec)

    @property
    def coefficient_symbol(self) -> str | None:
        """The coefficient's name when it is a bare state or parameter, else None."""
        return self.coefficient[1] if self.coefficient[0] == "name" else None

    def outputs(self) -> dict[str, str]:
        """Compared outputs: output name -> measurement column.

        Every measured state is an output under its own name; the coefficient is an output
        too (compared with ``[measured] coefficient`` or the ``mu`` column), named after
        itself when it is a state or parameter, else after its column.
        """
        states = [s.name for s in self.states]
        out = {s: self.measured[s] for s in states if s in self.measured}
        symbol = self.coefficient_symbol
        if symbol in out:
            return out
        column = self.measured.get(COEFFICIENT_KEY) or (self.measured.get(symbol) if symbol else None)
        column = column or DEFAULT_COEFFICIENT_COLUMN
        out = {(symbol or column): column, **out}
        return out

    @property
    def coefficient_output(self) -> str:
        """The coefficient's name among :meth:`outputs`: its own when it is a state or a
        parameter, else its column's (``[measured] coefficient``, by default ``mu``)."""
        symbol = self.coefficient_symbol
        if symbol:
            return symbol
        return self.measured.get(COEFFICIENT_KEY) or DEFAULT_COEFFICIENT_COLUMN


@dataclass(frozen=True)
class ModelSpec:
    """A composed model: mechanics + friction law + default overrides.

    ``files``: (composed file, mechanics file, law file); ``hash``: sha256 hex over the
    bytes of those files; ``parameters``: name -> :class:`Parameter`, mechanics first
    then law, with the composed file's ``[defaults]`` applied. ``mechanics`` is a
    :class:`MechanicsSpec`, or a :class:`modelgen.fe.spec.MatrixMechanicsSpec` for a model
    whose mechanics are matrices.
    """

    name: str
    title: str
    path: Path
    files: tuple[Path, ...]
    hash: str
    mechanics: MechanicsSpec
    law: LawSpec
    parameters: dict[str, Parameter]
    overrides: dict[str, float]
    document: dict = field(repr=False, default_factory=dict)


# --------------------------------------------------------------------------- reading


def read_toml(path: Path) -> dict:
    """Parse a TOML file; a syntax error or unreadable file is one :class:`ModelFileError`."""
    path = Path(path)
    try:
        if not path.is_file():
            raise ModelFileError("not a regular file", source=str(path))
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ModelFileError(f"model file larger than {MAX_FILE_BYTES} bytes ({size})", source=str(path))
        data = path.read_bytes()
    except OSError as exc:
        raise ModelFileError(f"cannot read model file: {exc.strerror}", source=str(path)) from None
    try:
        document = tomllib.loads(data.decode("utf-8-sig"))   # a byte-order mark (Windows editors) is no error
    except UnicodeDecodeError:
        raise ModelFileError("model file is not UTF-8 text", source=str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelFileError(f"malformed TOML: {exc}", source=str(path)) from None
    except RecursionError:
        raise ModelFileError("malformed TOML: nested too deeply", source=str(path)) from None
    return _normalised_keys(document, str(path))


def normalise(name: str) -> str:
    """A name as Python's parser reads it (NFKC)."""
    return unicodedata.normalize("NFKC", name)


def written_name_problem(name: str) -> str:
    """Why ``name`` is refused although its NFKC form is a name ("" if it is not): Python's
    tokenizer reads a name *before* normalising it, so ``μ₀`` (a subscript digit) or ``k²``
    is no name in an expression, while NFKC would make it ``μ0`` or ``k2`` (another name,
    perhaps a declared one). Such a key or name is refused rather than read as its NFKC form."""
    canonical = normalise(name)
    if canonical == name or name.isidentifier() or not canonical.isidentifier():
        return ""
    bad = next((ch for i, ch in enumerate(name) if not ("a" + name[:i + 1]).isidentifier()), name[0])
    return (f"{name!r} is not a name as written: {bad!r} (U+{ord(bad):04X} {unicodedata.name(bad, '?')}) "
            f"cannot be used in an expression, and Unicode normalisation (NFKC) would read it as "
            f"{canonical!r}; write {canonical!r}")


def _normalised_keys(document: dict, source: str) -> dict:
    """Copy of a TOML document with every table key NFKC-normalised (iterative walk).

    Two keys of one table that normalise to the same name are an error naming both.
    """
    root: dict = {}
    stack = [(document, root, "")]
    while stack:
        old, new, where = stack.pop()
        items = old.items() if isinstance(old, dict) else enumerate(old)
        for key, value in items:
            label = key
            if isinstance(old, dict):
                problem = written_name_problem(key)
                if problem:
                    raise ModelFileError(f"key {where + key!r}: {problem}", source=source)
                label = normalise(key)
                if label in new:
                    first = next(k for k in old if normalise(k) == label)
                    raise ModelFileError(f"key {where + label!r}: {key!r} and {first!r} are the same name "
                                         "after Unicode normalisation (NFKC), as Python reads it", source=source)
            if isinstance(value, (dict, list)):
                child = {} if isinstance(value, dict) else [None] * len(value)
                stack.append((value, child, f"{where}{label}." if isinstance(old, dict) else
                              f"{where.rstrip('.')}[{label}]."))
                value = child
            if isinstance(old, dict):
                new[label] = value
            else:
                new[key] = value
    return root


class ModelFile:
    """Helpers that read typed fields out of one TOML document with precise errors."""

    def __init__(self, path: Path, document: dict):
        self.path = path
        self.source = str(path)
        self.doc = document

    def fail(self, key: str, message: str) -> ModelFileError:
        return ModelFileError(f"key {key!r}: {message}", source=self.source)

    def table(self, key: str, required: bool = False) -> dict:
        node = self.doc
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                if required:
                    raise self.fail(key, "missing table")
                return {}
            node = node[part]
        if not isinstance(node, dict):
            raise self.fail(key, f"expected a table, got {type(node).__name__}")
        return node

    def text(self, table: dict, key: str, where: str, required: bool = True, default: str = "") -> str:
        if key not in table:
            if required:
                raise self.fail(f"{where}.{key}", "missing")
            return default
        value = table[key]
        if not isinstance(value, str):
            raise self.fail(f"{where}.{key}", f"expected a string, got {type(value).__name__}")
        return value

    def ident(self, name: str, where: str, ascii_only: bool = False) -> str:
        """The name as Python reads it (NFKC), checked; ``ascii_only`` for names that become file names."""
        if not isinstance(name, str):
            raise self.fail(where, f"expected a name string, got {type(name).__name__}")
        shown = name if len(name) <= 40 else name[:39] + "…"
        if len(name) > MAX_NAME:
            raise self.fail(where, f"{shown!r} is longer than {MAX_NAME} characters ({len(name)})")
        if written_name_problem(name):
            raise self.fail(where, written_name_problem(name))
        canonical = normalise(name)
        if (not canonical.isidentifier() or canonical.startswith("_") or keyword.iskeyword(canonical)
                or canonical in expressions.FUNCTIONS or canonical == "dot"):
            raise self.fail(where, f"{shown!r} is not a usable name ({_IDENT_HINT}, not a function name)")
        if ascii_only and not _ASCII_NAME.match(canonical):
            raise self.fail(where, f"{shown!r} is not a usable name here (ASCII letters, digits and '_', "
                                   "starting with a letter: it becomes file names and C symbols)")
        return canonical

    def new_name(self, name: str, where: str, names: set[str], declared_as: str = "") -> str:
        """A name being declared at ``where``: usable (:meth:`ident`) and not yet among ``names``
        (not added to them); ``declared_as`` ends the clash message (e.g. " (parameter, ...)")."""
        canonical = self.ident(name, where)
        if canonical in names:
            raise self.fail(where, f"{canonical!r} is already declared{declared_as}")
        return canonical

    def parameter_entries(self, key: str, parameters) -> Iterator[tuple[str, object, str]]:
        """The entries ``(name, value, where)`` of the table ``key``, whose keys must be among
        ``parameters`` (names, listed in that order by the error); each is checked as it is reached."""
        for pname, value in self.table(key).items():
            where = f"{key}.{pname}"
            if pname not in parameters:
                raise self.fail(where, f"unknown parameter {pname!r} (parameters: {', '.join(parameters)})")
            yield pname, value, where

    def expression_record(self, entry, where: str, scopes: dict[str, dict], shape: str) -> dict[str, tuple]:
        """The expressions of a table ``{<key> = "expression", ..., unit = "...", description =
        "..."}`` (``shape`` shows it in the error) as ``{key: tree}``; ``scopes``: expression key
        -> the keywords of :func:`expressions.parse` (``names``, ``coordinates``), parsed in that
        order. Its unit and description: :meth:`unit_and_description`."""
        if not isinstance(entry, dict):
            raise self.fail(where, f"expected a table {shape}")
        self.unknown_keys(entry, {*scopes, "unit", "description"}, where)
        return {key: expressions.parse(self.text(entry, key, where), source=self.source, key=f"{where}.{key}",
                                       **scope)
                for key, scope in scopes.items()}

    def unit_and_description(self, entry: dict, where: str) -> tuple[str, str]:
        """The optional ``unit`` and ``description`` strings of a table ("" when absent)."""
        return self.text(entry, "unit", where, False), self.text(entry, "description", where, False)

    def unknown_keys(self, table: dict, allowed: set[str], where: str) -> None:
        extra = sorted(set(table) - allowed)
        if extra:
            raise self.fail(f"{where}.{extra[0]}" if where else extra[0],
                            f"unknown key (allowed here: {', '.join(sorted(allowed))})")

    def parameters(self, key: str = "parameters") -> dict[str, Parameter]:
        out: dict[str, Parameter] = {}
        for name, entry in self.table(key).items():
            where = f"{key}.{name}"
            self.ident(name, where)
            if not isinstance(entry, dict):
                raise self.fail(where, "expected a table {default = ..., unit = ..., description = ...}")
            self.unknown_keys(entry, {"default", "unit", "description", "sign"}, where)
            if "default" not in entry:
                raise self.fail(f"{where}.default", "missing")
            default = self.parameter_value(entry["default"], f"{where}.default")
            sign = self.sign(entry, where, default)
            out[name] = Parameter(name, default, self.text(entry, "unit", where),
                                  self.text(entry, "description", where), self.source, sign)
        return out

    def sign(self, entry: dict, where: str, default: float) -> int:
        """The declared sign of a parameter entry (``sign = "positive" | "negative" | "any"``;
        absent: 0, either sign); the default must have it."""
        if "sign" not in entry:
            return 0
        text = entry["sign"]
        if text not in PARAMETER_SIGNS:
            raise self.fail(f"{where}.sign", f"expected one of {', '.join(PARAMETER_SIGNS)}, got {text!r}")
        sign = PARAMETER_SIGNS[text]
        if sign and not default * sign > 0:
            raise self.fail(f"{where}.sign", f"the default {default:g} is not {text}")
        return sign

    def interval(self, value, where: str) -> tuple[float, float]:
        """``[lo, hi]``: two finite numbers with lo < hi."""
        if not isinstance(value, list) or len(value) != 2:
            raise self.fail(where, "expected [lo, hi]")
        lo, hi = (self.number(item, where) for item in value)
        if not lo < hi:
            raise self.fail(where, f"lower bound {lo:g} is not below the upper bound {hi:g}")
        return lo, hi

    def parameter_value(self, value, where: str) -> float:
        """A parameter value: a finite number of magnitude within :data:`PARAMETER_MAGNITUDE`
        (or zero); beyond it the squares and products of the derivation and the eigenvalue
        computation overflow or underflow in double precision."""
        number = self.number(value, where)
        lo, hi = PARAMETER_MAGNITUDE
        if number != 0 and not lo <= abs(number) <= hi:
            raise self.fail(where, f"{number:g} is outside the magnitudes a parameter may have ({lo:g} to {hi:g}, "
                                   "or 0); give it in another unit")
        return number

    def number(self, value, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(where, f"expected a finite number, got {value!r}")
        return float(value)

    def definitions(self, key: str, names: set[str], coordinates: set[str]) -> dict[str, Quantity]:
        """Definitions in file order; each may use only names declared above it."""
        table = self.table(key)
        pending = {name: f"{key}.{name}" for name in table}
        out: dict[str, Quantity] = {}
        for name, value in table.items():
            where = f"{key}.{name}"
            self.new_name(name, where, names)
            del pending[name]
            text, unit, description = self.expression_entry(value, where)
            tree = expressions.parse(text, source=self.source, key=where, names=names, coordinates=coordinates,
                                     later=pending)
            out[name] = Quantity(name, tree, text, unit, description)
            names.add(name)
        return out

    def expression_entry(self, value, where: str) -> tuple[str, str, str]:
        """``"expr"`` or ``{expression = "expr", unit = ..., description = ...}``."""
        if isinstance(value, str):
            return value, "", ""
        if isinstance(value, dict):
            self.unknown_keys(value, {"expression", "unit", "description"}, where)
            return (self.text(value, "expression", where), *self.unit_and_description(value, where))
        raise self.fail(where, f"expected an expression string or table, got {type(value).__name__}")

    def conditions(self, names: set[str], coordinates: set[str], key: str = "validity",
                   entries=None) -> tuple[Condition, ...]:
        """The array of tables ``[[key]]`` (``entries``: its value when it sits inside another
        table, e.g. ``[[admissible.conditions]]``), each ``{condition, reason}``, parsed."""
        entries = self.doc.get(key, []) if entries is None else entries
        if not isinstance(entries, list):
            raise self.fail(key, f"expected an array of tables [[{key}]]")
        out = []
        for index, entry in enumerate(entries):
            where = f"{key}[{index}]"
            if not isinstance(entry, dict):
                raise self.fail(where, "expected a table {condition = ..., reason = ...}")
            self.unknown_keys(entry, {"condition", "reason"}, where)
            text = self.text(entry, "condition", where)
            tree = expressions.parse_condition(text, source=self.source, key=f"{where}.condition", names=names,
                                               coordinates=coordinates)
            reason = self.text(entry, "reason", where, required=False, default=f"violates {text}")
            out.append(Condition(text, tree, reason, self.source))
        return tuple(out)


def declare(file: ModelFile, names: set[str], new: list[str] | dict, where: str) -> list[str]:
    """Check and add names (normalised); returns them in order."""
    out = []
    for name in new:
        name = file.ident(name, f"{where}.{name}")
        file.new_name(name, f"{where}.{name}", names)
        names.add(name)
        out.append(name)
    return out


# --------------------------------------------------------------------------- mechanics


def read_mechanics(path: Path) -> MechanicsSpec:
    """Read and check a mechanics file (see module doc)."""
    file = ModelFile(path, read_toml(path))
    file.unknown_keys(file.doc, {"mechanics", "parameters", "definitions", "coordinates", "contact", "friction",
                                 "algebraic", "validity", "operating_point"}, "")
    head = file.table("mechanics", required=True)
    file.unknown_keys(head, {"name", "title", "description", "reference"}, "mechanics")
    name = file.ident(file.text(head, "name", "mechanics"), "mechanics.name", ascii_only=True)
    parameters = file.parameters()
    names = set(parameters)

    coord_table = file.table("coordinates", required=True)
    if not coord_table:
        raise file.fail("coordinates", "declare at least one coordinate")
    coordinates = set(coord_table)
    declare(file, names, coord_table, "coordinates")
    algebraic_table = file.table("algebraic")
    friction = file.table("friction")
    file.unknown_keys(friction, {"coefficient"}, "friction")
    coefficient = file.ident(file.text(friction, "coefficient", "friction", required=bool(algebraic_table),
                                       default=""), "friction.coefficient") if friction or algebraic_table else ""

    definitions = file.definitions("definitions", names, coordinates)
    contact_names = set(names)
    contact = {}
    for qname, value in file.table("contact").items():
        where = f"contact.{qname}"
        file.new_name(qname, where, names)
        text, unit, description = file.expression_entry(value, where)
        tree = expressions.parse(text, source=file.source, key=where, names=contact_names, coordinates=coordinates)
        contact[qname] = Quantity(qname, tree, text, unit, description)
    names |= set(contact)
    declare(file, names, algebraic_table, "algebraic")
    if coefficient:
        declare(file, names, [coefficient], "friction.coefficient")

    coords = []
    for cname, entry in coord_table.items():
        where = f"coordinates.{cname}"
        trees = file.expression_record(entry, where, {"mass": {"names": set(parameters) | set(definitions)},
                                                      "force": {"names": names, "coordinates": coordinates}},
                                       "{mass = ..., force = ...}")
        coords.append(Coordinate(cname, trees["mass"], trees["force"], *file.unit_and_description(entry, where)))
    algebraic = []
    for aname, entry in algebraic_table.items():
        where = f"algebraic.{aname}"
        residual = file.expression_record(entry, where, {"residual": {"names": names, "coordinates": coordinates}},
                                          "{residual = ...}")["residual"]
        if aname not in expressions.names_in(residual):
            raise file.fail(f"{where}.residual", f"the residual must contain {aname!r}")
        algebraic.append(Algebraic(aname, residual, *file.unit_and_description(entry, where)))
    validity = file.conditions(names - set(algebraic_table) - {coefficient}, coordinates)
    operating_point = _operating_point(file, contact)
    return MechanicsSpec(name, file.text(head, "title", "mechanics", False, name), path, parameters, definitions,
                         tuple(coords), contact, coefficient, tuple(algebraic), validity, file.doc, operating_point)


def _names_list(file: ModelFile, table: dict, key: str, where: str, allowed, kind: str) -> tuple[str, ...]:
    """An array of names from ``allowed`` (each at most once)."""
    value = table.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise file.fail(f"{where}.{key}", f"expected an array of {kind} names")
    for item in value:
        if item not in allowed:
            raise file.fail(f"{where}.{key}", f"unknown {kind} {item!r} (known: {', '.join(allowed) or 'none'})")
    if len(set(value)) != len(value):
        raise file.fail(f"{where}.{key}", "a name is listed twice")
    return tuple(value)


def _operating_point(file: ModelFile, contact: dict) -> OperatingPoint | None:
    table = file.table("operating_point")
    if "operating_point" not in file.doc:
        return None
    file.unknown_keys(table, {"quantities", "description"}, "operating_point")
    quantities = _names_list(file, table, "quantities", "operating_point", list(contact), "contact quantity")
    if not quantities:
        raise file.fail("operating_point.quantities", "name at least one contact quantity")
    return OperatingPoint(quantities, file.text(table, "description", "operating_point", False))


# --------------------------------------------------------------------------- friction law


def read_law(path: Path) -> LawSpec:
    """Read and check a friction-law file (see module doc)."""
    file = ModelFile(path, read_toml(path))
    file.unknown_keys(file.doc, {"law", "parameters", "definitions", "states", "measured", "validity", "similarity",
                                 "fit", "uncertainty", "admissible"}, "")
    head = file.table("law", required=True)
    file.unknown_keys(head, {"name", "title", "description", "reference", "inputs", "coefficient"}, "law")
    name = file.ident(file.text(head, "name", "law"), "law.name", ascii_only=True)
    parameters = file.parameters()
    names = set(parameters)
    inputs = head.get("inputs", [])
    if not isinstance(inputs, list) or not all(isinstance(item, str) for item in inputs):
        raise file.fail("law.inputs", "expected an array of contact-quantity names, e.g. [\"F_n\", \"v_r\"]")
    inputs = declare(file, names, inputs, "law.inputs")
    state_table = file.table("states")
    declare(file, names, state_table, "states")
    definitions = file.definitions("definitions", names, set())
    states = []
    for sname, entry in state_table.items():
        where = f"states.{sname}"
        pause = "frozen"
        if isinstance(entry, dict):
            file.unknown_keys(entry, {"rate", "unit", "description", "pause"}, where)
        if isinstance(entry, dict) and "pause" in entry:
            entry = {k: v for k, v in entry.items() if k != "pause"}
            pause = state_table[sname]["pause"]
        if pause not in PAUSE_MODES:
            raise file.fail(f"{where}.pause", f"expected one of {', '.join(PAUSE_MODES)}, got {pause!r}")
        rate = file.expression_record(entry, where, {"rate": {"names": names}}, "{rate = ...}")["rate"]
        states.append(State(sname, rate, *file.unit_and_description(entry, where), pause=pause))
    coefficient_text = file.text(head, "coefficient", "law")
    coefficient = expressions.parse(coefficient_text, source=file.source, key="law.coefficient", names=names)
    measured = {}
    for symbol, column in file.table("measured").items():
        where = f"measured.{symbol}"
        if symbol not in names and symbol != COEFFICIENT_KEY:
            raise file.fail(where, f"unknown name {symbol!r} (map a state, parameter, input or "
                                   f"'{COEFFICIENT_KEY}' to a column)")
        if not isinstance(column, str) or not column:
            raise file.fail(where, "expected a column name string")
        measured[symbol] = column
    validity = file.conditions(names, set())
    law = LawSpec(name, file.text(head, "title", "law", False, name), path, parameters, tuple(inputs), definitions,
                  tuple(states), coefficient, coefficient_text, measured, validity, file.doc)
    similarity = _similarity(file, law)
    fit = _fit(file, law)
    bands = _bands(file, law)
    admissible = _admissible(file, law)
    return LawSpec(**{**law.__dict__, "similarity": similarity, "fit": fit, "bands": bands,
                      "admissible": admissible})


def _similarity(file: ModelFile, law: LawSpec) -> Similarity | None:
    if "similarity" not in file.doc:
        return None
    table = file.table("similarity")
    file.unknown_keys(table, {"quantity", "exponents", "description"}, "similarity")
    input_defs = [n for n, q in law.definitions.items() if expressions.names_in(q.tree) <= set(law.inputs)]
    allowed = set(law.inputs) | set(input_defs)
    text = file.text(table, "quantity", "similarity")
    tree = expressions.parse(text, source=file.source, key="similarity.quantity", names=allowed)
    if not expressions.names_in(tree):
        raise file.fail("similarity.quantity", "the matched quantity must use at least one input")
    exponents_table = file.table("similarity.exponents", required=True)
    known = list(law.parameters) + [s.name for s in law.states]
    exponents: dict[str, dict[str, float]] = {}
    for pname, entry in exponents_table.items():
        where = f"similarity.exponents.{pname}"
        if pname not in known:
            raise file.fail(where, f"unknown name {pname!r} (declare the law's parameters and states: "
                                   f"{', '.join(known)})")
        if not isinstance(entry, dict):
            raise file.fail(where, "expected a table such as { quantity = -1, time = -1 } ({} for unchanged)")
        file.unknown_keys(entry, set(SIMILARITY_DIMENSIONS), where)
        exponents[pname] = {dim: _exponent(file, entry.get(dim, 0.0), f"{where}.{dim}")
                            for dim in SIMILARITY_DIMENSIONS}
    for state in law.states:
        exponents.setdefault(state.name, {dim: 0.0 for dim in SIMILARITY_DIMENSIONS})
    return Similarity(tree, text, exponents)


def _exponent(file: ModelFile, value, where: str) -> float:
    """A similarity exponent: a finite number of magnitude at most :data:`MAX_SIMILARITY_EXPONENT`."""
    number = file.number(value, where)
    if abs(number) > MAX_SIMILARITY_EXPONENT:
        raise file.fail(where, f"exponent {number:g} is outside [-{MAX_SIMILARITY_EXPONENT:g}, "
                               f"{MAX_SIMILARITY_EXPONENT:g}] (a dimension's power; the scales reach 1e3, so a "
                               "larger one overflows)")
    return number


def _fit(file: ModelFile, law: LawSpec) -> FitSpec:
    """``[fit]``: fixed and shared parameters, bounds, strategy, initial states and measured ranges."""
    table = file.table("fit")
    if not table:
        return FitSpec()
    file.unknown_keys(table, {"fixed", "shared", "bounds", "strategy", "initial_state", "ranges"}, "fit")
    params = list(law.parameters)
    fixed = _names_list(file, table, "fixed", "fit", params, "parameter")
    shared = _names_list(file, table, "shared", "fit", params, "parameter")
    both = sorted(set(fixed) & set(shared))
    if both:
        raise file.fail("fit.shared", f"parameter {both[0]!r} is also in fit.fixed")
    bounds = _fit_bounds(file, law)
    strategy = file.text(table, "strategy", "fit", required=False, default="auto")
    if strategy not in FIT_STRATEGIES:
        raise file.fail("fit.strategy", f"unknown strategy {strategy!r} (choose from {', '.join(FIT_STRATEGIES)})")
    initial = _initial_states(file, law)
    ranges = _ranges(file, law)
    _check_fixed_coefficient(file, law, fixed, ranges)
    return FitSpec(fixed, shared, bounds, strategy, initial, ranges)


def _fit_bounds(file: ModelFile, law: LawSpec) -> dict[str, tuple[float, float]]:
    """``[fit] bounds``: parameter -> [lo, hi] holding its default and keeping its declared sign."""
    bounds = {}
    for pname, value, where in file.parameter_entries("fit.bounds", list(law.parameters)):
        lo, hi = file.interval(value, where)
        if not lo <= law.parameters[pname].default <= hi:
            raise file.fail(where, f"the default {law.parameters[pname].default:g} lies outside [{lo:g}, {hi:g}]")
        sign = law.parameters[pname].sign
        if sign and not (lo * sign > 0 and hi * sign > 0):
            raise file.fail(where, f"bounds [{lo:g}, {hi:g}] leave the declared sign "
                                   f"({'positive' if sign > 0 else 'negative'}) of {pname!r}")
        bounds[pname] = (lo, hi)
    return bounds


def _initial_states(file: ModelFile, law: LawSpec) -> dict[str, str]:
    """``[fit] initial_state``: state -> one of :data:`INITIAL_STATES`."""
    initial = {}
    states = [s.name for s in law.states]
    for sname, mode in file.table("fit.initial_state").items():
        where = f"fit.initial_state.{sname}"
        if sname not in states:
            raise file.fail(where, f"unknown state {sname!r} (states: {', '.join(states) or 'none'})")
        if mode not in INITIAL_STATES:
            raise file.fail(where, f"expected one of {', '.join(INITIAL_STATES)}, got {mode!r}")
        if sname in law.measured:   # the fits start a measured state at its measured value: the entry would be ignored
            raise file.fail(where, f"{sname!r} is measured (column {law.measured[sname]!r}): a fit starts it at its "
                                   "measured value; initial_state is for unmeasured states")
        initial[sname] = mode
    return initial


def _check_fixed_coefficient(file: ModelFile, law: LawSpec, fixed, ranges: dict) -> None:
    """A coefficient held fixed must have its default inside the coefficient's measured range."""
    symbol = law.coefficient_symbol
    if symbol in fixed and symbol in law.parameters:
        lo, hi = ranges.get(COEFFICIENT_KEY, COEFFICIENT_RANGE)
        if not lo <= law.parameters[symbol].default <= hi:
            raise file.fail("fit.fixed", f"the coefficient {symbol!r} is held at its default "
                                         f"{law.parameters[symbol].default:g}, outside its range [{lo:g}, {hi:g}]")


def _ranges(file: ModelFile, law: LawSpec) -> dict[str, tuple[float, float]]:
    """``[fit] ranges``: ``coefficient`` or a measured state -> [lo, hi] of its measured column."""
    measured_states = [s.name for s in law.states if s.name in law.outputs()]
    allowed = [COEFFICIENT_KEY, *measured_states]
    ranges = {}
    for name, value in file.table("fit.ranges").items():
        where = f"fit.ranges.{name}"
        if name not in allowed:
            raise file.fail(where, f"unknown name {name!r} (give '{COEFFICIENT_KEY}' or a measured state: "
                                   f"{', '.join(allowed)})")
        ranges[name] = file.interval(value, where)
    return ranges


def _admissible(file: ModelFile, law: LawSpec) -> AdmissibleSpec:
    """``[admissible]``: ``bounds = {p = [lo, hi]}`` (``inf`` allowed, the default inside),
    ``[[admissible.conditions]]`` on the parameters (``condition``, ``reason``) and
    ``relax = true`` (the law's own dynamics relax; needs states)."""
    table = file.table("admissible")
    if not table:
        return AdmissibleSpec()
    file.unknown_keys(table, {"bounds", "conditions", "relax", "description"}, "admissible")
    params = list(law.parameters)
    bounds = {}
    for pname, value, where in file.parameter_entries("admissible.bounds", params):
        if not isinstance(value, list) or len(value) != 2 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v) for v in value):
            raise file.fail(where, "expected [lo, hi] (numbers; inf or -inf for an open end)")
        lo, hi = float(value[0]), float(value[1])
        if not lo < hi:
            raise file.fail(where, f"lower bound {lo:g} is not below the upper bound {hi:g}")
        if not lo <= law.parameters[pname].default <= hi:
            raise file.fail(where, f"the default {law.parameters[pname].default:g} lies outside [{lo:g}, {hi:g}]")
        bounds[pname] = (lo, hi)
    conditions = file.conditions(set(params), set(), "admissible.conditions", table.get("conditions", []))
    relax = table.get("relax", False)
    if not isinstance(relax, bool):
        raise file.fail("admissible.relax", f"expected true or false, got {relax!r}")
    if relax and not law.states:
        raise file.fail("admissible.relax", "the law has no states: there are no own dynamics to relax")
    return AdmissibleSpec(bounds, conditions, relax)


def _bands(file: ModelFile, law: LawSpec) -> tuple[str, ...]:
    outputs = list(law.outputs())
    table = file.table("uncertainty")
    file.unknown_keys(table, {"bands"}, "uncertainty")
    if "bands" not in table:
        return tuple(outputs)
    bands = _names_list(file, table, "bands", "uncertainty", outputs, "measured output")
    if not bands:
        raise file.fail("uncertainty.bands", "name at least one measured output")
    return bands


# --------------------------------------------------------------------------- composed model


@dataclass(frozen=True)
class ComposedFile:
    """The ``[model]`` table of a composed model file, checked: ``file`` (its
    :class:`ModelFile`), ``name``, ``title`` and the resolved ``mechanics`` and ``friction``
    paths (files that exist). Shared by the symbolic and the matrix readers."""

    file: ModelFile
    name: str
    title: str
    mechanics: Path
    friction: Path

    @property
    def path(self) -> Path:
        return self.file.path


def read_composed(path: Path) -> ComposedFile:
    """Read and check the ``[model]`` table of a composed model file (not the files it names)."""
    path = Path(path).resolve()
    file = ModelFile(path, read_toml(path))
    if "model" not in file.doc and ("mechanics" in file.doc or "law" in file.doc):
        kind = "mechanics" if "mechanics" in file.doc else "friction-law"
        raise file.fail("model", f"this is a {kind} file; load a composed model file with a [model] table "
                                 "naming mechanics and friction")
    file.unknown_keys(file.doc, {"model", "defaults"}, "")
    head = file.table("model", required=True)
    file.unknown_keys(head, {"name", "title", "description", "mechanics", "friction"}, "model")
    name = file.ident(file.text(head, "name", "model"), "model.name", ascii_only=True)
    if name in RESERVED_MODEL_NAMES:
        raise file.fail("model.name", f"{name!r} is reserved (the eigen kernel's file name); choose another name")
    return ComposedFile(file, name, file.text(head, "title", "model", False, name), _beside(file, head, "mechanics"),
                        _beside(file, head, "friction"))


def composed_parameters(composed: ComposedFile, mechanics: dict[str, Parameter],
                        law: LawSpec) -> tuple[dict[str, Parameter], dict[str, float]]:
    """The composed model's parameters (mechanics first, then law) with its ``[defaults]``
    applied, and those overrides (name -> value). An override keeps the parameter's declared
    sign and lies within the law file's ``[fit] bounds`` and ``[admissible] bounds`` of it
    (the fits start there; the law file's own default is held to both)."""
    file = composed.file
    parameters = dict(mechanics)
    parameters.update(law.parameters)
    overrides = {}
    for pname, value, where in file.parameter_entries("defaults", parameters):
        overrides[pname] = file.parameter_value(value, where)
        old = parameters[pname]
        if old.sign and not overrides[pname] * old.sign > 0:
            raise file.fail(where, f"{overrides[pname]:g} does not have the declared sign "
                                   f"({'positive' if old.sign > 0 else 'negative'}) of {pname!r} in {old.source}")
        _within_law_bounds(file, where, pname, overrides[pname], law)
        parameters[pname] = Parameter(old.name, overrides[pname], old.unit, old.description, file.source, old.sign)
    return parameters, overrides


def _within_law_bounds(file: ModelFile, where: str, pname: str, value: float, law: LawSpec) -> None:
    """A ``[defaults]`` override of a law parameter outside the law's declared bounds is refused."""
    for key, bounds in (("fit.bounds", law.fit.bounds), ("admissible.bounds", law.admissible.bounds)):
        lo, hi = bounds.get(pname, (-math.inf, math.inf))
        if not lo <= value <= hi:
            raise file.fail(where, f"{value:g} lies outside [{lo:g}, {hi:g}], the {key}.{pname} of {pname!r} "
                                   f"in {law.path}")


def read_model(path: Path) -> ModelSpec:
    """Read a composed model file and the mechanics and law files it names."""
    return compose(path, read_mechanics, _check_composition)


def compose(path: Path, read_mechanics_file, check_composition) -> ModelSpec:
    """A composed model file read with the mechanics reader ``read_mechanics_file(path)``
    (symbolic or matrix mechanics) and its law, checked by ``check_composition(mechanics,
    law)`` and for complete similarity exponents, with the ``[defaults]`` applied."""
    composed = read_composed(path)
    mechanics = read_mechanics_file(composed.mechanics)
    law = read_law(composed.friction)
    check_composition(mechanics, law)
    check_similarity_complete(law)
    parameters, overrides = composed_parameters(composed, mechanics.parameters, law)
    files = (composed.path, composed.mechanics, composed.friction)
    return ModelSpec(composed.name, composed.title, composed.path, files, spec_hash(files), mechanics, law,
                     parameters, overrides, composed.file.doc)


def _beside(file: ModelFile, head: dict, key: str) -> Path:
    """The file ``model.<key>`` names: relative to the composed file, else (a bare file
    name such as ``coulomb.toml``) the shipped file of that name."""
    relative = file.text(head, key, "model")
    target = (file.path.parent / relative).resolve()
    if target.is_file():
        return target
    shipped = models_dir() / relative
    if Path(relative).name == relative and shipped.is_file():
        return shipped.resolve()
    names = ", ".join(sorted(p.name for p in models_dir().glob("*.toml")))
    raise file.fail(f"model.{key}", f"file {relative!r} not found beside the model file ({target}) "
                                    f"nor among the shipped files ({names})")


def check_law_inputs(law: LawSpec, mechanics_name: str, mechanics_file: str, provided, where: str = "") -> None:
    """Every input of the law is among the ``provided`` contact quantities of the mechanics
    (one line naming the law file). ``where``: the table the mechanics provides them in,
    for the message (e.g. " in [contact]")."""
    missing = [q for q in law.inputs if q not in provided]
    if missing:
        shown = ", ".join(provided) or "none"
        raise ModelFile(law.path, law.document).fail(
            "law.inputs", f"the law uses contact quantity {missing[0]!r} which mechanics {mechanics_name!r} "
                          f"({mechanics_file}) does not provide{where} (provides: {shown})")


def check_law_names(law: LawSpec, mechanics_name: str, names: set[str]) -> None:
    """No parameter, definition or state of the law clashes with the mechanics' ``names``."""
    law_file = ModelFile(law.path, law.document)
    for kind, declared in (("parameter", law.parameters), ("definition", law.definitions),
                           ("state", [s.name for s in law.states])):
        for name in declared:
            if name in names:
                raise law_file.fail(f"{kind}s.{name}", f"{kind} {name!r} clashes with a name of mechanics "
                                                       f"{mechanics_name!r}")


def _check_composition(mechanics: MechanicsSpec, law: LawSpec) -> None:
    names = (set(mechanics.parameters) | set(mechanics.definitions) | {c.name for c in mechanics.coordinates}
             | {a.name for a in mechanics.algebraic} | set(mechanics.contact))
    check_law_inputs(law, mechanics.name, mechanics.path.name, list(mechanics.contact))
    if not mechanics.coefficient:
        raise ModelFileError(f"key 'friction.coefficient': mechanics {mechanics.name!r} declares no friction "
                             "coefficient for the law to supply", source=str(mechanics.path))
    check_law_names(law, mechanics.name, names)
    law_file = ModelFile(law.path, law.document)
    reserved = reserved_names(mechanics, law)
    mech_file = ModelFile(mechanics.path, mechanics.document)
    for owner, key, name in _declared(mechanics, law):
        if name in reserved:
            where = mech_file if owner == "mechanics" else law_file
            raise where.fail(key, f"{name!r} is reserved: it is the name of {reserved[name]} in the derivation; "
                                  "choose another name")


def reserved_names(mechanics: MechanicsSpec, law: LawSpec) -> dict[str, str]:
    """Names the derivation creates for this pair of files -> what they stand for.

    ``<coordinate>_dot`` (velocity) for every coordinate and ``<name>_0`` (steady-state
    value) for every MAD coordinate (coordinates, algebraic coordinates, law states).
    """
    out = {f"{c.name}_dot": f"the velocity of coordinate {c.name!r}" for c in mechanics.coordinates}
    for name in [c.name for c in mechanics.coordinates] + [a.name for a in mechanics.algebraic] + \
            [st.name for st in law.states]:
        out[f"{name}_0"] = f"the steady-state value of {name!r}"
    return out


def _declared(mechanics: MechanicsSpec, law: LawSpec):
    """(file kind, key, name) of every name the two files declare."""
    for name in mechanics.parameters:
        yield "mechanics", f"parameters.{name}", name
    for name in mechanics.definitions:
        yield "mechanics", f"definitions.{name}", name
    for c in mechanics.coordinates:
        yield "mechanics", f"coordinates.{c.name}", c.name
    for name in mechanics.contact:
        yield "mechanics", f"contact.{name}", name
    for a in mechanics.algebraic:
        yield "mechanics", f"algebraic.{a.name}", a.name
    if mechanics.coefficient:
        yield "mechanics", "friction.coefficient", mechanics.coefficient
    for name in law.parameters:
        yield "law", f"parameters.{name}", name
    for name in law.definitions:
        yield "law", f"definitions.{name}", name
    for st in law.states:
        yield "law", f"states.{st.name}", st.name


def check_similarity_complete(law: LawSpec) -> None:
    """Every law parameter must have its similarity exponents (checked after the
    composition, so a name clash is reported first)."""
    if law.similarity is None:
        return
    missing = [p for p in law.parameters if p not in law.similarity.exponents]
    if missing:
        raise ModelFile(law.path, law.document).fail(
            "similarity.exponents", f"parameter {missing[0]!r} has no exponents (every parameter must be declared; "
                                    "write {} for one that does not change)")


def spec_hash(files) -> str:
    """sha256 hex over the bytes of the given files (length-prefixed, in order)."""
    digest = hashlib.sha256()
    for path in files:
        data = Path(path).read_bytes()
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)
    return digest.hexdigest()
