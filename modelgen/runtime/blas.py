"""How many threads BLAS may use inside a block of work.

The project's arrays are small in the fits and the reduced FE models (thousands of samples,
a few hundred states), where waking a multi-threaded BLAS costs more than the work; the
callers hold it at one thread there and leave it to the library elsewhere.
"""

from __future__ import annotations

import contextlib
import sys

_CONTROLLER: list = []   # [ThreadpoolController, whether scipy was loaded at its scan]


def blas_threads(limit: int | None):
    """A context holding BLAS at ``limit`` threads (None: leave the library's setting). The
    loaded libraries are scanned once per process (a scan reads /proc: about 2 ms), and again
    once scipy is in use: numpy and scipy wheels each bundle an OpenBLAS, and a scan made
    before scipy's was loaded left it unlimited (two threads in ``dgehrd`` made a reduced M0
    point 12x slower on the loaded machine). scipy.linalg is imported here only where scipy
    is in use already: a process that never needs it (a study's fit worker) never loads it."""
    if limit is None:
        return contextlib.nullcontext()
    with_scipy = "scipy" in sys.modules
    if with_scipy:
        import scipy.linalg  # noqa: F401  loads scipy's own BLAS (its LAPACK runs modelgen.fe.hqr): limited too
    if not _CONTROLLER or (with_scipy and not _CONTROLLER[1]):
        from threadpoolctl import ThreadpoolController

        _CONTROLLER[:] = [ThreadpoolController(), with_scipy]
    return _CONTROLLER[0].limit(limits=int(limit), user_api="blas")
