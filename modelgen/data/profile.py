"""Reading profiles: a small TOML file that says how to read a rig's exports.

A profile names the columns of the export, their units (converted with pint,
:mod:`.units`), sign and scale, the text layout (separator, decimal mark, a units row
under the header), how the files are cut into applications (one per file, per header
block, per stroke of a reciprocating test, or from an id column) and which columns are
derived (the sliding speed from the displacement by the TV-regularised derivative). The
format is documented in ``docs/data.md`` (*Reading profiles*); shipped examples are in
``modelgen/profiles/``. Every mistake is one line naming the file and the key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import UserError
from . import units

#: where the shipped profiles live
PROFILE_DIR = Path(__file__).resolve().parent.parent / "profiles"
#: what a profile can map: the reader's signals and the displacement (for a derived speed)
NAMES = ("time", "mu", "temperature", "normal_force", "velocity", "displacement")
REQUIRED = ("time", "mu")
SPLITS = ("file", "block", "stroke", "column")
SEPARATORS = {"auto": None, ",": ",", ";": ";", "tab": "\t", "\t": "\t", "whitespace": " "}
#: default TVR weight (s^2, signal normalised by its standard deviation) of a derived speed
DERIVE_ALPHA = 1e-3
#: default hysteresis of the stroke split: fraction of the 95th percentile of |signal|
STROKE_HYSTERESIS = 0.1


@dataclass(frozen=True)
class ColumnSpec:
    """How one signal is read: file column, unit, sign/scale, or derived.

    factor/offset: value_read = factor * value_in_file + offset (unit and scale together);
    absolute: take |value| (a signed COF of the return strokes); derive: the signal is
    the TVR derivative of this other profile signal (``velocity`` from ``displacement``),
    with weight ``alpha`` (s^2); optional: absent from a file is not an error.
    """

    name: str
    column: str | None = None
    unit: str = ""
    factor: float = 1.0
    offset: float = 0.0
    absolute: bool = False
    derive: str | None = None
    alpha: float = DERIVE_ALPHA
    optional: bool = False
    note: str = ""

    def describe(self) -> str:
        if self.derive:
            return f"{self.name} = d({self.derive})/dt (TV-regularised, alpha {self.alpha:g} s^2)"
        text = f"{self.name} <- {self.column!r}"
        if self.unit:
            text += f" [{self.unit}]"
        if self.factor != 1.0 or self.offset:
            text += f" x {self.factor:.6g}" + (f" {self.offset:+.6g}" if self.offset else "")
        if self.absolute:
            text += " (absolute value)"
        if self.optional:
            text += " (optional)"
        return text


@dataclass(frozen=True)
class Profile:
    """A validated reading profile (see the module docstring and ``docs/data.md``)."""

    name: str
    source: str
    description: str = ""
    separator: str | None = None          # None: the one that splits the header into most fields
    decimal: str = "."
    units_row: bool = False
    encoding: str = "utf-8"
    pattern: str = "*.csv"                # files taken from a folder
    split: str = "file"
    split_column: str | None = None       # split = "column": the id column
    stroke_column: str | None = None      # split = "stroke": the file column whose sign reverses
    stroke_hysteresis: float = STROKE_HYSTERESIS
    columns: dict = field(default_factory=dict)   # name -> ColumnSpec

    @property
    def absent(self) -> tuple:
        """Reader signals the profile does not map (never required, all NaN)."""
        return tuple(n for n in ("temperature", "normal_force", "velocity") if n not in self.columns)

    def file_columns(self) -> list[str]:
        """Every file column the profile reads (mapped, split and stroke columns)."""
        cols = [c.column for c in self.columns.values() if c.column]
        for extra in (self.split_column, self.stroke_column):
            if extra and extra not in cols:
                cols.append(extra)
        return cols

    def required_columns(self) -> list[str]:
        cols = [c.column for c in self.columns.values() if c.column and not c.optional]
        return cols + [c for c in (self.split_column, self.stroke_column) if c and c not in cols]

    def describe(self) -> dict:
        """The profile as plain data (``data info --json``, summary.json)."""
        return {"name": self.name, "file": self.source, "description": self.description,
                "separator": self.separator or "auto", "decimal": self.decimal, "units_row": self.units_row,
                "split": self.split, "split_column": self.split_column, "stroke_column": self.stroke_column,
                "columns": {n: c.describe() for n, c in self.columns.items()},
                "notes": [c.note for c in self.columns.values() if c.note],
                "absent": list(self.absent)}


def _fail(source: str, key: str, text: str) -> UserError:
    return UserError(f"key {key!r}: {text}", source=source)


def _table(data: dict, key: str, source: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise _fail(source, key, f"expected a table, got {type(value).__name__}")
    return value


def _unknown(table: dict, allowed: set, prefix: str, source: str) -> None:
    for k in table:
        if k not in allowed:
            raise _fail(source, f"{prefix}{k}", f"unknown key (known: {', '.join(sorted(allowed))})")


def _string(table: dict, key: str, prefix: str, source: str, default=None):
    value = table.get(key, default)
    if value is not None and (not isinstance(value, str) or not value.strip()):
        raise _fail(source, prefix + key, f"expected a non-empty text, got {value!r}")
    return value


def _derived(name: str, spec: dict, derive: str, column, where: str, source: str) -> ColumnSpec:
    if name != "velocity" or derive != "displacement":
        raise _fail(source, where + ".derive", "only velocity = { derive = \"displacement\" } is derived "
                    f"(the TV-regularised derivative of the displacement), got {name} from {derive!r}")
    if column is not None:
        raise _fail(source, where, "give either 'column' or 'derive', not both")
    alpha = spec.get("alpha", DERIVE_ALPHA)
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not (math.isfinite(alpha) and alpha > 0):
        raise _fail(source, where + ".alpha", f"expected a positive number of s^2, got {alpha!r}")
    return ColumnSpec(name, derive=derive, alpha=float(alpha))


def _column(name: str, spec, source: str) -> ColumnSpec:
    where = f"columns.{name}"
    if isinstance(spec, str):
        spec = {"column": spec}
    if not isinstance(spec, dict):
        raise _fail(source, where, f"expected a column name or a table, got {spec!r}")
    _unknown(spec, {"column", "unit", "scale", "absolute", "derive", "alpha", "optional"}, where + ".", source)
    derive = _string(spec, "derive", where + ".", source)
    column = _string(spec, "column", where + ".", source)
    if derive is not None:
        return _derived(name, spec, derive, column, where, source)
    if column is None:
        raise _fail(source, where + ".column", "missing: the name of the column in the file")
    unit = spec.get("unit", "")
    if not isinstance(unit, str):
        raise _fail(source, where + ".unit", f"expected a unit text such as \"mm/s\", got {unit!r}")
    scale = spec.get("scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float, str)) or (
            not isinstance(scale, str) and not (math.isfinite(scale) and scale != 0)):
        raise _fail(source, where + ".scale", f"expected a non-zero number or a quantity such as \"25 cm^2\", "
                    f"got {scale!r}")
    for flag in ("absolute", "optional"):
        if not isinstance(spec.get(flag, False), bool):
            raise _fail(source, f"{where}.{flag}", f"expected true or false, got {spec[flag]!r}")
    if name in REQUIRED and spec.get("optional", False):
        raise _fail(source, where + ".optional", f"{name} is always required")
    factor, offset, note = units.conversion(unit or units.TARGET_UNITS[name], name, f"{source}: key '{where}.unit'",
                                            scale)
    return ColumnSpec(name, column=column, unit=unit, factor=factor, offset=offset,
                      absolute=bool(spec.get("absolute", False)), optional=bool(spec.get("optional", False)),
                      note=f"{name}: {note}" if note else "")


def _file_section(data: dict, source: str) -> dict:
    table = _table(data, "file", source)
    _unknown(table, {"separator", "decimal", "units_row", "encoding", "pattern"}, "file.", source)
    sep = table.get("separator", "auto")
    if sep not in SEPARATORS:
        raise _fail(source, "file.separator", f"expected one of auto, ',', ';', tab, whitespace; got {sep!r}")
    decimal = table.get("decimal", ".")
    if decimal not in (".", ","):
        raise _fail(source, "file.decimal", f"expected \".\" or \",\", got {decimal!r}")
    if decimal == "," and SEPARATORS[sep] == ",":
        raise _fail(source, "file.decimal", "a decimal comma needs another separator than the comma")
    units_row = table.get("units_row", False)
    if not isinstance(units_row, bool):
        raise _fail(source, "file.units_row", f"expected true or false, got {units_row!r}")
    encoding = _string(table, "encoding", "file.", source, "utf-8")
    try:
        "".encode(encoding)
    except LookupError:
        raise _fail(source, "file.encoding", f"unknown text encoding {encoding!r}") from None
    return {"separator": SEPARATORS[sep], "decimal": decimal, "units_row": units_row, "encoding": encoding,
            "pattern": _string(table, "pattern", "file.", source, "*.csv")}


def _split_section(data: dict, source: str) -> dict:
    table = _table(data, "applications", source)
    _unknown(table, {"split", "column", "stroke_column", "hysteresis"}, "applications.", source)
    split = table.get("split", "file")
    if split not in SPLITS:
        raise _fail(source, "applications.split", f"expected one of {', '.join(SPLITS)}; got {split!r}")
    column = _string(table, "column", "applications.", source)
    stroke = _string(table, "stroke_column", "applications.", source)
    if split == "column" and column is None:
        raise _fail(source, "applications.column", "split = \"column\" needs the id column")
    if split == "stroke" and stroke is None:
        raise _fail(source, "applications.stroke_column", "split = \"stroke\" needs the column whose sign "
                    "reverses with the sliding direction (the speed or the friction force)")
    hyst = table.get("hysteresis", STROKE_HYSTERESIS)
    if isinstance(hyst, bool) or not isinstance(hyst, (int, float)) or not 0 < hyst < 1:
        raise _fail(source, "applications.hysteresis", f"expected a fraction in (0, 1), got {hyst!r}")
    return {"split": split, "split_column": column if split == "column" else None,
            "stroke_column": stroke if split == "stroke" else None, "stroke_hysteresis": float(hyst)}


def read_profile(path) -> Profile:
    """Read and check a profile file (or a shipped profile by name, :func:`find_profile`)."""
    file = find_profile(path)
    source = str(file)
    try:
        data = tomllib.loads(file.read_text(encoding="utf-8-sig"))   # a byte-order mark is no error
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read the profile ({exc})", source=source) from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"not a valid TOML file ({exc})", source=source) from None
    _unknown(data, {"profile", "file", "applications", "columns"}, "", source)
    head = _table(data, "profile", source)
    _unknown(head, {"name", "description"}, "profile.", source)
    name = _string(head, "name", "profile.", source, file.stem)
    columns_table = _table(data, "columns", source)
    _unknown(columns_table, set(NAMES), "columns.", source)
    for needed in REQUIRED:
        if needed not in columns_table:
            raise _fail(source, f"columns.{needed}", "missing: the profile must say which column holds it")
    columns = {n: _column(n, columns_table[n], source) for n in NAMES if n in columns_table}
    velocity = columns.get("velocity")
    if velocity is not None and velocity.derive and "displacement" not in columns:
        raise _fail(source, "columns.displacement", "velocity is derived from the displacement: map it too")
    mapped = [c.column for c in columns.values() if c.column]
    for col in set(mapped):
        if mapped.count(col) > 1:
            names = [n for n, c in columns.items() if c.column == col]
            raise _fail(source, f"columns.{names[1]}.column", f"file column {col!r} is mapped to both "
                        f"{' and '.join(names)}")
    return Profile(name=name, source=source, description=_string(head, "description", "profile.", source) or "",
                   columns=columns, **_file_section(data, source), **_split_section(data, source))


def find_profile(path) -> Path:
    """A profile file: a path, or the name of a shipped profile (``modelgen/profiles/NAME.toml``)."""
    given = Path(path)
    if given.is_file():
        return given
    shipped = PROFILE_DIR / f"{given.name}.toml" if given.suffix == "" else PROFILE_DIR / given.name
    if given.parent == Path(".") and shipped.is_file():
        return shipped
    names = ", ".join(sorted(p.stem for p in PROFILE_DIR.glob("*.toml")))
    raise UserError(f"--profile: no such profile file or shipped profile {str(path)!r} (shipped: {names})")
