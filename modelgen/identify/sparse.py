"""Sparse regression (sequentially thresholded ridge) with the selection of eq. (21).

:class:`SparseRegression` fits ``y ~ Theta @ xi`` with few non-zero coefficients.
For a given threshold ``tau`` it runs STRidge (Rudy et al. 2017): solve a ridge problem on
the active terms, drop terms whose *normalised* coefficient is below ``tau``, repeat until
the support stops changing, then refit the support by plain least squares.
Columns of ``Theta`` are normalised by their standard deviation (a constant column by its
level) and the target by its RMS, so ``tau`` reads as "a term whose variation contributes
less than ``tau`` times the RMS of the target is dropped", whatever the units.

The threshold itself is chosen by eq. (21) of the paper evaluated on *contiguous*
hold-out blocks (random rows would leak: neighbouring samples of smoothed 100 Hz signals
are nearly identical)::

    score(tau) = mean_b ||y_b - Theta_b xi_tau^(-b)||^2 / ||y_b||^2 + epsilon * kappa(Theta) * ||xi_tau||_0

with ``xi_tau^(-b)`` fitted without block ``b`` and ``kappa`` the condition number of the
column-normalised library. Everything is float64 and works on Gram matrices, so each
candidate threshold costs a few k x k solves.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["SparseRegression", "SubsetRegression", "SupportScan", "scan_supports", "scan_targets", "select_subset",
           "supports"]


def _solve(G: np.ndarray, h: np.ndarray, active: np.ndarray, ridge: float) -> np.ndarray:
    xi = np.zeros(G.shape[0])
    if active.any():
        Ga = G[np.ix_(active, active)]
        if ridge:
            Ga = Ga + ridge * np.eye(Ga.shape[0])
        try:
            xi[active] = np.linalg.solve(Ga, h[active])
        except np.linalg.LinAlgError:
            xi[active] = np.linalg.lstsq(Ga, h[active], rcond=None)[0]
    return xi


def stridge(G: np.ndarray, h: np.ndarray, tau: float, ridge: float, max_iter: int,
            active: np.ndarray | None = None) -> np.ndarray:
    """Sequentially thresholded ridge on normal equations ``G xi = h`` (normalised units)."""
    active = np.ones(G.shape[0], dtype=bool) if active is None else active.copy()
    for _ in range(max_iter):
        xi = _solve(G, h, active, ridge)
        keep = active & (np.abs(xi) >= tau)
        if np.array_equal(keep, active):
            break
        active = keep
    return _solve(G, h, active, 0.0)


class SparseRegression:
    """Sparse linear regression ``y = Theta @ xi`` (fit/predict).

    Parameters
    ----------
    threshold: fixed normalised threshold; ``None`` searches it by eq. (21).
    epsilon: weight of the ``kappa * ||xi||_0`` penalty (dimensionless; the error term is a
        relative squared error).
    ridge: ridge weight on the normalised problem (relative to the unit column norms).
    n_blocks: number of contiguous hold-out blocks.
    n_thresholds: size of the geometric part of the threshold grid.
    max_iter: STRidge iterations per threshold.

    Learned attributes: ``coef_`` (m, k) or (k,) in the units of ``y``/``Theta``;
    ``support_`` bool like ``coef_``; ``threshold_`` (m,); ``score_`` (m,) the eq. (21)
    value at the chosen threshold; ``condition_number_`` of the normalised library;
    ``thresholds_`` (m, n_grid) and ``scores_`` (m, n_grid) the searched grid.
    """

    def __init__(self, threshold: float | None = None, epsilon: float = 1e-6, ridge: float = 1e-9,
                 n_blocks: int = 5, n_thresholds: int = 40, max_iter: int = 25):
        self.threshold = threshold
        self.epsilon = epsilon
        self.ridge = ridge
        self.n_blocks = n_blocks
        self.n_thresholds = n_thresholds
        self.max_iter = max_iter

    def fit(self, Theta, y) -> SparseRegression:
        """Fit ``Theta`` (n, k) to ``y`` (n,) or (n, m); each target column separately."""
        Theta = np.asarray(Theta, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        single = y.ndim == 1
        Y = y[:, None] if single else y
        n, k = Theta.shape
        if Y.shape[0] != n:
            raise ValueError(f"Theta has {n} rows but y has {Y.shape[0]}")
        rms = np.sqrt(np.mean(Theta**2, axis=0))
        std = np.std(Theta, axis=0)
        usable = rms > 0
        # a term's size is its variation (the constant term: its level), so that thresholds
        # compare contributions, not offsets that the constant term can absorb
        col = np.where(std > 1e-9 * rms, std, rms)
        col = np.where(usable, col, 1.0)
        X = Theta / col
        G = X.T @ X
        evals = np.linalg.eigvalsh(G[np.ix_(usable, usable)])
        kappa = float(np.sqrt(evals[-1] / evals[0])) if evals[0] > 0 else np.inf
        self.condition_number_ = kappa
        penalty = self.epsilon * min(kappa, 1e12)

        edges = np.linspace(0, n, self.n_blocks + 1).astype(int)
        blocks = [(X[a:b], a, b) for a, b in zip(edges[:-1], edges[1:])]
        Gb = [Xb.T @ Xb for Xb, _, _ in blocks]

        coefs, thresholds, scores, grids, all_scores = [], [], [], [], []
        for t in range(Y.shape[1]):
            ys = np.sqrt(np.mean(Y[:, t] ** 2))
            yn = Y[:, t] / ys if ys > 0 else Y[:, t]
            h = X.T @ yn
            hb = [Xb.T @ yn[a:b] for Xb, a, b in blocks]
            yyb = [float(yn[a:b] @ yn[a:b]) for _, a, b in blocks]
            if self.threshold is not None:
                grid = np.array([float(self.threshold)])
            else:
                full = np.abs(_solve(G, h, usable, self.ridge))[usable]
                mags = np.sort(full[full > 0])
                if mags.size:
                    geo = np.geomspace(mags[0] * 0.5, mags[-1], self.n_thresholds)
                    mids = np.sqrt(mags[:-1] * mags[1:])
                    grid = np.unique(np.concatenate([[0.0], geo, mids]))
                else:
                    grid = np.array([0.0])
            sc = np.empty(grid.size)
            for i, tau in enumerate(grid):
                err = 0.0
                for Gi, hi, yyi in zip(Gb, hb, yyb):
                    xi = stridge(G - Gi, h - hi, tau, self.ridge, self.max_iter, usable)
                    res = yyi - 2.0 * xi @ hi + xi @ Gi @ xi
                    err += max(res, 0.0) / yyi if yyi > 0 else 0.0
                xi_all = stridge(G, h, tau, self.ridge, self.max_iter, usable)
                sc[i] = err / len(blocks) + penalty * np.count_nonzero(xi_all)
            best = int(np.argmin(sc)) if self.threshold is None else 0
            xi = stridge(G, h, grid[best], self.ridge, self.max_iter, usable)
            coefs.append(xi * (ys if ys > 0 else 1.0) / col)
            thresholds.append(grid[best])
            scores.append(sc[best])
            grids.append(grid)
            all_scores.append(sc)
        coef = np.array(coefs)
        self.coef_ = coef[0] if single else coef
        self.support_ = self.coef_ != 0
        self.threshold_ = np.array(thresholds)
        self.score_ = np.array(scores)
        self.thresholds_ = grids
        self.scores_ = all_scores
        return self

    def predict(self, Theta) -> np.ndarray:
        """``Theta`` (n, k) -> predictions (n,) or (n, m)."""
        return np.asarray(Theta, dtype=np.float64) @ np.asarray(self.coef_).T


@lru_cache(maxsize=32)
def supports(k: int, max_terms: int) -> tuple[np.ndarray, ...]:
    """Every support of 1..``max_terms`` of ``k`` columns: one (n_s, s) int array per size."""
    return tuple(np.array(list(itertools.combinations(range(k), s)), dtype=np.intp).reshape(-1, s)
                 for s in range(1, min(max_terms, k) + 1))


def _spd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve stacked small symmetric positive-definite systems ``A x = b`` by Cholesky.

    A (m, s, s), b (m, s) -> x (m, s). The loops run over the (small) size ``s``; every
    step is vectorised over the ``m`` systems, which for thousands of 2x2..4x4 systems is
    several times faster than one LAPACK call per system."""
    return _cholesky_solve(_cholesky(A), b)


def _cholesky(A: np.ndarray) -> np.ndarray:
    """The lower Cholesky factors (m, s, s) of stacked SPD matrices ``A`` (m, s, s)."""
    s = A.shape[1]
    L = np.zeros_like(A)
    for j in range(s):
        d = A[:, j, j] - np.einsum("mk,mk->m", L[:, j, :j], L[:, j, :j])
        L[:, j, j] = np.sqrt(np.maximum(d, np.finfo(float).tiny))
        for i in range(j + 1, s):
            L[:, i, j] = (A[:, i, j] - np.einsum("mk,mk->m", L[:, i, :j], L[:, j, :j])) / L[:, j, j]
    return L


def _cholesky_solve(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` (m, s) of ``L L^T x = b`` for the factors ``L`` of :func:`_cholesky` and ``b`` (m, s)."""
    s = b.shape[1]
    z = np.empty_like(b)
    for i in range(s):
        z[:, i] = (b[:, i] - np.einsum("mk,mk->m", L[:, i, :i], z[:, :i])) / L[:, i, i]
    x = np.empty_like(b)
    for i in reversed(range(s)):
        x[:, i] = (z[:, i] - np.einsum("mk,mk->m", L[:, i + 1:, i], x[:, i + 1:])) / L[:, i, i]
    return x


@dataclass
class SupportScan:
    """Every support of up to ``max_terms`` library columns fitted to one target.

    supports: per size s (index s - 1) an (n_s, s) int array of column indices;
    holdout: per size (n_s,) — the relative hold-out error (first term of eq. 21) averaged
    over the contiguous blocks; coef: per size (n_s, s) — the least-squares coefficients
    on all rows, in the units of the target per unit of each ``Theta`` column;
    gram, moment, energy: the normalised normal equations (X^T X (k, k), X^T y (k,), y^T y)
    with ``X = Theta / scale`` and the target divided by ``target_scale``; ``n`` rows.
    """

    supports: tuple
    holdout: list
    coef: list
    gram: np.ndarray
    moment: np.ndarray
    energy: float
    scale: np.ndarray
    target_scale: float
    n: int

    def refit(self, support) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients on ``support`` (physical units) and the normalised Gram block."""
        S = np.asarray(support, dtype=np.intp)
        Gs = self.gram[np.ix_(S, S)] + _ridge(self.gram) * np.eye(S.size)
        xi = np.linalg.solve(Gs, self.moment[S])
        return xi * self.target_scale / self.scale[S], Gs


def _ridge(G: np.ndarray) -> float:
    """Ridge added to the normalised normal equations so that exactly collinear supports
    (a held input: its powers equal the constant column) stay solvable; 1e-10 of the
    mean diagonal, far below any resolvable contribution."""
    return 1e-10 * float(np.trace(G)) / max(G.shape[0], 1)


def scan_supports(Theta, y, max_terms: int = 4, n_blocks: int = 5) -> SupportScan:
    """Least squares and contiguous-block hold-out error of every support (Gram matrices).

    Columns are normalised by their RMS and the target by its RMS; for block b the fit on
    the other blocks predicts block b, and ``holdout`` is the mean over blocks of the
    relative squared error ``||y_b - Theta_b xi^(-b)||^2 / ||y_b||^2``.
    """
    return scan_targets(Theta, [y], max_terms, n_blocks)[0]


@dataclass
class _Target:
    """One target of :func:`scan_targets`: its RMS, X^T y, y^T y (normalised) and per block
    (X_b^T y_b, y_b^T y_b)."""

    scale: float
    moment: np.ndarray
    energy: float
    parts: list


def _target(X: np.ndarray, y, edges: np.ndarray) -> _Target:
    y = np.asarray(y, dtype=np.float64)
    ys = float(np.sqrt(np.mean(y**2))) or 1.0
    yn = y / ys
    parts = [(X[a:b].T @ yn[a:b], float(yn[a:b] @ yn[a:b])) for a, b in zip(edges[:-1], edges[1:])]
    return _Target(ys, X.T @ yn, float(yn @ yn), parts)


def scan_targets(Theta, targets, max_terms: int = 4, n_blocks: int = 5) -> list[SupportScan]:
    """:func:`scan_supports` of every target (each (n,)) on the same ``Theta``: the Gram
    matrices, their blocks per support and the Cholesky factors are formed once for all
    targets (the same numbers as one :func:`scan_supports` per target, bit for bit)."""
    Theta = np.asarray(Theta, dtype=np.float64)
    n, k = Theta.shape
    col = np.sqrt(np.mean(Theta**2, axis=0))
    col = np.where(col > 0, col, 1.0)
    X = Theta / col
    edges = np.linspace(0, n, n_blocks + 1).astype(int)
    grams = [X[a:b].T @ X[a:b] for a, b in zip(edges[:-1], edges[1:])]
    G = X.T @ X
    ridge = _ridge(G)
    fits = [_target(X, y, edges) for y in targets]
    sups = supports(k, max_terms)
    holdout, coef = [[] for _ in fits], [[] for _ in fits]
    for S in sups:
        rows, cols = S[:, :, None], S[:, None, :]
        eye = ridge * np.eye(S.shape[1])
        GS = G[rows, cols]
        for t, err in enumerate(_holdout(GS, grams, fits, S, eye)):
            holdout[t].append(err / len(grams))
        L = _cholesky(GS + eye)
        for t, f in enumerate(fits):
            coef[t].append(_cholesky_solve(L, f.moment[S]) * f.scale / col[S])
    return [SupportScan(sups, holdout[t], coef[t], G, f.moment, f.energy, col, f.scale, n)
            for t, f in enumerate(fits)]


def _holdout(GS: np.ndarray, grams: list, fits: list, S: np.ndarray, eye: np.ndarray) -> list:
    """Per target, the sum over blocks of the relative hold-out error of every support ``S``
    (``GS``: the Gram blocks of all rows per support; ``GS - Gb`` is ``(G - G_b)[S, S]``
    elementwise, the same numbers)."""
    rows, cols = S[:, :, None], S[:, None, :]
    errs = [np.zeros(len(S)) for _ in fits]
    for b, Gi in enumerate(grams):
        used = [t for t, f in enumerate(fits) if f.parts[b][1] > 0]
        if not used:
            continue
        Gb = Gi[rows, cols]
        L = _cholesky(GS - Gb + eye)
        for t in used:
            f = fits[t]
            hi, yyi = f.parts[b]
            xi = _cholesky_solve(L, (f.moment - hi)[S])
            held = yyi - 2.0 * np.einsum("si,si->s", xi, hi[S]) + np.einsum("si,sij,sj->s", xi, Gb, xi)
            errs[t] += np.maximum(held, 0.0) / yyi
    return errs


def select_subset(holdout, sups, complexity, tolerance: float) -> tuple[int, int]:
    """(size index, row) of the support chosen by the per-application rule of
    :class:`SubsetRegression` from a scan's hold-out errors."""
    scores = np.array([float(np.nanmin(e)) for e in holdout])
    limit = np.min(scores) * (1.0 + tolerance) + 1e-15
    pick = int(np.flatnonzero(scores <= limit)[0])
    err = holdout[pick]
    near = np.flatnonzero(err <= limit)
    order = np.lexsort((err[near], complexity[sups[pick][near]].sum(axis=1)))
    return pick, int(near[order[0]])


class SubsetRegression:
    """Best-subset sparse regression for discovery with full libraries (fit/predict).

    For every support of up to ``max_terms`` candidate terms the least-squares fit is
    scored by the first term of eq. (21) — the relative hold-out error on ``n_blocks``
    contiguous blocks — from Gram matrices, batched over all supports of one size. The
    chosen support is the smallest whose score is within ``tolerance`` (relative) of the
    best score of any size: an extra term must pay for itself on held-out data. Among the
    supports of that size within the tolerance, the one of least total ``complexity``
    (per-term weights passed to :meth:`fit`, e.g. the monomials' degrees) wins, then the
    lower score: a high-degree monomial of a slowly varying state can mimic a lower one
    within the noise, and the simpler explanation is preferred (Occam). Unlike
    thresholding (:class:`SparseRegression`) this does not start from the full
    least-squares solution, which for a high-degree library of slowly varying states is
    dominated by near-collinear columns.

    Learned attributes as :class:`SparseRegression`: ``coef_`` (k,), ``support_``,
    ``score_`` (the chosen support's hold-out error), ``scores_`` (best score per size,
    index 0 = size 1), ``condition_number_`` (of the normalised columns of the support),
    ``scan_`` (the :class:`SupportScan` of every support, which pooled discovery reuses).
    """

    def __init__(self, max_terms: int = 4, n_blocks: int = 5, tolerance: float = 0.1):
        self.max_terms = max_terms
        self.n_blocks = n_blocks
        self.tolerance = tolerance

    def fit(self, Theta, y, complexity=None, scan: SupportScan | None = None) -> SubsetRegression:
        """``Theta`` (n, k), ``y`` (n,); ``complexity`` (k,) per-term weights (default 0);
        ``scan``: the :func:`scan_supports` of ``Theta`` and ``y`` with this regression's
        settings where already computed (e.g. by :func:`scan_targets`)."""
        Theta = np.asarray(Theta, dtype=np.float64)
        k = Theta.shape[1]
        if scan is None:
            scan = scan_supports(Theta, y, self.max_terms, self.n_blocks)
        weight = np.zeros(k) if complexity is None else np.asarray(complexity, dtype=np.float64)
        pick, row = select_subset(scan.holdout, scan.supports, weight, self.tolerance)
        support = scan.supports[pick][row]
        xi = np.zeros(k)
        xi[support], Gs = scan.refit(support)
        self.coef_ = xi
        self.support_ = np.zeros(k, dtype=bool)
        self.support_[support] = True
        self.score_ = float(scan.holdout[pick][row])
        self.scores_ = np.array([float(np.nanmin(e)) for e in scan.holdout])
        self.scan_ = scan
        evals = np.linalg.eigvalsh(Gs)
        self.condition_number_ = float(np.sqrt(evals[-1] / evals[0])) if evals[0] > 0 else float("inf")
        return self

    def predict(self, Theta) -> np.ndarray:
        return np.asarray(Theta, dtype=np.float64) @ self.coef_
