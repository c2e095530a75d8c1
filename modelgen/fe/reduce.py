"""Parametric model reduction by POD of eigenvector snapshots, and the reduced evaluator.

``model.reduced(snapshots={"Omega": [...], "mu": [...]}, region=...)``:

1. **Snapshots.** The full CEA (:mod:`modelgen.fe.cea`) at every snapshot point (a
   mapping of lists is the Cartesian grid of its values; a list of mappings is a list of
   points; other parameters take their defaults) keeps every accepted eigenvector it
   found in its trusted discs with ``Im λ >= 0`` -- those in the region and the
   neighbours the discs caught, which make the basis robust to modes moving in and out.
   Only the structural block ``x`` of an augmented eigenvector is used; the friction
   law's rows are kept unreduced.
2. **POD.** The snapshot matrix ``X = [Re x̃_1, Im x̃_1, ...]`` of the eigenvectors in the
   equilibrated coordinates ``x̃ = S^{-1} x`` (``S`` the CEA's diagonal congruence scaling
   at the first snapshot, :func:`modelgen.fe.cea.equilibration`: the basis does not depend
   on the units of the DOFs; unit-norm columns) is factored by a thin SVD ``X = U Σ W^T``;
   the basis is ``V = S U[:, :d]`` (real; orthonormal in the equilibrated coordinates)
   with ``d`` the smallest dimension whose truncation error estimate
   ``σ_{d+1}/σ_1 = ‖X - V V^T X‖_2 / ‖X‖_2`` (Eckart-Young; the criterion of Gräbner
   et al., ZAMM 2016) is at most ``tol``, or ``dimension`` when given. The discarded
   energy ``(Σ_{i>d} σ_i² / Σ σ_i²)^{1/2}`` is reported with it.
3. **Projection.** Every affine term is projected once: ``V^T M_k V``, ``V^T D_k V``,
   ``V^T K_k V`` (d x d), the contact rows ``n_k V``, ``s_k V`` and the force column
   ``V^T g_k``. A parameter set then costs the coefficients, a d x d assembly and one
   dense eigenvalue problem.
4. **Compression** (optional, :meth:`ReducedEvaluator.compressed`): the POD of the reduced
   model's own region eigenvectors at many parameter sets (dense eigenproblems, no full
   solves) gives a smaller basis for the same region eigenvalues: the snapshot discs'
   neighbours make the first basis robust, the second keeps what the region needs.

The reduced evaluator solves, batched over sets, the first-order form
``y' = A y`` with ``y = (q, q', s)`` of the projected bordered QEP (``μ̃`` eliminated)::

    A = [[0, I, 0],
         [-M_r^{-1}(K_r - g_r c_u N_r), -M_r^{-1}(D_r - g_r c_u S_r), M_r^{-1} g_r c_s],
         [B N_r, B S_r, A_law]]

with LAPACK (balancing, Hessenberg reduction and the double-shift QR ``dlahqr`` per matrix,
:mod:`modelgen.fe.hqr`, at 75 to 256 states; ``numpy.linalg.eigvals`` on stacked matrices
otherwise; the project's small-matrix C kernel ``mg_eigvals_batch`` when
``2d + n_states <= 16``). Where the projected mass is
singular (``σ_min/σ_max < 1e-12``) that set is solved as the generalized companion
pencil by QZ instead.
"""

from __future__ import annotations

import itertools
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from ..parameters import broadcast
from ..runtime.blas import blas_threads
from .cea import CEAOptions, companion, finite_pencil_eigenvalues, in_region, open_right, sort_descending, upper_cover
from .evaluator import MatrixEvaluator, max_real_of, resolve_region
from .system import unique_rows

CHUNK = 256
SINGULAR_MASS = 1e-12
#: relative slack of :meth:`ReducedEvaluator.check_region` (rounding of region bounds written out)
REGION_SLACK = 1e-9
#: a set's coefficient lies outside the snapshots' range when beyond it by more than this
#: fraction of the range's largest magnitude (round-off of equal values is inside)
TRAINED_SLACK = 1e-9


class UncertifiedWarning(UserWarning):
    """Reduced max-Re values whose error indicator on the full model reaches |max Re|."""


class ExtrapolationWarning(UserWarning):
    """A reduced model evaluated at parameter sets beyond those its snapshots span."""


@dataclass
class Basis:
    """The POD basis: ``V = S U`` (n, d), ``U`` orthonormal, ``S = diag(weights)`` the
    equilibration of the DOFs (None: 1); ``singular_values`` all of them, descending;
    ``error_estimate`` σ_{d+1}/σ_1 (0 when nothing was cut); ``energy_error`` the
    discarded energy fraction's square root; ``points`` the snapshot parameter sets;
    ``vectors`` snapshot eigenvectors used; ``seconds`` by stage."""

    V: np.ndarray
    singular_values: np.ndarray
    error_estimate: float
    energy_error: float
    points: list
    vectors: int
    seconds: dict = field(default_factory=dict)
    modes: np.ndarray | None = field(default=None, repr=False)  # every left singular vector (n, rank)
    #: the snapshot eigenvectors per snapshot point (complex (n, m_i) each), for reuse
    snapshot_vectors: list = field(default_factory=list, repr=False)
    weights: np.ndarray | None = field(default=None, repr=False)
    #: the region the snapshot solves searched (re_lo, re_hi, im_lo, im_hi); None: not recorded
    region: tuple | None = None

    @property
    def dimension(self) -> int:
        return self.V.shape[1]

    def truncated(self, dimension: int) -> Basis:
        """The same snapshots truncated to another dimension (1..rank)."""
        sigma = self.singular_values
        if self.modes is None or not 1 <= int(dimension) <= sigma.size:
            raise UserError(f"dimension={dimension} outside 1..{sigma.size}", source="reduced")
        d = int(dimension)
        return Basis(self.modes[:, :d], sigma, *truncation_errors(sigma, d), self.points, self.vectors,
                     dict(self.seconds), self.modes, self.snapshot_vectors, self.weights, self.region)


def truncation_errors(sigma: np.ndarray, d: int) -> tuple[float, float]:
    """``(σ_{d+1}/σ_1, (Σ_{i>d} σ_i² / Σ σ_i²)^{1/2})`` of keeping ``d`` of the singular
    values ``sigma`` (descending): the error estimate (0 when nothing is cut) and the
    discarded energy."""
    error = float(sigma[d] / sigma[0]) if d < sigma.size else 0.0
    return error, float(np.sqrt(np.sum(sigma[d:] ** 2) / np.sum(sigma ** 2)))


def snapshot_points(parameter_names, defaults, snapshots) -> np.ndarray:
    """Snapshot parameter sets (n_params, S): a mapping name -> values is the Cartesian grid
    of the values; a list of mappings is a list of points."""
    if isinstance(snapshots, dict):
        if not snapshots:
            raise UserError("snapshots: give at least one parameter with values", source="snapshots")
        names = list(snapshots)
        values = []
        for name in names:
            column = np.atleast_1d(np.asarray(snapshots[name], dtype=float))
            if column.ndim != 1 or column.size == 0:
                raise UserError(f"snapshots[{name!r}] must be a non-empty list of numbers", source="snapshots")
            values.append(column)
        grid = list(itertools.product(*values))
        params = {name: np.array([point[j] for point in grid]) for j, name in enumerate(names)}
    elif isinstance(snapshots, (list, tuple)) and snapshots and all(isinstance(s, dict) for s in snapshots):
        keys = sorted({key for point in snapshots for key in point})
        params = {key: np.array([point.get(key, defaults.get(key, np.nan)) for point in snapshots], dtype=float)
                  for key in keys}
    else:
        raise UserError("snapshots must be a mapping name -> list of values (grid) or a list of mappings "
                        "(points)", source="snapshots")
    return broadcast(parameter_names, defaults, params)


def check_tol(tol) -> float:
    """The truncation tolerance ``σ_{d+1}/σ_1``: a number in [0, 1), else a UserError."""
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.integer, np.floating)) or not 0 <= tol < 1:
        raise UserError(f"tol={tol!r}: the truncation tolerance sigma_(d+1)/sigma_1 must be a number in [0, 1)",
                        source="reduced")
    return float(tol)


def pod(vectors: list[np.ndarray], tol: float = 1e-5, dimension: int | None = None, weights=None) -> tuple:
    """``(V, singular values, error estimate, energy error, all modes)`` of complex snapshot
    vectors (n, m_i); ``weights`` (n,): the POD of ``x / weights`` and ``V = weights * U``
    (module doc), the modes likewise."""
    if not any(v.size for v in vectors):
        raise UserError("the snapshot solves found no eigenvalue in the region, so the reduced model has no "
                        "basis and stability is not determined: widen [analysis] region (a band without modes, "
                        "or matrices in other units than the region's 1/s and rad/s)", source="snapshots")
    w = np.ones(vectors[0].shape[0]) if weights is None else np.asarray(weights, dtype=float)
    vectors = [v / w[:, None] for v in vectors]
    columns = [v / np.maximum(np.linalg.norm(v, axis=0), 1e-300) for v in vectors if v.size]
    X = np.concatenate(columns, axis=1)
    X = np.concatenate([X.real, X.imag], axis=1)
    U, sigma, _ = np.linalg.svd(X, full_matrices=False)
    if dimension is None:
        relative = sigma / sigma[0]
        d = int(np.searchsorted(-relative, -tol, side="right"))  # count of σ_i/σ_1 > tol
        d = max(d, 1)
    else:
        if not 1 <= int(dimension) <= sigma.size:
            raise UserError(f"dimension={dimension} outside 1..{sigma.size} (the snapshot vectors' rank bound)",
                            source="reduced")
        d = int(dimension)
    U = w[:, None] * U
    return U[:, :d], sigma, *truncation_errors(sigma, d), U


def dof_weights(full, P: np.ndarray) -> np.ndarray:
    """The CEA's equilibration of the structure's DOFs (n,) at the parameter set ``P``
    (n_params, 1): the POD's weights (module doc)."""
    from .cea import equilibration

    n = full.model.system.n
    mats = full.system.matrices_at(P)[0]
    if mats is None:
        return np.ones(n)
    return equilibration(*mats)[0][:n]


def reduce(model, snapshots, region=None, *, tol: float = 1e-5, dimension: int | None = None,
           options: CEAOptions | None = None, executor=None, snapshot_region=None, keep: str = "found",
           reuse=None):
    """Build the :class:`ReducedEvaluator` of ``model`` (see module doc).

    ``region``: the reduced evaluator's default region (default: the model file's);
    ``snapshot_region``: where the snapshot solves look (default: ``region``);
    ``tol`` / ``dimension``: truncation; ``executor``: spreads the snapshot solves;
    ``keep``: ``"found"`` (every accepted eigenvector of the trusted discs) or ``"region"``
    (only those in the snapshot region); ``reuse``: a reduced evaluator of the same model
    whose snapshot vectors join the new ones (its full solves are not repeated).
    """
    if keep not in ("found", "region"):
        raise UserError(f"keep={keep!r}: choose 'found' or 'region'", source="reduced")
    tol = check_tol(tol)
    if reuse is not None and (reuse.model.spec.hash != model.spec.hash or not reuse.basis.snapshot_vectors):
        raise UserError("reuse: a reduced evaluator of the same model (with its snapshot vectors) is needed",
                        source="reduced")
    with blas_threads(1 if options is None else options.blas_threads):
        return _reduce(model, snapshots, region, tol, dimension, options, executor, snapshot_region, keep, reuse)


def _reduce(model, snapshots, region, tol, dimension, options, executor, snapshot_region, keep, reuse):
    from .evaluator import SparseEvaluator

    full = SparseEvaluator(model, options)
    region = resolve_region(region, model.region)
    snapshot_region = resolve_region(snapshot_region, region) if snapshot_region is not None else region
    P = snapshot_points(full.parameter_names, full.defaults, snapshots)
    started = time.perf_counter()
    results = full.solve_sets(P, snapshot_region, vectors=True, executor=executor, accuracy=False)  # vectors only
    bad = [i for i, r in enumerate(results) if r.method == "invalid"]
    if bad:
        raise UserError(f"snapshot {bad[0] + 1} is not a valid operating point: {results[bad[0]].reason}",
                        source="snapshots")
    solved = time.perf_counter()
    n = model.system.n
    vectors = [r.found[:n] if keep == "found" else r.vectors[:n, r.eigenvalues.imag >= 0] for r in results]
    points = [dict(zip(full.parameter_names, column)) for column in P.T]
    if reuse is not None:
        vectors = list(reuse.basis.snapshot_vectors) + vectors
        points = list(reuse.basis.points) + points
    weights = reuse.basis.weights if reuse is not None and reuse.basis.weights is not None else \
        dof_weights(full, P[:, :1])
    V, sigma, error, energy, modes = pod(vectors, tol, dimension, weights)
    decomposed = time.perf_counter()
    searched = tuple(float(v) for v in snapshot_region)
    if reuse is not None and reuse.basis.region is not None:   # both sets of snapshots hold what both searched
        old = reuse.basis.region
        searched = (max(old[0], searched[0]), min(old[1], searched[1]), max(old[2], searched[2]),
                    min(old[3], searched[3]))
    basis = Basis(V, sigma, error, energy, points, int(sum(v.shape[1] for v in vectors)), modes=modes,
                  snapshot_vectors=vectors, weights=weights, region=searched)
    reduced = ReducedEvaluator(model, basis, region)
    basis.seconds = {"snapshots": solved - started, "svd": decomposed - solved,
                     "projection": time.perf_counter() - decomposed}
    return reduced


class ReducedEvaluator(MatrixEvaluator):
    """Eigenvalues of the POD-projected model, batched over parameter sets (module doc)."""

    backend = "reduced"
    #: True: :meth:`eigenvalues` takes the band's eigenvalues of neighbouring sets from a
    #: reference set's eigenbasis (:mod:`modelgen.fe.continuation`, certified per set;
    #: LAPACK for the rest); False: LAPACK's every eigenvalue of every set (the previous
    #: implementation, kept as the reference)
    continuation = True
    #: True: the eigenvalues of a set that the continuation does not take by LAPACK's
    #: balancing, Hessenberg reduction and double-shift QR (:mod:`modelgen.fe.hqr`, 1.1-1.6x
    #: ``dgeev`` at 100-250 states); False: ``numpy.linalg.eigvals`` (``dgeev``, the previous
    #: implementation, kept as the reference). The compression's eigenvectors keep ``dgeev``.
    hqr = True

    def __init__(self, model, basis: Basis, region=None):
        super().__init__(model, region)
        self.basis = basis
        V = basis.V
        self.d = V.shape[1]
        self.terms = {key: np.array([V.T @ (A @ V) for A in block.matrices]).reshape(-1, self.d, self.d)
                      for key, (block, _) in self.system.blocks.items()}
        self.slices = {key: where for key, (_, where) in self.system.blocks.items()}
        self.vector_terms = {key: (data @ V, where) for key, (data, where) in self.system.vectors.items()}
        self.n_states = self.system.n_states if self.system.coupled else 0
        self.size = 2 * self.d + self.n_states
        self._kernel = _small_kernel() if self.size <= 16 else None
        #: BLAS threads while solving (1: batched small eigenproblems lose badly to
        #: threaded LAPACK on a shared machine; None leaves the library's setting)
        self.blas_threads = 1
        #: threads over blocks of sets (each block one batched LAPACK call); results do not
        #: depend on it. Use 1 inside multi-process executors.
        self.threads = 2
        #: False: the previous assembly (a batched solve with the projected mass per set, its
        #: singularity by an SVD per set), kept as the reference of :meth:`_first_order`
        self.fast = True
        #: True: :meth:`all_eigenvalues` computes the sets' operating point and coefficients once
        #: per call (for the extrapolation check, the order and every block); False: each of
        #: them again (the previous implementation, kept as the reference; the same numbers)
        self.once = True
        #: True: a coupled law's band eigenvalues by :mod:`modelgen.fe.continuation` from the
        #: first-order rows as affine terms plus a change of low rank (a few m x m sums per
        #: set); False: from the rows themselves (two products per set; the previous
        #: implementation, kept as the reference)
        self.low_rank = True
        #: per call of :meth:`eigenvalues`: sets, and those the continuation accepted
        self.tracked = {"sets": 0, "accepted": 0}
        self._counts: list = []
        self._mass: dict = {}
        #: per assembly term coefficient (and, for a law with states or inputs, its parameters
        #: and the operating coefficient): ``(lo, hi)`` over the snapshot sets, the sets full
        #: solves were made at; beyond them the reduced eigenvalues are extrapolated
        self.trained = self._trained_box(basis.points)
        #: False: :meth:`all_eigenvalues` does not warn (the study reports extrapolation itself)
        self.warn = True
        #: per set of the last call of :meth:`all_eigenvalues`: why it lies outside the
        #: snapshots' range ("" inside)
        self.extrapolated: list[str] = []
        #: per set of the last call of :meth:`max_real`: the error indicator (1/s) of its max Re
        self.errors = np.empty(0)

    def __repr__(self):
        return f"<modelgen evaluator {self.model.name!r} backend='reduced' d={self.d}>"

    def _trained_values(self, P: np.ndarray, at=None) -> tuple[np.ndarray, list[str]]:
        """``(values (k, N), labels)``: what a set's reduced eigenvalues depend on -- the assembly
        terms' coefficients and, for a coupled law, its parameters and the operating coefficient;
        ``at``: ``(operating point, coefficients)`` of ``P`` when already computed."""
        op, c = at if at is not None else self._assembled(P)
        labels = [f"the coefficient of {matrix!r} in {where}" for where, matrix in self.system.term_names]
        rows = [c]
        if self.system.coupled:
            names = [self.system.parameter_names[i] for i in self.system.law_rows]
            rows += [P[self.system.law_rows], op.mu[None, :]]
            labels += [f"law parameter {name!r}" for name in names] + ["the operating coefficient of friction"]
        values = np.concatenate(rows).astype(float)
        values[:, ~np.asarray(op.valid, dtype=bool)] = np.nan
        return values, labels

    def _trained_box(self, points) -> np.ndarray:
        """``(k, 2)`` lo/hi of :meth:`_trained_values` over the snapshot ``points``."""
        names = self.parameter_names
        P = self.parameter_array({name: [float(point[name]) for point in points] for name in names}) \
            if points else np.empty((len(names), 0))
        values = self._trained_values(P)[0]
        if not values.size or not np.isfinite(values).any():
            return np.empty((values.shape[0], 2)) * np.nan
        return np.stack([np.nanmin(values, axis=1), np.nanmax(values, axis=1)], axis=1)

    def outside(self, params) -> list[str]:
        """Per parameter set: "" when it lies within the range of the snapshot sets (every
        assembly coefficient, and for a coupled law its parameters and operating coefficient,
        between its smallest and largest snapshot value), else which value lies outside and by
        how much: there the reduced eigenvalues are extrapolated, not checked by a full solve."""
        return self._outside(self.parameter_array(params))

    def _outside(self, P: np.ndarray, at=None) -> list[str]:
        values, labels = self._trained_values(P, at)
        lo, hi = self.trained[:, 0:1], self.trained[:, 1:2]
        slack = TRAINED_SLACK * np.maximum(np.maximum(np.abs(lo), np.abs(hi)), hi - lo)
        with np.errstate(invalid="ignore"):
            beyond = (values < lo - slack) | (values > hi + slack)
        out = []
        for j in range(values.shape[1]):
            rows = np.flatnonzero(beyond[:, j])
            if not rows.size:
                out.append("")
                continue
            i = int(rows[0])
            out.append(f"{labels[i]} is {values[i, j]:.6g}, outside {lo[i, 0]:.6g} .. {hi[i, 0]:.6g} of the "
                       "snapshots")
        return out

    def _warn_outside(self, P: np.ndarray, at=None) -> None:
        self.extrapolated = self._outside(P, at)
        beyond = [why for why in self.extrapolated if why]
        if beyond and self.warn:
            warnings.warn(f"modelgen: reduced model of {self.model.name!r}: {len(beyond)} of {P.shape[1]} parameter "
                          f"sets lie outside the range of its snapshots (first: {beyond[0]}): its eigenvalues "
                          "there are extrapolated; check them with a full solve (modelgen.fe.reduce.compare) or "
                          "add snapshots there", ExtrapolationWarning, stacklevel=3)

    def with_dimension(self, dimension: int) -> ReducedEvaluator:
        """The evaluator of the same snapshots truncated to ``dimension``."""
        return ReducedEvaluator(self.model, self.basis.truncated(dimension), self.region)

    def compressed(self, points, tol: float = 1e-5, region=None, reference: bool = False) -> ReducedEvaluator:
        """A second-level reduction: the POD (truncation ``tol``) of this model's own
        eigenvectors in ``region`` (default: its region) at the parameter sets ``points``
        (a mapping name -> scalar or (N,) array as for :meth:`eigenvalues`, or a list of
        mappings), mapped back to the full coordinates. The eigenvectors cost dense
        eigenproblems of this model, not full solves (eigenvalues batched; without law
        states each region eigenvector by two steps of inverse iteration on the d x d
        ``P(λ) = λ²M_r + λD_r + K_r``, else the eigenvectors of the first-order matrix); the
        new basis spans what the region eigenvalues need over those sets and drops the
        rest, so each set is cheaper. Measure the result with :func:`compare` (between the
        points it interpolates, as any reduction).

        The POD runs in this basis' coordinates (:meth:`_pod_in_basis`: an SVD of d x 2m, not
        of n x 2m; the same basis up to rounding); ``reference=True`` runs the previous POD
        of the vectors mapped back to the n full coordinates (kept to test against).
        """
        tol = check_tol(tol)
        region = resolve_region(region, self.region)
        self.check_region(region)
        started = time.perf_counter()
        P = (snapshot_points(self.parameter_names, self.defaults, points) if not isinstance(points, dict)
             else self.parameter_array(points))
        with blas_threads(self.blas_threads):
            coordinates = [q for q in self._region_vectors(P, region) if q.size]
            if not coordinates:
                raise UserError("compressed: no eigenvector in the region at the points", source="reduced")
            if reference:
                V, sigma, error, energy, modes = pod([self.basis.V @ q for q in coordinates], tol,
                                                     weights=self.basis.weights)
            else:
                V, sigma, error, energy, modes = self._pod_in_basis(coordinates, tol)
        seconds = {**self.basis.seconds, "compression": time.perf_counter() - started}
        basis = Basis(V, sigma, error, energy, self.basis.points, int(sum(q.shape[1] for q in coordinates)),
                      seconds, modes, self.basis.snapshot_vectors, self.basis.weights, self.basis.region)
        basis.first_level = {"dimension": self.d, "error_estimate": self.basis.error_estimate,
                             "vectors": self.basis.vectors, "points": int(P.shape[1])}
        return ReducedEvaluator(self.model, basis, self.region)

    def _pod_in_basis(self, coordinates: list[np.ndarray], tol: float) -> tuple:
        """:func:`pod` of the full vectors ``V q`` for reduced coordinates ``q`` (d, m_i),
        without forming them: with ``V = S Q R`` (``S`` the DOF weights, ``Q`` (n, d)
        orthonormal), the equilibrated vector is ``Q (R q)`` and ``Q`` keeps norms, singular
        values and real and imaginary parts, so the POD of the columns ``R q`` (d rows) mapped
        by ``S Q`` is that of the n-row snapshot matrix (an SVD of d x 2m instead of n x 2m)."""
        w = np.ones(self.basis.V.shape[0]) if self.basis.weights is None else self.basis.weights
        Q, R = np.linalg.qr(self.basis.V / w[:, None])
        V, sigma, error, energy, modes = pod([R @ q for q in coordinates], tol)
        frame = w[:, None] * Q
        return frame @ V, sigma, error, energy, frame @ modes

    def _region_vectors(self, P: np.ndarray, region) -> list[np.ndarray]:
        """Per valid set of ``P``: the reduced coordinates (d, m) of its eigenvectors with
        eigenvalues in ``region`` and ``Im λ >= 0`` (unit columns)."""
        import scipy.linalg

        op = self.system.operating_point(P)
        c = self.system.coefficients(P, op)
        M, D, K = self._structural(c)
        A, singular = self._state_matrices(op, c, (M, D, K))
        ok = np.flatnonzero(op.valid & ~singular)
        if not ok.size:
            return []
        if self.n_states:  # the first-order eigenvectors, one batched call
            values, Y = np.linalg.eig(A[ok])
            return [Y[row, :self.d][:, in_region(values[row], region) & (values[row].imag >= 0)]
                    for row in range(ok.size)]
        lam_all = self._eigvals(A[ok], qr=False)  # dgeev: the compressed bases as they were, bitwise
        rng = np.random.default_rng(0)
        out = []
        for row, i in enumerate(ok):
            lam = lam_all[row]
            lam = lam[in_region(lam, region) & (lam.imag >= 0)]
            columns = []
            for value in lam:
                pencil = (value * value) * M[i] + value * D[i] + K[i]
                with np.errstate(all="ignore"), warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    factors = scipy.linalg.lu_factor(pencil, check_finite=False)
                    q = rng.standard_normal(self.d) + 0j
                    for _ in range(2):
                        q = scipy.linalg.lu_solve(factors, q / np.linalg.norm(q), check_finite=False)
                if not np.all(np.isfinite(q)):  # an exactly singular factor: the eigenvector from eig
                    values, Y = np.linalg.eig(A[i])
                    q = Y[:self.d, int(np.argmin(np.abs(values - value)))]
                columns.append(q / np.linalg.norm(q))
            out.append(np.array(columns).T.reshape(self.d, len(columns)))
        return out

    def matrices(self, params):
        """Reduced structural ``(M_r, D_r, K_r)``, each (N, d, d) (NaN for invalid sets)."""
        P = self.parameter_array(params)
        op = self.system.operating_point(P)
        M, D, K = self._structural(self.system.coefficients(P, op))
        M[~op.valid] = D[~op.valid] = K[~op.valid] = np.nan
        return M, D, K

    def _structural(self, c: np.ndarray):
        return tuple(np.einsum("kN,kij->Nij", c[self.slices[key]], self.terms[key]) for key in ("M", "D", "K"))

    def state_matrices(self, params) -> tuple[np.ndarray, np.ndarray]:
        """``(A (N, m, m), valid (N,))``: the first-order matrices of the reduced model."""
        P = self.parameter_array(params)
        op = self.system.operating_point(P)
        return self._state_matrices(op, self.system.coefficients(P, op))[0], op.valid

    def _state_matrices(self, op, c: np.ndarray, structural=None) -> tuple[np.ndarray, np.ndarray]:
        """``(A (N, m, m), singular mass (N,))`` from the term coefficients ``c`` (n_terms, N)
        at the operating point ``op``; ``structural``: ``(M_r, D_r, K_r)`` of ``c`` when
        already assembled."""
        M, D, K = structural if structural is not None else self._structural(c)
        N, d, ns = c.shape[1], self.d, self.n_states
        if self.system.coupled:
            def rows(key):
                data, where = self.vector_terms[key]
                return np.einsum("kN,kd->Nd", c[where], data)

            inputs = self.system.spec.law.inputs
            Nr = np.stack([rows((q, "displacement")) for q in inputs], axis=1) if inputs else np.zeros((N, 0, d))
            Sr = np.stack([rows((q, "velocity")) for q in inputs], axis=1) if inputs else np.zeros((N, 0, d))
            g = rows("force")
            law = op.law
            c_u = law.c_u[:, None, :]  # (N, 1, nu)
            K = K - g[:, :, None] * (c_u @ Nr)
            D = D - g[:, :, None] * (c_u @ Sr)
            coupling = g[:, :, None] * law.c_s[:, None, :]  # (N, d, ns)
        rhs = np.concatenate([K, D] + ([coupling] if ns else []), axis=2)
        with np.errstate(all="ignore"):
            solved = np.linalg.solve(np.where(op.valid[:, None, None], M, np.eye(d)), rhs)
        A = np.zeros((N, 2 * d + ns, 2 * d + ns))
        A[:, :d, d:2 * d] = np.eye(d)
        A[:, d:2 * d, :d] = -solved[:, :, :d]
        A[:, d:2 * d, d:2 * d] = -solved[:, :, d:2 * d]
        if ns:
            A[:, d:2 * d, 2 * d:] = solved[:, :, 2 * d:]
            A[:, 2 * d:, :d] = law.B @ Nr
            A[:, 2 * d:, d:2 * d] = law.B @ Sr
            A[:, 2 * d:, 2 * d:] = law.A
        return A, self._singular_mass(M)

    def _premultiplied(self, key: np.ndarray):
        """For the mass coefficients ``key`` (n_M,): None if the projected mass is singular,
        else ``(-M_r^{-1} K_k, -M_r^{-1} D_k)`` flattened to (n_K, d*d), (n_D, d*d) and the
        force rows ``M_r^{-1} g_k`` (n_g, d) (cached: the mass rarely depends on the set)."""
        token = key.tobytes()
        if token not in self._mass:
            d = self.d
            M = np.einsum("k,kij->ij", key, self.terms["M"]) if key.size else np.zeros((d, d))
            if self._singular_mass(M[None])[0]:
                value = None
            else:
                Minv = np.linalg.inv(M)
                value = tuple(-(Minv @ self.terms[k]).reshape(-1, d * d) for k in ("K", "D"))
                if self.system.coupled:
                    data, _ = self.vector_terms["force"]
                    value += (data @ Minv.T,)
            if len(self._mass) > 64:
                self._mass.clear()
            self._mass[token] = value
        return self._mass[token]

    def _first_order(self, op, c: np.ndarray, factors: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`_state_matrices` for the valid sets, without a solve per set: the
        first-order matrix ``A`` from the terms premultiplied by ``M_r^{-1}`` once per
        distinct mass (one matrix product over the sets of each); invalid sets give zeros.
        Falls back to :meth:`_state_matrices` when the mass differs from set to set.
        ``factors``: for a coupled law and one mass, filled with the rows below the first d as
        affine terms plus a change of low rank (:meth:`_law_factors`)."""
        N, d, ns = c.shape[1], self.d, self.n_states
        valid = np.flatnonzero(op.valid)
        cM = c[self.slices["M"]][:, valid]
        keys, inverse = (unique_rows(cM.T) if valid.size
                         else (np.zeros((0, cM.shape[0])), np.zeros(0, int)))
        if keys.shape[0] > max(4, valid.size // 16):
            return self._state_matrices(op, c)
        inverse = np.reshape(inverse, -1)
        m = 2 * d + ns
        A = np.zeros((N, m, m))
        A[:, :d, d:2 * d] = np.eye(d)
        singular = np.zeros(N, dtype=bool)
        law = op.law
        for g, key in enumerate(keys):
            rows = valid[inverse == g]
            pre = self._premultiplied(np.ascontiguousarray(key))
            if pre is None:
                singular[rows] = True
                continue
            cr = c[:, rows]
            A[rows, d:2 * d, :d] = _combination(cr[self.slices["K"]], pre[0]).reshape(-1, d, d)
            A[rows, d:2 * d, d:2 * d] = _combination(cr[self.slices["D"]], pre[1]).reshape(-1, d, d)
            if self.system.coupled:
                def rows_of(key, cr=cr):
                    data, where = self.vector_terms[key]
                    return _combination(cr[where], data)

                inputs = self.system.spec.law.inputs
                n = rows.size
                Nr = np.stack([rows_of((q, "displacement")) for q in inputs], axis=1) if inputs else \
                    np.zeros((n, 0, d))
                Sr = np.stack([rows_of((q, "velocity")) for q in inputs], axis=1) if inputs else np.zeros((n, 0, d))
                _, where = self.vector_terms["force"]
                h = _combination(cr[where], pre[2])  # M_r^{-1} g per set (n, d)
                c_u = law.c_u[rows][:, None, :]
                A[rows, d:2 * d, :d] += h[:, :, None] * (c_u @ Nr)
                A[rows, d:2 * d, d:2 * d] += h[:, :, None] * (c_u @ Sr)
                if ns:
                    A[rows, d:2 * d, 2 * d:] = h[:, :, None] * law.c_s[rows][:, None, :]
                    B = law.B[rows]
                    A[rows, 2 * d:, :d] = B @ Nr
                    A[rows, 2 * d:, d:2 * d] = B @ Sr
                    A[rows, 2 * d:, 2 * d:] = law.A[rows]
                if factors is not None and keys.shape[0] == 1:
                    self._law_factors(factors, N, rows, pre, h, c_u @ Nr, c_u @ Sr, law.c_s[rows],
                                      A[rows, 2 * d:] if ns else None)
        return A, singular

    def _law_factors(self, factors: dict, N: int, rows, pre, h, cN, cS, c_s, law_rows) -> None:
        """``factors``: the rows ``d:`` of the first-order matrices of a coupled law as
        ``terms`` (the premultiplied K and D terms, whose coefficients are the rows ``which`` of
        the term coefficients) plus ``U V`` (N, d + ns, 1 + ns) x (N, 1 + ns, m): ``U``'s first
        column ``[M_r^{-1} g; 0]`` times ``V``'s first row ``[c_u N_r, c_u S_r, c_s]`` (the
        coupling in the structure's rows), the identity on the law's rows times the law's rows."""
        d, ns, m = self.d, self.n_states, self.size
        terms = _structure_terms(pre, d, d + ns, m)
        U, V = np.zeros((N, d + ns, 1 + ns)), np.zeros((N, 1 + ns, m))
        U[rows, :d, 0] = h
        U[:, d:, 1:] = np.eye(ns)
        V[rows, 0, :d] = cN[:, 0]
        V[rows, 0, d:2 * d] = cS[:, 0]
        V[rows, 0, 2 * d:] = c_s
        if ns:
            V[rows, 1:] = law_rows
        n_terms = len(self.system.term_names)
        which = np.concatenate([np.arange(n_terms)[self.slices[k]] for k in ("K", "D")])
        factors.update(terms=terms, U=U, V=V, which=which)

    @staticmethod
    def _singular_mass(M: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            s = np.linalg.svd(np.nan_to_num(M), compute_uv=False)
        return ~(s[:, -1] > SINGULAR_MASS * s[:, 0])

    def all_eigenvalues(self, params, progress=None, region=None) -> list[np.ndarray]:
        """Every eigenvalue of the reduced model per set (complex, descending real part);
        ``progress(k)`` is called as each block of ``k`` sets is done. ``region``: only the
        eigenvalues in and near ``open_right(region)`` are needed (every one of those is
        returned; others may be left out): :attr:`continuation` applies."""
        P = self.parameter_array(params)
        n = P.shape[1]
        at = self._assembled(P) if self.once else None
        self._warn_outside(P, at)
        size = min(CHUNK, max(1, -(-n // max(self.threads, 1))))
        sequence = self._neighbours(P, at) if region is not None and self.tracks() and n > 1 else np.arange(n)
        blocks = [sequence[start:start + size] for start in range(0, n, size)]

        def chunk(rows):
            return self._chunk(P[:, rows], region, None if at is None else (at[0].taken(rows), at[1][:, rows]))

        self._counts = []
        with blas_threads(self.blas_threads):
            if self.threads > 1 and len(blocks) > 1:
                from concurrent.futures import ThreadPoolExecutor

                with ThreadPoolExecutor(self.threads) as pool:  # LAPACK releases the GIL
                    parts = [_advanced(part, progress) for part in pool.map(chunk, blocks)]
            else:
                parts = [_advanced(chunk(rows), progress) for rows in blocks]
        self.tracked = {"sets": sum(k for k, _ in self._counts), "accepted": sum(a for _, a in self._counts)}
        out: list = [None] * n
        for i, lam in zip(sequence, (lam for part in parts for lam in part)):
            out[i] = lam
        return out

    def tracks(self) -> bool:
        """Whether :meth:`eigenvalues` uses :mod:`modelgen.fe.continuation` (see :attr:`continuation`)."""
        return self.continuation and self.fast

    def _assembled(self, P: np.ndarray) -> tuple:
        """``(operating point, term coefficients (n_terms, N))`` of the sets ``P``."""
        op = self.system.operating_point(P)
        return op, self.system.coefficients(P, op)

    def _neighbours(self, P: np.ndarray, at=None) -> np.ndarray:
        """An order of the sets ``P`` that keeps neighbours (in the coefficients of K and D)
        together, so that the blocks of :meth:`all_eigenvalues` hold neighbours; ``at`` as for
        :meth:`_trained_values`."""
        from .continuation import order

        _, c = at if at is not None else self._assembled(P)
        key = np.nan_to_num(np.concatenate([c[self.slices[k]] for k in ("M", "K", "D")] + [P]))
        return order(key)

    def _chunk(self, P, region=None, at=None) -> list[np.ndarray]:
        op, c = at if at is not None else self._assembled(P)
        factors: dict = {} if self.low_rank else None
        A, singular = self._first_order(op, c, factors) if self.fast else self._state_matrices(op, c)
        singular = singular & op.valid
        ok = op.valid & ~singular
        out: list = [None] * P.shape[1]
        if ok.any() and region is not None and self.tracks():
            tracked = self._tracked(A[ok], c[:, ok], region) if not self.system.coupled else \
                self._tracked_rows(A[ok], np.concatenate([c[:, ok], P[:, ok]]), region,
                                   (factors["terms"], factors["U"][ok], factors["V"][ok], factors["which"])
                                   if factors else None)
            for i, values in zip(np.flatnonzero(ok), tracked):
                out[i] = values
        rest = np.flatnonzero(ok & np.array([v is None for v in out]))
        if rest.size:
            for i, values in zip(rest, self._eigvals(A[rest])):
                out[i] = values
        for i in np.flatnonzero(singular):
            out[i] = self._pencil_eigenvalues(P[:, i:i + 1])
        for i in np.flatnonzero(~op.valid):
            out[i] = np.array([np.nan + 1j * np.nan])
        return [lam_i[sort_descending(lam_i)] for lam_i in out]

    def _tracked(self, A: np.ndarray, c: np.ndarray, region) -> list:
        """:func:`modelgen.fe.continuation.region_eigenvalues` of the valid, regular sets'
        first-order matrices ``A`` with coefficients ``c`` (n_terms, N): per set the band's
        eigenvalues, or None (LAPACK then). The structural rows ``d:2d`` of ``A`` are affine in
        the coefficients of K and D, premultiplied by the inverse mass; sets with another mass
        are grouped apart."""
        from .continuation import GROUP, region_eigenvalues

        d, m = self.d, A.shape[1]
        out: list = [None] * A.shape[0]
        self._counts.append((A.shape[0], 0))
        if A.shape[0] < 2 * GROUP:  # no group can form (one point per call): LAPACK, without the grouping's cost
            return out
        cM = c[self.slices["M"]]
        keys, inverse = np.unique(cM.T, axis=0, return_inverse=True)
        inverse = np.reshape(inverse, -1)
        for g, key in enumerate(keys):
            rows = np.flatnonzero(inverse == g)
            pre = self._premultiplied(np.ascontiguousarray(key)) if rows.size >= 2 * GROUP else None
            if pre is None:
                continue
            terms = _structure_terms(pre, d, d, m)
            coef = np.concatenate([c[self.slices["K"]][:, rows], c[self.slices["D"]][:, rows]])
            values, stats = region_eigenvalues(A[rows], terms, coef, slice(d, 2 * d), region)
            for i, v in zip(rows, values):
                out[i] = v
            self._counts.append((0, stats["accepted"]))  # list.append: safe from the block threads
        return out

    def _tracked_rows(self, A: np.ndarray, key: np.ndarray, region, factors=None) -> list:
        """As :meth:`_tracked` for a model with law states or inputs, whose first-order
        matrices are not affine in the coefficients: the rows below the first d (the
        structure's and the law's) are affine terms plus a change of low rank (``factors``
        ``(terms, U, V, which)`` of :meth:`_law_factors`), or, without factors, taken from
        the matrices themselves; ``key`` (k, N): the coefficients and parameters that order
        the sets."""
        from .continuation import MIN_GROUP, region_eigenvalues

        if A.shape[0] < MIN_GROUP:  # no group can form: LAPACK, without ordering the sets
            self._counts.append((A.shape[0], 0))
            return [None] * A.shape[0]
        terms = None
        if factors is not None:
            terms, U, V, which = factors
            factors = (U, V, which)
        values, stats = region_eigenvalues(A, terms, np.nan_to_num(key), slice(self.d, A.shape[1]), region,
                                           factors=factors)
        self._counts.append((A.shape[0], stats["accepted"]))
        return values

    def _eigvals(self, A: np.ndarray, qr: bool = True) -> np.ndarray:
        """Every eigenvalue of the first-order matrices ``A`` (N, m, m): the C kernel up to 16
        states, else LAPACK's double-shift QR (:mod:`modelgen.fe.hqr`, when :attr:`hqr` and
        ``qr``), else ``numpy.linalg.eigvals``."""
        if self._kernel is not None:
            a = np.ascontiguousarray(A, dtype=np.float64)
            wr, wi = np.empty(A.shape[:2]), np.empty(A.shape[:2])
            self._kernel(a.shape[0], a.shape[1], a.ctypes.data, wr.ctypes.data, wi.ctypes.data)
            return wr + 1j * wi
        if qr and self.hqr:
            from . import hqr

            return hqr.eigenvalues(A)
        return np.linalg.eigvals(A)

    def _pencil_eigenvalues(self, P) -> np.ndarray:
        """One set with a singular projected mass: QZ on the companion pencil of the bordered QEP."""
        import scipy.linalg

        A, B = companion(*self._reduced_qep(P))
        alpha, beta = scipy.linalg.eig(A, B, right=False, homogeneous_eigvals=True)
        finite = finite_pencil_eigenvalues(alpha, beta)
        return alpha[finite] / beta[finite]

    def error_indicators(self, params, eigenvalues: list[np.ndarray] | None = None, region=None,
                         every: bool = False):
        """Per set (N,) the error indicator (1/s) of its reduced eigenvalue of largest real part,
        measured on the full model (:mod:`modelgen.fe.indicator`: the lifted eigenpair's residual
        weighted by its condition); NaN for an invalid set or one without an eigenvalue.
        ``eigenvalues``: those :meth:`eigenvalues` gave for ``params`` (else computed here);
        ``every``: a list (N) of arrays, the indicator of each of the set's eigenvalues."""
        from .indicator import indicator

        P = self.parameter_array(params)
        lam = self.eigenvalues(params, region) if eigenvalues is None else eigenvalues
        op = self.system.operating_point(P)
        c = self.system.coefficients(P, op)
        out: list = []
        scale = self._indicator_scale()
        with blas_threads(self.blas_threads):
            for i, lam_i in enumerate(lam):
                if not op.valid[i] or lam_i.size == 0 or np.isnan(lam_i.real).any():
                    out.append(np.full(lam_i.size if every else 1, np.nan))
                    continue
                qep, (residual, lift) = self._reduced_qep(P[:, i:i + 1]), self._full_residual(P[:, i:i + 1], c[:, i])
                which = lam_i if every else lam_i[[np.argmax(lam_i.real)]]
                out.append(np.array([indicator(qep, residual, lift, complex(v), scale) for v in which]))
        return out if every else np.array([e[0] for e in out])

    def max_real(self, params, region=None) -> np.ndarray:
        """Max Re (N,) of the reduced eigenvalues in the region; records in :attr:`errors` the
        error indicator of each set's max Re (:meth:`error_indicators`) and warns
        (:class:`UncertifiedWarning`) when it reaches |max Re| for some set: that set's sign is
        not certified by the reduced model (solve it in full)."""
        lam = self.eigenvalues(params, region)
        values = max_real_of(lam)
        self.errors = self.error_indicators(params, lam)
        doubtful = np.isfinite(values) & ~(self.errors < np.abs(values))
        if doubtful.any():
            i = int(np.flatnonzero(doubtful)[0])
            warnings.warn(f"{int(doubtful.sum())} of {values.size} sets: the reduced max Re is not certified (error "
                          f"indicator on the full model >= |max Re|; the first: max Re {values[i]:.6g} 1/s, indicator "
                          f"{self.errors[i]:.3g}); solve those sets in full", UncertifiedWarning, stacklevel=2)
        return values

    def _indicator_scale(self):
        """The basis' equilibration of the DOFs (law rows 1), or None."""
        w = self.basis.weights
        if w is None:
            return None
        return np.concatenate([w, np.ones(self.n_states + 1)]) if self.system.coupled else w

    def _full_residual(self, P: np.ndarray, c: np.ndarray) -> tuple:
        """``(residual(λ, x) = P(λ) x, lift(y))`` of one set on the full model: the affine terms'
        sparse mat-vecs (a bordered model: its assembled matrices)."""
        V, d = self.basis.V, self.d
        if self.system.coupled:
            M, D, K = self.system.matrices_at(P)[0]
            return (lambda lam, x: lam * lam * (M @ x) + lam * (D @ x) + K @ x,
                    lambda y: np.concatenate([V @ y[:d].real + 1j * (V @ y[:d].imag), y[d:]]))
        power = {"M": 2, "D": 1, "K": 0}

        def residual(lam, x):
            parts = np.column_stack([x.real, x.imag])          # real sparse times real columns: no complex copy
            r = np.zeros(x.shape, dtype=complex)
            for key, (block, where) in self.system.blocks.items():
                for coefficient, A in zip(c[where], block.matrices):
                    if coefficient != 0:
                        product = A @ parts
                        r += (coefficient * lam ** power[key]) * (product[:, 0] + 1j * product[:, 1])
            return r
        return residual, lambda y: V @ y.real + 1j * (V @ y.imag)     # V real: no complex copy of V

    def _reduced_qep(self, P) -> tuple:
        """One set's projected (bordered) QEP ``(M_r, D_r, K_r)``, dense."""
        from .system import border

        op = self.system.operating_point(P)
        c = self.system.coefficients(P, op)
        M, D, K = (X[0] for X in self._structural(c))
        if self.system.coupled:
            import scipy.sparse as sp

            def row(key):
                data, where = self.vector_terms[key]
                return c[where, 0] @ data

            inputs = self.system.spec.law.inputs
            Nr = np.array([row((q, "displacement")) for q in inputs]).reshape(-1, self.d)
            Sr = np.array([row((q, "velocity")) for q in inputs]).reshape(-1, self.d)
            law = op.law
            M, D, K = (X.toarray() for X in border(sp.csr_matrix(M), sp.csr_matrix(D), sp.csr_matrix(K), Nr, Sr,
                                                   row("force"), law.A[0], law.B[0], law.c_s[0], law.c_u[0]))
        return M, D, K

    def eigenvalues(self, params, region=None, progress=None) -> list[np.ndarray]:
        """Reduced eigenvalues in the region per set (list of complex arrays, descending real
        part); ``progress`` as for :meth:`all_eigenvalues`."""
        region = resolve_region(region, self.region)
        self.check_region(region)
        return [lam if np.isnan(lam.real).any() else lam[in_region(lam, open_right(region))]
                for lam in self.all_eigenvalues(params, progress, region=region)]

    def check_region(self, region) -> None:
        """Refuse a region reaching beyond the one the snapshot solves searched (Im below or above
        its band, Re left of its left bound): the basis holds no eigenvector from there, and the
        projection's eigenvalues there are neither found nor missed modes. A 300-DOF chain reduced
        over 0-800 rad/s gave 23 eigenvalues where 1500-2500 rad/s holds 36, its max Re -6.05
        1/s where the full solve has -11.73. (The right bound only limits the search: the
        reduced model reports every eigenvalue right of it.)"""
        if self.basis.region is None:
            return
        re_lo, _, lo, hi = upper_cover(region)      # real matrices: a band below the axis mirrors one above
        s_lo, _, s_im_lo, s_im_hi = upper_cover(self.basis.region)
        slack = REGION_SLACK * max(abs(s_im_lo), abs(s_im_hi), abs(s_lo), 1.0)
        if re_lo < s_lo - slack or lo < s_im_lo - slack or hi > s_im_hi + slack:
            shown = ", ".join(f"{v:g}" for v in region)
            searched = ", ".join(f"{v:g}" for v in self.basis.region)
            raise UserError(f"region ({shown}) reaches beyond the region its snapshots searched ({searched}): the "
                            "reduced basis holds no eigenvector from there, so its eigenvalues there are not known; "
                            "reduce with that region (model.reduced(snapshots, region=...)) or solve in full",
                            source="reduced")


def _combination(coef: np.ndarray, terms: np.ndarray) -> np.ndarray:
    """``sum_k coef[k, s] * terms[k]`` per set ``s``: (N, p) from ``coef`` (n_k, N) and ``terms``
    (n_k, p), summed term by term in one order, so that a set's row is the same to the bit
    whatever the other sets of the call (a matrix product ``coef.T @ terms`` rounds differently
    for one set than for a block: M0's first-order matrices differed by 3.6e-11, their max Re by
    up to 3.5e-10 1/s, between one point per call and the same point in a batch)."""
    out = np.multiply.outer(coef[0], terms[0]) if len(terms) else np.zeros((coef.shape[1], terms.shape[1]))
    for k in range(1, len(terms)):
        out += np.multiply.outer(coef[k], terms[k])
    return out


def _structure_terms(pre, d: int, n_rows: int, m: int) -> np.ndarray:
    """The premultiplied K and D terms ``pre`` (:meth:`ReducedEvaluator._premultiplied`) as
    ``(n_K + n_D, n_rows, m)`` terms of the first-order rows ``d:``: ``M_r^{-1} K_k`` in the
    first ``d`` rows' displacement columns, ``M_r^{-1} D_k`` in their velocity columns, zero
    elsewhere (the law's rows below, if any)."""
    nK, nD = pre[0].shape[0], pre[1].shape[0]
    terms = np.zeros((nK + nD, n_rows, m))
    terms[:nK, :d, :d] = pre[0].reshape(nK, d, d)
    terms[nK:, :d, d:2 * d] = pre[1].reshape(nD, d, d)
    return terms


def _advanced(part: list, progress) -> list:
    if progress is not None:
        progress(len(part))
    return part



def compare(reduced: ReducedEvaluator, full, params, region=None) -> list[dict]:
    """Error of the reduced evaluator against full solves at the sets ``params``.

    Per set: ``error`` max over the full solve's eigenvalues in the region of the distance
    to the nearest reduced eigenvalue, relative to the largest modulus among them;
    ``missing`` full eigenvalues without a reduced one within 1e-3 relative; ``extra``
    reduced eigenvalues in the region without a full one; ``stable_full``,
    ``stable_reduced`` (max Re < 0) and ``max_real_full/reduced``; ``outside``: why the set lies
    beyond the snapshots' range ("" within it, :meth:`ReducedEvaluator.outside`).
    """
    region = resolve_region(region, reduced.region)
    exact = full.eigenvalues(params, region)
    approx = reduced.all_eigenvalues(params)
    out = []
    for lam, mu, why in zip(exact, approx, reduced.extrapolated):
        inside = mu[in_region(mu, open_right(region))]
        scale = float(np.abs(lam).max()) if lam.size else 1.0
        if lam.size and mu.size:
            gaps = np.abs(lam[:, None] - mu[None, :]).min(axis=1) / scale
        else:
            gaps = np.full(lam.size, np.inf)
        back = np.abs(inside[:, None] - lam[None, :]).min(axis=1) / scale if lam.size and inside.size \
            else np.full(inside.size, np.inf)
        re_full, re_reduced = (float(x) for x in max_real_of([lam, inside]))
        out.append({"error": float(gaps.max()) if gaps.size else 0.0, "missing": int((gaps > 1e-3).sum()),
                    "extra": int((back > 1e-3).sum()), "max_real_full": re_full, "max_real_reduced": re_reduced,
                    "stable_full": bool(re_full < 0), "stable_reduced": bool(re_reduced < 0),
                    "n_full": int(lam.size), "outside": why})
    return out


_KERNEL: list = []


def _small_kernel():
    """``mg_eigvals_batch`` of the project's C kernel, or None without a compiler."""
    if not _KERNEL:
        import ctypes

        from ..codegen import build
        from ..errors import BuildError

        try:
            lib = build.load(build.kernel_library("mg_eig_fe"))
            fn = build.declare(lib, "mg_eigvals_batch", [ctypes.c_long, ctypes.c_int, ctypes.c_void_p,
                                                         ctypes.c_void_p, ctypes.c_void_p])
        except BuildError:
            fn = None
        _KERNEL.append(fn)
    return _KERNEL[0]
