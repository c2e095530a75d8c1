"""Small dense kernels of the fits, without NumPy's generic wrapping.

``numpy.linalg.pinv(a, rcond, hermitian=True)`` of the fits' small Gram matrices (k × k, k of
3 or 4, alone or stacked for a band grid's shifts) spent more in its argument handling than
in its eigendecomposition: three wrappers (``pinv``, ``svd``, ``eigh``), each with its own
checks and floating-point-error context. :func:`pinv_hermitian` makes the same calls on the
same arrays in the same order, so its numbers are NumPy's to the last bit (the test compares
the bytes); only the checks are left out, which the fits do not need (real float64 arrays,
square in their last two axes). :func:`eigh` and :func:`svd_thin` are ``numpy.linalg.eigh``
and ``numpy.linalg.svd(..., full_matrices=False)`` so, for the regressions' column-normalised
libraries (m × k) and their Gram matrices. A decomposition that does not converge raises
``numpy.linalg.LinAlgError`` as NumPy's does.

:func:`column_norms` is :func:`.covariance.column_norms` (``sqrt(add.reduce(X * X, axis=0))``)
by one compiled pass (``csrc/mg_band.c``, the order NumPy's reduction takes); the regressions
normalise their libraries' columns with it four times per fit (2.5 % of the default study's
fits by py-spy, an inner loop of 3 or 4 elements per row in NumPy).
"""

from __future__ import annotations

import numpy as np
from numpy.linalg import LinAlgError, _umath_linalg

from . import covariance as _covariance

__all__ = ["pinv_hermitian", "eigh", "svd_thin", "column_norms"]


def _not_converged(err, flag):
    raise LinAlgError("Eigenvalues did not converge")


def _svd_not_converged(err, flag):
    raise LinAlgError("SVD did not converge")


def eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``numpy.linalg.eigh(a)`` (lower triangle) of a real float64 ``a`` (..., k, k): ``(w, v)``."""
    if not a.size:
        return np.linalg.eigh(a)
    with np.errstate(call=_not_converged, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _umath_linalg.eigh_lo(a, signature="d->dd")


def svd_thin(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``numpy.linalg.svd(a, full_matrices=False)`` of a real float64 ``a`` (..., m, k): ``(u, s, vh)``."""
    if not a.size:
        return np.linalg.svd(a, full_matrices=False)
    with np.errstate(call=_svd_not_converged, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _umath_linalg.svd_s(a, signature="d->ddd")


def pinv_hermitian(a: np.ndarray, rcond) -> np.ndarray:
    """``numpy.linalg.pinv(a, rcond=rcond, hermitian=True)`` for a real float64 ``a`` (..., k,
    k) (``rcond``: a float or an array of the leading shape); the same operations as NumPy's
    (numpy 2: ``pinv`` -> ``svd(hermitian=True)`` -> ``eigh``), so the same numbers."""
    s, u = eigh(a.conjugate())
    # svd(hermitian=True): singular values descending, the eigenvalues' signs moved into v
    sgn = np.copysign(1.0, s)
    s = abs(s)
    sidx = np.argsort(s)[..., ::-1]
    sgn = np.take_along_axis(sgn, sidx, axis=-1)
    s = np.take_along_axis(s, sidx, axis=-1)
    u = np.take_along_axis(u, sidx[..., None, :], axis=-1)
    vt = np.swapaxes(u * sgn[..., None, :], -1, -2).conjugate()
    # pinv: the singular values below rcond times the largest dropped
    cutoff = np.asarray(rcond)[..., np.newaxis] * np.amax(s, axis=-1, keepdims=True)
    large = s > cutoff
    s = np.divide(1, s, where=large, out=s)
    s[~large] = 0
    return np.matmul(np.swapaxes(vt, -1, -2), np.multiply(s[..., np.newaxis], np.swapaxes(u, -1, -2)))


def column_norms(X: np.ndarray) -> np.ndarray:
    """The Euclidean norm of each column of a float64 matrix ``X`` (m, k): the numbers of
    :func:`.covariance.column_norms` to the bit. Compiled for a C-contiguous ``X`` with k >= 2
    (NumPy sums its columns row by row there, and so does the kernel; a single column NumPy
    sums pairwise, so that, other layouts and no C compiler take NumPy's reduction)."""
    fn = _sumsq_kernel()
    if fn is None or X.ndim != 2 or X.shape[1] < 2 or X.dtype != np.float64 or not X.flags.c_contiguous:
        return _covariance.column_norms(X)
    out = np.empty(X.shape[1])
    fn(X.shape[0], X.shape[1], X.ctypes.data, out.ctypes.data)
    return np.sqrt(out)


def _sumsq_kernel():
    from .tvr import _band_library

    return _band_library().get("mg_column_sumsq")
