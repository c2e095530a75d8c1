"""Eigenvalues of stacked real dense matrices of a reduced model's size, by LAPACK's
double-shift QR.

``numpy.linalg.eigvals`` calls LAPACK's ``dgeev``: balancing (``dgebal``), Hessenberg
reduction (``dgehrd``) and the QR iteration of ``dhseqr``, which above 75 rows is the
multishift QR with aggressive early deflation (``dlaqr0``). At the sizes of a reduced FE
model (2d + n_states of about 100 to 250) LAPACK's own small-matrix routine, the implicit
double-shift QR ``dlahqr`` (what ``dhseqr`` runs below 75 rows), is faster for the same
eigenvalues: measured 1.1 to 1.6 times on M0's and on mass-spring chains' first-order
matrices of 100 to 240 states, no faster at 336 and slower at 500 (``docs/fe.md``).

:func:`eigenvalues` runs, per matrix, ``dgebal`` (permutation and scaling, as ``dgeev``),
``dgehrd`` and ``dlahqr`` (eigenvalues only) through the function pointers of
``scipy.linalg.cython_lapack`` (scipy's public Cython interface to its LAPACK, read through
the module's ``__pyx_capi__`` capsules; the calls release the GIL). The eigenvalues isolated
by the balancing's permutation are the diagonal entries outside ``ilo..ihi``, as in ``dgeev``.
A matrix with a non-finite entry, one whose QR iteration does not converge (``info > 0``),
sizes outside :data:`SIZES` and a scipy without the capsules go to ``numpy.linalg.eigvals``.
Both are backward stable: the eigenvalues agree to rounding (measured on M0: within 1e-14 of
the largest modulus; ``tests/test_fe_hqr.py`` against ``scipy.linalg.eigvals``); they are not
bitwise those of ``dgeev``. The result of a matrix depends on that matrix alone (not on the
others of the stack).
"""

from __future__ import annotations

import ctypes

import numpy as np

#: sizes (first-order states) at which :func:`eigenvalues` uses ``dlahqr``; others ``dgeev``
SIZES = (75, 256)

_FUNCTIONS: list = []
_P = ctypes.byref


def _lapack():
    """``{name: ctypes function}`` of ``dgebal``, ``dgehrd``, ``dlahqr`` from
    ``scipy.linalg.cython_lapack``, or None when they cannot be read (resolved once)."""
    if not _FUNCTIONS:
        _FUNCTIONS.append(_resolve())
    return _FUNCTIONS[0]


def _resolve():
    arguments = {"dgebal": 8, "dgehrd": 9, "dlahqr": 14}
    try:
        from scipy.linalg import cython_lapack

        capsules = cython_lapack.__pyx_capi__
        name_of = ctypes.PYFUNCTYPE(ctypes.c_char_p, ctypes.py_object)(("PyCapsule_GetName", ctypes.pythonapi))
        pointer = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.py_object, ctypes.c_char_p)(
            ("PyCapsule_GetPointer", ctypes.pythonapi))
        out = {}
        for name, count in arguments.items():
            capsule = capsules[name]
            address = pointer(capsule, name_of(capsule))
            if not address:
                return None
            out[name] = ctypes.CFUNCTYPE(None, *([ctypes.c_void_p] * count))(address)
        return out
    except (ImportError, AttributeError, KeyError, TypeError, ValueError, OSError):
        return None


def available() -> bool:
    """Whether :func:`eigenvalues` can use ``dlahqr`` here."""
    return _lapack() is not None


def eigenvalues(A: np.ndarray) -> np.ndarray:
    """Eigenvalues (N, m) complex of the real matrices ``A`` (N, m, m) (module doc)."""
    A = np.asarray(A)
    N, m = A.shape[0], A.shape[-1]
    functions = _lapack()
    if functions is None or A.ndim != 3 or not SIZES[0] <= m <= SIZES[1] or np.iscomplexobj(A):
        return np.linalg.eigvals(A)
    out = np.empty((N, m), dtype=complex)
    work = _Workspace(m)
    for s in range(N):
        values = work.solve(functions, A[s]) if np.isfinite(A[s]).all() else None
        out[s] = np.linalg.eigvals(A[s]) if values is None else values
    return out


class _Workspace:
    """The arrays and integers of one matrix's calls, reused over the stack."""

    def __init__(self, m: int):
        self.H = np.empty((m, m), order="F")
        self.scale, self.tau = np.empty(m), np.empty(m)
        self.wr, self.wi = np.empty(m), np.empty(m)
        self.lwork = 64 * m
        self.work = np.empty(self.lwork)
        self.n, self.ilo, self.ihi, self.info = (ctypes.c_int(m), ctypes.c_int(), ctypes.c_int(), ctypes.c_int())
        self.job, self.no, self.one = ctypes.c_char(b"B"), ctypes.c_int(0), ctypes.c_int(1)
        self.lw = ctypes.c_int(self.lwork)

    def solve(self, functions, a: np.ndarray):
        """The eigenvalues of ``a`` (m,) complex, or None when LAPACK reports a failure."""
        H, n, ilo, ihi, info = self.H, self.n, self.ilo, self.ihi, self.info
        H[...] = a
        functions["dgebal"](_P(self.job), _P(n), H.ctypes.data, _P(n), _P(ilo), _P(ihi), self.scale.ctypes.data,
                            _P(info))
        if info.value:
            return None
        functions["dgehrd"](_P(n), _P(ilo), _P(ihi), H.ctypes.data, _P(n), self.tau.ctypes.data,
                            self.work.ctypes.data, _P(self.lw), _P(info))
        if info.value:
            return None
        wr, wi = self.wr, self.wi
        functions["dlahqr"](_P(self.no), _P(self.no), _P(n), _P(ilo), _P(ihi), H.ctypes.data, _P(n),
                            wr.ctypes.data, wi.ctypes.data, _P(self.one), _P(n), self.work.ctypes.data, _P(n),
                            _P(info))
        if info.value:
            return None
        lo, hi = ilo.value - 1, ihi.value  # rows outside lo:hi were isolated by the permutation
        diagonal = np.diagonal(H)
        wr[:lo], wr[hi:] = diagonal[:lo], diagonal[hi:]
        wi[:lo] = wi[hi:] = 0.0
        return wr + 1j * wi
