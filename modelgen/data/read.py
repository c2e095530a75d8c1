"""Reading tribometer procedures (Parquet or CSV), one application at a time.

The file holds one row per sample with the columns of :data:`COLUMNS` (names can be
mapped). Rows of one application must be contiguous and applications must appear in
increasing id order; a file where an application's rows are split, or ids run
backwards, is refused as a whole (sort it by application, then time) — a streaming
reader cannot merge fragments without holding the whole file.

Opening a procedure scans the file once in batches (Parquet row-group batches, the
pyarrow streaming CSV reader) and validates everything: file-level problems raise
:class:`~modelgen.errors.DataFileError` at once, per-application problems are recorded
in the index. :meth:`Procedure.applications` streams the file again and yields one
:class:`Application` at a time, so memory stays bounded by one application plus one
batch whatever the file size. A large file's validated index is kept in the cache and
read instead of validating again while the file is unchanged (:func:`_cached_index`).

Row numbers in messages count data rows from 1 (in a CSV file, row N is line N + 1).
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import re
import stat
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Iterator

import numpy as np

from ..errors import NOT_TEXT_NAME, DataFileError, UserError
from .options import ReadOptions
from .timegrid import FileLines
from .validate import (NO_TEMPERATURE_COLUMN_NOTE, READER_COLUMNS, Preparation, apply_preparation, prepare_application,
                       too_short)

#: documented columns and their units
COLUMNS = ("time", "application", "mu", "temperature", "normal_force", "velocity")
UNITS = {"time": "s", "application": "-", "mu": "-", "temperature": "°C",
         "normal_force": "N", "velocity": "m/s"}
SIGNALS = ("time", "mu", "temperature", "normal_force", "velocity")
PARQUET_SUFFIXES = (".parquet", ".pq")
#: delimited text: rig software writes .txt, .tsv or .dat as often as .csv (the separator is sniffed)
CSV_SUFFIXES = (".csv", ".txt", ".tsv", ".dat")
#: a compression suffix after a delimited-text suffix (``.csv.gz``, as rig software and
#: archives write exports): read as the text it compresses (pyarrow decompresses by suffix)
COMPRESSED_SUFFIXES = (".gz",)
BATCH_ROWS = 1 << 16
CSV_BLOCK_BYTES = 1 << 22
#: floating-point application ids must be below this to be exact integers
EXACT_FLOAT_IDS = 2**53
_NUMBER = r"^\s*[-+]?((\d+\.?\d*)|(\.\d+))([eE][-+]?\d+)?\s*$|^\s*[-+]?(nan|NaN|NAN|inf|Inf|INF)\s*$|^\s*$"


#: a comma that starts the next NAME= of --columns (a comma inside a column name does not)
_MAPPING_COMMA = re.compile(r",(?=\s*[A-Za-z_]\w*\s*=)")


def parse_column_mapping(text: str | None) -> dict[str, str]:
    """Parse ``"mu=COF,temperature=T_disc"`` into {documented name: file column}. An item
    ends at the comma before the next ``NAME=``, so a column name that holds a
    comma (``normal_force=Fn, gefiltert``) is read whole; quotes around it are dropped."""
    if not text:
        return {}
    mapping = {}
    for item in _MAPPING_COMMA.split(text):
        if not item.strip(" ,\t"):        # empty items (a trailing or doubled comma)
            continue
        if "=" not in item:
            raise UserError(f"--columns: expected NAME=COLUMN, got {item.strip()!r}")
        key, value = (s.strip() for s in item.split("=", 1))
        value = value.rstrip(", ")            # a trailing comma (mu=COF,) holds no item
        if len(value) >= 2 and value[0] == value[-1] and value[0] in "\"'":
            value = value[1:-1]
        if key not in COLUMNS:
            raise UserError(f"--columns: unknown name {key!r} (known: {', '.join(COLUMNS)})")
        if not value:
            raise UserError(f"--columns: empty column name for {key!r}")
        if key in mapping:     # the last one used to win silently
            raise UserError(f"--columns: {key!r} given twice ({mapping[key]!r} and {value!r}); map each name once")
        mapping[key] = value
    return mapping


def _check_mapping(columns: dict[str, str] | None) -> dict[str, str]:
    if columns is not None and not isinstance(columns, dict):
        raise UserError(f"column mapping must be a mapping name -> column, got {type(columns).__name__}")
    columns = dict(columns or {})
    unknown = [k for k in columns if k not in COLUMNS]
    if unknown:
        raise UserError(f"column mapping: unknown name {unknown[0]!r} (known: {', '.join(COLUMNS)})")
    bad = [k for k, v in columns.items() if not isinstance(v, str) or not v]
    if bad:
        raise UserError(f"column mapping: the column for {bad[0]!r} must be a non-empty name")
    mapping = {name: columns.get(name, name) for name in COLUMNS}
    for col, count in Counter(mapping.values()).items():
        if count > 1:
            names = [n for n, c in mapping.items() if c == col]
            raise UserError(f"--columns: file column {col!r} would be read as both {' and '.join(names)} "
                            f"(each documented name needs its own column; map the other one too)")
    return mapping


@dataclass
class Application:
    """One brake application: float64 arrays of shape (n,) in the documented units.

    The arrays are the application's *loaded phase* as the reader prepared it (see
    ``docs/data.md``): unloaded rows before and after are trimmed, missing samples
    (dropouts, spikes, short non-physical excursions, missing rows) are NaN, time is
    complete. ``Procedure.applications(analysed=False)`` gives the rows as in the file.
    status is "ok" or "failed"; reason is "" when ok, else the problems found.
    first_row is the 1-based file row of the first sample; ``decisions`` the reader's
    per-application record (:data:`~modelgen.data.validate.READER_COLUMNS`).
    """

    id: int
    time: np.ndarray
    mu: np.ndarray
    temperature: np.ndarray
    normal_force: np.ndarray
    velocity: np.ndarray
    rate_hz: float
    status: str = "ok"
    reason: str = ""
    first_row: int = 1
    decisions: dict = field(default_factory=dict)
    source: str = ""                 # where it was read (a reading profile: file, block, stroke)
    absent: tuple = ()               # signals the source does not hold (all NaN, never missing)
    metadata: dict = field(default_factory=dict)   # the export's key: value lines for it

    @property
    def missing(self) -> np.ndarray:
        """Boolean (n,): samples where any signal is missing (bridged by the analysis)."""
        out = np.zeros(len(self.time), dtype=bool)
        for name in ("mu", "temperature", "normal_force", "velocity"):
            if name not in self.absent:
                out |= ~np.isfinite(getattr(self, name))
        return out

    @property
    def n_samples(self) -> int:
        return len(self.time)

    @property
    def dt(self) -> float:
        """Sampling step, s."""
        return 1.0 / self.rate_hz

    @property
    def power(self) -> np.ndarray:
        """Friction-power input of the Ostermeyer law |F_n * v|, W, shape (n,)."""
        return np.abs(self.normal_force * self.velocity)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass
class ApplicationSummary:
    """What the index keeps about one application (no sample arrays)."""

    id: int
    first_row: int
    n_samples: int
    rate_hz: float
    status: str
    reason: str
    t_start: float
    t_end: float
    mean: dict = field(default_factory=dict)   # column -> mean over finite samples
    min: dict = field(default_factory=dict)
    max: dict = field(default_factory=dict)
    mean_power: float = float("nan")           # mean |F_n v|, W
    preparation: Preparation | None = None     # the reader's decisions
    source: str = ""                           # reading profile: file, block, stroke
    metadata: dict = field(default_factory=dict)

    def decisions(self) -> dict:
        """The reader's per-application record (:data:`READER_COLUMNS`)."""
        if self.preparation is None:
            return {k: None for k in READER_COLUMNS}
        return {**self.preparation.record(), "source": self.source}

    def as_dict(self) -> dict:
        out = {k: getattr(self, k) for k in ("id", "first_row", "n_samples", "rate_hz",
                                              "status", "reason", "t_start", "t_end",
                                              "mean_power")}
        for stat_name in ("mean", "min", "max"):
            for col, value in getattr(self, stat_name).items():
                out[f"{col}_{stat_name}"] = value
        out.update(self.decisions())
        return out


def _open_bytes(path: Path):
    """The file's bytes for reading: a gzip-compressed text (``.csv.gz``) decompressed."""
    if Path(path).suffix.lower() in COMPRESSED_SUFFIXES:
        import gzip

        return gzip.open(path, "rb")
    return open(path, "rb")


def _file_format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in PARQUET_SUFFIXES:
        return "parquet"
    if suffix in CSV_SUFFIXES:
        return "csv"
    if suffix in COMPRESSED_SUFFIXES and Path(path.stem).suffix.lower() in CSV_SUFFIXES:
        return "csv"
    if path.is_dir():
        raise DataFileError("is a directory, not a measurement file (a folder of rig exports is read through a "
                            "reading profile: --profile NAME|FILE; docs/data.md)", source=str(path))
    raise DataFileError(f"unknown file type {path.suffix or '(no suffix)'!r} (expected .parquet or .pq, "
                        f"or delimited text: {', '.join(CSV_SUFFIXES)}, also gzip-compressed: .csv.gz, ...)",
                        source=str(path))


def _brief(exc: BaseException, limit: int = 160) -> str:
    """First line of an exception's text, printable and short (for one-line messages)."""
    text = (str(exc).splitlines() or [type(exc).__name__])[0]
    text = "".join(c if c.isprintable() else "?" for c in text)
    return text if len(text) <= limit else text[:limit] + " ..."


def _check_readable(path: Path) -> None:
    """Only an existing, readable, non-empty *regular* file is opened (a FIFO or device
    named ``.csv`` would block or never end), under a name that is text (UTF-8): a name with
    other bytes (a Latin-1 name on a mounted share) ended in a traceback from the Parquet and
    CSV readers, and could not be written into summary.json and report.html."""
    try:
        os.fspath(path).encode("utf-8")
    except UnicodeEncodeError:
        raise DataFileError(NOT_TEXT_NAME, source=os.fsencode(path).decode("utf-8", "backslashreplace")) from None
    try:
        info = os.stat(path)
    except FileNotFoundError:
        hint = (" (a pattern of several exports is read through a reading profile: --profile NAME|FILE; "
                "docs/data.md)" if any(c in str(path) for c in "*?[") else "")
        raise DataFileError("no such file" + hint, source=str(path)) from None
    except OSError as exc:
        raise DataFileError(f"cannot read: {exc.strerror or _brief(exc)}", source=str(path)) from None
    if stat.S_ISDIR(info.st_mode):
        raise DataFileError("is a directory, not a measurement file", source=str(path))
    if not stat.S_ISREG(info.st_mode):
        kind = ("a FIFO (named pipe)" if stat.S_ISFIFO(info.st_mode) else
                "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode) else
                "a socket" if stat.S_ISSOCK(info.st_mode) else "not a regular file")
        raise DataFileError(f"is {kind}, not a regular measurement file", source=str(path))
    try:
        with open(path, "rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise DataFileError(f"cannot read: {exc.strerror or _brief(exc)}", source=str(path)) from None
    if info.st_size == 0:
        raise DataFileError("file is empty", source=str(path))


_TEXT_BOMS = ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"),
              (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16"))


def _csv_head(path: Path) -> bytes:
    """The first 64 KiB of a CSV file: what its text check and its layout are judged by."""
    try:
        with _open_bytes(path) as fh:
            return fh.read(1 << 16)
    except (OSError, EOFError) as exc:             # gzip: not a gzip file, or cut short
        raise DataFileError(f"cannot read as gzip-compressed text: {_brief(exc)}", source=str(path)) from None


#: how a CSV file in another encoding is read without converting it
_PROFILE_ENCODING = ", or read it through a reading profile (--profile) with its [file] encoding (docs/data.md)"


def _check_csv_text(path: Path, head: bytes) -> None:
    """A CSV file must be UTF-8 (or ASCII) text: refuse UTF-16/32, NUL bytes, a non-UTF-8
    header (``head``: :func:`_csv_head`)."""
    for bom, name in _TEXT_BOMS:
        if head.startswith(bom):
            raise DataFileError(f"encoded as {name} (byte-order mark); save the CSV as UTF-8 text{_PROFILE_ENCODING}",
                                source=str(path))
    if b"\x00" in head:
        raise DataFileError("holds NUL bytes: not a UTF-8 text file (UTF-16 without byte-order mark, "
                            "or binary data); save the CSV as UTF-8 text", source=str(path))
    line = head.split(b"\n", 1)[0]
    if len(head) == 1 << 16 and b"\n" not in head:
        return  # a header longer than the probe: the CSV reader decides
    try:
        line.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DataFileError(f"header is not UTF-8 text (byte 0x{line[exc.start]:02x} at position "
                            f"{exc.start}); save the CSV as UTF-8{_PROFILE_ENCODING}", source=str(path)) from None


def _check_unique(present: list[str], mapping: dict[str, str], path: Path) -> None:
    """A column the study reads must appear once in the file (else which one is meant?)."""
    counts = Counter(present)
    for name in COLUMNS:
        col = mapping[name]
        if counts[col] > 1:
            where = ", ".join(str(i + 1) for i, c in enumerate(present) if c == col)
            raise DataFileError(f"column {col!r} appears {counts[col]} times (columns {where}); "
                                f"rename or remove the duplicates", source=str(path))


#: a unit at the end of a column name: ``Fn [kN]``, ``Zeit (ms)``
_NAME_UNIT = re.compile(r"[\[(]\s*([^\[\]()]*?)\s*[\])]\s*$")


def _check_name_units(mapping: dict[str, str], path: Path) -> None:
    """A column whose name ends in a bracketed unit (``normal_force [kN]``, ``time (ms)``) is
    refused when that unit is not the reader's, as a units row is (:func:`_check_units`); a
    bracket that is not a unit pint reads (``T (disc)``) is part of the name."""
    for name in COLUMNS:
        col = mapping[name]
        unit = _other_name_unit(name, col)
        if unit is not None:
            unknown = "" if _reads_as_unit(unit) else " (a unit modelgen does not know)"
            raise DataFileError(f"column {col!r} is in {unit!r}{unknown} by its name; the reader expects "
                                f"{_UNIT_SHOWN[name]}: convert the column, or read the file through a reading "
                                f"profile, which converts units (docs/data.md)", source=str(path))


def _reads_as_unit(text: str) -> bool:
    from . import units

    try:
        units.parse(text, "")
    except UserError:
        return False
    return True


def _other_name_unit(name: str, col: str) -> str | None:
    """The unit at the end of the column name ``col`` read as ``name`` when it is a unit and
    not the reader's (``K`` of ``temperature [K]``), else None. Square brackets hold a unit
    by convention (``Größe [Einheit]``, DIN 1313): one pint does not read (``Fn [kp]``,
    ``v [km/std]``) is returned too, since reading the values as the reader's unit would be a
    guess; in round brackets such a text is part of the name (``T (disc)``)."""
    from . import units

    found = _NAME_UNIT.search(col)
    if name == "application" or not found or not found.group(1):
        return None
    unit = found.group(1)
    if re.sub(r"\s", "", unit).lower() in {u.replace(" ", "") for u in CSV_UNITS[name]}:
        return None
    if not _reads_as_unit(unit):
        return unit if found.group(0).lstrip().startswith("[") else None
    return None if units.same_unit(unit, units.TARGET_UNITS[name]) else unit


#: the refusal's way on for a file without a temperature column (the laws that do not read it
#: need none)
_NO_TEMPERATURE_HINT = ("; a record without a temperature is read without --columns temperature=...: a file without "
                        "a temperature column is analysed without it (the laws that read it fail on every "
                        "application, the others are fitted; docs/data.md)")


def _missing(mapping: dict[str, str], present: list[str], path: Path, absent=()) -> None:
    _check_unique(present, mapping, path)
    _check_name_units(mapping, path)
    for name in COLUMNS:
        col = mapping[name]
        if name in absent:
            continue
        if col not in present:
            mapped = f" (mapped to {name})" if col != name else ""
            shown = ", ".join(present[:12]) + (" ..." if len(present) > 12 else "")
            near = _near_column(col, present)
            hint = (f" ('{near}' differs only in case, spaces, a unit or its Unicode form: --columns {name}={near})"
                    if near else "")
            unit = _other_name_unit(name, near) if near else None
            if unit is not None:         # mapped, it would be refused for its unit: say that first
                hint = (f" ('{near}' is that column in {unit!r}, the reader expects {_UNIT_SHOWN[name]}: convert "
                        "the column, or read the file through a reading profile, which converts units (docs/data.md))")
            hint = hint or _whitespace_hint(present) or (_NO_TEMPERATURE_HINT if name == "temperature" else "")
            raise DataFileError(f"missing column {col!r}{mapped}; columns present: {shown}{hint}",
                                source=str(path))


#: signals a plain file may lack: read as absent (all NaN, never missing), the laws that read
#: them fail naming it
OPTIONAL_SIGNALS = ("temperature",)


def _absent_signals(mapping: dict[str, str], present: list[str], explicit) -> tuple:
    """The :data:`OPTIONAL_SIGNALS` a plain file does not hold: not a column of its header,
    not mapped by ``--columns`` (``explicit``: a column named there must be there), and no
    column that differs from it only in case, spaces or a unit (that one is named instead,
    :func:`_missing`: a misnamed column must not be read as absent)."""
    return tuple(name for name in OPTIONAL_SIGNALS
                 if name not in explicit and mapping[name] not in present
                 and _near_column(mapping[name], present) is None)


def _header_names(path: Path, fmt: str, mapping: dict[str, str]) -> tuple[list[str], dict[str, str]] | None:
    """The column names of a plain file and the mapping as its header reads it
    (:func:`_padded_names`); None when the header cannot be read (the scan says why)."""
    import pyarrow as pa

    try:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            return list(pq.read_schema(path).names), mapping
        head = _csv_head(path)
        _check_csv_text(path, head)
        layout = _csv_layout(_head_lines(head))
        header = _csv_reader(path, layout, None, None).schema.names
        return header, _padded_names(mapping, header)
    except (pa.ArrowException, OSError, UnicodeDecodeError, DataFileError):
        return None


def file_absent(path: Path, fmt: str, mapping: dict[str, str], explicit=()) -> tuple:
    """The signals a plain file does not hold and is read without (:func:`_absent_signals`)."""
    found = _header_names(path, fmt, mapping)
    return () if found is None else _absent_signals(found[1], found[0], set(explicit))


def _whitespace_hint(present: list[str]) -> str:
    """For a header read as one column that holds several names apart by spaces (a file
    separated by runs of spaces, as some rig software and ``numpy.savetxt`` write it): the
    separators a plain file takes, and the profile key that reads it."""
    if len(present) != 1 or len(present[0].split()) < 2:
        return ""
    return (f" (the header is one field of {len(present[0].split())} names apart by spaces: a plain file is "
            "separated by commas, semicolons or tabs; read this one through a reading profile with "
            "separator = \"whitespace\", docs/data.md)")


def _near_column(column: str, present: list[str]) -> str | None:
    """The one present column that is ``column`` but for case, spaces, underscores, a
    bracketed unit, Unicode compatibility forms and the letter μ for ``mu`` (``TIME``,
    ``Normal Force``, ``time [s]``, ``µ`` written with the micro sign, ``Temperatur`` with a
    decomposed umlaut); None if none or several."""
    import unicodedata

    def key(name: str) -> str:
        name = unicodedata.normalize("NFKC", name).casefold().replace("μ", "mu")
        return re.sub(r"[\s_\-]+", "", re.sub(r"\s*[\[(].*?[\])]\s*$", "", name))

    found = [p for p in present if key(p) == key(column)]
    return found[0] if len(found) == 1 else None


#: a number written with a decimal comma (no decimal point, no thousands separator)
_NUMBER_DECIMAL_COMMA = _NUMBER.replace(r"\d+\.?\d*", r"\d+,?\d*").replace(r"\.\d+", r",\d+")


#: a time of day or a date in a local format (``10:00:01.500``, ``01.05.2024 10:00:01,5``)
_CLOCK = re.compile(r"^\s*\"?(\d{1,2}[./]\d{1,2}[./]\d{2,4}\s+)?\d{1,2}:\d{2}(:\d{2}([.,]\d+)?)?\"?\s*$")


#: what the message of a text id (``B001``) adds: the reader that takes such ids
_TEXT_ID_HINT = (" (a plain file's application ids are integers; text ids such as 'B001' or 'T-01' are read "
                 "through a reading profile with [applications] split = \"column\", docs/data.md)")


def _text_id_hint(path: Path) -> str:
    """A reading profile reads text; a Parquet file's text ids are renumbered instead."""
    if Path(path).suffix.lower() in (".parquet", ".pq"):
        return (" (application ids are integers: number the applications 1, 2, ... in the order they were run; "
                "a reading profile reads text ids of delimited text exports only)")
    return _TEXT_ID_HINT


def _first_text(values, path: Path, col: str, row0: int = 0, decimal: str = ".", otherwise: str = "") -> None:
    """Raise naming the first non-numeric value of a string column (pyarrow array); with
    ``decimal`` ``","`` a number is written with a decimal comma (``1.234,5`` and ``0.41``
    are not numbers then). ``otherwise``: the message's hint where no other applies."""
    import pyarrow.compute as pc

    ok = pc.match_substring_regex(values.cast("string"), _NUMBER if decimal == "." else _NUMBER_DECIMAL_COMMA)
    ok = ok.fill_null(True).to_numpy(zero_copy_only=False)
    bad = np.flatnonzero(~ok)
    if bad.size:
        k = int(bad[0])
        text = values[k].as_py()
        shown = repr(text if len(text) <= 40 else text[:40] + "...")
        hint = (" (the file is read with a decimal comma, as its first data line with a decimal mark; a decimal "
                "point is not a number then, nor a thousands separator but between groups of three digits)"
                if decimal == "," else otherwise)
        if _CLOCK.match(text):
            hint = (" (a clock time: a time column is read as seconds or as ISO 8601 date and time stamps, "
                    "2024-05-01 10:00:01.5)")
        if text.strip().strip('"') == col:
            hint = (" (the header line again: exports concatenated into one file? a plain file has one header; "
                    "remove the repeated ones, or read the file through a reading profile, which reads each header "
                    "as a block, docs/data.md)")
        raise DataFileError(f"column {col!r} is not numeric: row {row0 + k + 1} holds {shown}{hint}",
                            source=str(path))


def _ids(values, row0: int, path: Path, col: str) -> np.ndarray:
    """Application ids of one batch (pyarrow array) as exact int64 (n,); raises naming the row.

    Integer columns (and integer text) are read exactly; floating-point ids must be whole
    numbers below 2**53, the largest range in which a float holds every integer exactly.
    """
    import pyarrow as pa

    if pa.types.is_string(values.type) or pa.types.is_large_string(values.type):
        import pyarrow.compute as pc   # text ids only: importing it costs the data stage 0.1 s

        text = pc.utf8_trim_whitespace(values)
        try:
            values = pc.cast(text, pa.int64())
        except pa.ArrowInvalid:
            _first_text(text, path, col, row0, otherwise=_text_id_hint(path))
            values = pc.cast(text, pa.float64())
    if values.null_count:
        k = int(np.flatnonzero(values.is_null().to_numpy(zero_copy_only=False))[0])
        raise DataFileError(f"application id missing at row {row0 + k + 1}", source=str(path))
    if pa.types.is_integer(values.type):
        if values.type == pa.uint64() and len(values) and _to_numpy(values).max() > np.iinfo(np.int64).max:
            k = int(np.argmax(_to_numpy(values) > np.iinfo(np.int64).max))
            raise DataFileError(f"application id {values[k].as_py()} at row {row0 + k + 1} is too large "
                                f"(ids are integers below 2**63)", source=str(path))
        ids = _to_numpy(values).astype(np.int64)
    else:
        ids = _float_ids(_to_numpy(values).astype(np.float64), row0, path)
    low = ids < 1
    if low.any():
        k = int(np.flatnonzero(low)[0])
        raise DataFileError(f"application id {int(ids[k])} at row {row0 + k + 1} "
                            f"(ids are integers >= 1{_low_id_hint(path)})", source=str(path))
    return ids


def _low_id_hint(path: Path) -> str:
    """The way on for ids counted from 0 (or below): a profile renumbers a text export's ids."""
    if Path(path).suffix.lower() in (".parquet", ".pq"):
        return "; number the applications 1, 2, ... in the order they were run"
    return ("; a file counted from 0 is read through a reading profile with [applications] split = \"column\", "
            "which numbers the applications 1, 2, ... in file order, docs/data.md")


def _float_ids(ids: np.ndarray, row0: int, path: Path) -> np.ndarray:
    bad = ~np.isfinite(ids)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise DataFileError(f"application id missing at row {row0 + k + 1}", source=str(path))
    frac = ids != np.round(ids)
    if frac.any():
        k = int(np.flatnonzero(frac)[0])
        raise DataFileError(f"application id {ids[k]:g} at row {row0 + k + 1} is not an integer",
                            source=str(path))
    big = np.abs(ids) >= EXACT_FLOAT_IDS
    if big.any():
        k = int(np.flatnonzero(big)[0])
        raise DataFileError(f"application id {ids[k]:.17g} at row {row0 + k + 1} cannot be read exactly: "
                            f"floating-point ids must be below 2**53 (store ids as integers)",
                            source=str(path))
    return ids.astype(np.int64)


_SECONDS_PER_UNIT = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}


def _is_temporal(typ) -> bool:
    import pyarrow as pa

    return pa.types.is_timestamp(typ) or pa.types.is_duration(typ)


#: fixed-width Arrow number types read straight from their data buffer (pyarrow's own
#: ``to_numpy`` imports pandas, 0.2-0.3 s of a warm study's data stage)
_PLAIN = {"double": np.float64, "float": np.float32, "int64": np.int64, "int32": np.int32, "int16": np.int16,
          "int8": np.int8, "uint64": np.uint64, "uint32": np.uint32, "uint16": np.uint16, "uint8": np.uint8}


def _to_numpy(values) -> np.ndarray:
    """A pyarrow array as NumPy: a view of the data buffer for a fixed-width number type
    without nulls, else pyarrow's ``to_numpy`` (nulls become NaN or objects, as there)."""
    dtype = _PLAIN.get(str(values.type))
    if dtype is not None and not values.null_count:
        buf = values.buffers()[1]
        if buf is not None or len(values) == 0:
            if len(values) == 0:
                return np.empty(0, dtype=dtype)
            return np.frombuffer(buf, dtype=dtype, count=len(values), offset=values.offset * np.dtype(dtype).itemsize)
    return values.to_numpy(zero_copy_only=False)


def _numeric(batch_column) -> np.ndarray:
    return _to_numpy(batch_column).astype(np.float64, copy=False)


def _all_missing(batch_column) -> np.ndarray:
    """A Parquet column of the null type (a channel without one value, as pandas writes an
    all-None column): every value missing (NaN), as an empty CSV column is read."""
    return np.full(len(batch_column), np.nan)


class _Seconds:
    """A Parquet timestamp or duration column (the time column) in float64 seconds since
    the file's first time stamp: the ticks are subtracted as integers first, so no
    precision is lost to the size of an epoch time; nulls become NaN."""

    def __init__(self):
        self.origin = None

    def __call__(self, column) -> np.ndarray:
        import pyarrow as pa

        ticks = column.cast(pa.int64()).to_numpy(zero_copy_only=False)
        if column.null_count:
            valid = ~column.is_null().to_numpy(zero_copy_only=False)
        else:
            valid = np.ones(ticks.size, dtype=bool)
        if self.origin is None and valid.any():
            self.origin = int(ticks[valid][0])
        out = np.full(ticks.size, np.nan)
        out[valid] = (ticks[valid].astype(np.int64) - (self.origin or 0)) * _SECONDS_PER_UNIT[column.type.unit]
        return out


def _plain(column):
    """A Parquet column as plain values: a dictionary-encoded column (pandas' ``category``
    dtype) decoded, a decimal column (``decimal128``, as databases export) as float64 (a
    decimal's 38 digits do not fit a float: the nearest float64, as for a CSV number)."""
    import pyarrow as pa

    if pa.types.is_dictionary(column.type):
        column = column.dictionary_decode()
    if pa.types.is_decimal(column.type):
        column = column.cast(pa.float64())
    return column


class _ShortFloatTime:
    """A Parquet time column of float32 (or float16) as float64 seconds, refused in one line
    where its precision is coarser than its sampling: float32 holds 24 bits, so a clock of
    Unix seconds (1.7e9) resolves 128 s and every stamp of a braking is the same value
    (each application then failed for 'time stamp repeated', nothing said of the type)."""

    def __init__(self, column: str, path: Path):
        self.column, self.path = column, path

    def __call__(self, column) -> np.ndarray:
        values = _to_numpy(column)
        finite = values[np.isfinite(values)]
        if finite.size > 1:
            steps = np.diff(finite)
            if np.count_nonzero(steps == 0) > 0.1 * steps.size:
                top = float(np.max(np.abs(finite)))
                raise DataFileError(
                    f"column {self.column!r} is {column.type} (a {np.finfo(values.dtype).bits}-bit float): at "
                    f"t = {top:.6g} it resolves only {float(np.spacing(values.dtype.type(top))):.3g} s, and "
                    f"{np.count_nonzero(steps == 0)} of {steps.size} consecutive stamps are equal; store the time "
                    "as float64, a timestamp or seconds from the start", source=str(self.path))
        return values.astype(np.float64)


def _text_stamp_type(pf, col: str):
    """The Arrow timestamp type of a Parquet text column whose first value is an ISO 8601
    date and time (UTC when it names a zone), else None."""
    import pyarrow as pa

    for batch in pf.iter_batches(batch_size=BATCH_ROWS, columns=[col]):
        values = batch.column(0).drop_null()
        if len(values):
            first = str(values[0].as_py())
            if not ISO_STAMP.match(first):
                return None
            return pa.timestamp("ns", tz="UTC") if ISO_ZONE.search(first.strip()) else pa.timestamp("ns")
    return None


class _TextNumbers:
    """A Parquet text column of numbers (checked by :func:`_check_parquet_types`) as float64,
    read as a CSV column with a decimal point is (:func:`_grouped_numbers`): an empty field is
    a missing value, a number with an unambiguous thousands separator (``1,234.5``,
    ``1 234.5``, ``1'234.5``) is read without it; the batches are counted so that a message
    names the file's row."""

    def __init__(self, column: str, path: Path):
        self.column, self.path, self.row0 = column, path, 0

    def __call__(self, column) -> np.ndarray:
        out = _grouped_numbers(column, ".", self.column, self.path, self.row0)
        self.row0 += len(column)
        return out


def _check_parquet_types(pf, mapping: dict[str, str], path: Path, absent=()) -> None:
    import pyarrow as pa

    schema = pf.schema_arrow
    for name in COLUMNS:
        if name in absent:
            continue
        col = mapping[name]
        typ = schema.field(col).type
        if pa.types.is_dictionary(typ):
            typ = typ.value_type          # a pandas categorical column: read by its values (_plain)
        if (pa.types.is_integer(typ) or pa.types.is_floating(typ) or pa.types.is_decimal(typ)
                or (name == "time" and _is_temporal(typ))):
            continue
        if pa.types.is_null(typ) and name not in ("time", "application"):
            continue        # a channel without one value (pandas writes an all-None column so): all missing, as in CSV
        text = pa.types.is_string(typ) or pa.types.is_large_string(typ)
        if name == "application" and text:
            continue        # integer text ids (a column pandas kept as str), read exactly as in CSV (_ids)
        if text and name == "time" and _text_stamp_type(pf, col) is not None:
            continue        # ISO 8601 stamps as text (a CSV read by pandas without parse_dates), as in CSV
        if text:
            row0 = 0
            for batch in pf.iter_batches(batch_size=BATCH_ROWS, columns=[col]):
                # thousands separators read where unambiguous, anything else named (as in CSV)
                _grouped_numbers(_plain(batch.column(0)), ".", col, path, row0)
                row0 += batch.num_rows
            continue        # numbers as text (an object column pandas wrote as strings): read as in CSV
        raise DataFileError(f"column {col!r} is not numeric (type {typ})", source=str(path))


def _parquet_readers(pf, schema, mapping: dict[str, str], path: Path, absent=()) -> dict:
    """signal -> the function that turns one Parquet batch column into float64 (n,):
    numbers as they are, text as numbers (:class:`_TextNumbers`), time stamps (or ISO 8601
    text) as seconds since the first, a float32 time checked for its resolution."""
    import pyarrow as pa

    readers = {}
    for name in SIGNALS:
        if name in absent:
            continue
        typ = schema.field(mapping[name]).type
        if pa.types.is_dictionary(typ):
            typ = typ.value_type
        text = pa.types.is_string(typ) or pa.types.is_large_string(typ)
        readers[name] = (_TextNumbers(mapping[name], path) if text else _all_missing if pa.types.is_null(typ)
                         else _numeric)
    time = schema.field(mapping["time"]).type
    if _is_temporal(time):
        readers["time"] = _Seconds()
    elif str(time) in ("float", "halffloat"):
        readers["time"] = _ShortFloatTime(mapping["time"], path)
    elif isinstance(readers["time"], _TextNumbers) and _text_stamp_type(pf, mapping["time"]) is not None:
        readers["time"] = _CommaStamps(_text_stamp_type(pf, mapping["time"]), mapping["time"], path)
    return readers


def _signal_arrays(batch, cols: list[str], mapping: dict[str, str], readers: dict, absent=(),
                   plain=lambda column: column) -> dict:
    """signal -> float64 (n,) of one batch (``readers``: :func:`_parquet_readers` or
    :func:`_csv_columns`; ``plain`` applied to each column first), an absent signal all NaN;
    ``application`` the id column as read."""
    out = {name: (np.full(batch.num_rows, np.nan) if name in absent else
                  readers[name](plain(batch.column(cols.index(mapping[name]))))) for name in SIGNALS}
    out["application"] = plain(batch.column(cols.index(mapping["application"])))
    return out


def _parquet_batches(path: Path, mapping: dict[str, str], absent=()) -> Iterator[dict]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        pf = pq.ParquetFile(path, memory_map=True)
        schema = pf.schema_arrow
    except (pa.ArrowException, OSError) as exc:
        raise DataFileError(f"not a readable Parquet file ({_brief(exc)})", source=str(path)) from None
    _missing(mapping, schema.names, path, absent)
    try:
        _check_parquet_types(pf, mapping, path, absent)
        if pf.metadata.num_rows == 0:
            raise DataFileError("no data rows", source=str(path))
        cols = [mapping[n] for n in COLUMNS if n not in absent]
        readers = _parquet_readers(pf, schema, mapping, path, absent)
        groups = pf.num_row_groups
        pf.close()
        for group in range(groups):
            # one memory map per row group, closed after it: the file's pages are resident
            # (and counted in the process's memory) for one row group at a time, not the file
            with pq.ParquetFile(path, memory_map=True) as part:
                for batch in part.iter_batches(batch_size=BATCH_ROWS, row_groups=[group], columns=cols,
                                               use_threads=False):
                    yield _signal_arrays(batch, cols, mapping, readers, absent, _plain)
    except (pa.ArrowException, OSError) as exc:
        raise DataFileError(f"cannot read Parquet data ({_brief(exc)})", source=str(path)) from None


#: data lines of the file's head searched for the first one with a decimal mark (point or comma)
DECIMAL_PROBE_LINES = 200
#: field separators a CSV header is tried with (the one giving the most fields wins; ties: comma)
CSV_DELIMITERS = (",", ";", "\t")
_DECIMAL_COMMA = re.compile(r"^\s*\"?[-+]?\d+,\d+(?:[eE][-+]?\d+)?\"?\s*$")
_DECIMAL_POINT = re.compile(r"\d\.\d")
#: ``1.234,5``: a decimal comma with a thousands separator (a decimal comma file, refused by the value)
_THOUSANDS_COMMA = re.compile(r"^\s*\"?[-+]?\d{1,3}(\.\d{3})+,\d+\"?\s*$")


#: units a CSV units row (a second header line) may give per column, compared without
#: case, spaces and brackets; anything else is refused rather than read in other units
CSV_UNITS = {"time": {"s", "sec"}, "application": {"", "-", "1", "#", "no", "nr"}, "mu": {"", "-", "1"},
             "temperature": {"°c", "degc", "c", "deg c", "grad c", "celsius"}, "normal_force": {"n"},
             "velocity": {"m/s", "ms^-1", "m s^-1", "m*s^-1"}}
_UNIT_SHOWN = {"time": "s", "application": "no unit", "mu": "no unit (-)", "temperature": "°C",
               "normal_force": "N", "velocity": "m/s"}
_NUMERIC_FIELD = re.compile(r"^\s*\"?[-+]?(\d+([.,]\d*)?|[.,]\d+)([eE][-+]?\d+)?\"?\s*$|^\s*\"?(nan|inf|-inf)\"?\s*$",
                     re.IGNORECASE)


def _units_row(lines: list[str], delimiter: str) -> list[str] | None:
    """The units row (the first line after the header, when it has as many fields as the
    header, none of them a number and one not empty), field by field; None without one."""
    first = next((line for line in lines[1:] if line.strip()), "")
    fields = [f.strip().strip('"') for f in first.split(delimiter)] if first else []
    width = len(lines[0].split(delimiter)) if lines else 0
    # "1" is the dimensionless unit of rig software (beside "-"): a row of unit texts and 1s
    # is a units row; a data row has a number in its time column at least
    if (len(fields) == width and any(f and f != "1" for f in fields)
            and not any(_NUMERIC_FIELD.match(f) for f in fields if f and f != "1")):
        return fields
    return None


def _check_units(path: Path, header: list[str], units: list[str], mapping: dict[str, str]) -> None:
    for name in COLUMNS:
        column = mapping[name]
        if column not in header or header.index(column) >= len(units):
            continue
        unit = units[header.index(column)]
        if "\ufffd" in unit:
            raise DataFileError(f"the units row (line 2) is not UTF-8 text (column {column!r}: {unit!r}, e.g. a "
                                f"degree sign in Latin-1); save the CSV as UTF-8{_PROFILE_ENCODING}", source=str(path))
        key = re.sub(r"[\[\]()\s]", "", unit).lower()
        if name == "application" and re.fullmatch(r"(nr|no|#|id|n°|num|number)?\.?", key):
            continue                       # a label of the id column ("Nr.", "No."): no unit
        if key not in {u.replace(" ", "") for u in CSV_UNITS[name]} and not _same_unit(unit, name):
            raise DataFileError(f"column {column!r} is in {unit!r} by the units row (line 2); the reader expects "
                                f"{_UNIT_SHOWN[name]}: convert the column, or read the file through a reading "
                                f"profile, which converts units (docs/data.md); removing the units row would not "
                                f"convert it (its values would be read as {_UNIT_SHOWN[name]})", source=str(path))


def _same_unit(unit: str, name: str) -> bool:
    """Whether ``unit`` is another spelling of the reader's unit of column ``name`` (``m s-1``,
    ``meter/second``, ``newton``), as pint reads it; False for no unit or another one."""
    from . import units

    text = re.sub(r"[\[\]()]", "", unit).strip()
    if not text or name == "application":
        return False
    try:
        units.parse(text, "")
    except UserError:
        return False
    return units.same_unit(text, units.TARGET_UNITS[name])


#: the first line a spreadsheet may write to name the separator (``sep=;``)
_SEP_LINE = re.compile(r"^\ufeff?\s*\"?sep=([,;\t])\"?\s*$")


def _head_lines(head: bytes) -> list[str]:
    """The text lines of a file head (:func:`_csv_head`), a UTF-8 byte-order mark and a
    spreadsheet's ``sep=;`` line dropped (the reader skips that line too)."""
    lines = head.decode("utf-8", errors="replace").lstrip("\ufeff").splitlines()
    return lines[1:] if lines and _SEP_LINE.match(lines[0]) else lines


def _sep_line(path: Path) -> bool:
    """Whether the file starts with a spreadsheet's ``sep=`` line."""
    with _open_bytes(path) as fh:
        first = fh.readline(64).decode("utf-8", errors="replace")
    return bool(_SEP_LINE.match(first.rstrip("\r\n")))


def _csv_layout(lines: list[str]) -> tuple[str, str, list[str] | None]:
    """``(delimiter, decimal_point, units row or None)`` of a CSV file from its head lines
    (:func:`_head_lines`; read once per file open).

    The delimiter is the one of :data:`CSV_DELIMITERS` that splits the header into the
    most fields; with ``;`` or a tab, numbers written with a decimal comma (``0,41``; a
    spreadsheet in a German or French locale) are read as such when the first data line
    with a decimal mark (among the first :data:`DECIMAL_PROBE_LINES`) has such a field and
    none with a decimal point; the units row is :func:`_units_row`."""
    header = lines[0] if lines else ""
    delimiter = max(CSV_DELIMITERS, key=lambda d: (len(header.split(d)), d == ","))
    decimal = "."
    data = [line for line in lines[1:] if line.strip()]
    first = data[0] if data else ""
    if first and not any(_NUMERIC_FIELD.match(f) for f in first.split(delimiter) if f.strip() and f.strip() != "1"):
        data = data[1:]                                   # a units row: judge the decimal by the data
    # the first data line with a decimal mark decides: a rig's first row before contact may
    # hold integers only (0;1;0;25;0;0), and a decimal comma file was then read with points
    for line in data[:DECIMAL_PROBE_LINES] if delimiter != "," else ():
        fields = line.split(delimiter)
        points = [f for f in fields if _DECIMAL_POINT.search(f) and not _THOUSANDS_COMMA.match(f)]
        if points:
            break
        if any(_DECIMAL_COMMA.match(f) or _THOUSANDS_COMMA.match(f) for f in fields):
            decimal = ","
            break
    return delimiter, decimal, _units_row(lines, delimiter)


def _csv_reader(path: Path, layout: tuple[str, str, list[str] | None], include: list[str] | None,
                types: dict | None):
    """A pyarrow streaming CSV reader of ``path`` with the file's :func:`_csv_layout`."""
    import pyarrow.csv as pcsv

    delimiter, decimal, units = layout
    return pcsv.open_csv(
        path,
        read_options=pcsv.ReadOptions(block_size=CSV_BLOCK_BYTES, skip_rows=1 if _sep_line(path) else 0,
                                      skip_rows_after_names=1 if units is not None else 0),
        parse_options=pcsv.ParseOptions(delimiter=delimiter),
        convert_options=pcsv.ConvertOptions(include_columns=include, column_types=types,
                                            strings_can_be_null=True, decimal_point=decimal),
    )


def _csv_text_error(path: Path, layout: tuple, cols: list[str], exc: Exception) -> DataFileError:
    """Find which column and row of a CSV file hold text, for the one-line message."""
    import pyarrow as pa

    match = re.search(r"column #(\d+)", str(exc))
    suspects = cols
    try:
        if match:
            header = _csv_reader(path, layout, None, None).schema.names
            suspects = [header[int(match.group(1))]]
    except (pa.ArrowException, IndexError, UnicodeDecodeError):
        pass
    for col in suspects:
        try:
            reader = _csv_reader(path, layout, [col], {col: pa.string()})
            row0 = 0
            for batch in reader:
                _first_text(batch.column(0), path, col, row0, layout[1])
                row0 += batch.num_rows
        except (pa.ArrowException, UnicodeDecodeError) as inner:
            if "UTF8" in str(inner) or isinstance(inner, UnicodeDecodeError):
                return DataFileError(f"column {col!r} holds bytes that are not UTF-8 text (a value in another "
                                     f"encoding?); save the CSV as UTF-8", source=str(path))
            return DataFileError(f"CSV conversion failed ({_brief(inner)})", source=str(path))
    return DataFileError(f"CSV conversion failed ({_brief(exc)})", source=str(path))


#: an ISO 8601 date and time (``2024-05-01 10:00:01.5``, ``2024-05-01T10:00:01Z``,
#: ``…+02:00``): a CSV time column written so is read as time stamps (``ISO_ZONE``: its zone)
ISO_STAMP = re.compile(r"^\s*\"?\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}(:\d{2}([.,]\d+)?)?(Z|[+-]\d{2}:?\d{2})?\"?\s*$")
#: an ISO 8601 stamp whose fraction of a second follows a comma (``10:00:01,5``: ISO 8601
#: allows both marks, and a German or French locale writes the comma)
_COMMA_FRACTION = re.compile(r"\d{2}:\d{2}:\d{2},\d")
ISO_ZONE = re.compile(r"(Z|[+-]\d{2}:?\d{2})\"?\s*$")


def _stamp_type(lines: list[str], layout: tuple, column: str):
    """The Arrow timestamp type of the CSV time column when its first data value is an ISO
    8601 date and time (UTC when it names a zone), else None (the column is seconds)."""
    import pyarrow as pa

    delimiter, _, units = layout
    header = [f.strip().strip('"') for f in (lines[0] if lines else "").split(delimiter)]
    data = [line for line in lines[1:] if line.strip()][1 if units is not None else 0:]
    if column not in header or not data:
        return None
    fields = data[0].split(delimiter)
    value = fields[header.index(column)] if header.index(column) < len(fields) else ""
    if not ISO_STAMP.match(value):
        return None
    return pa.timestamp("ns", tz="UTC") if ISO_ZONE.search(value.strip()) else pa.timestamp("ns")


def _comma_fraction(lines: list[str], layout: tuple, column: str) -> bool:
    """Whether the first data value of the CSV time column (an ISO 8601 stamp,
    :func:`_stamp_type`) gives its fraction of a second after a comma."""
    delimiter, _, units = layout
    header = [f.strip().strip('"') for f in lines[0].split(delimiter)]
    data = [line for line in lines[1:] if line.strip()][1 if units is not None else 0:]
    fields = data[0].split(delimiter)
    k = header.index(column)
    return k < len(fields) and bool(_COMMA_FRACTION.search(fields[k]))


class _CommaStamps:
    """A CSV time column of ISO 8601 stamps with a decimal comma (``10:00:01,5``) as float64
    seconds since the file's first stamp: the comma read as the decimal mark, then as
    :class:`_Seconds`. A value that is not such a stamp is one line naming the column."""

    def __init__(self, stamp_type, column: str, path: Path):
        self.type, self.column, self.path = stamp_type, column, path
        self.seconds = _Seconds()

    def __call__(self, column) -> np.ndarray:
        import pyarrow as pa
        import pyarrow.compute as pc

        try:
            stamps = pc.cast(pc.replace_substring(pc.utf8_trim(column, " \""), ",", "."), self.type)
        except pa.ArrowInvalid as exc:
            raise DataFileError(f"column {self.column!r} holds ISO 8601 time stamps with a decimal comma (as its "
                                f"first data line), but a later value is not one, or names a zone where the first "
                                f"does not ({_brief(exc)})", source=str(self.path)) from None
        return self.seconds(stamps)


def _without_empty_rows(batch):
    """The batch without rows whose every read field is empty (``;;;;;``, the rows a
    spreadsheet writes after its data): skipped like blank lines, whose row numbers the
    messages do not count either."""
    import pyarrow as pa

    empty = _empty_rows(batch)
    return batch if empty is None else batch.filter(pa.array(~empty))


def _empty_rows(batch) -> np.ndarray | None:
    """Boolean (n,) of the batch's rows whose every read field is empty (:func:`_without_empty_rows`);
    None when there is none."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if not batch.num_rows or not any(c.null_count for c in batch.columns):
        return None
    empty = None
    for column in batch.columns:
        null = column.is_null()
        if pa.types.is_string(column.type) or pa.types.is_large_string(column.type):
            null = pc.or_(null, pc.fill_null(pc.equal(pc.utf8_trim_whitespace(column), ""), False))
        empty = null if empty is None else pc.and_(empty, null)
    return empty.to_numpy(zero_copy_only=False) if pc.any(empty).as_py() else None


def _metadata_hint(lines: list[str], layout: tuple) -> str:
    """A hint when the first line has fewer fields than the lines below it: metadata lines
    above the header (``Rig: XY``), which a plain CSV file does not have."""
    delimiter = layout[0]
    widths = [(i + 1, len(line.split(delimiter))) for i, line in enumerate(lines[:200]) if line.strip()]
    if len(widths) > 1:
        line, most = max(widths, key=lambda w: w[1])
        if widths[0][1] < most:
            return (f"; its first line has {widths[0][1]} field(s) but line {line} has {most}: lines of metadata "
                    f"above the header? read the file through a reading profile (--profile; docs/data.md)")
    return ""


def _width_hint(path: Path, layout: tuple, exc: Exception) -> str:
    """For pyarrow's ``Expected N columns, got M: <row text>`` (which names no line): the
    first line whose number of fields differs from the header's, found by reading the file
    again with the csv module (the error path only); "" when there is none."""
    if not re.search(r"Expected \d+ columns, got \d+", str(exc)):
        return ""
    import csv

    try:
        import io

        with io.TextIOWrapper(_open_bytes(path), newline="", encoding="utf-8-sig", errors="replace") as fh:
            rows = csv.reader(fh, delimiter=layout[0])
            width = None
            for row in rows:
                if width is None and row and _SEP_LINE.match(layout[0].join(row)):
                    continue
                if not row or not any(f.strip() for f in row):
                    continue
                if width is None:
                    width = len(row)
                elif len(row) != width:
                    if row == ["\x1a"]:
                        return (f"; line {rows.line_num} is a DOS end-of-file mark (Ctrl-Z, byte 0x1a) of an old "
                                "logger, no row: remove it")
                    return f"; line {rows.line_num} has {len(row)} field(s), the header {width}"
    except (OSError, csv.Error):
        return ""
    return ""


def _padded_names(mapping: dict[str, str], header: list[str]) -> dict[str, str]:
    """The mapping with each column that the header holds only with spaces around it
    (``time, application, mu``: a ``", "`` separator, as numpy's savetxt and many loggers
    write it) taken by its name in the file; a name the header holds as given, or that
    several padded names match, stays as it is (and is named as missing if absent)."""
    import unicodedata

    def nfc(text: str) -> str:
        return unicodedata.normalize("NFC", text.strip())

    out = dict(mapping)
    for name, column in mapping.items():
        if column not in header:
            # the same text but for the spaces around it or its Unicode composition (an umlaut
            # as one character or as a letter and a combining mark: the same name on screen)
            padded = [h for h in header if nfc(h) == nfc(column)]
            if len(padded) == 1:
                out[name] = padded[0]
    return out


def _csv_columns(lines: list[str], layout: tuple, mapping: dict[str, str], path: Path, absent=()):
    """``(Arrow types, readers, stamp type or None)`` of the columns the study reads from a
    CSV file: numbers, the id as text (read exactly by :func:`_ids`), and the time as
    seconds, ISO 8601 stamps (:class:`_Seconds`) or stamps with a decimal comma
    (:class:`_CommaStamps`)."""
    import pyarrow as pa

    types = {mapping[n]: pa.float64() for n in COLUMNS if n not in absent}
    types[mapping["application"]] = pa.string()
    stamps = _stamp_type(lines, layout, mapping["time"])
    readers = {name: _numeric for name in SIGNALS}
    if stamps is not None and _comma_fraction(lines, layout, mapping["time"]):
        types[mapping["time"]] = pa.string()
        readers["time"] = _CommaStamps(stamps, mapping["time"], path)
    elif stamps is not None:
        types[mapping["time"]] = stamps
        readers["time"] = _Seconds()
    return types, readers, stamps


@functools.lru_cache(maxsize=1)
def missing_markers() -> frozenset:
    """The texts a plain CSV reads as a missing value (pyarrow's null values: an empty field,
    ``NA``, ``N/A``, ``#N/A``, ``NULL``, ``null``, ``n/a``, ``NaN``, ...); an export read
    through a reading profile reads them the same (``NA`` was 'not numeric' there only)."""
    import pyarrow.csv as pcsv

    return frozenset(pcsv.ConvertOptions().null_values)


def _grouped_numbers(column, decimal: str, col: str, path: Path, row0: int) -> np.ndarray:
    """A CSV column read as text (float64 (n,)): plain numbers as the float reader reads them,
    an empty field and the missing-value markers a plain CSV reads as missing
    (:func:`missing_markers`: ``NA``, ``n/a``, ``NULL``, ...) as missing, numbers
    written with a thousands separator (:func:`.grouping.grouped_value`) without it;
    any other text is one line naming the column and the row (:func:`_first_text`, with the
    hint of a grouping that cannot be read)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    from .grouping import grouped_value

    text = pc.utf8_trim_whitespace(column.cast(pa.string()))
    missing = pc.is_in(text, value_set=pa.array(sorted(missing_markers())))     # "" among them
    text = pc.if_else(missing, pa.scalar(None, pa.string()), text)
    plain = pc.match_substring_regex(text, _NUMBER if decimal == "." else _NUMBER_DECIMAL_COMMA).fill_null(True)
    numbers = text if decimal == "." else pc.replace_substring(text, ",", ".")
    out = _numeric(pc.cast(pc.if_else(plain, numbers, pa.scalar(None, pa.string())), pa.float64()))
    for k in np.flatnonzero(~plain.to_numpy(zero_copy_only=False)):
        value = grouped_value(text[int(k)].as_py(), decimal)
        if not isinstance(value, float):
            shown = text[int(k)].as_py()
            shown = repr(shown if len(shown) <= 40 else shown[:40] + "...")
            if isinstance(value, str):
                raise DataFileError(f"column {col!r} is not numeric: row {row0 + int(k) + 1} holds {shown}{value}",
                                    source=str(path))
            # the first field read neither way is named (a grouped field before it was read)
            _first_text(column.cast(pa.string()).slice(int(k), 1), path, col, row0 + int(k), decimal)
        out[k] = value
    return out


def _csv_rest(path: Path, layout: tuple, mapping: dict[str, str], types: dict, readers: dict,
              skip: int, absent=()) -> Iterator[dict]:
    """The batches of a CSV file after its first ``skip`` rows, its number columns read as text
    (:func:`_grouped_numbers`): the float reader stopped on a value it does not read (a
    thousands separator, ``1,234.5``); the rows before were read by it and stay as read."""
    import pyarrow as pa

    cols = [mapping[n] for n in COLUMNS if n not in absent]
    text_types = {c: (pa.string() if t == pa.float64() else t) for c, t in types.items()}
    decimal = layout[1]
    row0 = 0
    for batch in _csv_reader(path, layout, cols, text_types):
        n = batch.num_rows
        if row0 + n <= skip:
            row0 += n
            continue
        if row0 < skip:
            batch, row0 = batch.slice(skip - row0), skip
        first = row0
        row0 += batch.num_rows
        out = {}
        for name in SIGNALS:       # converted before empty rows go: messages count the file's rows
            if name in absent:
                out[name] = np.full(batch.num_rows, np.nan)
                continue
            column = batch.column(cols.index(mapping[name]))
            out[name] = (_grouped_numbers(column, decimal, mapping[name], path, first)
                         if text_types[mapping[name]] != types[mapping[name]] else readers[name](column))
        out["application"] = batch.column(cols.index(mapping["application"]))
        empty = _empty_rows(batch)
        if empty is not None:
            out = {k: v[~empty] if k != "application" else v.filter(pa.array(~empty)) for k, v in out.items()}
        yield out


def _csv_batches(path: Path, mapping: dict[str, str], absent=()) -> Iterator[dict]:
    import pyarrow as pa

    head = _csv_head(path)
    _check_csv_text(path, head)
    lines = _head_lines(head)
    layout = _csv_layout(lines)
    try:
        header = _csv_reader(path, layout, None, None).schema.names
    except (pa.ArrowException, OSError, UnicodeDecodeError) as exc:
        hint = _metadata_hint(lines, layout) or _width_hint(path, layout, exc)
        raise DataFileError(f"not a readable CSV file ({_brief(exc)}){hint}", source=str(path)) from None
    mapping = _padded_names(mapping, header)
    _missing(mapping, header, path, absent)
    if layout[2] is not None:
        _check_units(path, header, layout[2], mapping)
    cols = [mapping[n] for n in COLUMNS if n not in absent]
    types, readers, stamps = _csv_columns(lines, layout, mapping, path, absent)
    count = {"read": 0, "rows": 0}      # rows the float reader read (empty ones included); data rows
    grouped = yield from _float_batches(path, lines, layout, mapping, (types, readers, stamps), count, absent)
    if grouped is not None:
        # a value the float reader does not read: from its block on the numbers are read as
        # text, those with a thousands separator without it (any other text is named)
        try:
            for out in _csv_rest(path, layout, mapping, types, readers, count["read"], absent):
                count["rows"] += len(out["time"])
                yield out
        except pa.ArrowInvalid as exc:
            if "conversion error" in str(exc) or "UTF8" in str(exc):
                raise _csv_text_error(path, layout, cols, exc) from None
            hint = _metadata_hint(lines, layout) or _width_hint(path, layout, exc)
            raise DataFileError(f"not a readable CSV file ({_brief(exc)}){hint}", source=str(path)) from None
    if count["rows"] == 0:
        raise DataFileError("no data rows", source=str(path))


def _float_batches(path: Path, lines: list[str], layout: tuple, mapping: dict[str, str], columns: tuple,
                   count: dict, absent=()):
    """The batches of a CSV file as the float reader reads them (``columns``: the types,
    readers and stamp type of :func:`_csv_columns`; ``count`` counts the rows read and the data
    rows); returns the conversion error where a value is no number it reads (else None)."""
    import pyarrow as pa

    types, readers, stamps = columns
    cols = [mapping[n] for n in COLUMNS if n not in absent]
    try:
        for batch in _csv_reader(path, layout, cols, types):
            count["read"] += batch.num_rows
            batch = _without_empty_rows(batch)
            count["rows"] += batch.num_rows
            yield _signal_arrays(batch, cols, mapping, readers, absent)
    except pa.ArrowInvalid as exc:
        if "conversion error" in str(exc) and stamps is not None and "timestamp" in str(exc):
            raise DataFileError(f"column {mapping['time']!r} holds ISO 8601 time stamps (as its first data line), "
                                f"but a later value is not one, or names a zone where the first does not "
                                f"({_brief(exc)})", source=str(path)) from None
        if "conversion error" in str(exc):
            return exc
        hint = _metadata_hint(lines, layout) or _width_hint(path, layout, exc)
        raise DataFileError(f"not a readable CSV file ({_brief(exc)}){hint}", source=str(path)) from None
    except (pa.ArrowException, OSError, UnicodeDecodeError) as exc:
        hint = _metadata_hint(lines, layout) or _width_hint(path, layout, exc)
        raise DataFileError(f"not a readable CSV file ({_brief(exc)}){hint}", source=str(path)) from None
    return None


def iter_runs(path: Path, fmt: str, mapping: dict[str, str], owned: bool = True,
              absent=()) -> Iterator[tuple[int, dict, int]]:
    """Yield (application id, column -> float64 (n,), first row) for each application.

    ``owned`` (default): the arrays are this application's own, writable; False: where the
    application lies in one batch of the file, read-only views of it (for a caller that
    copies what it keeps, :func:`~.validate.apply_preparation`: one copy of the samples
    instead of two). Raises DataFileError when the file, its columns or the application ids
    are wrong.
    """
    batches = _parquet_batches(path, mapping, absent) if fmt == "parquet" else _csv_batches(path, mapping, absent)
    pending: list[dict] = []
    current, start, last = None, 1, 0
    seen: set[int] = set()
    row0 = 0
    for batch in filter(_has_rows, batches):      # a batch of empty rows only holds none
        ids = _ids(batch["application"], row0, path, mapping["application"])
        cuts = np.flatnonzero(ids[1:] != ids[:-1]) + 1
        bounds = [0, *cuts.tolist(), len(ids)]
        for lo, hi in zip(bounds[:-1], bounds[1:]):
            app_id = int(ids[lo])
            if app_id != current:
                if current is not None:
                    yield current, _concat(pending, owned), start
                if app_id <= last:
                    split = app_id in seen
                    what = (f"rows of application {app_id} are not contiguous: it appears again"
                            if split else f"applications out of order: {app_id}")
                    advice = ("sort the file by application, then time" if split else
                              "the ids must increase down the file: where they are not the order the tests were "
                              "run in, renumber them in that order (sorting by id would reorder the procedure and "
                              "what each application carries over from the one before); else sort the file by "
                              "application, then time")
                    raise DataFileError(f"{what} at row {row0 + lo + 1} after application {current} ({advice})",
                                        source=str(path))
                seen.add(app_id)
                pending, current, start, last = [], app_id, row0 + lo + 1, app_id
            pending.append({name: batch[name][lo:hi] for name in SIGNALS})
        row0 += len(ids)
    if current is not None:
        yield current, _concat(pending, owned), start


def _has_rows(batch: dict) -> bool:
    """Whether a batch holds a row (one whose rows were all empty, ``,,,,,``, dropped, holds none)."""
    return len(batch["time"]) > 0


def _concat(parts: list[dict], owned: bool = True) -> dict:
    """One application's arrays, owned and writable (not views into a read-only batch); with
    ``owned`` False, the batch's own arrays where it lies in one."""
    if len(parts) == 1:
        return {k: np.array(v, dtype=np.float64) for k, v in parts[0].items()} if owned else dict(parts[0])
    return {name: np.concatenate([p[name] for p in parts]) for name in SIGNALS}


def _summarise(app_id: int, arrays: dict, first_row, options: ReadOptions,
               absent=(), names: dict | None = None) -> ApplicationSummary:
    """Prepare one application (:mod:`.validate`) and keep its decisions and statistics of
    the analysed samples (missing ones excluded). first_row: the first row's number, or the
    :class:`~.timegrid.FileLines` of its rows (a reading profile)."""
    with np.errstate(over="ignore", invalid="ignore"):   # values near the float range: inf, no warning
        prep = prepare_application(arrays, first_row, options, absent, names)
        data = apply_preparation(arrays, prep)
        finite = {k: v[np.isfinite(v)] for k, v in data.items()}
        power = np.abs(data["normal_force"] * data["velocity"])
        power = power[np.isfinite(power)]
        first = first_row.first if isinstance(first_row, FileLines) else first_row
        return _summary(app_id, arrays, first, prep, finite, power)


#: applications with fewer rows than this are summarised in bulk (:func:`_index`): every
#: statistic one reduction over many applications, numpy's own mean below 8 terms (where its
#: pairwise sum is the plain one)
BULK_ROWS = 8
#: applications per bulk summary
BULK_SIZE = 4096


def _index(runs, options: ReadOptions, absent=(), names: dict | None = None) -> list[ApplicationSummary]:
    """The :class:`ApplicationSummary` of every run ``(id, arrays, first row)``: runs of fewer
    than :data:`BULK_ROWS` rows (too short to be analysed, failed at once) in bulk, so a file of
    200 000 one-row applications is indexed without 200 000 passes of the per-application
    preparation; the others by :func:`_summarise`. ``absent``: the signals the file does not
    hold (:func:`file_absent`), noted on every application; ``names``: signal -> the file's column
    (the notes name it)."""
    out, pending = [], []
    for app_id, arrays, first_row in runs:
        if len(arrays["time"]) < BULK_ROWS and not isinstance(first_row, FileLines):
            pending.append((app_id, arrays, first_row))
            if len(pending) >= BULK_SIZE:
                out += _bulk_short(pending, options, absent)
                pending = []
            continue
        if pending:
            out += _bulk_short(pending, options, absent)
            pending = []
        out.append(_summarise(app_id, arrays, first_row, options, absent, names))
    out += _bulk_short(pending, options, absent) if pending else []
    if "temperature" in absent:
        for summary in out:
            summary.preparation.notes.append(NO_TEMPERATURE_COLUMN_NOTE)
    return out


def _bulk_short(runs: list, options: ReadOptions, absent=()) -> list[ApplicationSummary]:
    """:func:`_summarise` of many runs of fewer than :data:`BULK_ROWS` rows at once, with the
    same numbers: their preparation fails them as too short, their statistics are over their
    values, reduced along the rows of one (applications, rows) array per length (numpy's mean
    along a row is its mean of the row alone); a run with a non-finite value or no row goes
    the general way."""
    lengths = np.array([len(a["time"]) for _, a, _ in runs], dtype=np.int64)
    out: list = [None] * len(runs)
    for length in np.unique(lengths):
        rows = np.flatnonzero(lengths == length)
        if not length:
            continue
        block = {k: np.concatenate([runs[r][1][k] for r in rows]).astype(np.float64, copy=False).reshape(-1, length)
                 for k in SIGNALS}
        with np.errstate(over="ignore", invalid="ignore"):
            power = np.abs(block["normal_force"] * block["velocity"])
            finite = np.isfinite(power).all(axis=1)
            for k, v in block.items():
                if k not in absent:         # an absent signal is all NaN, never missing
                    finite &= np.isfinite(v).all(axis=1)
            stats = {k: (v.mean(axis=1), v.min(axis=1), v.max(axis=1)) for k, v in block.items()}
            mean_power = power.mean(axis=1)
        for j in np.flatnonzero(finite):
            app_id, arrays, first_row = runs[rows[j]]
            prep = too_short(int(length), arrays["time"], absent)
            out[rows[j]] = ApplicationSummary(
                id=app_id, first_row=first_row, n_samples=int(length), rate_hz=prep.rate_hz, status=prep.status,
                reason=prep.reason, t_start=float(stats["time"][1][j]), t_end=float(stats["time"][2][j]),
                mean={n: float(stats[n][0][j]) for n in SIGNALS[1:]},
                min={n: float(stats[n][1][j]) for n in SIGNALS[1:]},
                max={n: float(stats[n][2][j]) for n in SIGNALS[1:]}, mean_power=float(mean_power[j]), preparation=prep)
    return [o if o is not None else _summarise(*run, options, absent) for o, run in zip(out, runs)]


def _summary(app_id, arrays, first_row, prep, finite, power) -> ApplicationSummary:
    stat = lambda f, v: float(f(v)) if v.size else float("nan")  # noqa: E731
    return ApplicationSummary(
        id=app_id, first_row=first_row, n_samples=len(arrays["time"]), rate_hz=prep.rate_hz,
        status=prep.status, reason=prep.reason,
        t_start=stat(np.min, finite["time"]), t_end=stat(np.max, finite["time"]),
        mean={k: stat(np.mean, v) for k, v in finite.items() if k != "time"},
        min={k: stat(np.min, v) for k, v in finite.items() if k != "time"},
        max={k: stat(np.max, v) for k, v in finite.items() if k != "time"},
        mean_power=stat(np.mean, power), preparation=prep,
    )


def _skipped_ids(ids: np.ndarray, shown: int = 10) -> tuple[int, list[int]]:
    """(number of ids skipped between the first and last, the first ``shown`` of them);
    never materialises the range (ids may run to 10**12 and beyond)."""
    if ids.size < 2:
        return 0, []
    gaps = np.diff(ids) - 1
    first: list[int] = []
    for k in np.flatnonzero(gaps > 0):
        first.extend(range(int(ids[k]) + 1, int(ids[k]) + 1 + min(int(gaps[k]), shown - len(first))))
        if len(first) >= shown:
            break
    return int(gaps.sum()), first


def _spread(values) -> dict | None:
    values = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if not values.size:
        return None
    return {"min": float(values.min()), "median": float(np.median(values)), "max": float(values.max())}


#: files with at least this many rows keep their validated index in the cache (smaller
#: ones validate in milliseconds)
INDEX_CACHE_MIN_ROWS = 100_000
#: bump when the pickled index changes shape
INDEX_VERSION = 1
#: the modules whose code decides the index: an edit to any of them invalidates every entry
_INDEX_CODE = ("read", "validate", "contact", "spikes", "timegrid", "options", "reasons")
_CODE_HASH: list = []


def _code_hash() -> str:
    if not _CODE_HASH:
        from .. import staleness

        here = Path(__file__).parent
        _CODE_HASH.append(staleness.inputs_hash((f"{m}.py", here / f"{m}.py") for m in _INDEX_CODE))
    return _CODE_HASH[0]


def _file_identity(path: Path) -> tuple:
    """What says the file is the one that was validated: device, inode, size, mtime (ns)."""
    st = os.stat(path)
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def _index_path(path: Path, columns: dict, options: ReadOptions) -> Path:
    import json

    from .. import paths

    key = json.dumps({"path": str(path.resolve()), "columns": columns, "options": options.describe(),
                      "version": INDEX_VERSION, "code": _code_hash()}, sort_keys=True, default=str)
    return paths.cache_dir() / "data" / f"index-{hashlib.sha256(key.encode()).hexdigest()[:24]}.pickle"


def _cached_index(path: Path, columns: dict, options: ReadOptions):
    """``(index, sha256)`` of a file validated before with the same columns, options and
    reader code, while its identity (:func:`_file_identity`) is unchanged; else None. An
    entry that does not load (truncated, another version) is removed."""
    import contextlib
    import pickle

    try:
        entry = _index_path(path, columns, options)
        if not entry.is_file():
            return None
        with entry.open("rb") as handle:
            held = pickle.load(handle)
        if held.get("identity") != _file_identity(path):
            return None
        index, sha = held["index"], held["sha256"]
        if not (isinstance(index, list) and all(isinstance(a, ApplicationSummary) for a in index)
                and isinstance(sha, str)):
            raise ValueError("not an index")
        return index, sha
    except Exception:  # a corrupt or foreign entry only costs the validation
        with contextlib.suppress(Exception):
            entry.unlink()
        return None


def _store_index(path: Path, columns: dict, options: ReadOptions, index: list, sha256: str) -> None:
    import pickle

    from ..runtime.atomic import write_bytes

    try:
        identity = _file_identity(path)
        blob = pickle.dumps({"identity": identity, "index": index, "sha256": sha256},
                            protocol=pickle.HIGHEST_PROTOCOL)
        if _file_identity(path) == identity:     # not changed while hashed
            write_bytes(_index_path(path, columns, options), blob, fsync=False)
    except (OSError, pickle.PicklingError):
        pass  # an unwritable cache only costs time


class Procedure:
    """A validated tribometer procedure on disk.

    ``index`` lists one :class:`ApplicationSummary` per application in id order;
    ``applications()`` streams the samples. ``columns`` maps documented names to the
    file's column names; ``options`` (:class:`~modelgen.data.options.ReadOptions`) says
    how each application is prepared (contact phase, missing samples, offsets).
    """

    absent: tuple = ()

    def __init__(self, path, columns: dict[str, str] | None = None, options: ReadOptions | None = None):
        self.path = Path(path)
        self.columns = _check_mapping(columns)
        self.options = ReadOptions.coerce(options)
        self.format = _file_format(self.path)
        _check_readable(self.path)
        self._sha256: str | None = None
        #: signals the file does not hold (a plain file without a temperature column), all NaN
        self.absent = file_absent(self.path, self.format, self.columns, explicit=columns or {})
        cached = _cached_index(self.path, self.columns, self.options)
        if cached is not None:
            self.index, self._sha256 = cached
            return
        self.index: list[ApplicationSummary] = _index(self._runs(), self.options, self.absent, self.columns)
        if sum(a.n_samples for a in self.index) >= INDEX_CACHE_MIN_ROWS:
            _store_index(self.path, self.columns, self.options, self.index, self.sha256)

    def _runs(self, owned: bool = True) -> Iterator[tuple[int, dict, int]]:
        """(id, column -> float64 (n,), first row) of every application, streamed from the file
        (``owned``: as :func:`iter_runs`)."""
        return iter_runs(self.path, self.format, self.columns, owned, self.absent)

    def __repr__(self) -> str:
        return f"Procedure({str(self.path)!r}, {len(self.index)} applications)"

    def __len__(self) -> int:
        return len(self.index)

    @property
    def sha256(self) -> str:
        """SHA-256 of the file bytes (hex)."""
        if self._sha256 is None:
            h = hashlib.sha256()
            with open(self.path, "rb") as fh:
                for chunk in iter(lambda: fh.read(1 << 20), b""):
                    h.update(chunk)
            self._sha256 = h.hexdigest()
        return self._sha256

    @property
    def n_ok(self) -> int:
        return sum(a.status == "ok" for a in self.index)

    def require_usable(self) -> None:
        """Raise the one-line ``no usable application out of N (reasons: ...)`` error
        (:class:`~modelgen.errors.DataFileError`, exit 2) when no application is ok."""
        if not self.n_ok:
            from .reasons import no_usable
            from .validate import TIME_UNIT_NOTE_STARTS

            noted = _reader_notes([a.decisions() for a in self.index if a.preparation is not None])
            notes = [n for n in noted if n.startswith(TIME_UNIT_NOTE_STARTS)]
            raise no_usable(len(self.index), [a.reason for a in self.index], source=str(self.path),
                            suffix=f"; {notes[0]}" if notes else "")

    def applications(self, analysed: bool = True) -> Iterator[Application]:
        """Yield each application in id order, failed ones included (with their reason).

        ``analysed`` (default): the loaded phase as prepared (missing samples NaN, time
        complete, offset subtracted if asked); ``False``: every row as in the file.
        """
        # analysed: apply_preparation copies the loaded phase, so the rows are read as they lie
        for summary, (app_id, arrays, first_row) in zip(self.index, self._runs(owned=not analysed)):
            if (app_id, first_row, len(arrays["time"])) != (summary.id, summary.first_row, summary.n_samples):
                raise DataFileError(f"the file changed since it was opened (application {app_id} at row {first_row} "
                                    f"has {len(arrays['time'])} rows; the index has application {summary.id} at row "
                                    f"{summary.first_row} with {summary.n_samples}): open it again",
                                    source=str(self.path))
            data = apply_preparation(arrays, summary.preparation) if analysed else arrays
            absent = summary.preparation.absent if summary.preparation is not None else ()
            yield Application(id=app_id, rate_hz=summary.rate_hz, status=summary.status,
                              reason=summary.reason, first_row=first_row,
                              decisions=summary.decisions(), source=summary.source, absent=absent,
                              metadata=summary.metadata, **{k: data[k] for k in SIGNALS})

    def preparation(self) -> dict:
        """What the reader did over all applications: settings, totals, offsets, notes."""
        records = [a.decisions() for a in self.index if a.preparation is not None]
        # the analysis counts are the usable applications' (a failed one is not analysed: its
        # loaded phase and NaN counted beside the `ok` ones made "4,800 analysed" of 4,000)
        ok = [a for a in self.index if a.preparation is not None and a.status == "ok"]
        return {
            "options": self.options.describe(),
            **_preparation_totals([a.decisions() for a in ok]),
            "n_rows": int(sum(r["n_rows"] for r in records)),
            **_duplicates_dropped([a.preparation for a in self.index if a.preparation is not None]),
            **_applications_prepared(ok, [a.decisions() for a in ok]),
            "force_offset_n": _estimated_offsets([r["force_offset_n"] for r in records]),
            "force_offset_policy": self.options.force_offset,
            "force_offset_applied": _applied_offsets(records),
            "notes": _reader_notes(records),
        }

    def info(self, per_application: bool = False) -> dict:
        """Summary: counts (``n_rows`` of the file, ``n_samples`` analysed), sampling rate,
        durations and value ranges, all of the analysed samples of the usable applications
        (a failed application is not analysed), the reader's
        preparation, problems found; ``per_application`` adds one record per
        application (id, rows, status, reason and :data:`READER_COLUMNS`)."""
        from .reasons import reason_applications, reason_counts

        idx = self.index
        ok = [a for a in idx if a.status == "ok"]
        dialect = self._csv_dialect()
        out = {
            "path": str(self.path),
            "format": self.format,
            **dialect,
            "columns": {k: v for k, v in self.columns.items() if k != v},
            "n_applications": len(idx),
            "n_ok": len(ok),
            "n_failed": len(idx) - len(ok),
            "n_rows": int(sum(a.n_samples for a in idx)),
            "n_samples": int(sum(a.decisions()["n_analysed"] for a in ok)),
            "rate_hz": _spread([a.rate_hz for a in ok]),
            "duration_s": _spread(_analysed_durations(ok)),
            "ranges": _value_ranges(ok),
            "mean_mu": _mean_mu_over(ok),
            "reference_power_w": _reference_power(ok),
            "preparation": self.preparation(),
            "failure_reasons": dict(reason_counts(a.reason for a in idx if a.status != "ok")),
            "failure_applications": reason_applications((a.reason, a.id) for a in idx if a.status != "ok"),
            "problems": _problems(idx),
            "problem_kinds": problem_kinds(idx),
            **({"absent_columns": list(self.absent)} if self.absent else {}),
        }
        if per_application:
            out["applications"] = [_application_record(a) for a in idx]
        return out

    def _csv_dialect(self) -> dict:
        """``{"csv_dialect": {delimiter, decimal_point, units_row}}`` of a CSV file as its
        head reads; ``{}`` for other formats or when no dialect is recognised."""
        layout = _csv_layout(_head_lines(_csv_head(self.path))) if self.format == "csv" else None
        if not layout:
            return {}
        return {"csv_dialect": dict(zip(("delimiter", "decimal_point", "units_row"), layout))}


#: the totals of :meth:`Procedure.preparation`, summed over the applications' decisions
_PREPARATION_TOTALS = ("n_rows", "n_analysed", "trimmed_before", "trimmed_after", "n_bridged", "n_nonfinite",
                       "n_spikes", "n_excursions", "n_rows_inserted", "n_time_filled", "n_resampled")


def _preparation_totals(records: list[dict]) -> dict:
    """Each of :data:`_PREPARATION_TOTALS` summed over the applications' decision records."""
    return {k: int(sum(r[k] for r in records)) for k in _PREPARATION_TOTALS}


def _duplicates_dropped(preparations: list) -> dict:
    """Rows dropped as exact duplicates (the same stamp and values as the row before) over all
    applications, failed ones included (their rows are dropped too), and in how many."""
    counts = [p.n_duplicates for p in preparations]
    return {"n_duplicates": int(sum(counts)), "applications_deduplicated": sum(1 for c in counts if c)}


def _applications_prepared(index: list[ApplicationSummary], records: list[dict]) -> dict:
    """How many applications were trimmed, bridged and resampled."""
    return {
        "applications_trimmed": sum(1 for r in records if r["trimmed_before"] or r["trimmed_after"]),
        "applications_bridged": sum(1 for r in records if r["n_bridged"]),
        "applications_resampled": sum(1 for a in index
                                      if a.preparation is not None and a.preparation.resample is not None),
    }


def _estimated_offsets(offsets: list[float]) -> dict | None:
    """Spread (min, median, max) of the estimated normal-force offsets and how many
    applications had one; None when none was estimated."""
    spread = _spread(offsets)
    if not spread:
        return None
    return {**spread, "n_estimated": sum(1 for v in offsets if math.isfinite(v))}


def _applied_offsets(records: list[dict]) -> dict:
    """Number of applications with a normal-force offset subtracted and the spread of those offsets."""
    applied = [r["force_offset_applied_n"] for r in records if r["force_offset_applied_n"]]
    return {"n_applications": len(applied), **(_spread(applied) or {})}


def _reader_notes(records: list[dict]) -> dict:
    """The ten most frequent reader notes over all applications, with their counts."""
    notes = Counter(n for r in records for n in r["reader_notes"].split("; ") if n)
    return dict(notes.most_common(10))


def _analysed_durations(index: list[ApplicationSummary]) -> list[float]:
    """Duration (s) of each application's analysed samples, where its rate is known."""
    return [a.decisions()["n_analysed"] / a.rate_hz for a in index
            if math.isfinite(a.rate_hz) and a.rate_hz > 0]


def _value_range(index: list[ApplicationSummary], col: str) -> list[float] | None:
    """[lowest, highest] finite value of one signal over all applications; None if there is none."""
    lo = [a.t_start if col == "time" else a.min.get(col, math.nan) for a in index]
    hi = [a.t_end if col == "time" else a.max.get(col, math.nan) for a in index]
    lo = [v for v in lo if math.isfinite(v)]
    hi = [v for v in hi if math.isfinite(v)]
    return [min(lo), max(hi)] if lo and hi else None


def _value_ranges(index: list[ApplicationSummary]) -> dict:
    """:func:`_value_range` of time, mu, temperature, normal force and velocity."""
    return {col: _value_range(index, col) for col in ("time", "mu", "temperature", "normal_force", "velocity")}


def _mean_mu_over(ok: list[ApplicationSummary]) -> dict | None:
    """Mean, std, min and max over the usable applications of their mean friction
    coefficient; None when no application has one."""
    mean_mu = np.array([a.mean.get("mu", math.nan) for a in ok])
    mean_mu = mean_mu[np.isfinite(mean_mu)]
    if not mean_mu.size:
        return None
    return {"mean": float(mean_mu.mean()), "std": float(mean_mu.std()),
            "min": float(mean_mu.min()), "max": float(mean_mu.max())}


def _reference_power(ok: list[ApplicationSummary]) -> float | None:
    """Median over the usable applications of their mean |F_n v| (W); None when there is none."""
    power = [a.mean_power for a in ok if math.isfinite(a.mean_power)]
    return float(np.median(power)) if power else None


def _problems(index: list[ApplicationSummary]) -> list[str]:
    """One line per failed application (id, source, row, reason), then the skipped ids."""
    problems = [f"application {a.id} ({a.source + ', ' if a.source else ''}row {a.first_row}): {a.reason}"
                for a in index if a.status != "ok"]
    skipped = _skipped_ids_line(np.array([a.id for a in index], dtype=np.int64))
    if skipped:
        problems.append(skipped)
    return problems


def problem_kinds(index: list[ApplicationSummary]) -> list[dict]:
    """The failed applications' problems by kind (:func:`.reasons.reason_kind`), most frequent
    first: ``{"kind", "count", "first"}``, ``first`` the first such application's problem line
    (a file of 200 000 one-row applications: one kind, not 200 000 lines). Each distinct
    reason is split once."""
    from .reasons import reason_kind, split_reason

    kinds_of: dict = {}
    counts: dict = {}
    first: dict = {}
    for a in index:
        if a.status == "ok":
            continue
        kinds = kinds_of.get(a.reason)
        if kinds is None:
            parts = split_reason(a.reason or "") or [""]
            kinds = kinds_of[a.reason] = tuple(dict.fromkeys(reason_kind(p) for p in parts))
        for kind in kinds:
            counts[kind] = counts.get(kind, 0) + 1
            first.setdefault(kind, f"application {a.id} ({a.source + ', ' if a.source else ''}row {a.first_row}): "
                                   f"{a.reason}")
    return [{"kind": k, "count": c, "first": first[k]} for k, c in sorted(counts.items(), key=lambda kc: -kc[1])]


def _skipped_ids_line(ids: np.ndarray) -> str | None:
    """``application ids skipped: 3, 4 ...`` (the first ten, then the total) or None when
    no id between the first and the last is missing."""
    n_skipped, skipped = _skipped_ids(ids)
    if not n_skipped:
        return None
    shown = ", ".join(map(str, skipped)) + (f" ... ({n_skipped} in total)" if n_skipped > len(skipped) else "")
    return f"application ids skipped: {shown}"


def _application_record(a: ApplicationSummary) -> dict:
    """One application's record in ``info(per_application=True)``: id, row, status, reason,
    rate, its source and metadata (if from a profile's file) and its decisions."""
    return {"id": a.id, "first_row": a.first_row, "status": a.status,
            "reason": a.reason, "rate_hz": a.rate_hz,
            "n_duplicates": a.preparation.n_duplicates if a.preparation is not None else 0,
            **({"source": a.source, "metadata": a.metadata} if a.source else {}),
            **a.decisions()}


def open_procedure(path, columns: dict[str, str] | None = None, options: ReadOptions | dict | None = None,
                   **settings) -> Procedure:
    """Open and validate a measurement file (Parquet or CSV).

    columns: optional {documented name: column name in the file}, e.g. {"mu": "COF"}.
    options: a :class:`~modelgen.data.options.ReadOptions` or a mapping of its fields;
    keywords override single settings, e.g. ``open_procedure(path, contact=0.1,
    max_gap=0.2, force_offset="auto")``.
    Raises DataFileError (one line naming the file and column/row) for file-level problems.
    """
    return Procedure(path, columns, ReadOptions.coerce(options, **settings))
