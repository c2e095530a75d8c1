"""A strict Matrix Market reader: every token checked, sizes checked before allocation.

The format (NIST, https://math.nist.gov/MatrixMarket/formats.html)::

    %%MatrixMarket matrix <coordinate|array> <real|integer|complex|pattern> <general|symmetric|skew-symmetric|hermitian>
    % comment lines
    ROWS COLS [ENTRIES]            (ENTRIES for coordinate only)
    data lines: "i j value" (coordinate, 1-based) or "value" (array, column by column)

Rules enforced here (each breach is one line naming the file, the line and the token):

* every size and index is a plain decimal integer (no sign, at most 12 digits), every value
  a decimal number (``[+-]digits[.digits][e[+-]digits]``, or ``nan``/``inf``, which the
  caller's finiteness check names by row and column): ``0x10``, ``1.5.3``, ``1,5`` and
  ``1_000`` are refused;
* the declared rows, columns and entries are checked against :data:`MAX_DIMENSION` and
  against what the file's bytes can hold before anything is allocated;
* the number of data lines is exactly the declared one; indices lie within the shape;
* ``symmetric``, ``skew-symmetric`` and ``hermitian`` files store one triangle only (the
  standard's lower triangle, the diagonal included except for skew). A coordinate file
  whose off-diagonal entries all lie *above* the diagonal (the upper triangle: not the
  standard, but what some exporters write) is read mirrored as ``scipy.io.mmread`` reads
  it, with a note (``notes``); one with entries on both sides is an error naming the first
  that breaks the side of the others, never silently mirrored and added (a file that stores
  both triangles would otherwise have its off-diagonal entries doubled). For an array
  layout the declared count (n(n+1)/2 or n(n-1)/2 values) enforces the lower triangle;
* a ``pattern`` file holds no values and is refused.

Repeated coordinates are summed (the COO convention of ``scipy.io.mmread``).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import scipy.sparse as sp

_INTEGER = r"[+-]?\d+"
_REAL = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity)"
_SIZE = re.compile(r"\d{1,12}")
_NUMBER = {"real": re.compile(_REAL, re.IGNORECASE), "integer": re.compile(_INTEGER),
           "complex": re.compile(_REAL, re.IGNORECASE)}
_WORDS = {"format": ("coordinate", "array"), "field": ("real", "integer", "complex", "pattern"),
          "symmetry": ("general", "symmetric", "skew-symmetric", "hermitian")}


def read_matrix_market(path: Path, fail, max_dimension: int, notes: list | None = None):
    """The matrix of the Matrix Market file ``path``: a sparse COO matrix (coordinate) or a
    dense 2-D array (array layout), float64 or complex128. ``fail(message)`` makes the
    caller's error; ``max_dimension`` bounds rows and columns; ``notes``: a list that gets
    one line for a file read otherwise than the standard says (its upper triangle mirrored)."""
    name = path.name
    with open(path, "rb") as handle:
        raw = handle.read()
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise fail(f"{name!r} line {line}: not a text (ASCII) Matrix Market file") from None
    lines = text.splitlines()
    layout, field, symmetry = _banner(name, lines, fail)
    at = 1
    while at < len(lines) and (not lines[at].strip() or lines[at].lstrip().startswith("%")):
        at += 1
    if at == len(lines):
        raise fail(f"{name!r}: no size line after the banner and comments")
    rows, cols, entries = _sizes(name, lines[at], at + 1, layout, field, symmetry, len(raw), max_dimension, fail)
    body = [(k + 1, line) for k, line in enumerate(lines[at + 1:], start=at + 1)
            if line.strip() and not line.lstrip().startswith("%")]
    if len(body) != entries:
        more = "more" if len(body) > entries else "fewer"
        where = f" (first extra: line {body[entries][0]})" if len(body) > entries else ""
        raise fail(f"{name!r}: {len(body)} data lines, {more} than the {entries} the size line declares{where}")
    number = _NUMBER[field]
    n_values = 2 if field == "complex" else 1
    if layout == "coordinate":
        matrix, upper = _coordinate(name, body, rows, cols, symmetry, number, n_values, fail)
        if upper and notes is not None:
            notes.append(f"{name!r} is declared {symmetry} but stores its upper triangle (the standard stores the "
                         "lower one): read mirrored, as scipy.io.mmread reads it")
        return matrix
    return _array(name, body, rows, cols, symmetry, number, n_values, fail)


def _banner(name: str, lines: list[str], fail) -> tuple[str, str, str]:
    """``(layout, field, symmetry)`` of the banner line, checked."""
    if not lines or not lines[0].lower().startswith("%%matrixmarket"):
        raise fail(f"{name!r} line 1: expected the banner '%%MatrixMarket matrix coordinate|array "
                   "real|integer|complex general|symmetric|skew-symmetric|hermitian'")
    words = lines[0].split()
    if len(words) != 5 or words[1].lower() != "matrix":
        raise fail(f"{name!r} line 1: the banner needs 'matrix' and three words (layout, field, symmetry), "
                   f"got {lines[0].strip()!r}")
    layout, field, symmetry = (w.lower() for w in words[2:])
    for (kind, allowed), word in zip(_WORDS.items(), (layout, field, symmetry)):
        if word not in allowed:
            raise fail(f"{name!r} line 1: unknown {kind} {word!r} (expected one of {', '.join(allowed)})")
    if field == "pattern":
        raise fail(f"{name!r} is a pattern Matrix Market file: it holds positions, no values "
                   "(write the matrix with field real or integer)")
    if symmetry == "hermitian" and field != "complex":
        raise fail(f"{name!r} line 1: symmetry 'hermitian' needs field 'complex'")
    return layout, field, symmetry


def _sizes(name, line, lineno, layout, field, symmetry, size, max_dimension, fail) -> tuple[int, int, int]:
    """``(rows, cols, data lines)`` of the size line, checked against the limits and the
    file's ``size`` in bytes before anything is allocated."""
    want = 3 if layout == "coordinate" else 2
    tokens = line.split()
    if len(tokens) != want:
        raise fail(f"{name!r} line {lineno}: the size line needs {want} integers "
                   f"({'rows columns entries' if want == 3 else 'rows columns'}), got {line.strip()!r}")
    for token in tokens:
        if not _SIZE.fullmatch(token):
            raise fail(f"{name!r} line {lineno}: size {token!r} is not a non-negative integer of at most 12 digits")
    rows, cols = int(tokens[0]), int(tokens[1])
    if rows > max_dimension or cols > max_dimension:
        raise fail(f"{name!r} line {lineno}: declares {rows} x {cols}, more than {max_dimension:.0e} rows or columns "
                   "is refused (a corrupt file, or a model too large for a CEA on one machine)")
    if rows == 0 or cols == 0:
        raise fail(f"{name!r} line {lineno}: declares an empty matrix ({rows} x {cols})")
    if symmetry != "general" and rows != cols:
        raise fail(f"{name!r} line {lineno}: a {symmetry} matrix must be square, declared {rows} x {cols}")
    per_value = 2 if field != "complex" else 4
    if layout == "coordinate":
        entries, least = int(tokens[2]), int(tokens[2]) * (4 + per_value)
    else:
        entries = rows * cols if symmetry == "general" else \
            (rows * (rows + 1) // 2 if symmetry != "skew-symmetric" else rows * (rows - 1) // 2)
        least = entries * per_value
    if least > size:
        raise fail(f"{name!r} declares {rows} x {cols} with {entries} values, more than its {size} bytes can hold "
                   "(a truncated or corrupt file)")
    limit = rows * cols if symmetry == "general" else rows * (rows + 1) // 2
    if layout == "coordinate" and entries > limit:
        raise fail(f"{name!r} line {lineno}: declares {entries} entries for a {rows} x {cols} {symmetry} matrix "
                   f"(at most {limit})")
    return rows, cols, entries


def _values(name, lineno, tokens, number, fail) -> complex | float:
    for token in tokens:
        if not number.fullmatch(token):
            raise fail(f"{name!r} line {lineno}: {token!r} is not a number")
    if len(tokens) == 2:
        return complex(float(tokens[0]), float(tokens[1]))
    return float(tokens[0])


def _coordinate(name, body, rows, cols, symmetry, number, n_values, fail):
    """``(matrix, upper)``: the COO matrix, one-triangle files mirrored; ``upper`` when the
    file stored its upper triangle."""
    count = len(body)
    row = np.empty(count, dtype=np.int64)
    col = np.empty(count, dtype=np.int64)
    data = np.empty(count, dtype=np.complex128 if n_values == 2 else np.float64)
    side = None                               # "lower" or "upper": the side of the first off-diagonal entry
    for k, (lineno, line) in enumerate(body):
        tokens = line.split()
        if len(tokens) != 2 + n_values:
            raise fail(f"{name!r} line {lineno}: expected {2 + n_values} fields (row column "
                       f"{'real imaginary' if n_values == 2 else 'value'}), got {line.strip()!r}")
        for token, limit, what in ((tokens[0], rows, "row"), (tokens[1], cols, "column")):
            if not _SIZE.fullmatch(token) or not 1 <= int(token) <= limit:
                raise fail(f"{name!r} line {lineno}: {what} index {token!r} is not an integer in 1..{limit}")
        i, j = int(tokens[0]), int(tokens[1])
        if symmetry != "general":
            side = _side(name, lineno, i, j, symmetry, side, fail)
        row[k], col[k] = i - 1, j - 1
        data[k] = _values(name, lineno, tokens[2:], number, fail)
    if symmetry != "general":
        off = row != col
        sign = {"symmetric": 1.0, "skew-symmetric": -1.0}.get(symmetry)
        mirrored = sign * data[off] if sign is not None else np.conj(data[off])
        row, col, data = np.concatenate([row, col[off]]), np.concatenate([col, row[off]]), \
            np.concatenate([data, mirrored])
    return sp.coo_matrix((data, (row, col)), shape=(rows, cols)), side == "upper"


def _side(name, lineno, i, j, symmetry, side, fail):
    """The triangle an entry ``(i, j)`` of a one-triangle file lies in, checked against the
    ``side`` of the entries before it (None: none off the diagonal yet); a skew-symmetric
    file has no diagonal."""
    if symmetry == "skew-symmetric" and i == j:
        raise fail(f"{name!r} line {lineno}: entry ({i}, {j}) lies on the diagonal of a file declared "
                   "skew-symmetric, which stores only one triangle strictly off the diagonal")
    if i == j:
        return side
    here = "upper" if j > i else "lower"
    if side is not None and here != side:
        where, before = ("above", "below") if here == "upper" else ("below", "above")
        raise fail(f"{name!r} line {lineno}: entry ({i}, {j}) lies {where} the diagonal of a file declared "
                   f"{symmetry} whose entries before it lie {before} it: a one-triangle file stores one side only "
                   "(a file holding both triangles: declare it general)")
    return here


def _array(name, body, rows, cols, symmetry, number, n_values, fail):
    out = np.zeros((rows, cols), dtype=np.complex128 if n_values == 2 else np.float64)
    if symmetry == "general":
        positions = ((i, j) for j in range(cols) for i in range(rows))
    else:
        first = 1 if symmetry == "skew-symmetric" else 0
        positions = ((i, j) for j in range(cols) for i in range(j + first, rows))
    for (lineno, line), (i, j) in zip(body, positions):
        tokens = line.split()
        if len(tokens) != n_values:
            raise fail(f"{name!r} line {lineno}: expected {n_values} value{'s' if n_values > 1 else ''}, "
                       f"got {line.strip()!r}")
        out[i, j] = _values(name, lineno, tokens, number, fail)
    if symmetry != "general":
        lower = np.tril(out, -1)
        sign = {"symmetric": 1.0, "skew-symmetric": -1.0}.get(symmetry)
        out += (sign * lower.T) if sign is not None else np.conj(lower.T)
    return out
