"""Text exports of rig software: metadata lines, header blocks, data rows.

A rig export is a text file in which the column header is preceded by lines of
metadata (``Run date 12 May 2022``, ``Set Force    = -200``, ``Started at: 12:21:58``)
and may repeat: each *block* is a header line, optionally a units row, and the data rows
under it, up to the first line that is not a data row. :func:`read_export` finds the
header by the column names a reading profile asks for (the first line holding all of
them as fields), so any number of metadata lines may come first; everything outside the
blocks is kept as metadata — ``key: value`` and ``key = value`` lines as pairs, other
lines as text — for the file (before the first block) and for each block (between the
previous block and its header).

Line numbers count from 1 (as an editor shows them). Problems raise
:class:`~modelgen.errors.DataFileError` with the file, the column and the line.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import DataFileError
from .grouping import grouped_value
from .read import ISO_STAMP, ISO_ZONE, missing_markers

_KEY_VALUE = re.compile(r"^\s*([A-Za-z][^:=\\]{0,60}?)\s*(?::(?![\\\d])|=)\s*(.*?)\s*$")


@dataclass
class Block:
    """One header block: ``values`` column -> float64 (n,), ``lines`` (n,) file line of each
    row, the units row (column -> text) and the block's metadata."""

    header: list
    values: dict
    lines: np.ndarray
    units: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
    header_line: int = 0
    n_metadata_lines: int = 0       # non-blank metadata lines before this block's header


@dataclass
class Export:
    """A parsed export: the file's metadata (lines before the first block) and its blocks."""

    path: Path
    separator: str
    metadata: dict
    blocks: list
    stamps: bool = False            # the time column holds ISO 8601 stamps (read as seconds)


def metadata_of(lines: list[tuple[int, str]]) -> dict:
    """``key: value`` / ``key = value`` pairs of metadata lines ((line number, text) pairs);
    other non-blank lines under ``"text"``; a repeated key gets `` (2)``, `` (3)``…"""
    out: dict = {}
    text = []
    for _, line in lines:
        line = line.strip().strip("\ufeff")
        if not line:
            continue
        match = _KEY_VALUE.match(line)
        if match and match.group(2):
            key, value = match.group(1).strip(), match.group(2)
            k, n = key, 1
            while k in out:
                n += 1
                k = f"{key} ({n})"
            out[k] = value
        else:
            text.append(line)
    if text:
        out["text"] = text
    return out


def _split(line: str, separator: str) -> list[str]:
    if separator == " ":
        return line.split()
    return [f.strip() for f in next(csv.reader([line], delimiter=separator))]


def _separator(lines: list[str], wanted: list[str], given: str | None) -> tuple[str, int]:
    """(separator, index of the header line): the first line holding every wanted column."""
    candidates = [given] if given else [",", ";", "\t", " "]
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        for sep in candidates:
            fields = set(_split(line, sep))
            if all(w in fields for w in wanted):
                return sep, i
    return "", -1


def _number(text: str, decimal: str) -> float:
    """The number a field holds (a missing-value marker: NaN); a number with a thousands
    separator grouped unambiguously (:func:`.grouping.grouped_value`) is read without it.
    Raises ValueError for any other text."""
    text = text.strip().strip('"')
    if text in missing_markers():
        return float("nan")
    try:
        return float(text.replace(",", ".") if decimal == "," and "." not in text else text)
    except ValueError:
        value = grouped_value(text, decimal)
        if isinstance(value, float):
            return value
        raise ValueError(value or text) from None


def _is_data(fields: list[str], width: int, decimal: str, probe: int) -> bool:
    """A data row: at least ``width`` fields, the ``probe`` (time) field a number or an ISO
    8601 time stamp."""
    if len(fields) < width:
        return False
    try:
        _number(fields[probe], decimal)
    except ValueError:
        return bool(ISO_STAMP.match(fields[probe]))
    return True


def _stamp_values(rows: list[list[str]], index: int, name: str, lines: list[int], path: Path,
                  clock: dict) -> np.ndarray:
    """A time column of ISO 8601 stamps as float64 seconds since the file's first stamp
    (``clock["origin"]``, integer nanoseconds, set by the first block); a value that is not a
    stamp (or names a zone where the first does not) is one line naming it."""
    import pyarrow as pa
    import pyarrow.compute as pc

    texts = [r[index].strip().strip('"') for r in rows]
    zoned = bool(ISO_ZONE.search(texts[0]))
    for k, t in enumerate(texts):
        if t and not (ISO_STAMP.match(t) and bool(ISO_ZONE.search(t)) == zoned):
            raise DataFileError(f"column {name!r} holds ISO 8601 time stamps (as its first row), but line {lines[k]} "
                                f"holds {t[:40]!r}", source=str(path))
    # a comma before the fraction of a second is ISO 8601's other decimal mark (10:00:01,5)
    values = pa.array([t.replace(",", ".") or None for t in texts], type=pa.string())
    try:
        ticks = values.cast(pa.timestamp("ns", tz="UTC") if zoned else pa.timestamp("ns")).cast(pa.int64())
    except pa.ArrowInvalid as exc:
        raise DataFileError(f"column {name!r}: a time stamp cannot be read ({str(exc).splitlines()[0][:120]})",
                            source=str(path)) from None
    valid = ~pc.is_null(ticks).to_numpy(zero_copy_only=False)
    ns = ticks.to_numpy(zero_copy_only=False)
    if clock.get("origin") is None and valid.any():
        clock["origin"] = int(ns[valid][0])
    out = np.full(len(texts), np.nan)
    out[valid] = (ns[valid].astype(np.int64) - clock.get("origin", 0)) * 1e-9
    clock["stamps"] = True
    return out


def _column_values(rows: list[list[str]], index: int, decimal: str, name: str, lines: list[int],
                   path: Path) -> np.ndarray:
    texts = [r[index] for r in rows]
    markers = missing_markers()
    try:
        if decimal == ",":
            texts = [t.replace(",", ".") for t in texts]
        return np.array([t if t.strip().strip('"') not in markers else "nan" for t in texts], dtype=np.float64)
    except ValueError:
        out = np.empty(len(rows))
        for k, row in enumerate(rows):     # numbers with a thousands separator, else the first text named
            try:
                out[k] = _number(row[index], decimal)
            except ValueError as exc:
                shown = row[index]
                shown = repr(shown if len(shown) <= 40 else shown[:40] + "...")
                hint = str(exc) if str(exc).startswith(" (") else ""
                raise DataFileError(f"column {name!r} is not numeric: line {lines[k]} holds {shown}{hint}",
                                    source=str(path)) from None
        return out


def _label_values(rows: list[list[str]], index: int, decimal: str) -> np.ndarray:
    """A label column (an application id column): float64 when every value is a number (or
    empty), else the texts themselves (object array, stripped; ``T-01``, ``Probe 3``)."""
    texts = [r[index].strip().strip('"') for r in rows]
    try:
        return np.array([_number(t, decimal) for t in texts], dtype=np.float64)
    except ValueError:
        return np.array(texts, dtype=object)


def read_export(path: Path, wanted: list[str], optional: list[str], *, separator: str | None, decimal: str,
                units_row: bool, encoding: str, labels: tuple = ()) -> Export:
    """Parse an export: every block whose header holds all ``wanted`` columns (and those of
    ``optional`` it has). Raises DataFileError naming the file when no header is found,
    a value is not a number or the file cannot be read as ``encoding`` text. Columns in
    ``labels`` (an application id column) may hold text (:func:`_label_values`)."""
    lines = _export_lines(path, encoding)
    sep, first = _separator(lines, wanted, separator)
    if first < 0:
        head = next((ln for ln in lines if ln.strip()), "")
        raise DataFileError(f"no header line with the profile's columns {', '.join(map(repr, wanted))} "
                            f"(first line: {head[:80]!r})", source=str(path))
    header = _split(lines[first], sep)
    index = _column_index(header, wanted + [o for o in optional if o in header], first, path)
    blocks, file_lines = [], [(k + 1, lines[k]) for k in range(first) if lines[k].strip()]
    file_meta = metadata_of(file_lines)
    pending = []
    clock: dict = {}
    i = first
    while i < len(lines):
        fields = _split(lines[i], sep) if lines[i].strip() else []
        if fields != header:
            pending.append((i + 1, lines[i]))
            i += 1
            continue
        _refuse_stray_rows(pending, header, first, wanted, sep, decimal, path)
        block, i = _block(lines, i, header, index, sep, decimal, units_row, path, clock, labels)
        block.metadata = metadata_of(pending)
        block.n_metadata_lines = sum(1 for _, text in pending if text.strip())
        pending = []
        blocks.append(block)
    _refuse_stray_rows(pending, header, first, wanted, sep, decimal, path)
    _first_block_metadata(blocks, file_lines, file_meta)
    trailer = metadata_of(pending)
    if trailer:
        file_meta["after the last block"] = trailer
    return Export(path, sep, file_meta, blocks, stamps=bool(clock.get("stamps")))


def _refuse_stray_rows(pending: list, header: list[str], first: int, wanted: list[str], sep: str, decimal: str,
                       path: Path) -> None:
    """Refuse lines after the first header that no block reads but that hold data: another
    header with the profile's columns (a block of other columns: its rows do not have the
    first header's shape), or a row of numbers only (two or more fields, every one a
    number: a row cut short, rows under another header). Kept as metadata, they were
    dropped without a word (half of an application, 230 of 460 rows, under a header
    without its optional column). Summary rows (``Mittelwert;103,0``) hold text."""
    for k, (line_no, text) in enumerate(pending):
        if not text.strip():
            continue
        fields = _split(text, sep)
        if fields != header and all(w in fields for w in wanted):
            raise DataFileError(f"line {line_no} is another header with the profile's columns "
                                f"({len(fields)} fields; the header at line {first + 1} has {len(header)}): "
                                "its rows would not be read; export the blocks under one header, or as "
                                "files of their own", source=str(path))
        if len(fields) >= 2 and all(_is_number(f, decimal) for f in fields):
            count = sum(1 for _, t in pending[k:] if t.strip() and _is_row_of_numbers(t, sep, decimal))
            raise DataFileError(f"line {line_no} holds {len(fields)} numbers but is no data row of the header at "
                                f"line {first + 1} ({len(header)} fields; {count} such line(s) from there): a row "
                                "cut short, or rows under another header? they would not be read",
                                source=str(path))


def _is_number(text: str, decimal: str) -> bool:
    """Whether a field is written as a number (an empty field or a missing-value marker is not)."""
    text = text.strip().strip('"')
    if text in missing_markers():
        return False
    try:
        _number(text, decimal)
    except ValueError:
        return False
    return True


def _is_row_of_numbers(text: str, sep: str, decimal: str) -> bool:
    fields = _split(text, sep)
    return len(fields) >= 2 and all(_is_number(f, decimal) for f in fields)


#: file signatures of formats that are not text exports: (leading bytes, what the file is)
_BINARY = ((b"PAR1", "a Parquet file, not a text export: a reading profile reads delimited text; a Parquet file "
                     "is read as a plain measurement file (--data FILE, --columns to map its names)"),
           (b"PK\x03\x04", "a zip archive (an Excel .xlsx workbook is one), not a text export: save the sheet as "
                            "CSV"),
           (b"\xd0\xcf\x11\xe0", "an Excel .xls workbook (an OLE2 file), not a text export: save the sheet as CSV"),
           (b"\x1f\x8b", "gzip-compressed, not a text export: decompress it first"))


def _not_text(path: Path, head: bytes) -> None:
    """DataFileError naming the file when its first bytes are the signature of a binary format
    (a Parquet file in a folder of exports was read as text and refused with advice to set
    an encoding; read as Latin-1 it decodes to something)."""
    for magic, what in _BINARY:
        if head.startswith(magic):
            raise DataFileError(f"is {what}", source=str(path))


def _export_lines(path: Path, encoding: str) -> list[str]:
    """The export's lines read as ``encoding`` text (a leading byte-order mark dropped);
    DataFileError naming the file for a binary file (:func:`_not_text`), a UTF-16 file read
    as another encoding, text that is not ``encoding`` or a file that cannot be read."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
        _not_text(path, head)
        bom = head[:2]
        if bom in (b"\xff\xfe", b"\xfe\xff") and not encoding.lower().replace("-", "").startswith("utf16"):
            # Excel's "Unicode text": a cp1252 or UTF-8 read of it finds no header in
            # NUL-separated characters and showed them as the "first line"
            raise DataFileError(f"encoded as UTF-16 (byte-order mark), read as {encoding}: set [file] encoding = "
                                f"\"utf-16\" in the profile", source=str(path))
        text = path.read_text(encoding=encoding)
    except UnicodeDecodeError as exc:
        raise DataFileError(f"not {encoding} text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); "
                            f"set [file] encoding in the profile", source=str(path)) from None
    except OSError as exc:
        raise DataFileError(f"cannot read: {exc.strerror or exc}", source=str(path)) from None
    return text.lstrip("\ufeff").splitlines()


def _column_index(header: list[str], columns: list[str], first: int, path: Path) -> dict[str, int]:
    """Column name -> its position in ``header`` (the header line's index ``first``);
    DataFileError naming both positions when the header names a column twice."""
    for c in dict.fromkeys(columns):
        places = [k + 1 for k, h in enumerate(header) if h == c]
        if len(places) > 1:   # header.index would take the first without a word (two thermocouples named alike)
            raise DataFileError(f"column {c!r} appears {len(places)} times in the header at line {first + 1} "
                                f"(columns {', '.join(map(str, places))}); rename the duplicates in the export",
                                source=str(path))
    return {c: header.index(c) for c in columns}


def _first_block_metadata(blocks: list, file_lines: list, file_meta: dict) -> None:
    """With repeated blocks, the last lines before the first header are the first block's
    metadata (a step's settings), not the file's, when they are as many as the second
    block's metadata lines and give the same keys in the same order: they move to it."""
    if len(blocks) < 2 or not blocks[1].n_metadata_lines:
        return
    n = blocks[1].n_metadata_lines
    keys = [k for k in blocks[1].metadata if k != "text"]
    tail = metadata_of(file_lines[-n:]) if len(file_lines) >= n else {}
    if keys and [k for k in tail if k != "text"] == keys:
        blocks[0].metadata = tail
        file_meta.clear()
        file_meta.update(metadata_of(file_lines[:-n]))


def _block(lines, i, header, index, sep, decimal, units_row, path, clock=None, labels=()):
    """Read the block whose header is line ``i``; returns (Block, index of the next line)."""
    header_line = i + 1
    i += 1
    units = {}
    if units_row and i < len(lines):
        fields = _split(lines[i], sep)
        units = {c: (fields[k] if k < len(fields) else "") for c, k in index.items()}
        i += 1
    width = max(index.values()) + 1
    rows, numbers = [], []
    while i < len(lines):
        line = lines[i]
        if not line.strip():
            i += 1
            continue
        fields = _split(line, sep)
        probe = index[next(iter(index))]
        if not _is_data(fields, width, decimal, probe):
            if not rows and len(fields) == len(header) and fields[probe].strip():
                # the first row under the header has the header's shape but its time is no number
                # (a clock time, a date): say so, where "no data rows" would hide it
                raise DataFileError(f"column {next(iter(index))!r} (time) is not numeric: line {i + 1} holds "
                                    f"{fields[probe][:40]!r}; a reading profile reads time as a number in its "
                                    f"unit (s, ms, ...) or as ISO 8601 stamps (2024-05-01 10:00:01.5)",
                                    source=str(path))
            _require_end_of_data(lines, i, header, index, sep, decimal, header_line, path)
            break
        rows.append(fields)
        numbers.append(i + 1)
        i += 1
    clock = {} if clock is None else clock
    time_column = next(iter(index))
    stamped = bool(rows) and bool(ISO_STAMP.match(rows[0][index[time_column]]))
    values = {c: (_stamp_values(rows, k, c, numbers, path, clock) if stamped and c == time_column
                  else _label_values(rows, k, decimal) if c in labels
                  else _column_values(rows, k, decimal, c, numbers, path)) for c, k in index.items()}
    return Block(header, values, np.array(numbers, dtype=np.int64), units, {}, header_line), i


def _numeric_row(fields: list[str], index: dict, decimal: str) -> bool:
    """Every field the profile reads is a number (or empty): a data row beyond doubt (a
    metadata line such as ``12 May 2022`` starts with a number too)."""
    if max(index.values()) >= len(fields):
        return False
    for k in index.values():
        try:
            _number(fields[k], decimal)
        except ValueError:
            if not ISO_STAMP.match(fields[k]):
                return False
    return True


def _require_end_of_data(lines, i, header, index, sep, decimal, header_line, path) -> None:
    """Line ``i`` is not a data row and would end the block: refuse when data rows follow it
    before the next header (a row with a field missing, a logger's ``Pause`` line in the
    middle of the data). Ending the block there would move every later row into the
    metadata and analyse the application on its first part alone, without a word."""
    width = max(index.values()) + 1
    following = 0
    for line in lines[i + 1:]:
        if not line.strip():
            continue
        fields = _split(line, sep)
        if fields == header or not _numeric_row(fields, index, decimal):
            break
        following += 1
    if following:
        text = lines[i].strip()
        shown = repr(text if len(text) <= 40 else text[:40] + "...")
        fields = _split(lines[i], sep)
        shape = (f"{len(fields)} field(s) where the header at line {header_line} has {len(header)}"
                 if len(fields) < width else f"its time column {next(iter(index))!r} is not a number")
        raise DataFileError(f"line {i + 1} holds {shown}, not a data row ({shape}), but {following} data row(s) "
                            f"follow it: the data of the block under line {header_line} would end there and the "
                            f"rows after it would be lost; remove the line or complete its fields", source=str(path))

