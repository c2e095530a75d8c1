"""Long-run variance of P(stable) from a fitted model of the sequence of stability margins.

P(stable) is the mean of the indicators ``s_i = 1[m_i < 0]`` of the per-application
stability margins ``m_i`` (max Re, 1/s) in procedure order. With serial dependence its
variance is the *long-run* variance of the indicator over ``n``::

    Var(P) = (1/n) [ g(0) + 2 sum_{k=1}^{n-1} (1 - k/n) g(k) ],   g(k) = Cov(s_i, s_{i+k}).

A resampling method (block bootstrap) estimates the sum only up to its block length;
memory comparable to ``n / 7`` then shows as a standard error that grows with the block
length without a plateau. Here the dependence is *modelled* instead:

1. **Gaussian copula.** The margins are replaced by their normal scores
   ``z_i = Phi^-1((rank_i - 1/2) / n)``, so the marginal distribution is irrelevant and
   ``s_i = 1[z_i < c]`` with ``c = Phi^-1(P)``.
2. **AR(p) of the scores** (:mod:`statsmodels`: order by BIC up to ``10 log10 n``, OLS
   fit). Least squares underestimates the persistence of a short series (Kendall's bias,
   ``-(1 + 3 phi) / n`` for AR(1): a memory of 100 applications in 461 is estimated at
   about half), so the coefficients are **bias-corrected** by a parametric bootstrap
   (Kilian 1998: simulate the fitted model, refit, subtract the mean shift, shrink the
   correction while the corrected model is not stationary).
3. **Indicator autocovariance** from the scores' model autocorrelation ``rho_k``: for a
   bivariate normal pair, ``g(k) = Phi2(c, c; rho_k) - P^2 = (1/2pi) int_0^{asin rho_k}
   exp(-c^2 / (1 + sin t)) dt`` (smooth integrand, Gauss-Legendre).

The result is a standard error and an *effective number of independent applications*
``n_eff = P (1 - P) / Var(P)``; the interval is the Wilson score interval with ``n_eff``
(it stays inside [0, 1] and is not degenerate at P = 0 or 1 when n_eff is finite).
Seeded (the bias-correction draws): identical numbers for one seed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np
from scipy import signal, special, stats

#: simulated series of the bias correction
BIAS_DRAWS = 200
#: Monte Carlo series of the indicator variance with design-dependent thresholds
MC_DRAWS = 4000
#: fewer usable applications than this: no model is fitted
MIN_APPLICATIONS = 20
#: a sequence model whose standard error varies more than this (coefficient of variation over
#: re-simulated sequences) does not determine the memory of the sequence
MAX_SE_SPREAD = 0.5
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(8)


@dataclass(frozen=True)
class LongRun:
    """Model-based sampling uncertainty of one P(stable).

    ``estimate``: P(stable) of the usable applications; ``std``: its standard error;
    ``lo``/``hi``: the Wilson interval at ``level`` with ``n_eff``; ``n``: usable
    applications; ``n_eff``: effective independent applications; ``arma``: (phi, theta)
    of the ARMA(1,1) of the normal scores; ``memory``: the time constant ``-1/ln phi`` (in
    applications) of its correlated part (0 when phi <= 0), however small that part's
    share; ``bias_factor``: the variance correction for the
    fit's small-sample bias (>= 1); ``available``: False with ``reason`` when no model
    could be fitted; ``se_spread``: coefficient of variation of the standard error the same
    fit gives on series simulated from the fitted model (how well this sequence determines
    its own memory); ``determined``: ``se_spread <= MAX_SE_SPREAD``.
    """

    estimate: float
    std: float
    lo: float
    hi: float
    level: float
    n: int
    n_eff: float
    arma: tuple
    memory: float
    bias_factor: float
    available: bool = True
    reason: str = ""
    se_spread: float = float("nan")
    determined: bool = False

    def as_dict(self) -> dict:
        d = asdict(self)
        d["arma"] = list(self.arma)
        d["method"] = ("ARMA(1,1) of the normal scores of the stability margins (Whittle fit, variance "
                       "bias-corrected by re-simulation), Gaussian-copula indicator covariance, Wilson interval "
                       "with the effective number of applications")
        return d


def normal_scores(x: np.ndarray) -> np.ndarray:
    """``Phi^-1((rank - 1/2) / n)`` of a 1-D series (average ranks for ties)."""
    r = stats.rankdata(x)
    return special.ndtri((r - 0.5) / x.size)


def indicator_autocovariance(rho: np.ndarray, p: float) -> np.ndarray:
    """``Cov(1[Z1 < c], 1[Z2 < c])`` for standard normal pairs of correlation ``rho``, ``c = Phi^-1(p)``.

    ``(1/2pi) int_0^{asin rho} exp(-c^2 / (1 + sin t)) dt``: the integrand is smooth in ``t``,
    so the integral is tabulated once per ``p`` (Gauss-Legendre per panel, 2048 panels) and
    interpolated at ``asin rho``; any shape of ``rho``.
    """
    rho = np.clip(np.asarray(rho, dtype=np.float64), -1.0, 1.0)
    if p <= 0.0 or p >= 1.0:
        return np.zeros_like(rho)
    t, table = _covariance_table(float(p))
    return np.interp(np.arcsin(rho), t, table)


@lru_cache(maxsize=32)
def _covariance_table(p: float) -> tuple[np.ndarray, np.ndarray]:
    c = special.ndtri(p)
    edges = np.linspace(-np.pi / 2.0, np.pi / 2.0, 2049)
    mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * np.diff(edges)
    s = mid[:, None] + half[:, None] * _NODES[None, :]
    panels = half * (np.exp(-c * c / (1.0 + np.sin(s))) @ _WEIGHTS) / (2.0 * np.pi)
    table = np.concatenate([[0.0], np.cumsum(panels)])
    return edges, table - np.interp(0.0, edges, table)


#: ARMA(1,1) grid of the Whittle fit: memory time tau (applications, phi = exp(-1/tau)) and MA coefficient
_TAU = np.geomspace(0.15, 5000.0, 140)
_PHI = np.r_[0.0, np.exp(-1.0 / _TAU)]
_THETA = np.linspace(-0.95, 0.95, 39)


def arma11_acf(phi, theta, n: int) -> np.ndarray:
    """Autocorrelation rho(0..n-1) of the ARMA(1,1) ``z_t = phi z_{t-1} + e_t + theta e_{t-1}``.

    ``phi``, ``theta``: scalars or arrays of one shape ``S``; returns ``S + (n,)``.
    """
    phi, theta = np.asarray(phi, dtype=np.float64)[..., None], np.asarray(theta, dtype=np.float64)[..., None]
    r1 = (1.0 + phi * theta) * (phi + theta) / (1.0 + 2.0 * phi * theta + theta * theta)
    k = np.arange(n)
    rho = r1 * phi ** np.maximum(k - 1, 0)
    return np.where(k == 0, 1.0, rho)


@lru_cache(maxsize=8)
def _grid(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The Whittle grid for series of length n: ``1/g`` (G, m) and ``mean log g`` (G,) of the
    spectral shapes ``g`` at the non-zero Fourier frequencies, and the grid's phi, theta (G,)."""
    w = 2.0 * np.pi * np.arange(1, (n - 1) // 2 + 1) / n
    c = np.cos(w)
    P, T = np.meshgrid(_PHI, _THETA, indexing="ij")
    P, T = P.ravel(), T.ravel()
    g = (1.0 + T[:, None] ** 2 + 2.0 * T[:, None] * c) / (1.0 + P[:, None] ** 2 - 2.0 * P[:, None] * c)
    return 1.0 / g, np.log(g).mean(axis=1), P, T


def whittle_arma11(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whittle estimates (phi, theta) of ARMA(1,1) models of the rows of ``z`` (B, n).

    The profile Whittle objective ``log mean_j(I_j / g_j) + mean_j log g_j`` (periodogram
    ``I`` at the non-zero Fourier frequencies, mean removed) is evaluated on a fixed grid
    (memory times 0.15 ... 5000 applications, geometric; MA coefficient -0.95 ... 0.95), all
    rows at once; the grid minimum is the estimate.
    """
    z = np.atleast_2d(z)
    n = z.shape[1]
    inv_g, mean_log_g, P, T = _grid(n)
    f = np.fft.rfft(z - z.mean(axis=1, keepdims=True), axis=1)[:, 1: inv_g.shape[1] + 1]
    periodogram = (f.real ** 2 + f.imag ** 2) / n          # (B, m)
    obj = np.log(periodogram @ inv_g.T) + mean_log_g[None, :]
    best = np.argmin(obj, axis=1)
    return P[best], T[best]


def _simulate(phi: float, theta: float, n: int, draws: int, rng: np.random.Generator) -> np.ndarray:
    burn = int(min(20000, max(200, 10.0 / max(1e-12, -math.log(max(phi, 1e-300))) if phi > 0 else 200)))
    e = rng.standard_normal((draws, n + burn))
    return signal.lfilter([1.0, theta], [1.0, -phi], e, axis=1)[:, burn:]


def _variance(rho: np.ndarray, p: float) -> np.ndarray:
    """Var of the mean of n indicators ``1[z < Phi^-1(p)]`` of normal series with autocorrelations
    ``rho`` (..., n); returns (...)."""
    n = rho.shape[-1]
    g = indicator_autocovariance(rho, p)
    k = np.arange(1, n)
    return (g[..., 0] + 2.0 * np.sum((1.0 - k / n) * g[..., 1:], axis=-1)) / n


def _scores_rows(y: np.ndarray) -> np.ndarray:
    r = stats.rankdata(y, axis=1)
    return special.ndtri((r - 0.5) / y.shape[1])


def wilson(p: float, n_eff: float, level: float) -> tuple[float, float]:
    """Wilson score interval of a proportion ``p`` observed with ``n_eff`` effective trials."""
    if not (n_eff > 0 and math.isfinite(n_eff)):
        return 0.0, 1.0
    z = float(special.ndtri(0.5 + level / 2.0))
    z2 = z * z / n_eff
    centre = (p + z2 / 2.0) / (1.0 + z2)
    half = z * math.sqrt(p * (1.0 - p) / n_eff + z * z / (4.0 * n_eff * n_eff)) / (1.0 + z2)
    return max(0.0, centre - half), min(1.0, centre + half)


def design_features(normal_force: list, velocity: list) -> np.ndarray:
    """Design covariates (n, k) of the applications from their controlled inputs.

    ``normal_force``/``velocity``: per application the loaded-phase samples (N, m/s). The
    columns are what the rig was set to do, not how the friction answered: log mean normal
    force and speed, their squares and product, the relative change of the speed from the
    first to the last tenth (stop vs drag) and the relative range of the normal force
    (pressure steps). Non-finite entries become the column mean; constant columns are dropped.
    """
    rows = []
    for f, v in zip(normal_force, velocity):
        f = np.asarray(f, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        f, v = f[np.isfinite(f)], v[np.isfinite(v)]
        if f.size < 2 or v.size < 2 or np.mean(f) <= 0 or np.mean(np.abs(v)) <= 0:
            rows.append([np.nan] * 7)
            continue
        lf, lv = math.log(np.mean(f)), math.log(np.mean(np.abs(v)))
        tenth = max(1, v.size // 10)
        first, last = np.mean(np.abs(v[:tenth])), np.mean(np.abs(v[-tenth:]))
        rows.append([lf, lv, lf * lf, lv * lv, lf * lv, (last - first) / max(first, 1e-300),
                     float(np.ptp(f) / np.mean(f))])
    X = np.asarray(rows, dtype=np.float64).reshape(len(rows), 7)
    mean = np.nanmean(np.where(np.isfinite(X), X, np.nan), axis=0) if len(rows) else np.zeros(7)
    X = np.where(np.isfinite(X), X, np.nan_to_num(mean)[None, :])
    keep = np.ptp(X, axis=0) > 1e-9 * np.maximum(1.0, np.abs(X).max(axis=0)) if len(rows) else np.zeros(7, bool)
    X = X[:, keep]
    return (X - X.mean(axis=0)) / X.std(axis=0) if X.shape[1] else X


def _residual_model(z: np.ndarray, design: np.ndarray | None):
    """OLS of the scores on the design (with a constant); returns (fitted (n,), residuals (n,), dof)."""
    n = z.size
    X = np.ones((n, 1)) if design is None or design.size == 0 else np.column_stack([np.ones(n), design])
    beta, *_ = np.linalg.lstsq(X, z, rcond=None)
    fitted = X @ beta
    return fitted, z - fitted, n - int(np.linalg.matrix_rank(X))


def _score_of(sample: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Normal scores of ``values`` under the empirical distribution of ``sample`` (plotting
    positions (rank - 1/2) / n, linear between them, clipped to the outermost)."""
    n = sample.size
    order = np.sort(sample)
    levels = np.interp(values, order, (np.arange(1, n + 1) - 0.5) / n)
    return special.ndtri(levels)


def _mc_variance(phi: float, theta: float, thresholds: np.ndarray, rng: np.random.Generator) -> float:
    """Var of mean_i 1[u_i < c_i] for a unit-variance ARMA(1,1) series u (Monte Carlo)."""
    u = _simulate(phi, theta, thresholds.size, MC_DRAWS, rng)
    u /= math.sqrt(max(float(arma11_variance(phi, theta)), 1e-300))
    return float(np.var((u < thresholds[None, :]).mean(axis=1), ddof=1))


def arma11_variance(phi: float, theta: float) -> float:
    """Variance of the ARMA(1,1) with unit innovations."""
    return (1.0 + 2.0 * phi * theta + theta * theta) / (1.0 - phi * phi)


def long_run(margins, *, level: float = 0.95, seed: int = 0, design: np.ndarray | None = None) -> LongRun:
    """Model-based standard error and interval of P(stable) = mean(margins < 0).

    ``margins``: max Re (1/s) per application in procedure order; NaN entries (failed
    applications) are left out and their neighbours become adjacent. ``design`` (n, k):
    covariates of the applications that every repetition of the procedure would share
    (:func:`design_features`); their effect on the margins is part of the procedure, not
    of its sampling uncertainty, and is regressed out before the dependence is modelled.
    """
    x = np.asarray(margins, dtype=np.float64).ravel()
    keep = np.isfinite(x)
    x = x[keep]
    n = int(x.size)
    p = float(np.mean(x < 0.0)) if n else float("nan")
    if n < MIN_APPLICATIONS:
        return LongRun(p, float("nan"), float("nan"), float("nan"), level, n, float("nan"), (float("nan"),) * 2,
                       float("nan"), 1.0, False, f"fewer than {MIN_APPLICATIONS} usable applications")
    D = None if design is None else np.asarray(design, dtype=np.float64)[keep]
    scale = float(np.median(np.abs(x)))
    y = np.arcsinh(x / scale) if scale > 0 else x       # monotone, keeps the sign: tames the tails
    fitted, resid, _ = _residual_model(y, D)
    u = normal_scores(resid)
    (phi,), (theta,) = whittle_arma11(u[None, :])
    rho = arma11_acf(phi, theta, n)
    thresholds = _score_of(resid, -fitted)               # stable <=> resid < -fitted <=> u < threshold
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x10A6]))
    var = _mc_variance(phi, theta, thresholds, rng)
    # the fit underestimates persistence in a short series: correct the variance it implies by the
    # mean ratio observed when the same fit is applied to series simulated from the fitted model
    q = min(max(p, 0.5 / n), 1.0 - 0.5 / n)
    sims = _simulate(phi, theta, n, BIAS_DRAWS, rng)
    if D is not None and D.size:
        X = np.column_stack([np.ones(n), D])
        sims = sims - (sims @ np.linalg.pinv(X).T) @ X.T
    phis, thetas = whittle_arma11(sims)
    model_var = float(_variance(rho[None, :], q)[0])
    refits = _variance(arma11_acf(phis, thetas, n), q)
    refit = float(np.mean(refits))
    factor = max(model_var / refit, 1.0) if refit > 0 else 1.0
    roots = np.sqrt(np.maximum(refits, 0.0))
    spread = float(np.std(roots) / np.mean(roots)) if np.mean(roots) > 0 else float("inf")
    var = min(var * factor, q * (1.0 - q))
    n_eff = float(q * (1.0 - q) / var) if var > 0 else float(n)
    std = math.sqrt(var) if 0.0 < p < 1.0 else 0.0
    lo, hi = wilson(p, n_eff, level)
    memory = -1.0 / math.log(phi) if 0.0 < phi < 1.0 else 0.0
    return LongRun(p, std, lo, hi, level, n, n_eff, (float(phi), float(theta)), memory, factor,
                   se_spread=spread, determined=bool(spread <= MAX_SE_SPREAD))
