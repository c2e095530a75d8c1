"""Complex eigenvalue analysis (CEA) of a large sparse QEP in a region of the complex plane.

Finds every eigenvalue ``λ`` of ``(λ² M + λ D + K) x = 0`` (real sparse n x n matrices;
M may be singular, e.g. bordered by algebraic rows) with ``re_lo < Re λ < re_hi`` and
``im_lo < Im λ < im_hi``, and those of the Im band found to the right of ``re_hi``
(:func:`open_right`: the right bound limits the search, never the answer).

**Linearisation.** ``A z = λ B z`` with ``z = (x, λx)``, ``A = [[0, I], [-K, -D]]``,
``B = diag(I, M)``. Shift-invert Arnoldi (ARPACK via :func:`scipy.sparse.linalg.eigs`)
works on ``T = (A - σB)^{-1} B``, whose largest eigenvalues ``θ = 1/(λ - σ)`` are the λ
nearest σ. ``T`` is applied through one sparse LU of the n x n matrix
``P(σ) = σ²M + σD + K``: for ``w = (w1, w2)``,
``x = -P(σ)^{-1} (M w2 + (D + σM) w1)``, ``T w = (x, w1 + σx)``. One complex LU
(SuperLU, ordering ``MMD_AT_PLUS_A``, diagonal pivots preferred) per shift; the pattern
of ``P`` is assembled once per parameter set and reused by every shift.

**Shifts and coverage.** The k eigenvalues returned at σ are the k nearest, so every
eigenvalue in the open disc of radius ρ = (distance of the farthest one) has been found:
that disc is the shift's *trusted disc*. Shifts are added until the trusted discs cover
the region, tested exactly by :mod:`modelgen.fe.coverage`. The matrices are real, so
eigenvalues come in conjugate pairs: only the part of the region mirrored into
``Im λ >= 0`` is covered and the conjugates are added. Tall regions (a frequency band)
get shifts on their centre line, placed upward from the lowest uncovered point at 0.8
of the half-height the previous discs covered; other regions get shifts at the
uncovered points themselves. A shift whose successor would land on it is re-solved
with twice as many eigenvalues instead. Work is bounded by ``max_shifts`` and
``max_per_shift``; an incomplete cover is reported (``complete`` False, ``coverage`` the
covered area fraction), never hidden.

**Equilibration.** Before any solve the QEP is scaled by a diagonal congruence
``M -> S M S``, ``D -> S D S``, ``K -> S K S`` (:func:`equilibration`): ``s_i =
(|K_ii| + γ|D_ii| + γ²|M_ii|)^{-1/2}`` with ``γ² = median(|K_ii| / |M_ii|)``, and for a row
with a zero diagonal ``s_i = 1 / max_j W_ij s_j`` (``W = |K| + γ|D| + γ²|M|``); the
eigenvalue is scaled too, ``λ = γ μ`` (Fan, Lin and Van Dooren 2004), so the QEP solved in
μ has ``γ²SMS``, ``γSDS``, ``SKS`` (a well-scaled linearisation for QZ and Arnoldi). A change of
units of the DOFs (``x -> T x``, T diagonal: M -> T M T, ...) gives the same scaled problem,
so the shifts, the Krylov iterations, every acceptance test and every tolerance are the
same: the eigenvalues and their count do not depend on the units of the DOFs.

**Filters.** Infinite eigenvalues (``θ`` = 0; singular M) never enter: they are not the
largest ``θ`` and they fall outside any finite region. Every returned pair is checked
by its backward error for the scaled QEP (Tisseur 2000)
``η = ‖P(λ)x‖ / ((|λ|²‖M‖ + |λ|‖D‖ + ‖K‖) ‖x‖)`` (Frobenius matrix norms, 2-norm
vectors; x the better of the two blocks of z); pairs with ``η > residual_tol`` (default
1e-8) are dropped as spurious and counted. A pair near the real axis is **real** when the
real vector of its phase-normalised eigenvector with ``Re λ`` passes the same test (its
imaginary part is round-off: a real eigenvalue is kept once, never mirrored, never
dropped). An eigenvalue found twice (by several shifts, or twice by one shift) is kept
once: copies are the same eigenpair when their eigenvalues agree within 1e-6 relative and
their eigenvectors are parallel; within such a cluster every eigenvector independent of
those kept survives (a true multiple eigenvalue keeps its copies). A pair inside another
shift's trusted disc whose nearest pair there has a parallel eigenvector within 1e-3 relative
is a copy of it (that shift found every eigenvalue of its disc; :func:`_disc_copies`). A shift
whose own answer holds a copy trusts only the disc up to that copy.

**Tolerances and verdicts.** Each eigenvalue gets an absolute accuracy ``τ = 10 κ(λ)
max(η, 1e-15)`` from its backward error and its condition number ``κ(λ) = (|λ|²‖M‖ +
|λ|‖D‖ + ‖K‖) ‖x‖ ‖y‖ / |y^H P'(λ) x|`` (y the left eigenvector, by inverse iteration on
``P(λ)^H``, one sparse LU each; on the dense path for all; on the sparse path where ``|Re λ|``
is within ``10⁸ η |λ|`` -- the modes whose sign could be in doubt -- and for the eigenvalues in
descending real part up to the first whose sign its accuracy settles: the set's max Re; and for
every eigenvalue with ``Re λ > 0``, so that each mode counted unstable has its sign settled by its
own accuracy; the others' accuracy is not computed, NaN: not known, never a guess).
A mode with ``|Re λ| <= τ`` is *marginal*: its sign is not known and it is never called
unstable (:func:`modelgen.fe.stability.classify`).

A shift that is exactly an eigenvalue (``P(σ)`` singular) is moved by 1e-7 of the
region's size and solved there. Small problems (linearisation of size ``<= dense_below``)
are solved densely (QZ of the scaled companion pencil, all eigenvalues), with the same
region, residual, realness and tolerance rules.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from ..errors import UserError
from ..runtime.blas import blas_threads
from . import coverage

#: eigenvalues closer than this (relative) may be copies of one eigenpair (see _merge)
CLUSTER_TOLERANCE = 1e-6
#: a vector independent of the kept ones of a cluster leaves their span by more than this
INDEPENDENT = 1e-2
#: a pair inside another shift's trusted disc is a copy of its nearest pair there within this
#: (relative) when their eigenvectors are parallel (see _disc_copies)
COPY_WINDOW = 1e-3
#: safety factor of the eigenvalue accuracy tau = SAFETY * kappa * eta
SAFETY = 10.0
#: backward error floor (rounding of the assembly and of the scaling)
ETA_FLOOR = 1e-15
#: relative move of λ for the left eigenvector when P(λ) is exactly singular in floating point
NUDGE = 1e-12
#: condition numbers are computed where |Re λ| <= CANDIDATE * eta * |λ|
CANDIDATE = 1e8
#: an eigenvalue within this much of |λ| (or within its accuracy τ, up to EDGE_CAP |λ|) of a
#: closed Im bound of the region lies on it (see :func:`edge_slack`)
EDGE = 1e-12
#: the largest slack (relative) an eigenvalue's accuracy gives at a bound
EDGE_CAP = 1e-8
#: a shift on the centre line of a tall band aims at a trusted disc of this many half-widths
BAND_RADIUS = 1.5
#: eigenvalues requested beyond the density estimate (the density varies along the band)
DENSITY_SAFETY = 1.25


@dataclass(frozen=True)
class CEAOptions:
    """Knobs of the region solver (defaults suit FE brake models of 10^3-10^5 DOF).

    ``per_shift``: eigenvalues requested per shift (k); ``krylov``: Arnoldi basis size
    (ncv; default :func:`krylov_size`); ``tol``: ARPACK relative tolerance;
    ``max_shifts``: shift budget per parameter set; ``max_per_shift``: upper bound for k
    when a shift is re-solved; ``residual_tol``: backward-error filter; ``dense_below``:
    largest linearisation solved densely; ``seed``: start vector (results are reproducible);
    ``blas_threads``: BLAS threads inside the solver (1: ARPACK's small dense operations gain
    nothing from threads and lose up to 3x on a loaded machine; None: leave as is);
    ``batch``: shifts placed and solved together per round (1: one at a time, each placed
    from all before it; a tall band's first round spreads its shifts evenly up the band);
    with an executor the shifts of a round run in parallel. The eigenvalues found depend on
    ``batch``, never on the executor. ``max_eigenvalues``: when the cover is not complete
    after :data:`PREDICT_AFTER` shifts, the band's eigenvalues are counted in advance
    (:func:`predicted_count`); more than this stops the solve at once, incomplete, with the
    count in its reason (matrices in inconsistent units put thousands of modes in a band).
    """

    per_shift: int = 24
    krylov: int | None = None
    tol: float = 1e-12
    max_shifts: int = 40
    max_per_shift: int = 200
    residual_tol: float = 1e-8
    dense_below: int = 400
    maxiter: int = 3000
    permc_spec: str = "MMD_AT_PLUS_A"
    pivot_threshold: float = 0.1
    seed: int = 0
    blas_threads: int | None = 1
    batch: int = 1
    max_eigenvalues: int = 2000

    def __post_init__(self):
        checks = (("per_shift", self.per_shift >= 1), ("max_shifts", self.max_shifts >= 1), ("batch", self.batch >= 1),
                  ("max_eigenvalues", self.max_eigenvalues >= 1),
                  ("tol", self.tol >= 0), ("residual_tol", self.residual_tol > 0),
                  ("max_per_shift", self.max_per_shift >= self.per_shift), ("dense_below", self.dense_below >= 0),
                  ("krylov", self.krylov is None or self.krylov > self.per_shift + 1))
        for name, ok in checks:
            if not ok:
                raise UserError(f"CEA option {name}={getattr(self, name)!r} is out of range", source="options")


@dataclass
class CEAResult:
    """Eigenvalues of one parameter set in the region, with what it took to find them.

    ``eigenvalues`` complex (m,), descending real part; ``vectors`` (n, m) unit 2-norm
    eigenvectors of the QEP (only when requested); ``residuals`` (m,) backward errors of
    the equilibrated QEP; ``tolerances`` (m,) absolute accuracy of each eigenvalue (1/s;
    |Re λ| <= it: marginal; NaN where it was not computed, see :func:`tolerances`);
    ``shifts`` complex (s,), ``radii`` (s,) trusted-disc radii (0: ARPACK did not converge there);
    ``coverage`` area fraction of the region covered;
    ``complete`` the exact cover test; ``rejected`` pairs dropped by the residual filter;
    ``found`` (n, f) every accepted eigenvector in the trusted discs with ``Im λ >= 0``,
    inside the region or not (only with vectors; the snapshots of the reduction).
    """

    eigenvalues: np.ndarray
    residuals: np.ndarray
    vectors: np.ndarray | None = None
    found: np.ndarray | None = None
    shifts: np.ndarray = field(default_factory=lambda: np.empty(0, complex))
    radii: np.ndarray = field(default_factory=lambda: np.empty(0))
    coverage: float = 1.0
    complete: bool = True
    rejected: int = 0
    factorizations: int = 0
    solves: int = 0
    seconds: float = 0.0
    method: str = "arnoldi"
    reason: str = ""
    tolerances: np.ndarray | None = None

    def __post_init__(self):
        if self.tolerances is None:
            self.tolerances = np.zeros(np.shape(self.eigenvalues))


def upper_cover(region) -> tuple[float, float, float, float]:
    """The rectangle in ``Im >= 0`` whose eigenvalues and their conjugates hold every
    eigenvalue of ``region`` (real matrices: the spectrum is symmetric about the real axis)."""
    re_lo, re_hi, im_lo, im_hi = region
    if im_lo >= 0:
        return re_lo, re_hi, im_lo, im_hi
    if im_hi <= 0:
        return re_lo, re_hi, -im_hi, -im_lo
    return re_lo, re_hi, 0.0, max(im_hi, -im_lo)


def in_region(lam: np.ndarray, region, slack=0.0) -> np.ndarray:
    """``re_lo < Re λ < re_hi`` and ``im_lo - slack <= Im λ <= im_hi + slack`` (bool mask): the Im
    bounds are closed, so a region from ``Im = 0`` holds the real eigenvalues (0 Hz: static
    divergence); ``slack`` (absolute, per eigenvalue) widens them (:func:`edge_slack`), never
    across the real axis (a bound at Im = 0 takes neither conjugate of a pair near the axis)."""
    re_lo, re_hi, im_lo, im_hi = region
    lo, hi = im_lo - slack, im_hi + slack
    if im_lo >= 0:
        lo = np.maximum(lo, 0.0)
    if im_hi <= 0:
        hi = np.minimum(hi, 0.0)
    return (lam.real > re_lo) & (lam.real < re_hi) & (lam.imag >= lo) & (lam.imag <= hi)


def edge_slack(lam: np.ndarray, tolerances=None) -> np.ndarray:
    """How far beyond a closed Im bound an eigenvalue still lies on it: :data:`EDGE` |λ| (the
    rounding of the solve and of the scaling λ = γμ) or its accuracy τ, at most :data:`EDGE_CAP`
    |λ|. A band edge placed exactly at an eigenvalue (its Im as printed) held it or not by the
    last bit of a re-solve: M0's fastest-growing mode (119.18 1/s at 4179 Hz) was left out of
    the band ending at its own Im, found but 1 ulp above it."""
    size = np.abs(lam)
    slack = EDGE * size
    if tolerances is not None:
        tau = np.nan_to_num(np.asarray(tolerances, dtype=float), nan=0.0, posinf=0.0)
        slack = np.maximum(slack, np.minimum(tau, EDGE_CAP * size))
    return slack


def open_right(region) -> tuple[float, float, float, float]:
    """``region`` without its right bound: what is *reported*. ``re_hi`` bounds the search (the
    shifts' cover), never the answer: an eigenvalue found to its right (dense path and reduced
    model: every one; sparse path: those in the trusted discs) is a faster-growing mode of the
    band, not a stable one."""
    re_lo, _, im_lo, im_hi = region
    return re_lo, np.inf, im_lo, im_hi


def _in_cover(lam: np.ndarray, rect) -> np.ndarray:
    """Like :func:`in_region` for the upper cover, with slack (real eigenvalues' round-off)."""
    re_lo, re_hi, im_lo, im_hi = rect
    slack = 1e-8 * np.maximum(np.abs(lam), 1e-300)
    return (lam.real > re_lo) & (lam.real < re_hi) & (lam.imag >= im_lo - slack) & (lam.imag <= im_hi + slack)


def sort_descending(lam: np.ndarray) -> np.ndarray:
    """Order of ``lam`` by descending real part, then descending imaginary part."""
    return np.lexsort((-lam.imag, -lam.real))


def equilibration(M, D, K) -> tuple[np.ndarray, float]:
    """The diagonal congruence scaling ``s`` (n,) of the QEP and the eigenvalue scale ``γ``
    (1/s; module doc): ``S M S`` with ``S = diag(s)`` is the same for every choice of units
    of the DOFs."""
    M, D, K = (sp.csr_matrix(X) for X in (M, D, K))
    dm, dk = (np.abs(X.diagonal()) for X in (M, K))
    both = (dm > 0) & (dk > 0)
    gamma = float(np.sqrt(np.median(dk[both] / dm[both]))) if both.any() else 1.0
    if not np.isfinite(gamma) or gamma <= 0:
        gamma = 1.0
    return congruence(M, D, K, gamma), gamma


def congruence(M, D, K, gamma: float) -> np.ndarray:
    """The diagonal congruence scaling ``s`` (n,) of the QEP for the eigenvalue scale ``gamma``
    (:func:`equilibration`)."""
    M, D, K = (sp.csr_matrix(X) for X in (M, D, K))
    dm, dd, dk = (np.abs(X.diagonal()) for X in (M, D, K))
    with np.errstate(all="ignore"):
        w = dk + gamma * dd + gamma * gamma * dm
        s = np.where((w > 0) & np.isfinite(w), 1.0 / np.sqrt(w), 0.0)
    rest = np.flatnonzero(s == 0)
    if rest.size:
        W = (abs(K) + gamma * abs(D) + (gamma * gamma) * abs(M)).tocsr()
        W = (W + W.T).tocsr()
        for _ in range(3):  # rows whose neighbours are scaled only after them: a few passes
            reach = W[rest] @ sp.diags(s)
            top = np.asarray(reach.max(axis=1).toarray()).reshape(-1)
            with np.errstate(all="ignore"):
                s[rest] = np.where(top > 0, 1.0 / top, 0.0)
            rest = rest[s[rest] == 0]
            if not rest.size:
                break
        s[rest] = 1.0
    return s


class _Pencil:
    """``P(λ) = λ²M + λD + K`` on the union pattern of M, D, K (CSC), assembled per λ."""

    def __init__(self, M, D, K):
        self.M, self.D, self.K = (sp.csr_matrix(X) for X in (M, D, K))
        self.n = self.M.shape[0]
        union = (abs(self.M) + abs(self.D) + abs(self.K)).tocsc()
        union.sort_indices()
        self.pattern = union
        self.parts = [self._aligned(sp.csc_matrix(X)) for X in (self.M, self.D, self.K)]
        self.norms = [float(np.sqrt(np.sum(X.data ** 2))) for X in (self.M, self.D, self.K)]

    def _aligned(self, X) -> np.ndarray:
        """X's entries on the union pattern (zeros where X has none)."""
        X = X.tocoo()
        key = X.col.astype(np.int64) * self.n + X.row
        union = self.pattern.tocoo()
        ukey = union.col.astype(np.int64) * self.n + union.row
        order = np.argsort(ukey)
        data = np.zeros(ukey.size)
        np.add.at(data, order[np.searchsorted(ukey[order], key)], X.data)
        # union.tocoo() of a sorted CSC enumerates entries in CSC data order
        return data

    def at(self, sigma: complex) -> sp.csc_matrix:
        m, d, k = self.parts
        data = (sigma * sigma) * m + sigma * d + k
        return sp.csc_matrix((data, self.pattern.indices, self.pattern.indptr), shape=self.pattern.shape)

    def weight(self, lam: np.ndarray) -> np.ndarray:
        """``|λ|²‖M‖ + |λ|‖D‖ + ‖K‖`` (Frobenius norms)."""
        nm, nd, nk = self.norms
        return np.abs(lam) ** 2 * nm + np.abs(lam) * nd + nk

    def residuals(self, lam: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Backward errors η of the pairs (lam[j], X[:, j])."""
        if lam.size == 0:
            return np.empty(0)
        R = (self.M @ X) * lam ** 2 + (self.D @ X) * lam + self.K @ X
        scale = self.weight(lam) * np.linalg.norm(X, axis=0)
        with np.errstate(all="ignore"):
            return np.linalg.norm(R, axis=0) / scale


@dataclass
class _Shift:
    sigma: complex
    k: int
    lam: np.ndarray
    X: np.ndarray
    eta: np.ndarray
    radius: float
    solves: int
    rejected: int


def solve_region(M, D, K, region, options: CEAOptions | None = None, vectors: bool = False,
                 executor=None, accuracy: bool = True) -> CEAResult:
    """Every eigenvalue of the QEP in ``region`` (see module doc); ``vectors``: keep eigenvectors;
    ``executor`` (:mod:`modelgen.runtime.executor`): runs the shifts of a round (``options.batch``);
    ``accuracy=False``: no condition numbers, ``tolerances`` NaN (the eigenvalues, vectors and
    backward errors are the same)."""
    options = options or CEAOptions()
    started = time.perf_counter()
    region = tuple(float(v) for v in region)
    s, gamma = equilibration(M, D, K)
    split = _damping_split(M, D, K) if 2 * M.shape[0] <= options.dense_below else None
    if split is not None:
        return _split_solve(M, D, K, region, options, vectors, accuracy, split, started)
    return _solve_scaled(M, D, K, region, options, vectors, executor, accuracy, s, gamma, started)


#: ``‖D‖² / (‖K‖ ‖M‖)`` beyond which a QEP is heavily damped: its eigenvalues split into a large
#: group near ``‖D‖/‖M‖`` and a small one near ``‖K‖/‖D‖``, which one eigenvalue scale cannot
#: both resolve (Fan, Lin, Van Dooren 2004; Gaubert, Sharify 2009: tropical scaling)
HEAVY_DAMPING = 1e4


def _damping_split(M, D, K) -> tuple[float, float] | None:
    """``(γ-, γ+)``, the tropical eigenvalue scales ``‖K‖/‖D‖`` and ``‖D‖/‖M‖`` of a heavily
    damped QEP (:data:`HEAVY_DAMPING`), else None."""
    nm, nd, nk = (float(sla.norm(sp.csr_matrix(X))) if sp.csr_matrix(X).nnz else 0.0 for X in (M, D, K))
    if not (nm > 0 and nd > 0 and nk > 0) or not nd * nd > HEAVY_DAMPING * nm * nk:
        return None
    return nk / nd, nd / nm


def _split_solve(M, D, K, region, options, vectors, accuracy, split, started) -> CEAResult:
    """The dense solve of a heavily damped QEP at both tropical scales: the eigenvalues below
    ``sqrt(γ- γ+)`` from the solve scaled by γ-, the others from the one scaled by γ+ (one
    scale lost the small ones: M = 1e-20 M1 dropped a flutter pair at +21.6 1/s and said
    'stable')."""
    low, high = split
    parts = [_solve_scaled(M, D, K, region, options, vectors, None, accuracy, congruence(M, D, K, g), g, started)
             for g in (low, high)]
    boundary = np.sqrt(low * high)
    masks = [np.abs(parts[0].eigenvalues) < boundary, np.abs(parts[1].eigenvalues) >= boundary]
    pick = lambda name: np.concatenate([getattr(r, name)[..., m] for r, m in zip(parts, masks)], axis=-1)  # noqa: E731
    lam = pick("eigenvalues")
    order = sort_descending(lam)
    result = CEAResult(lam[order], pick("residuals")[order], pick("vectors")[:, order] if vectors else None,
                       None, method="dense", rejected=sum(r.rejected for r in parts),
                       tolerances=pick("tolerances")[order])
    if vectors and all(r.found is not None for r in parts):
        result.found = np.concatenate([r.found for r in parts], axis=1)
    result.seconds = time.perf_counter() - started
    return result


def _solve_scaled(M, D, K, region, options, vectors, executor, accuracy, s, gamma, started) -> CEAResult:
    """:func:`solve_region` at the congruence scaling ``s`` and eigenvalue scale ``gamma``."""
    S = sp.diags(s)
    # λ = γ μ: the scaled QEP in μ has |K̂_ii| + |D̂_ii| + |M̂_ii| = 1 (well-scaled linearisation)
    pencil = _Pencil(*(c * (S @ sp.csr_matrix(X) @ S) for c, X in ((gamma * gamma, M), (gamma, D), (1.0, K))))
    _check_regular(pencil)
    scaled_region = tuple(v / gamma for v in region)
    with blas_threads(options.blas_threads):
        if 2 * pencil.n <= options.dense_below:
            result = _dense(pencil, open_right(scaled_region), options)
        else:
            result = _arnoldi(pencil, scaled_region, options, executor)
        lam, X = result.eigenvalues, result.vectors
        result.tolerances = gamma * tolerances(pencil, lam, X, result.residuals, every=result.method == "dense") \
            if accuracy else np.full(lam.shape, np.nan)
    result.eigenvalues = gamma * lam
    result.shifts = gamma * result.shifts
    result.radii = gamma * result.radii
    # the scaling's rounding at the edges; an eigenvalue within its accuracy of a closed Im bound is on it
    keep = in_region(result.eigenvalues, open_right(region), edge_slack(result.eigenvalues, result.tolerances))
    if result.method == "dense":   # every eigenvalue is known: a growing one is reported wherever its Im lies
        keep |= _growing(result.eigenvalues) & ~(result.eigenvalues.real <= result.tolerances)
    if not keep.all():
        result.eigenvalues, result.residuals, result.tolerances = (a[keep] for a in (
            result.eigenvalues, result.residuals, result.tolerances))
        X = X[:, keep]
    result.vectors = _unit(s[:, None] * X) if vectors else None
    result.found = _unit(s[:, None] * result.found) if vectors and result.found is not None else None
    result.seconds = time.perf_counter() - started
    return result


def _unit(X: np.ndarray) -> np.ndarray:
    return X / np.maximum(np.linalg.norm(X, axis=0), 1e-300)


def _check_regular(pencil: _Pencil) -> None:
    """A DOF with no mass, damping or stiffness makes ``P(λ)`` singular for every λ: one line."""
    touched = np.zeros(pencil.n, dtype=bool)
    for X in (pencil.M, pencil.D, pencil.K):
        coo = X.tocoo()
        nonzero = coo.data != 0
        touched[coo.row[nonzero]] = True
        touched[coo.col[nonzero]] = True
    if not touched.all():
        free = np.flatnonzero(~touched)
        raise UserError(f"DOF {free[0]} (0-based{f', and {free.size - 1} more' if free.size > 1 else ''}) has no "
                        "mass, damping or stiffness: the QEP is singular (an unconnected DOF)", source="matrices")




# --------------------------------------------------------------------------- accuracy


def tolerances(pencil: _Pencil, lam: np.ndarray, X: np.ndarray, eta: np.ndarray, every: bool = False) -> np.ndarray:
    """Absolute accuracy (m,) of each eigenvalue (module doc): ``SAFETY * κ(λ) * max(η, ETA_FLOOR)``,
    NaN where the condition number was not computed (not known: never a guess). ``every``: the
    condition number of every eigenvalue (small problems); else of the candidates (``|Re λ| <=
    CANDIDATE η |λ|``) and of the eigenvalues in descending real part up to the first one whose
    sign its accuracy settles (the set's max Re and verdict), and of every eigenvalue with Re λ > 0:
    each one counted unstable has its sign settled by its own accuracy (the count of flutter and
    divergence modes), not by the candidate rule, which holds only while κ(λ)/|λ| < 1e7."""
    if lam.size == 0:
        return np.empty(0)
    eta = np.maximum(np.nan_to_num(eta, nan=1.0), ETA_FLOOR)
    tau = np.full(lam.size, np.nan)
    done: dict = {}

    def accuracy(i: int) -> float:
        key = complex(lam[i].real, abs(lam[i].imag))   # a conjugate pair has one condition number
        if key not in done:
            done[key] = _condition(pencil, lam[i], X[:, i])
        kappa = max(done[key], abs(lam[i])) if np.isfinite(done[key]) else np.inf
        tau[i] = SAFETY * kappa * eta[i]
        return tau[i]

    candidates = np.arange(lam.size) if every else \
        np.flatnonzero((np.abs(lam.real) <= CANDIDATE * eta * np.maximum(np.abs(lam), 1e-300)) | (lam.real > 0))
    for i in candidates:
        accuracy(int(i))
    for i in np.argsort(-lam.real, kind="stable"):     # marginal ones (|Re λ| <= τ) leave the sign to the next
        if abs(lam[i].real) > (accuracy(int(i)) if np.isnan(tau[i]) else tau[i]):
            break
    return tau


def _left_vector(pencil: _Pencil, lam: complex) -> np.ndarray | None:
    """Left eigenvector by two steps of inverse iteration on ``P(λ)ᴴ`` (None when it fails).
    An eigenvalue computed to the last bit (a DOF decoupled from the rest) can make ``P(λ)``
    exactly singular in floating point, a zero pivot: the iteration is then repeated at ``λ``
    moved by ``NUDGE`` relative, which converges to the same vector. Relative to ``|λ|`` or,
    for ``λ = 0`` exactly (a rigid-body mode: ``P(0) = K`` singular), to the pencil's own
    eigenvalue scale ``sqrt(‖K‖/‖M‖)``: a move relative to 1e-300 left ``P`` singular, the
    condition number infinite and the mode's accuracy ``inf``."""
    nm, nd, nk = pencil.norms
    typical = math.sqrt(nk / nm) if nm > 0 and nk > 0 else (nd / nm if nm > 0 and nd > 0 else 1.0)
    for shift in (lam, lam + NUDGE * max(abs(lam), typical if abs(lam) < NUDGE * typical else 1e-300) * (1 + 1j)):
        y = _inverse_iteration(pencil.at(shift), pencil.n)
        if y is not None:
            return y
    return None


def _inverse_iteration(P, n: int) -> np.ndarray | None:
    import warnings

    rng = np.random.default_rng(1)
    y = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
            if n <= 2000:
                lu = scipy.linalg.lu_factor(P.toarray(), check_finite=False)
                solve = lambda v: scipy.linalg.lu_solve(lu, v, trans=2, check_finite=False)  # noqa: E731
            else:
                # the shifts' ordering (CEAOptions.permc_spec, diagonal pivots): on M0's P(λ) 0.19 s
                # against 0.52 s with SuperLU's default COLAMD, one thread
                lu_sparse = sla.splu(P.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                                     options={"SymmetricMode": True})
                solve = lambda v: lu_sparse.solve(v, trans="H")  # noqa: E731
            for _ in range(2):
                y = solve(y)
                y = y / np.linalg.norm(y)
    except (RuntimeError, ValueError, np.linalg.LinAlgError):
        return None
    return y if np.all(np.isfinite(y)) else None


def _condition(pencil: _Pencil, lam: complex, x: np.ndarray) -> float:
    """Absolute condition number of the simple eigenvalue ``lam`` with right vector ``x``."""
    y = _left_vector(pencil, lam)
    if y is None:
        return np.inf
    derivative = (2 * lam) * (pencil.M @ x) + pencil.D @ x
    denominator = abs(np.vdot(y, derivative))
    weight = float(pencil.weight(np.array([lam]))[0])
    with np.errstate(all="ignore"):
        return float(weight * np.linalg.norm(x) / denominator) if denominator > 0 else np.inf


# --------------------------------------------------------------------------- dense path


def companion(M: np.ndarray, D: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The linearisation ``A z = λ B z`` (module doc) of a dense QEP: ``(A, B)``, each (2n, 2n)."""
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -D]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    return A, B


def finite_pencil_eigenvalues(alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Which homogeneous eigenvalues ``(alpha, beta)`` of QZ are finite (bool mask)."""
    return np.abs(beta) > 1e-13 * np.abs(alpha)


def _dense(pencil: _Pencil, region, options: CEAOptions) -> CEAResult:
    A, B = companion(*(X.toarray() for X in (pencil.M, pencil.D, pencil.K)))
    alpha_beta, Z = scipy.linalg.eig(A, B, homogeneous_eigvals=True)
    alpha, beta = alpha_beta
    finite = finite_pencil_eigenvalues(alpha, beta)
    with np.errstate(all="ignore"):
        lam = np.where(finite, alpha / np.where(finite, beta, 1.0), np.inf)
    keep = finite & _in_cover(np.where(finite, lam, 0), upper_cover(region))
    keep |= finite & _in_cover(np.where(finite, np.conj(lam), 0), upper_cover(region))
    keep |= finite & _growing(lam)     # a growing mode outside the Im band: the dense path has it (reported)
    # QZ of the real pencil returns each complex pair as exact conjugates: keep the member in
    # Im > 0 and no merge (two eigenvalues of QZ are never copies: a defective double eigenvalue,
    # e.g. an undamped rigid-body mode or coalescing modes at a flutter boundary, has two of them
    # with parallel vectors, which the merge counted once)
    keep &= lam.imag >= 0
    lam, Z = lam[keep], Z[:, keep]
    X, eta = _best_block(pencil, lam, Z)
    good = eta <= options.residual_tol
    pair = lam.imag[good] > 0
    lam, X, eta = _realified(pencil, lam[good], X[:, good], eta[good], options.residual_tol)
    snapped = pair & (lam.imag == 0)        # a pair whose members are real: both eigenvalues stay
    lam, X, eta = (np.concatenate([a, a[..., snapped]], axis=-1) for a in (lam, X, eta))
    found = X[:, lam.imag >= 0]
    lam, X, eta = _mirror(lam, X, eta, region)
    order = sort_descending(lam)
    return CEAResult(lam[order], eta[order], X[:, order], found,
                     method="dense", rejected=int((~good).sum()), factorizations=0, solves=0)


def _best_block(pencil: _Pencil, lam: np.ndarray, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvector x of the QEP from z = (x, λx): the block with the smaller backward error, unit norm."""
    n = pencil.n
    top = Z[:n]
    with np.errstate(all="ignore"):
        bottom = Z[n:] / np.where(lam == 0, 1.0, lam)
    top = top / np.maximum(np.linalg.norm(top, axis=0), 1e-300)
    bottom = bottom / np.maximum(np.linalg.norm(bottom, axis=0), 1e-300)
    eta_top, eta_bottom = pencil.residuals(lam, top), pencil.residuals(lam, bottom)
    use_bottom = np.nan_to_num(eta_bottom, nan=np.inf) < np.nan_to_num(eta_top, nan=np.inf)
    X = np.where(use_bottom[None, :], bottom, top)
    eta = np.where(use_bottom, eta_bottom, eta_top)
    return X, np.nan_to_num(eta, nan=np.inf)


def _realified(pencil: _Pencil, lam, X, eta, residual_tol):
    """Pairs in ``Im >= 0`` (a pair below the axis becomes its conjugate); a pair whose
    real snap ``(Re λ, real phase-normalised x)`` passes the residual test becomes real."""
    lower = lam.imag < 0
    lam = np.where(lower, np.conj(lam), lam)
    X = np.where(lower[None, :], np.conj(X), X)
    near = np.flatnonzero((lam.imag != 0) & (lam.imag <= 1e-4 * np.abs(lam)))
    if near.size:
        Xn = X[:, near]
        top = np.argmax(np.abs(Xn), axis=0)
        phase = Xn[top, np.arange(near.size)]
        Xr = (Xn * (np.abs(phase) / phase)[None, :]).real.astype(complex)
        Xr = Xr / np.maximum(np.linalg.norm(Xr, axis=0), 1e-300)
        eta_r = pencil.residuals(lam[near].real.astype(complex), Xr)
        real = np.nan_to_num(eta_r, nan=np.inf) <= residual_tol
        idx = near[real]
        lam = lam.copy()
        X = X.copy()
        eta = eta.copy()
        lam[idx] = lam[idx].real
        X[:, idx] = Xr[:, real]
        eta[idx] = eta_r[real]
    return lam, X, eta


# --------------------------------------------------------------------------- Arnoldi path


def _factor(pencil: _Pencil, sigma: complex, options: CEAOptions, step: float):
    """Sparse LU of ``P(σ)``; a σ at which it is exactly singular (σ an eigenvalue) is moved
    by ``step`` (then 10x further, up to 4 times). Returns ``(lu, sigma)``."""
    for attempt in range(5):
        try:
            lu = sla.splu(pencil.at(sigma), permc_spec=options.permc_spec,
                          diag_pivot_thresh=options.pivot_threshold,
                          options={"SymmetricMode": options.pivot_threshold < 1.0})
            return lu, sigma
        except RuntimeError:
            sigma = sigma + step * (10.0 ** attempt) * complex(0.6, 0.8)
    raise UserError(f"P(λ) = λ²M + λD + K is singular at every shift tried near {sigma:.6g}: the QEP is singular "
                    "(a DOF or a combination of DOFs without mass, damping or stiffness)", source="matrices")


def krylov_size(k: int) -> int:
    """ARPACK's basis size (ncv) for ``k`` eigenvalues: ``max(2k + 1, 40)`` up to k = 48, else
    ``3k``. Measured: on M0 (18 eigenvalues below 6.4 kHz) k = 24 with ncv = 49 is the
    fastest (ncv = 96: 1.4x slower); on the 40 400-DOF strip (about 2.6 eigenvalues per rad/s
    near 800 Hz) k = 24 with ncv = 49 had not converged after 8 minutes, while k = 60 with
    ncv = 180 converged in one Krylov pass (181 solves, 8 s): a crowded spectrum needs a
    basis well beyond 2k."""
    return max(2 * k + 1, 40) if k <= 48 else 3 * k


def _shift_solve(pencil: _Pencil, sigma: complex, k: int, options: CEAOptions, step: float = 1e-7) -> _Shift:
    n = pencil.n
    lu, sigma = _factor(pencil, sigma, options, step)
    d_sigma = (pencil.D + sigma * pencil.M).tocsr()
    M = pencil.M
    count = [0]

    def apply(w):
        w = np.asarray(w).reshape(-1)
        count[0] += 1
        x = -lu.solve(M @ w[n:] + d_sigma @ w[:n])
        return np.concatenate([x, w[:n] + sigma * x])

    size = 2 * n
    k = min(k, size - 2)
    ncv = min(max(options.krylov or krylov_size(k), k + 2), size)    # ARPACK: k + 1 < ncv <= size
    rng = np.random.default_rng(options.seed)
    v0 = rng.standard_normal(size) + 1j * rng.standard_normal(size)
    operator = sla.LinearOperator((size, size), matvec=apply, dtype=complex)
    converged = True
    try:
        theta, Z = sla.eigs(operator, k=k, which="LM", ncv=ncv, tol=options.tol, maxiter=options.maxiter, v0=v0)
    except sla.ArpackNoConvergence as exc:
        theta, Z, converged = exc.eigenvalues, exc.eigenvectors, False
    # θ = 0 is an infinite eigenvalue (singular M): |λ - σ| beyond 1e12 of the problem's scale
    reach = 1e12 * max(abs(sigma), step / 1e-7)
    with np.errstate(all="ignore"):
        finite = np.abs(theta) * reach > 1.0
    lam = sigma + 1.0 / theta[finite]
    X, eta = _best_block(pencil, lam, Z[:, finite])
    good = eta <= options.residual_tol
    distance = np.abs(lam - sigma)
    if not converged:
        radius = 0.0
    elif not finite.all():
        radius = np.inf  # fewer finite eigenvalues than k: all of them were found
    elif not good.all():
        radius = float(distance[~good].min())
    else:
        radius = float(distance.max(initial=0.0))
    copies = _merge([(lam[good], X[:, good], eta[good])])[3]
    if copies.size:  # the answer holds a copy: only the disc up to it holds the nearest eigenvalues
        radius = min(radius, float(np.min(np.abs(copies - sigma))))
    # near the real axis a shift returns both λ and conj(λ): one pair, no copy
    lam_g, X_g, eta_g = _realified(pencil, lam[good], X[:, good], eta[good], options.residual_tol)
    lam_g, X_g, eta_g, _ = _merge([(lam_g, X_g, eta_g)])
    return _Shift(sigma, k, lam_g, X_g, eta_g, radius, count[0], int((~good).sum()))


def _shift_task(task) -> _Shift:
    """One shift solved where an executor puts it: ``(M, D, K, sigma, k, options, step)``."""
    M, D, K, sigma, k, options, step = task
    with blas_threads(options.blas_threads):
        return _shift_solve(_Pencil(M, D, K), sigma, k, options, step)


def _solve_round(pencil: _Pencil, plan, options: CEAOptions, step: float, executor) -> list[_Shift]:
    if executor is None:
        return [_shift_solve(pencil, sigma, k, options, step) for sigma, k in plan]
    tasks = [(pencil.M, pencil.D, pencil.K, sigma, k, options, step) for sigma, k in plan]
    return list(executor.map(_shift_task, tasks))


def _plan(gaps, shifts, rect, centre_re, tall, options, budget: int) -> list:
    """Up to ``min(options.batch, budget)`` shifts for the next round: the one
    :func:`_next_shift` places, then (tall bands) further ones up the band, each a predicted
    covered height above the previous, or (other regions) the next uncovered points at
    least a predicted radius from those chosen."""
    sigma, k = _next_shift(gaps, shifts, rect, centre_re, tall, options)
    if sigma is None:
        return []
    plan = [(sigma, k)]
    room = min(options.batch, budget)
    x0, x1, y0, y1 = rect
    half = 0.5 * (x1 - x0)
    resolved = [s.radius for s in shifts if 0 < s.radius < np.inf]
    predicted = float(np.median(resolved)) if resolved else 0.25 * max(x1 - x0, y1 - y0)
    if tall:
        k_band, radius = _band_k(shifts, half, options)
        predicted = predicted if radius is None else radius
        if k == k_band and predicted > 1.05 * half:
            reach = 0.8 * np.sqrt(predicted ** 2 - half ** 2)
            while len(plan) < room and plan[-1][0].imag + reach < y1:
                plan.append((complex(centre_re, plan[-1][0].imag + 2 * reach), k))
            return plan
    key = (lambda p: (p.imag, p.real)) if tall else (lambda p: (p.real, p.imag))
    for point in sorted(gaps, key=key):
        if len(plan) >= room:
            break
        if all(abs(point - s) >= predicted for s, _ in plan):
            plan.append((point, options.per_shift))
    return plan


def _finite_cover(region) -> tuple[float, float, float, float]:
    """The rectangle (x0, x1, y0, y1) the shifts must cover (upper half of ``region``);
    raises :class:`UserError` when its bounds are not finite or beyond ±1e150."""
    rect = upper_cover(region)
    x0, x1, y0, y1 = rect
    width, height = x1 - x0, y1 - y0
    bound = max(abs(x0), abs(x1), abs(y0), abs(y1))
    if not (np.isfinite(width) and np.isfinite(height) and np.isfinite(bound) and bound < 1e150):
        raise UserError(f"region {list(region)}: bounds beyond ±1e150 cannot be covered by shifts; give a finite "
                        "band (1/s, rad/s)", source="region")
    return rect


def _first_plan(rect, centre_re: float, tall: bool, options: CEAOptions) -> list:
    """The first round's (shift, k): one shift a half-width above the bottom of the
    rectangle, or for a tall band one per batch slot spread evenly up it."""
    x0, x1, y0, y1 = rect
    width, height = x1 - x0, y1 - y0
    if tall and options.batch > 1:
        return [(complex(centre_re, y0 + (j + 0.5) * height / options.batch), options.per_shift)
                for j in range(min(options.batch, options.max_shifts))]
    return [(complex(centre_re, y0 + 0.5 * min(width, height)), options.per_shift)]


#: shifts after which an incomplete cover counts the band's eigenvalues in advance
PREDICT_AFTER = 4
#: how the reason of a cover stopped by the predicted count begins (``modelgen cea`` then does not
#: advise more shifts)
CROWDED_BAND = "the band holds about"


def predicted_count(pencil: _Pencil, im_lo: float, im_hi: float) -> int | None:
    """The number of undamped modes with ``im_lo < ω < im_hi`` (pencil units): Sylvester's
    inertia of the symmetric parts, negative pivots of ``sym(K) - ω² sym(M)`` in an LDLᵀ-like
    factorisation (SuperLU, diagonal pivots, symmetric ordering), at both ends. Damping,
    gyroscopic and circulatory terms move the modes, so this predicts the band's count (one
    eigenvalue with ``Im λ > 0`` per mode), it does not prove it. None where it does not apply
    (a mass with a zero or negative diagonal, e.g. a bordered law, or a failed factorisation)."""
    M = 0.5 * (pencil.M + pencil.M.T)
    if not np.all(M.diagonal() > 0):
        return None
    K = 0.5 * (pencil.K + pencil.K.T)

    def below(w: float) -> int:
        if w <= 0:
            return 0
        lu = sla.splu((K - (w * w) * M).tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options={"SymmetricMode": True})
        return int(np.sum(lu.U.diagonal() < 0))

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return below(im_hi) - below(im_lo)
    except (RuntimeError, ValueError):
        return None


def _cover_by_shifts(pencil: _Pencil, rect, centre_re: float, tall: bool, options: CEAOptions, executor):
    """Rounds of shifted solves until the trusted discs cover ``rect`` or the budget is
    spent -> (shifts, factorizations, centres, radii, uncovered points, reason to stop early)."""
    x0, x1, y0, y1 = rect
    step = 1e-7 * max(x1 - x0, y1 - y0)
    shifts: list[_Shift] = []
    factorizations = 0
    plan = _first_plan(rect, centre_re, tall, options)
    counted, stop = False, ""
    while True:
        for shift in _solve_round(pencil, plan, options, step, executor):
            factorizations += 1
            shifts = [s for s in shifts if s.sigma != shift.sigma] + [shift]
        centres = np.array([s.sigma for s in shifts])
        radii = np.array([min(s.radius, 1e300) for s in shifts])
        gaps = coverage.uncovered_points(rect, centres, radii)
        if not gaps or factorizations >= options.max_shifts:
            break
        if not counted and factorizations >= PREDICT_AFTER:
            counted = True
            count = predicted_count(pencil, y0, y1)
            if count is not None and count > options.max_eigenvalues:
                stop = (f"{CROWDED_BAND} {count} eigenvalues (inertia count of the undamped symmetric part), "
                        f"more than max_eigenvalues = {options.max_eigenvalues}: stopped after {factorizations} "
                        "shifts; are the matrices in consistent units, or is the region wider than meant?")
                break
        plan = _plan(gaps, shifts, rect, centre_re, tall, options, options.max_shifts - factorizations)
        if not plan:
            break
    return shifts, factorizations, centres, radii, gaps, stop


def _arnoldi(pencil: _Pencil, region, options: CEAOptions, executor=None) -> CEAResult:
    """Shift-and-invert Arnoldi over ``region``: shifts placed until their trusted discs
    cover it, their eigenpairs merged and mirrored (module doc)."""
    rect = _finite_cover(region)
    x0, x1, y0, y1 = rect
    centre_re = 0.5 * (x0 + x1)
    tall = y1 - y0 >= 2 * (x1 - x0)
    shifts, factorizations, centres, radii, gaps, stop = _cover_by_shifts(pencil, rect, centre_re, tall, options,
                                                                          executor)
    lam, X, eta, _ = _merge([(s.lam[keep], s.X[:, keep], s.eta[keep])
                             for s, keep in zip(shifts, _disc_copies(shifts))])
    found = X[:, lam.imag >= 0]
    lam, X, eta = _mirror(lam, X, eta, open_right(region))
    order = sort_descending(lam)
    return CEAResult(lam[order], eta[order], X[:, order], found, centres, radii,
                     coverage.covered_fraction(rect, centres, radii), not gaps,
                     sum(s.rejected for s in shifts), factorizations, sum(s.solves for s in shifts),
                     reason="" if not gaps else stop or f"region not covered after {factorizations} shifts")


def _band_gap(rect, shifts) -> tuple[float, float] | None:
    """Lowest interval of Im values whose full-width horizontal segment lies in no single disc."""
    x0, x1, y0, y1 = rect
    spans = []
    for s in shifts:
        half = max(abs(x0 - s.sigma.real), abs(x1 - s.sigma.real))
        if s.radius > half:
            reach = np.sqrt(min(s.radius, 1e300) ** 2 - half ** 2) if np.isfinite(s.radius) else np.inf
            spans.append((s.sigma.imag - reach, s.sigma.imag + reach))
    low = y0
    for a, b in sorted(spans):
        if a > low:
            return low, min(a, y1)
        low = max(low, b)
        if low >= y1:
            return None
    return (low, y1) if low < y1 else None


def line_density(shifts) -> float:
    """Eigenvalues per unit of Im λ found so far: per shift with a finite trusted disc, the
    eigenvalues inside it over the Im extent they span (at least over the disc's diameter
    when fewer than two; lightly damped modes lie on a line off the band's centre line, where
    a disc of radius ρ holds a chord shorter than 2ρ); the largest of the last three
    (densities grow with frequency in FE models)."""
    values = []
    for s in shifts:
        if 0 < s.radius < np.inf:
            inside = s.lam[np.abs(s.lam - s.sigma) < s.radius]
            span = float(np.ptp(inside.imag)) if inside.size > 1 else 0.0
            values.append(inside.size / (span if span > 0 else 2.0 * s.radius))
    return float(max(values[-3:])) if values else 0.0


def _band_k(shifts, half, options) -> tuple[int, float | None]:
    """``(k, predicted radius)`` for a shift on the centre line of a tall band: enough
    eigenvalues, from the density already found (:func:`line_density`), for a trusted disc
    of :data:`BAND_RADIUS` times the band's half-width (each shift then covers the full
    width over ``2 sqrt(1.5² - 1) = 2.2`` half-widths of height); ``options.per_shift``
    when that is already enough (radius None: predict from the discs so far)."""
    delta = line_density(shifts)
    if delta <= 0:
        return options.per_shift, None
    wanted = int(np.ceil(DENSITY_SAFETY * delta * 2.0 * BAND_RADIUS * half))
    if wanted <= options.per_shift:
        return options.per_shift, None
    k = min(wanted, options.max_per_shift)
    return k, k / (DENSITY_SAFETY * 2.0 * delta)


def _next_shift(gaps, shifts, rect, centre_re, tall, options):
    """The next shift and its k (see module doc); ``(None, None)`` when the budget is spent."""
    x0, x1, y0, y1 = rect
    resolved = [s.radius for s in shifts if 0 < s.radius < np.inf]
    predicted = float(np.median(resolved)) if resolved else 0.25 * max(x1 - x0, y1 - y0)
    half = 0.5 * (x1 - x0)
    band = _band_gap(rect, shifts) if tall else None
    k_next = options.per_shift
    if tall:
        k_next, radius = _band_k(shifts, half, options)
        predicted = predicted if radius is None else radius
    if band is not None and predicted > 1.05 * half:
        reach = np.sqrt(predicted ** 2 - half ** 2)
        low, high = band
        sigma = complex(centre_re, low + min(0.8 * reach, 0.5 * (high - low)))
    else:
        key = (lambda p: (p.imag, p.real)) if tall else (lambda p: (p.real, p.imag))
        sigma = min(gaps, key=key)
    nearest = min(shifts, key=lambda s: abs(s.sigma - sigma))
    if nearest.radius == 0 or abs(nearest.sigma - sigma) < 0.1 * nearest.radius:
        if nearest.k >= options.max_per_shift:
            return None, None
        return nearest.sigma, min(2 * max(nearest.k, k_next), options.max_per_shift)
    return sigma, k_next




def _disc_copies(shifts) -> list[np.ndarray]:
    """Per shift a mask of its eigenpairs to keep: a pair lying inside another shift's trusted
    disc is a copy of that shift's nearest pair when their eigenvectors are parallel (within
    :data:`INDEPENDENT`) and their eigenvalues within :data:`COPY_WINDOW` relative, although
    farther apart than :data:`CLUSTER_TOLERANCE`: every eigenvalue of that disc was found by its
    shift, so a distinct one would be among its pairs. An ill-conditioned eigenvalue found by two
    shifts differs between them by more than rounding (a 400-DOF chain with 200 massless DOFs:
    -0.15455+223.90953i and -0.15481+223.90972i, 1.4e-6 relative, its accuracy 0.08 by the dense
    QZ, which has it once) and was listed twice. Of two such copies the one with the smaller
    backward error stays (or the earlier shift's)."""
    keep = [np.ones(s.lam.size, dtype=bool) for s in shifts]
    for j, s in enumerate(shifts):
        for b in range(s.lam.size):
            keep[j][b] = not any(_copy_in_disc(s, b, t, j < i) for i, t in enumerate(shifts) if i != j)
    return keep


def _copy_in_disc(s: _Shift, b: int, t: _Shift, first: bool) -> bool:
    """Whether pair ``b`` of shift ``s`` is a copy of a pair of shift ``t`` (:func:`_disc_copies`);
    ``first``: ``s`` is the earlier shift (it wins a tie)."""
    lam = s.lam[b]
    if not t.lam.size or not abs(lam - t.sigma) < t.radius:
        return False
    distance = np.abs(t.lam - lam)
    a = int(np.argmin(distance))
    size = max(abs(lam), 1e-300)
    if distance[a] <= CLUSTER_TOLERANCE * size or distance[a] > COPY_WINDOW * size:
        return False        # the same value (merged later) or no copy
    x, y = s.X[:, b], t.X[:, a]
    overlap = abs(np.vdot(x, y)) / max(np.linalg.norm(x) * np.linalg.norm(y), 1e-300)
    if overlap < math.sqrt(1.0 - INDEPENDENT ** 2):
        return False
    mutual = abs(t.lam[a] - s.sigma) < s.radius     # both in the other's disc: the better one stays
    return not mutual or t.eta[a] < s.eta[b] or (t.eta[a] == s.eta[b] and not first)


def _merge(parts):
    """Union of eigenpairs (each part ``(lam, X, eta)`` in ``Im >= 0``) with copies removed
    (module doc). Returns ``(lam, X, eta, copies)``, ``copies`` the eigenvalues dropped."""
    parts = [p for p in parts if p[0].size]
    if not parts:
        return np.empty(0, complex), np.empty((0, 0), complex), np.empty(0), np.empty(0, complex)
    lam = np.concatenate([p[0] for p in parts])
    X = np.concatenate([p[1] for p in parts], axis=1)
    eta = np.concatenate([p[2] for p in parts])
    X = X / np.maximum(np.linalg.norm(X, axis=0), 1e-300)
    order = np.argsort(eta, kind="stable")
    keep, copies, taken = [], [], np.zeros(lam.size, dtype=bool)
    for i in order:
        if taken[i]:
            continue
        near = np.abs(lam - lam[i]) <= CLUSTER_TOLERANCE * max(abs(lam[i]), 1e-300)
        cluster = np.flatnonzero(near & ~taken)
        cluster = cluster[np.argsort(eta[cluster], kind="stable")]
        basis = np.empty((X.shape[0], 0), complex)
        for j in cluster:
            v = X[:, j]
            rest = v - basis @ (basis.conj().T @ v)
            size = np.linalg.norm(rest)
            if size > INDEPENDENT:
                keep.append(j)
                basis = np.column_stack([basis, rest / size])
            else:
                copies.append(lam[j])
        taken[cluster] = True
    keep = np.array(sorted(keep), dtype=int)
    return lam[keep], X[:, keep], eta[keep], np.array(copies, dtype=complex)


def _growing(lam: np.ndarray) -> np.ndarray:
    """Eigenvalues whose real part is positive beyond round-off (1e-10 |λ|): a growing mode,
    which the dense path reports wherever its Im lies (a divergence at 0 Hz below a band that
    starts above it was left out, and the brake read stable)."""
    return lam.real > 1e-10 * np.abs(lam)


def _mirror(lam, X, eta, region):
    """Eigenvalues of ``region`` from those found in ``Im >= 0``: each λ and conj(λ), a
    real one (Im exactly 0, see :func:`_realified`) once."""
    mirrored = lam.imag != 0
    all_lam = np.concatenate([lam, np.conj(lam[mirrored])])
    all_X = np.concatenate([X, np.conj(X[:, mirrored])], axis=1)
    all_eta = np.concatenate([eta, eta[mirrored]])
    slack = EDGE_CAP * np.abs(all_lam)   # the final cut (edge_slack) is made with the accuracies
    inside = in_region(all_lam, region, slack)
    # a growing mode the band does not hold is reported once, with Im >= 0 (dense path)
    inside |= _growing(all_lam) & (all_lam.imag >= 0) & ~in_region(np.conj(all_lam), region, slack)
    return all_lam[inside], all_X[:, inside], all_eta[inside]
