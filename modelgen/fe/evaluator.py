"""The sparse evaluator of a matrix model: full complex eigenvalue analysis per parameter set.

``model.evaluator(backend="sparse")`` (``"auto"`` for matrix models) returns a
:class:`SparseEvaluator` with the evaluator API of the other backends, adapted to a
region of the complex plane (a QEP of thousands of DOF has thousands of eigenvalues;
the analysis asks for those in a frequency band)::

    ev.parameter_names, ev.parameters         # names, defaults
    ev.eigenvalues(params, region=None)       # list (N) of complex 1-D arrays, descending Re
    ev.max_real(params, region=None)          # float (N,)
    ev.solve(params, region=None, ...)        # list (N) of CEAResult (shifts, coverage, ...)
    ev.matrices(params)                       # (M, D, K): lists (N) of sparse matrices
    ev.equilibrium(params)                    # operating point: name -> (N,)
    ev.validity(params)                       # (valid bool (N,), reason str (N,))

``region = (re_lo, re_hi, im_lo, im_hi)`` in 1/s and rad/s (``Im λ = 2π f``); None uses the
model file's ``[analysis] region``. An invalid set (operating point not found, a validity
condition violated) gives ``[nan]`` eigenvalues and NaN max Re, with its reason in
:meth:`validity`. A region without eigenvalues gives an empty array and max Re ``-inf``.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import UserError
from ..evaluator import Evaluator, modal_data
from .cea import CEAOptions, CEAResult, solve_region
from .spec import check_region


def resolve_region(region, default):
    """The region to analyse: the argument, else the model file's, else a one-line error."""
    if region is None:
        if default is None:
            raise UserError("give region=(re_lo, re_hi, im_lo, im_hi) (1/s, rad/s) or declare "
                            "[analysis] region in the model file", source="region")
        return default
    return check_region(region)


class MatrixEvaluator(Evaluator):
    """What every evaluator of a matrix model shares: parameters, the default region, the
    operating point (validity, equilibrium) and the region-based max Re and modes.
    Subclasses implement ``eigenvalues(params, region=None)`` and ``matrices``."""

    def __init__(self, model, region=None):
        self.model = model
        self.system = model.system
        self.parameter_names = tuple(model.parameters)
        self.parameters = dict(model.parameters)
        self.defaults = self.parameters
        self.region = region if region is not None else model.region

    def validity(self, params):
        """``(valid bool (N,), reason str (N,))`` of the operating point."""
        op = self.system.operating_point(self.parameter_array(params))
        return op.valid, op.reason

    def equilibrium(self, params) -> dict:
        """Operating point: the coefficient, the contact values and the law's states, each (N,)."""
        return operating_values(self.model, self.parameter_array(params))

    def max_real(self, params, region=None) -> np.ndarray:
        """Largest real part in the region per set (N,): -inf without eigenvalues, NaN if invalid."""
        return max_real_of(self.eigenvalues(params, region))

    def modes(self, params, region=None):
        """Per set ``(freq_hz, damping_ratio)`` of the eigenvalues in the region."""
        return [modal_data(lam) for lam in self.eigenvalues(params, region)]


class SparseEvaluator(MatrixEvaluator):
    """Full CEA of one matrix model (see module doc)."""

    backend = "sparse"

    def __init__(self, model, options: CEAOptions | None = None):
        super().__init__(model)
        self.options = options or CEAOptions()
        #: threads over the sets of one call when no executor spreads them (each set one
        #: single-threaded CEA; SuperLU releases the GIL); results do not depend on it
        self.threads = THREADS

    def __repr__(self):
        return f"<modelgen evaluator {self.model.name!r} backend='sparse' n={self.system.size}>"

    def matrices(self, params):
        """``(M, D, K)``: three lists of N sparse CSR matrices (None for invalid sets);
        bordered by the friction law's rows when its coefficient is dynamic."""
        per_set = self.system.matrices_at(self.parameter_array(params))
        return tuple([None if mats is None else mats[j] for mats in per_set] for j in range(3))

    def solve(self, params, region=None, vectors: bool = False, executor=None) -> list[CEAResult]:
        """A :class:`~modelgen.fe.cea.CEAResult` per set. ``executor``: a
        :class:`modelgen.runtime.executor.Executor` spreading the sets over processes or Dask."""
        return self.solve_sets(self.parameter_array(params), resolve_region(region, self.region), vectors, executor)

    def solve_sets(self, P: np.ndarray, region, vectors: bool = False, executor=None,
                   accuracy: bool = True) -> list[CEAResult]:
        """:meth:`solve` for parameter columns ``P`` (n_params, N) already broadcast;
        ``accuracy=False``: no condition numbers (``tolerances`` NaN; the reduction's snapshots
        use the vectors only)."""
        if executor is not None and getattr(executor, "spreads", True) and P.shape[1] > 1:
            tasks = [(self.model.loader, str(self.model.path), P[:, i:i + 1], region, self.options, vectors,
                      accuracy) for i in range(P.shape[1])]
            return [result for chunk in executor.map(solve_chunk, tasks) for result in chunk]
        rounds = executor if executor is not None and self.options.batch > 1 else None
        if self.threads > 1 and P.shape[1] > 1 and rounds is None:
            return self._solve_threads(P, region, vectors, accuracy)
        return self._solve(P, region, vectors, rounds, accuracy)

    def _solve_threads(self, P: np.ndarray, region, vectors: bool, accuracy: bool = True) -> list[CEAResult]:
        """:meth:`_solve` of each set in a pool of :attr:`threads` threads, BLAS held at the
        solver's thread count around the whole pool (a limit entered and left by each thread
        would restore another thread's setting while it runs)."""
        from concurrent.futures import ThreadPoolExecutor

        from ..runtime.blas import blas_threads

        with blas_threads(self.options.blas_threads), ThreadPoolExecutor(min(self.threads, P.shape[1])) as pool:
            parts = pool.map(lambda i: self._solve(P[:, i:i + 1], region, vectors, accuracy=accuracy),
                             range(P.shape[1]))
            return [result for part in parts for result in part]

    def _solve(self, P: np.ndarray, region, vectors: bool, executor=None, accuracy: bool = True) -> list[CEAResult]:
        op = self.system.operating_point(P)
        out = []
        for i, mats in enumerate(self.system.matrices_at(P, op)):
            if mats is None:
                out.append(CEAResult(np.array([np.nan + 1j * np.nan]), np.array([np.nan]), coverage=0.0,
                                     complete=False, method="invalid", reason=op.reason[i]))
                continue
            out.append(solve_region(*mats, region, self.options, vectors=vectors, executor=executor,
                                    accuracy=accuracy))
        return out

    def eigenvalues(self, params, region=None, executor=None) -> list[np.ndarray]:
        """Eigenvalues in the region per set (list of complex 1-D arrays, descending real part)."""
        return [r.eigenvalues for r in self.solve(params, region, executor=executor)]

    def max_real(self, params, region=None, executor=None, neutral: bool = True) -> np.ndarray:
        """Largest real part in the region per set (N,): -inf without eigenvalues, NaN if invalid.

        With ``neutral`` a marginal eigenvalue (|Re λ| within its own accuracy, ``tolerances``:
        a rigid-body mode's λ = 0, an undamped brake below its flutter boundary) enters as minus
        its tolerance, as in the FE study (:func:`decisive_max_real`), so
        :meth:`is_stable` counts it stable; ``neutral=False``: the raw largest real part."""
        results = self.solve(params, region, executor=executor)
        if not neutral:
            return max_real_of([r.eigenvalues for r in results])
        return np.array([decisive_max_real(r.eigenvalues, r.tolerances) for r in results])


def operating_values(model, P: np.ndarray) -> dict:
    """The operating point of a matrix model at parameter columns ``P`` (n_params, N): the
    coefficient, the contact values and the law's states, name -> (N,) (NaN where invalid)."""
    system = model.system
    op = system.operating_point(P)
    out = {model.spec.mechanics.coefficient: np.where(op.valid, op.mu, np.nan)}
    for name, row in zip(system.scalars.contact_names, op.contact):
        out[name] = np.where(op.valid, row, np.nan)
    if op.law is not None:
        for name, row in zip(system.law.state_names, op.law.states):
            out[name] = np.where(op.valid, row, np.nan)
    return out


def max_real_of(eigenvalues: list[np.ndarray]) -> np.ndarray:
    """Max real part per set: -inf for an empty array, NaN for an invalid set."""
    return np.array([np.nan if lam.size and np.isnan(lam.real).any() else
                     (float(lam.real.max()) if lam.size else -np.inf) for lam in eigenvalues])


def decisive_max_real(lam: np.ndarray, tolerance) -> float:
    """Max Re λ that decides stability: a marginal eigenvalue enters as ``-tolerance``
    (never unstable: counted apart), the others with their real part; ``-inf`` without
    eigenvalues, NaN for an invalid set."""
    lam = np.asarray(lam, dtype=complex).reshape(-1)
    if not lam.size:
        return -np.inf
    if np.isnan(lam.real).any():
        return float("nan")
    tol = np.broadcast_to(np.asarray(tolerance, dtype=float), lam.shape)
    marginal = np.abs(lam.real) <= tol
    return float(np.max(np.where(marginal, -tol, lam.real)))


def reentrant_arpack() -> bool:
    """Whether scipy's ARPACK keeps its state per call (the C translation, ``_arpacklib``,
    whose state travels in a dict per solve), so that two CEAs may run in two threads; the
    Fortran ARPACK of older scipy keeps it in static variables."""
    try:
        from scipy.sparse.linalg._eigen.arpack import _arpacklib  # noqa: F401
    except ImportError:
        return False
    return True


#: default :attr:`SparseEvaluator.threads` (1 where ARPACK is not re-entrant)
THREADS = min(2, os.cpu_count() or 1) if reentrant_arpack() else 1


def solve_chunk(task):
    """An executor task: ``(loader, model path, P (n_params, m), region, CEAOptions, vectors, accuracy)``
    -> list of m CEAResult. ``loader(path)`` gives the matrix model in the worker process (the
    model's own :attr:`~modelgen.fe.model.FEModel.loader`: whoever loaded it says how, e.g.
    once per process); the task carries the path and its own parameter columns only."""
    loader, path, P, region, options, vectors, accuracy = task
    return SparseEvaluator(loader(path), options)._solve(P, region, vectors, accuracy=accuracy)
