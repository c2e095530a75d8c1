"""Reading FE matrices named in a model file: ``"file:variable"`` references.

Formats (chosen by the file's suffix):

* ``.mat``: MATLAB v5/v7 (``scipy.io.loadmat``), ``"file.mat:variable"``;
* ``.mtx``: Matrix Market (the strict reader :mod:`modelgen.fe.matrixmarket`), no variable;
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


#: largest number of rows or columns a matrix file may declare (index arrays of 10^8 rows take
#: 800 MB per matrix; an FE model that size does not fit one machine's CEA)
MAX_DIMENSION = 10**8
#: largest array (bytes, as float64) a matrix file may declare
MAX_BYTES = 4 * 2**30


def read_matrix(reference: str, base: Path, *, source: str, key: str, notes: list | None = None) -> sp.csr_matrix:
    """The matrix a ``"file:variable"`` reference names, relative to folder ``base``.

    Checks: the file exists and is readable in its format, the variable exists (the
    message lists the variables present), the declared sizes are checked before anything
    is allocated for them (:data:`MAX_DIMENSION`, :data:`MAX_BYTES`, and what the file's
    bytes can hold), the content is a 2-D numeric array or sparse matrix with real finite
    entries. Every dtype NumPy reads (float16/32/64 of either byte order, integers,
    booleans, complex with zero imaginary part) comes back as native float64. ``notes``: a list
    that gets a line for a file read otherwise than its format's standard says (a Matrix Market
    file declared symmetric that stores its upper triangle: mirrored).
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
    what = f"{file}" + (f":{variable}" if variable else "")
    try:
        value = _load(path, suffix, variable, fail, notes)
        return _checked(value, fail, what)
    except ModelFileError:
        raise
    except MemoryError:
        raise fail(f"matrix file {file!r} declares more data than fits in memory") from None
    except Exception as exc:  # noqa: BLE001 - any reader failure on a corrupt file is one line naming it
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise fail(f"cannot read matrix file {file!r} as {suffix}: {first}") from None


def _load(path: Path, suffix: str, variable: str, fail, notes=None):
    if path.stat().st_size == 0:
        raise fail(f"matrix file {path.name!r} is empty (0 bytes)")
    if suffix == ".mat":
        return _load_mat(path, variable, fail)
    if suffix == ".mtx":
        if variable:
            raise fail(f"a Matrix Market file holds one matrix: drop ':{variable}'")
        from .matrixmarket import read_matrix_market

        return read_matrix_market(path, fail, MAX_DIMENSION, notes)
    if suffix == ".npy":
        if variable:
            raise fail(f"a .npy file holds one array: drop ':{variable}'")
        with open(path, "rb") as handle:
            shape, _ = _npy_header(handle)
            _check_declared(path, shape, fail, dense=True, stored=path.stat().st_size)
        return np.load(str(path), allow_pickle=False)
    with zipfile.ZipFile(str(path)) as archive:
        members = [name[:-4] if name.endswith(".npy") else name for name in archive.namelist()]
        if not variable and {"format", "shape", "data"} <= set(members):
            return _noted(path, _sparse_npz(path, archive, fail), notes)
        if not variable:
            raise fail(f"name the array of {path.name!r}: \"{path.name}:NAME\" (arrays: {', '.join(members)})")
        if variable not in members:
            raise fail(f"array {variable!r} not in {path.name!r} (arrays: {', '.join(members) or 'none'})")
        return _npz_member(path, archive, variable, fail)


def _load_mat(path: Path, variable: str, fail):
    """A variable of a MATLAB v5/v7 file, its declared shape checked before it is read."""
    import scipy.io

    if not variable:
        raise fail(f"name the variable of {path.name!r}: \"{path.name}:NAME\" "
                   f"(variables: {', '.join(_mat_variables(path)) or 'none'})")
    try:
        listed = scipy.io.whosmat(str(path))
    except NotImplementedError:
        raise fail(f"{path.name!r} is a MATLAB v7.3 (HDF5) file, which is not read: save it with "
                   "save(file, ..., '-v7') or export the matrices as Matrix Market (.mtx)") from None
    shapes = {name: (shape, kind) for name, shape, kind in listed}
    if variable not in shapes:
        raise fail(f"variable {variable!r} not in {path.name!r} (variables: {', '.join(shapes) or 'none'})")
    shape, kind = shapes[variable]
    _check_declared(path, tuple(int(v) for v in shape), fail, dense=kind != "sparse")
    content = scipy.io.loadmat(str(path), variable_names=[variable])
    if variable not in content:
        raise fail(f"variable {variable!r} of {path.name!r} could not be read (class {kind})")
    return content[variable]


def _npy_header(handle) -> tuple[tuple[int, ...], np.dtype]:
    """``(shape, dtype)`` of the ``.npy`` stream at ``handle`` (its header only)."""
    version = np.lib.format.read_magic(handle)
    reader = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}.get(version)
    if reader is None:
        raise ValueError(f"unsupported .npy format version {version}")
    shape, _, dtype = reader(handle)
    return tuple(int(v) for v in shape), dtype


def _npz_member(path: Path, archive: zipfile.ZipFile, member: str, fail, dense: bool = True) -> np.ndarray:
    """One array of a NumPy archive, its declared shape checked before it is read."""
    name = member + ".npy" if member + ".npy" in archive.namelist() else member
    with archive.open(name) as handle:
        shape, _ = _npy_header(handle)
    _check_declared(path, shape, fail, dense=dense, what=f"array {member!r}")
    with archive.open(name) as handle:
        return np.lib.format.read_array(handle, allow_pickle=False)


def _noted(path: Path, matrix, notes):
    """``matrix``; a line in ``notes`` when it bears the mark of indices counted from 1."""
    if notes is not None and one_based_tell(matrix):
        notes.append(f"{path.name!r}: row and column 0 hold no entry while the diagonal is nonzero at every other "
                     f"index (1..{matrix.shape[0] - 1}): indices counted from 1 read as 0-based shift every entry "
                     "by one DOF (scipy's indices count from 0); check how the file was written")
    return matrix


def one_based_tell(matrix) -> bool:
    """The mark of a square sparse matrix written with indices from 1 and read as 0-based (its
    largest index below n, so nothing is out of range): row and column 0 empty while every other
    diagonal entry is nonzero (n >= 3). A massless DOF 0 of a mass matrix still has its column of
    coupling or a diagonal elsewhere empty too; a friction matrix has no full diagonal."""
    n = matrix.shape[0]
    if matrix.shape[1] != n or n < 3:
        return False
    A = sp.csr_matrix(matrix)
    diagonal = A.diagonal()
    return bool(A.getrow(0).nnz == 0 and A.getcol(0).nnz == 0 and np.all(diagonal[1:] != 0))


def _sparse_npz(path: Path, archive: zipfile.ZipFile, fail) -> sp.spmatrix:
    """A ``scipy.sparse.save_npz`` archive (csr, csc or coo; others through scipy), every
    member's declared size checked before it is read; data of any real dtype."""
    fmt = _npz_member(path, archive, "format", fail).item()
    fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
    shape = tuple(int(v) for v in _npz_member(path, archive, "shape", fail).reshape(-1))
    if len(shape) != 2 or min(shape) < 0:
        raise fail(f"{path.name!r}: a sparse matrix of shape {shape}")
    _check_declared(path, shape, fail, dense=False)
    data = _npz_member(path, archive, "data", fail, dense=False)
    data = np.asarray(data, dtype=np.complex128 if data.dtype.kind == "c" else np.float64) \
        if data.dtype.kind in "biufc" else data
    if fmt in ("csr", "csc"):
        major, minor = shape if fmt == "csr" else shape[::-1]
        indices = _indices(path, archive, "indices", minor, fail)
        indptr = _indices(path, archive, "indptr", data.size + 1, fail)
        if indptr.size != major + 1 or (indptr.size and (indptr[0] != 0 or indptr[-1] != data.size)) \
                or np.any(np.diff(indptr) < 0) or indices.size != data.size:
            raise fail(f"{path.name!r}: the {fmt} arrays do not fit together (indptr of length {indptr.size} "
                       f"for {major} {'rows' if fmt == 'csr' else 'columns'}, from 0, nondecreasing, ending at "
                       f"the {data.size} values; {indices.size} indices)")
        cls = sp.csr_matrix if fmt == "csr" else sp.csc_matrix
        return cls((data, indices, indptr), shape=shape)
    if fmt == "coo":
        rows = _indices(path, archive, "row", shape[0], fail)
        cols = _indices(path, archive, "col", shape[1], fail)
        if not rows.size == cols.size == data.size:
            raise fail(f"{path.name!r}: {rows.size} rows, {cols.size} columns and {data.size} values")
        return sp.coo_matrix((data, (rows, cols)), shape=shape)
    return sp.load_npz(str(path))


def _indices(path: Path, archive: zipfile.ZipFile, member: str, bound: int, fail) -> np.ndarray:
    """An index array of a sparse archive: integers in ``0 .. bound - 1`` (0-based, as scipy writes
    them); a fractional, negative or too large index is an error naming the first one."""
    values = _npz_member(path, archive, member, fail, dense=False).reshape(-1)
    if values.dtype.kind not in "iu":
        raise fail(f"{path.name!r}: {member!r} holds {values.dtype} values, not integer indices")
    bad = np.flatnonzero((values < 0) | (values >= bound))
    if bad.size:
        raise fail(f"{path.name!r}: {member!r} entry {int(bad[0])} is {int(values[bad[0]])}, outside "
                   f"0..{bound - 1} (0-based indices)")
    return values


def _check_declared(path: Path, shape: tuple, fail, dense: bool, stored: int | None = None,
                    what: str = "") -> None:
    """Refuse, before allocating, a declared shape beyond :data:`MAX_DIMENSION` per axis or,
    for a dense array, beyond :data:`MAX_BYTES` (as float64) or the ``stored`` bytes of the file."""
    label = f"{path.name!r}" + (f" {what}" if what else "")
    if any(v > MAX_DIMENSION for v in shape[:2]):
        raise fail(f"{label} declares shape {' x '.join(map(str, shape))}: more than {MAX_DIMENSION:.0e} rows or "
                   "columns is refused (a corrupt file, or a model too large for a CEA on one machine)")
    if dense:
        count = int(np.prod([int(v) for v in shape], dtype=object)) if shape else 1
        if count * 8 > MAX_BYTES:
            raise fail(f"{label} declares {' x '.join(map(str, shape))} values ({count * 8 / 2**30:.3g} GiB as "
                       f"float64), more than the {MAX_BYTES / 2**30:g} GiB limit")
        if stored is not None and count > stored:
            raise fail(f"{label} declares {' x '.join(map(str, shape))} values, more than its {stored} bytes can "
                       "hold (a truncated or corrupt file)")


def _mat_variables(path: Path) -> list[str]:
    import scipy.io

    try:
        return [name for name, *_ in scipy.io.whosmat(str(path))]
    except (OSError, ValueError, TypeError, NotImplementedError):
        return []


def _checked(value, fail, what: str) -> sp.csr_matrix:
    """``value`` as a real, finite, non-empty float64 CSR matrix (sorted, no stored zeros);
    else ``fail(message)`` is raised."""
    matrix = _as_csr(value, fail, what)
    if matrix.dtype.kind not in "biufc":
        raise fail(f"{what} is not numeric (type {matrix.dtype})")
    if matrix.dtype.kind == "c":
        if matrix.nnz and np.any(matrix.data.imag != 0):
            raise fail(f"{what} has complex entries (the QEP matrices must be real)")
        matrix = sp.csr_matrix(matrix.real)
    matrix = matrix.astype(np.float64)
    if matrix.shape[0] == 0 or matrix.shape[1] == 0:
        raise fail(f"{what} is empty (shape {matrix.shape})")
    _require_finite_entries(matrix, fail, what)
    matrix.eliminate_zeros()
    matrix.sort_indices()
    return matrix


def _as_csr(value, fail, what: str) -> sp.csr_matrix:
    """A sparse or dense numeric ``value`` as CSR in its native dtype (a 1-D array is one row)."""
    if sp.issparse(value):
        if value.dtype.kind not in "biufc":
            raise fail(f"{what} is not numeric (type {value.dtype})")
        return sp.csr_matrix(value.astype(_native(value.dtype)))
    array = np.asarray(value)
    if array.dtype == object or array.dtype.kind not in "biufc":
        raise fail(f"{what} is not a numeric array (type {array.dtype})")
    if array.ndim == 1:
        array = array.reshape(1, -1)
    if array.ndim != 2:
        raise fail(f"{what} has {array.ndim} dimensions (expected a 2-D matrix)")
    return sp.csr_matrix(np.asarray(array, dtype=_native(array.dtype)))


def _require_finite_entries(matrix: sp.csr_matrix, fail, what: str) -> None:
    """Raise ``fail`` naming the count and first (1-based row, column) of non-finite entries."""
    bad = ~np.isfinite(matrix.data)
    if bad.any():
        rows = np.repeat(np.arange(matrix.shape[0]), np.diff(matrix.indptr))
        first = int(np.flatnonzero(bad)[0])
        kind = "NaN" if np.isnan(matrix.data[first]) else "infinite"
        raise fail(f"{what} has {int(bad.sum())} non-finite entries (first: {kind} at row {rows[first] + 1}, "
                   f"column {matrix.indices[first] + 1})")


def _native(dtype: np.dtype) -> type:
    """The native dtype a matrix of ``dtype`` is computed in: complex128 or float64 (float16,
    float32, big-endian, integer and boolean arrays are converted exactly)."""
    return np.complex128 if np.dtype(dtype).kind == "c" else np.float64


def symmetry_defect(matrix: sp.csr_matrix, sign: int) -> float:
    """``max|A - sign*A^T| / max|A|`` (0 for the zero matrix): 0 for exactly (skew-)symmetric."""
    scale = abs(matrix).max() if matrix.nnz else 0.0
    if scale == 0:
        return 0.0
    difference = matrix - sign * matrix.T
    return float(abs(difference).max() / scale) if difference.nnz else 0.0
