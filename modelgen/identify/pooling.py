"""One structure for many applications: support selection pooled over a procedure.

A friction law is one structure whose parameters scatter from application to application
(the paper's aleatory variability). Applied to one application, the selection of eq. (21)
cannot tell the law's terms from terms that absorb what the law does not contain (a
patch process modulating the coefficient by a few per cent, sensor drift): inside one
record both lower the hold-out error. Across applications they differ: the law's terms
enter every application with coefficients of one sign and similar size, terms that fit
unmodelled dynamics change sign and size from one application to the next.

:class:`PooledSelection` accumulates the :class:`~.sparse.SupportScan` of one rate over
applications (streaming: only sums per support are kept) and selects the support

1. *fidelity* ``F(S)`` — the mean over applications of ``log`` of the relative hold-out
   error on contiguous blocks (first term of eq. 21; the geometric mean, so applications
   with small and large errors weigh alike), each application with its own coefficients;
2. *consistency* ``K(S)`` — for every term of ``S`` the mean of its least-squares
   coefficient over the applications divided by their standard deviation (in the units of
   the data, i.e. the inverse coefficient of variation); ``K(S)`` is the smallest over the
   terms. A support is admissible when ``K(S) >= consistency`` (default 3: every
   coefficient scatters by less than a third of its mean);
3. among admissible supports, the rule of the per-application selection: the smallest
   size whose best ``F`` is within ``tolerance`` (10 %) of the best ``F`` of any size;
   of that size, within the same limit, the least total degree (``complexity``), then
   the lower ``F``.

Confidence: the selection is repeated on ``n_bootstrap`` resamples of the applications
(Poisson(1) weights per application drawn from ``(seed, application id)``, so the
result does not depend on the order or the chunking of the applications); ``inclusion``
is the share of resamples whose support contains a term, ``frequency`` the share that
return exactly the chosen support.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .sparse import SupportScan, supports

__all__ = ["PooledSelection", "PooledStructure"]


@dataclass
class PooledStructure:
    """The support selected for one rate over a pool of applications.

    support: column indices (sorted) or () when no support is admissible; score: its ``F``;
    consistency: per term of the support, |mean| / standard deviation of its coefficient
    over the pool; mean, cv: the coefficient's mean (data units) and coefficient of
    variation; inclusion: (k,) share of bootstrap resamples selecting each library term;
    frequency: share of resamples selecting exactly ``support``; n_applications: pool size;
    best_scores: best admissible ``F`` per size (inf where none).
    """

    support: tuple
    score: float
    consistency: np.ndarray
    mean: np.ndarray
    cv: np.ndarray
    inclusion: np.ndarray
    frequency: float
    n_applications: int
    best_scores: np.ndarray = field(default_factory=lambda: np.zeros(0))


class PooledSelection:
    """Accumulate per-application scans of one rate; :meth:`select` the common support.

    ``n_terms``, ``max_terms``: the library size and the largest support scanned (as in the
    scans); ``consistency``, ``tolerance``: the selection rule (module doc);
    ``n_bootstrap`` resamples for the confidence; ``seed`` their random stream.
    """

    def __init__(self, n_terms: int, max_terms: int = 4, consistency: float = 3.0, tolerance: float = 0.1,
                 n_bootstrap: int = 50, seed: int = 0):
        self.n_terms, self.max_terms = int(n_terms), int(max_terms)
        self.consistency, self.tolerance = float(consistency), float(tolerance)
        self.n_bootstrap, self.seed = int(n_bootstrap), int(seed)
        self.supports = supports(self.n_terms, self.max_terms)
        reps = self.n_bootstrap + 1                       # replicate 0: every application once
        self.weight = np.zeros(reps)
        self.log_error = [np.zeros((reps, len(S))) for S in self.supports]
        self.first = [np.zeros((reps,) + S.shape) for S in self.supports]
        self.second = [np.zeros((reps,) + S.shape) for S in self.supports]
        self.ids: list[int] = []

    @property
    def n_applications(self) -> int:
        return len(self.ids)

    def _weights(self, key: int) -> np.ndarray:
        w = np.ones(self.n_bootstrap + 1)
        if self.n_bootstrap:
            rng = np.random.default_rng([self.seed, int(key) & 0xFFFFFFFF])
            w[1:] = rng.poisson(1.0, self.n_bootstrap)
        return w

    def add(self, scan: SupportScan, key: int) -> None:
        """Add one application's scan; ``key`` (its id) seeds its bootstrap weights."""
        if len(scan.supports) != len(self.supports) or scan.gram.shape[0] != self.n_terms:
            raise ValueError("scan does not match the pooled library")
        w = self._weights(key)
        self.weight += w
        for s, (err, coef) in enumerate(zip(scan.holdout, scan.coef)):
            self.log_error[s] += np.outer(w, np.log(np.maximum(err, 1e-300)))
            self.first[s] += w[:, None, None] * coef[None]
            self.second[s] += w[:, None, None] * (coef * coef)[None]
        self.ids.append(int(key))

    def merge(self, other: PooledSelection) -> PooledSelection:
        """Add the sums of another accumulator of the same library (chunks of a procedure)."""
        self.weight += other.weight
        for s in range(len(self.supports)):
            self.log_error[s] += other.log_error[s]
            self.first[s] += other.first[s]
            self.second[s] += other.second[s]
        self.ids.extend(other.ids)
        return self

    def _statistics(self, r: int):
        """(F per size, K per size, mean per size, sd per size) of replicate ``r``."""
        n = self.weight[r]
        F, K, M, SD = [], [], [], []
        for s in range(len(self.supports)):
            mean = self.first[s][r] / n
            var = np.maximum(self.second[s][r] / n - mean * mean, 0.0) * (n / max(n - 1.0, 1.0))
            sd = np.sqrt(var)
            with np.errstate(divide="ignore", invalid="ignore"):
                k = np.where(sd > 0, np.abs(mean) / sd, np.inf)
            F.append(self.log_error[s][r] / n)
            K.append(np.min(k, axis=1))
            M.append(mean)
            SD.append(sd)
        return F, K, M, SD

    def _choose(self, F, K, complexity) -> tuple[int, int] | None:
        admissible = [k >= self.consistency for k in K]
        best = np.array([f[a].min() if a.any() else np.inf for f, a in zip(F, admissible)])
        if not np.isfinite(best).any():
            return None
        limit = best.min() + np.log1p(self.tolerance)
        size = int(np.flatnonzero(best <= limit)[0])
        near = np.flatnonzero(admissible[size] & (F[size] <= limit))
        order = np.lexsort((F[size][near], complexity[self.supports[size][near]].sum(axis=1)))
        return size, int(near[order[0]])

    def select(self, complexity=None) -> PooledStructure:
        """The common support (module doc). ``complexity`` (k,) per-term weights (degrees)."""
        weight = np.zeros(self.n_terms) if complexity is None else np.asarray(complexity, dtype=np.float64)
        n = self.n_applications
        empty = PooledStructure((), float("nan"), np.zeros(0), np.zeros(0), np.zeros(0),
                                np.zeros(self.n_terms), 0.0, n)
        if n < 3:
            return empty
        F, K, M, SD = self._statistics(0)
        best_scores = np.array([f[k >= self.consistency].min() if (k >= self.consistency).any() else np.inf
                                for f, k in zip(F, K)])
        chosen = self._choose(F, K, weight)
        inclusion = np.zeros(self.n_terms)
        same = 0
        picks = [self._choose(*self._statistics(r)[:2], weight) for r in range(1, self.n_bootstrap + 1)]
        for pick in picks:
            if pick is not None:
                inclusion[self.supports[pick[0]][pick[1]]] += 1
                same += pick == chosen
        if self.n_bootstrap:
            inclusion /= self.n_bootstrap
        if chosen is None:
            empty.inclusion, empty.best_scores = inclusion, best_scores
            return empty
        size, row = chosen
        support = self.supports[size][row]
        mean, sd = M[size][row], SD[size][row]
        with np.errstate(divide="ignore", invalid="ignore"):
            consistency = np.where(sd > 0, np.abs(mean) / sd, np.inf)
            cv = sd / np.abs(mean)
        return PooledStructure(tuple(int(i) for i in support), float(F[size][row]), consistency, mean, cv,
                               inclusion, same / self.n_bootstrap if self.n_bootstrap else float("nan"), n,
                               best_scores)
