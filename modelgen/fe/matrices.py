"""Reading FE matrices named in a model file: ``"file:variable"`` references.

Formats (chosen by the file's suffix):

* ``.mat``: MATLAB v5/v7 (``scipy.io.loadmat``), ``"file.mat:variable"``;
* ``.mtx``: Matrix Market (``scipy.io.mmread``), no variable;
* ``.npz``: written by ``scipy.sparse.save_npz`` (no variable), or a NumPy archive
  (``numpy.savez``) member ``"file.npz:variable"``;
* ``.npy``: one NumPy array, no variable.

Paths are relative to the model file that names them (absolute paths work too). Every
matrix comes back as a ``scipy.sparse.csr_matrix`` of float64; vectors (1 x n, n x 1 or
1-D) keep their 2-D shape here, the caller decides their orientation. Every problem is one
:class:`~modelgen.errors.ModelFileError` naming the model file, the key and the matrix file.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from ..errors import ModelFileError

SUFFIXES = (".mat", ".mtx", ".npz", ".npy")


def split_reference(text: str) -> tuple[str, str]:
    """``"dir/file.mat:BKLL"`` -> ``("dir/file.mat", "BKLL")``; no variable -> ``""``.

    The variable is what follows the last ``:`` after the suffix, so Windows drive
    letters (``C:\\...``) stay part of the path.
    """
    lowered = text.lower()
    for suffix in SUFFIXES:
        at = lowered.rfind(suffix)
        if at >= 0 and (at + len(suffix) == len(text) or text[at + len(suffix)] == ":"):
            return text[: at + len(suffix)], text[at + len(suffix) + 1:]
    file, _, variable = text.rpartition(":") if ":" in text else (text, "", "")
    return file, variable


def read_matrix(reference: str, base: Path, *, source: str, key: str) -> sp.csr_matrix:
    """The matrix a ``"file:variable"`` reference names, relative to folder ``base``.

    Checks: the file exists and is readable in its format, the variable exists (the
    message lists the variables present), the content is a 2-D numeric array or sparse
    matrix with real finite entries.
    """
    def fail(message: str) -> ModelFileError:
        return ModelFileError(f"key {key!r}: {message}", source=source)

    if not isinstance(reference, str) or not reference.strip():
        raise fail("expected a matrix reference \"file:variable\" (a string)")
    file, variable = split_reference(reference.strip())
    path = (base / file).expanduser()
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise fail(f"matrix file {file!r} has an unknown format (use {', '.join(SUFFIXES)})")
    if not path.is_file():
        what = "is not a regular file" if path.exists() else "not found"
        raise fail(f"matrix file {file!r} {what} ({path})")
    try:
        value = _load(path, suffix, variable, fail)
    except ModelFileError:
        raise
    except (OSError, ValueError, TypeError, KeyError, NotImplementedError, zipfile.BadZipFile,
            EOFError, IndexError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise fail(f"cannot read matrix file {file!r} as {suffix}: {first}") from None
    except MemoryError:
        raise fail(f"matrix file {file!r} declares more data than fits in memory") from None
    return _checked(value, fail, f"{file}" + (f":{variable}" if variable else ""))


def _load(path: Path, suffix: str, variable: str, fail):
    if suffix == ".mat":
        import scipy.io

        if not variable:
            raise fail(f"name the variable of {path.name!r}: \"{path.name}:NAME\" "
                       f"(variables: {', '.join(_mat_variables(path)) or 'none'})")
        try:
            content = scipy.io.loadmat(str(path), variable_names=[variable])
        except NotImplementedError:
            raise fail(f"{path.name!r} is a MATLAB v7.3 (HDF5) file, which is not read: save it with "
                       "save(file, ..., '-v7') or export the matrices as Matrix Market (.mtx)") from None
        if variable not in content:
            raise fail(f"variable {variable!r} not in {path.name!r} "
                       f"(variables: {', '.join(_mat_variables(path)) or 'none'})")
        return content[variable]
    if suffix == ".mtx":
        import scipy.io

        if variable:
            raise fail(f"a Matrix Market file holds one matrix: drop ':{variable}'")
        _check_matrix_market_size(path, fail)
        return scipy.io.mmread(str(path))
    if suffix == ".npy":
        if variable:
            raise fail(f"a .npy file holds one array: drop ':{variable}'")
        return np.load(str(path), allow_pickle=False)
    with np.load(str(path), allow_pickle=False) as archive:
        members = list(archive.files)
        if not variable and {"format", "shape", "data"} <= set(members):
            return sp.load_npz(str(path))
        if not variable:
            raise fail(f"name the array of {path.name!r}: \"{path.name}:NAME\" (arrays: {', '.join(members)})")
        if variable not in members:
            raise fail(f"array {variable!r} not in {path.name!r} (arrays: {', '.join(members) or 'none'})")
        return archive[variable]


def _check_matrix_market_size(path: Path, fail) -> None:
    """Refuse a pattern file (no values) and a Matrix Market header that declares more values than the file can hold
    (each value takes at least 2 bytes, each coordinate entry at least 4), before
    anything is allocated for them."""
    import scipy.io

    rows, cols, entries, layout, field, symmetry = scipy.io.mminfo(str(path))
    if field == "pattern":
        raise fail(f"{path.name!r} is a pattern Matrix Market file: it holds positions, no values "
                   "(write the matrix with field real or integer)")
    if layout == "array":
        n = rows * (rows + 1) // 2 if symmetry != "general" and rows == cols else rows * cols
        least = 2 * n
    else:
        n, least = entries, 4 * entries
    size = path.stat().st_size
    if least > size:
        raise fail(f"{path.name!r} declares {rows} x {cols} with {n} values, more than its {size} bytes can hold "
                   "(a truncated or corrupt file)")


def _mat_variables(path: Path) -> list[str]:
    import scipy.io

    try:
        return [name for name, *_ in scipy.io.whosmat(str(path))]
    except (OSError, ValueError, TypeError, NotImplementedError):
        return []


def _checked(value, fail, what: str) -> sp.csr_matrix:
    if sp.issparse(value):
        matrix = sp.csr_matrix(value)
    else:
        array = np.asarray(value)
        if array.dtype == object or array.dtype.kind not in "biufc":
            raise fail(f"{what} is not a numeric array (type {array.dtype})")
        if array.ndim == 1:
            array = array.reshape(1, -1)
        if array.ndim != 2:
            raise fail(f"{what} has {array.ndim} dimensions (expected a 2-D matrix)")
        matrix = sp.csr_matrix(array)
    if matrix.dtype.kind not in "biufc":
        raise fail(f"{what} is not numeric (type {matrix.dtype})")
    if matrix.dtype.kind == "c":
        if matrix.nnz and np.any(matrix.data.imag != 0):
            raise fail(f"{what} has complex entries (the QEP matrices must be real)")
        matrix = sp.csr_matrix(matrix.real)
    matrix = matrix.astype(np.float64)
    if matrix.shape[0] == 0 or matrix.shape[1] == 0:
        raise fail(f"{what} is empty (shape {matrix.shape})")
    bad = ~np.isfinite(matrix.data)
    if bad.any():
        rows = np.repeat(np.arange(matrix.shape[0]), np.diff(matrix.indptr))
        first = int(np.flatnonzero(bad)[0])
        kind = "NaN" if np.isnan(matrix.data[first]) else "infinite"
        raise fail(f"{what} has {int(bad.sum())} non-finite entries (first: {kind} at row {rows[first] + 1}, "
                   f"column {matrix.indices[first] + 1})")
    matrix.eliminate_zeros()
    matrix.sort_indices()
    return matrix


def symmetry_defect(matrix: sp.csr_matrix, sign: int) -> float:
    """``max|A - sign*A^T| / max|A|`` (0 for the zero matrix): 0 for exactly (skew-)symmetric."""
    scale = abs(matrix).max() if matrix.nnz else 0.0
    if scale == 0:
        return 0.0
    difference = matrix - sign * matrix.T
    return float(abs(difference).max() / scale) if difference.nnz else 0.0
