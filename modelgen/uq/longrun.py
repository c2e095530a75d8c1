"""Variance of P(stable) from a fitted model of the sequence of stability margins.

P(stable) is the mean of the indicators ``s_i = 1[m_i < 0]`` of the per-application
stability margins ``m_i`` (max Re, 1/s) in procedure order. With serial dependence its
variance over repetitions of the procedure is the *finite-n* variance of a mean::

    Var(P) = (1/n) [ g(0) + 2 sum_{k=1}^{n-1} (1 - k/n) g(k) ],   g(k) = Cov(s_i, s_{i+k}),

not the asymptotic long-run variance (spectral density at 0), which overstates it when the
memory is comparable to the record. A resampling method (block bootstrap) sees the sum only
up to its block length; here the dependence is *modelled*:

1. **Design.** The margins, monotonically compressed by ``asinh(m / median|m|)`` (keeps the
   sign), are regressed on covariates every repetition of the procedure shares
   (:func:`design_features`: the rig's set loads and speeds, and the heat the schedule has
   put into the disc); that part of the margins is the procedure, not its sampling
   uncertainty. Each application is stable when the normal score ``u_i`` of its residual is
   below its own threshold ``c_i`` (the score of minus its fitted value).
2. **Two time scales plus scatter.** ``u = X b + a + l + w``: a short AR(1) ``a`` (memory
   0.3 ... 15 applications), a long AR(1) ``l`` (memory 24 applications ... ``MAX_MEMORY``
   times the record), independent scatter ``w``; memory ``tau`` means lag-1 coefficient
   ``exp(-1/tau)``, shares of the variance on a grid of 0.1. A single AR(1) fitted to all
   frequencies follows the short scale and misses the slow one, which dominates the variance
   of a mean.
3. **Restricted likelihood** (REML) of every grid model by the Kalman filter, the design's
   regression coefficients integrated out (so the low frequencies the regression absorbs
   count against the memory), the scale profiled. REML has a smaller downward small-sample
   bias of the persistence than least-squares or Whittle fits (Cheang & Reinsel 2000).
4. **Integration over the memory.** The grid models are weighted by likelihood x prior
   (uniform in each lag-1 coefficient and on the simplex of shares, with prior probability
   ``NO_LONG_MEMORY`` that there is no long component at all): the posterior of the memory,
   which a short record leaves wide. Each model's ``Var(P)`` is the finite-n sum above with
   the Gaussian-copula indicator covariance ``g(k) = Phi2(c, c; rho_k) - P^2``
   (:func:`indicator_autocovariance`), corrected for the applications' own thresholds by
   the ratio a Monte Carlo of the most likely model shows (own thresholds / one common
   threshold). The reported variance is the posterior ``SUMMARY_QUANTILE`` quantile of
   ``Var(P)`` (above the median: the memory the record can barely see sits in the upper
   tail, and the most likely model understates it).
5. **t interval.** The standard error rests on the few effective memories the record holds,
   so it is itself uncertain: the interval is ``P +- t_nu s.e.``, clipped to [0, 1], with
   ``nu = 2 / Var(log Var(P))`` over the posterior (:func:`variance_dof`; a variance
   estimated with ``nu`` degrees of freedom has ``Var(log s^2) ~= 2 / nu``): about 3 where
   the memory is long (t quantile 3.0-3.3), 11 or more where the applications are nearly
   independent (2.0-2.2).
6. **Not determined.** When the posterior of the standard error spans more than a factor
   ``MAX_SE_BAND`` between its 10 % and 90 % quantiles, the sequence does not determine its
   own memory: ``determined`` is False, the reported variance is the posterior's
   ``UPPER_QUANTILE`` quantile (not a narrow interval the data cannot back) and the summary
   says so.

The tuned constants (``NO_LONG_MEMORY``, ``SUMMARY_QUANTILE``, ``MAX_SE_BAND``) were chosen
on seeds 0-19 of ``benchmarks/bench_sampling.py`` and are reported on seeds 100-119 and
1000-1099; the t interval has no constant of its own. Judged against the generators'
expected P(stable) (the mean of seeds 1000-1099), the 80 headline intervals of seeds 0-19
held it 77 times with the t interval and 72 times with the normal one. Why the default
generator's interval stays conservative while the others are calibrated (``bench_sampling.py
--diagnose``, docs/study.md): one record of 461 applications cannot tell a memory of 33
applications from one of 90 (the likelihood ratio between the two generators' pooled models
sides with the wrong one in 31 % of records), so no single summary of its posterior fits both.
Seeded (the Monte Carlo of the threshold correction): identical numbers for one seed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from functools import lru_cache

import numpy as np



class _Special:
    """``scipy.special``, imported when first used: its array-API layer costs a process
    0.2-0.4 s to import, which a study's start-up need not wait for (the study imports it
    in the background while its workers fit, :func:`import_special_soon`)."""

    def __getattr__(self, name):
        from scipy import special as module

        return getattr(module, name)


special = _Special()


def import_special_soon() -> None:
    """Import ``scipy.special`` in a background thread now (this process has a CPU to spare:
    its worker processes are fitting)."""
    import importlib
    import threading

    threading.Thread(target=importlib.import_module, args=("scipy.special",), daemon=True,
                     name="import scipy.special").start()


#: fewer usable applications than this: no model is fitted
MIN_APPLICATIONS = 20
#: Monte Carlo series of the heterogeneous-threshold correction
MC_DRAWS = 2000
#: memory grid (applications) of the short and the long AR(1) component; the long one runs to
#: MAX_MEMORY x the number of applications
SHORT_MEMORY = tuple(np.geomspace(0.3, 15.0, 6))
LONG_MEMORY_MIN, LONG_MEMORY_POINTS = 24.0, 8
MAX_MEMORY = 0.5
#: grid step of the variance shares of the two components and the scatter
SHARE_STEP = 0.1
#: prior probability that there is no long component (the rest spread uniformly in its lag-1
#: coefficient and over the shares); without it the many slightly-worse long-memory models
#: outweigh "no long memory" whenever the record cannot exclude them
NO_LONG_MEMORY = 0.7
#: the posterior quantile of Var(P) that is reported
SUMMARY_QUANTILE = 0.75
#: posterior 90 % / 10 % quantile of the standard error above this: the memory is not determined,
#: and the reported variance is the posterior's UPPER_QUANTILE quantile
MAX_SE_BAND = 4.0
UPPER_QUANTILE = 0.9
# NO_LONG_MEMORY, SUMMARY_QUANTILE and MAX_SE_BAND were chosen on seeds 0-19 of benchmarks/bench_sampling.py
#: cooling time constants (s) of the heat the schedule has put into the disc (design covariates)
COOLING_TIMES = (150.0, 600.0, 2400.0)


@dataclass(frozen=True)
class LongRun:
    """Model-based sampling uncertainty of one P(stable).

    ``estimate``: P(stable) of the usable applications; ``std``: its standard error (the
    posterior ``SUMMARY_QUANTILE`` quantile of the variance, ``UPPER_QUANTILE`` when not
    determined); ``lo``/``hi``: ``estimate +- t_dof std`` clipped to [0, 1]; ``dof``: the
    degrees of freedom of that standard error (:func:`variance_dof`); ``n``: usable
    applications; ``n_eff``: effective independent applications ``P(1-P)/std^2``;
    ``memory``: posterior median memory (applications) of the long component, weighted by
    its share (0 when the posterior puts no weight on one); ``components``: the most likely
    model ``{"short": [tau, share], "long": [tau, share], "scatter": share}``; ``se_band``:
    10 % and 90 % posterior quantiles of the standard error; ``determined``: their ratio <=
    ``MAX_SE_BAND``; ``threshold_factor``: the own-threshold variance correction;
    ``available``: False with ``reason`` when no model could be fitted.
    """

    estimate: float
    std: float
    lo: float
    hi: float
    level: float
    n: int
    n_eff: float
    memory: float
    components: dict = field(default_factory=dict)
    se_band: tuple = (float("nan"), float("nan"))
    threshold_factor: float = 1.0
    available: bool = True
    reason: str = ""
    determined: bool = False
    dof: float = float("inf")

    @property
    def se_spread(self) -> float:
        """Ratio of the 90 % to the 10 % posterior quantile of the standard error."""
        lo, hi = self.se_band
        return float(hi / lo) if lo > 0 else float("inf")

    def as_dict(self) -> dict:
        d = asdict(self)
        d["se_band"] = list(self.se_band)
        d["se_spread"] = self.se_spread
        d["method"] = ("short + long AR(1) + scatter of the normal scores of the design residuals of the stability "
                       "margins (restricted likelihood, posterior over the memory); finite-n Gaussian-copula "
                       "variance of the mean indicator, posterior quantile; t interval with the degrees of freedom of "
                       "the posterior of the variance")
        return d


def normal_scores(x: np.ndarray) -> np.ndarray:
    """``Phi^-1((rank - 1/2) / n)`` of a 1-D series (average ranks for ties)."""
    r = average_ranks(x)
    return special.ndtri((r - 0.5) / x.size)


def average_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n of a 1-D series, ties given their average rank; all NaN when one value is
    NaN. The same numbers as ``scipy.stats.rankdata`` (half-integers, exact in floating point),
    without importing scipy.stats (0.3-0.5 s of a study's start-up for this one function)."""
    x = np.asarray(x, dtype=np.float64).ravel()
    if np.isnan(x).any():
        return np.full(x.size, np.nan)
    order = np.argsort(x, kind="stable")
    ordered = x[order]
    first = np.r_[True, ordered[1:] != ordered[:-1]]   # the first of each run of equal values
    run = np.cumsum(first) - 1
    starts = np.flatnonzero(first)
    ends = np.r_[starts[1:], x.size]                  # one past the last of each run
    ranks = np.empty(x.size)
    ranks[order] = 0.5 * (starts + ends + 1)[run]
    return ranks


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


_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(8)


@lru_cache(maxsize=32)
def _covariance_table(p: float) -> tuple[np.ndarray, np.ndarray]:
    c = special.ndtri(p)
    edges = np.linspace(-np.pi / 2.0, np.pi / 2.0, 2049)
    mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * np.diff(edges)
    s = mid[:, None] + half[:, None] * _NODES[None, :]
    panels = half * (np.exp(-c * c / (1.0 + np.sin(s))) @ _WEIGHTS) / (2.0 * np.pi)
    table = np.concatenate([[0.0], np.cumsum(panels)])
    return edges, table - np.interp(0.0, edges, table)


def mean_indicator_variance(rho: np.ndarray, p: float) -> np.ndarray:
    """Finite-n variance of the mean of n indicators ``1[z < Phi^-1(p)]`` of stationary normal
    series with autocorrelations ``rho`` (..., n); returns (...)."""
    n = rho.shape[-1]
    g = indicator_autocovariance(rho, p)
    k = np.arange(1, n)
    return (g[..., 0] + 2.0 * np.sum((1.0 - k / n) * g[..., 1:], axis=-1)) / n


def two_scale_acf(tau_short, share_short, tau_long, share_long, n: int) -> np.ndarray:
    """Autocorrelation rho(0..n-1) of short AR(1) + long AR(1) + scatter (shapes broadcast; (..., n))."""
    k = np.arange(n)
    out = 0.0
    for tau, share in ((tau_short, share_short), (tau_long, share_long)):
        phi = np.exp(-1.0 / np.asarray(tau, dtype=np.float64))
        distinct, which = np.unique(phi, return_inverse=True)    # a grid has few memories
        power = (distinct[:, None] ** k)[which.reshape(phi.shape)]
        out = out + np.asarray(share, dtype=np.float64)[..., None] * power
    out = np.broadcast_to(out, np.broadcast(out, k).shape).copy()
    out[..., 0] = 1.0
    return out


#: time steps of the Kalman filter's whitened innovations collected before they are added to the
#: cross-product matrices by one batched matrix product
FILTER_BLOCK = 16


def reml_loglik(u: np.ndarray, X: np.ndarray, tau_short, share_short, tau_long, share_long):
    """Restricted log-likelihood (up to a constant) of ``u = X b + a + l + w`` for a vector of models.

    ``a``, ``l``: independent stationary AR(1) with memory ``tau_*`` (lag-1 coefficient
    ``exp(-1/tau)``) and variance ``share_* s2``; ``w``: white noise of variance
    ``(1 - share_short - share_long) s2``; ``b`` integrated out (REML), ``s2`` profiled. One
    Kalman filter over all models and all columns of ``[u, X]`` at once. Returns
    ``(loglik (G,), s2 (G,))``.

    The filter's state updates run in place on preallocated (G, m) arrays, and the whitened
    innovations of ``FILTER_BLOCK`` steps are added to the cross products ``C = V' V`` by one
    batched matrix product instead of an outer product per step: the same arithmetic as
    :func:`reml_loglik_reference` except the order of the sums in ``C`` (on the default study
    the log-likelihoods agree to 2.2e-13 relative, 1.4e-11 absolute). A component of zero share
    is absent whatever its memory, so models that differ only in the memory of an absent
    component (a quarter of the default grid) are filtered once (the same numbers).
    """
    unique, inverse = distinct_models(tau_short, share_short, tau_long, share_long)
    loglik, s2 = _reml_filter(np.asarray(u, dtype=np.float64), X, *unique.T)
    return loglik[inverse], s2[inverse]


def distinct_models(tau_short, share_short, tau_long, share_long) -> tuple[np.ndarray, np.ndarray]:
    """The distinct models (D, 4) among the given ones and the index (G,) of each in them: the
    memory of a component of zero share is irrelevant (set to 1)."""
    models = np.column_stack(np.broadcast_arrays(*(np.asarray(a, dtype=np.float64).ravel() for a in
                                                   (tau_short, share_short, tau_long, share_long))))
    models[models[:, 1] == 0.0, 0] = 1.0
    models[models[:, 3] == 0.0, 2] = 1.0
    unique, inverse = np.unique(models, axis=0, return_inverse=True)
    return unique, inverse.ravel()


def _state_space(tau_short, share_short, tau_long, share_long):
    """The filter's constants per model: lag-1 coefficients, shares, white share and the AR
    innovations' variances ``(phi1, phi2, s1, s2, r, q1, q2)``, each (G,)."""
    phi1, phi2 = np.exp(-1.0 / np.asarray(tau_short, float)), np.exp(-1.0 / np.asarray(tau_long, float))
    s1, s2 = np.asarray(share_short, float), np.asarray(share_long, float)
    r = np.maximum(1.0 - s1 - s2, 0.0)
    return phi1, phi2, s1, s2, r, s1 * (1.0 - phi1 ** 2), s2 * (1.0 - phi2 ** 2)


def _restricted(C: np.ndarray, logdet: np.ndarray, n: int):
    """``(loglik (G,), s2 (G,))`` from the whitened cross products ``C`` (G, m, m) of ``[u, X]``
    and the innovations' log-determinant: the design integrated out, the scale profiled."""
    cyy, cyx, cxx = C[:, 0, 0], C[:, 0, 1:], C[:, 1:, 1:]
    rss = cyy - np.einsum("gi,gi->g", cyx, np.linalg.solve(cxx, cyx[:, :, None])[:, :, 0])
    k = C.shape[1] - 1
    _, logdet_x = np.linalg.slogdet(cxx)
    return -0.5 * (logdet + logdet_x + (n - k) * np.log(rss / (n - k))), rss / (n - k)


@lru_cache(maxsize=1)
def _filter_kernel():
    """The compiled steps of :func:`_reml_filter` (``csrc/mg_reml.c``), or None without a C compiler."""
    import ctypes

    from ..codegen.build import project_kernels

    fns = project_kernels("mg_reml", {"mg_reml_steps": [ctypes.c_long] * 5 + [ctypes.c_void_p] * 7})
    return fns.get("mg_reml_steps")


def _reml_filter(u: np.ndarray, X: np.ndarray, tau_short, share_short, tau_long, share_long,
                 compiled: bool = True):
    """:func:`reml_loglik` for the given models (no deduplication): the filter's steps by the
    compiled kernel (``csrc/mg_reml.c``, the same operations in the same order: the same
    numbers; the statistics stage's largest cost, 0.15 of its 0.23 s per model in NumPy), a
    block of :data:`FILTER_BLOCK` steps per call, the cross products by the same batched
    matrix products; without a C compiler (or ``compiled=False``) in NumPy."""
    kernel = _filter_kernel() if compiled else None
    if kernel is not None:
        return _reml_filter_compiled(kernel, u, X, tau_short, share_short, tau_long, share_long)
    n = u.size
    Y = np.column_stack([u, X])
    m = Y.shape[1]
    phi1, phi2, s1, s2, r, q1, q2 = _state_space(tau_short, share_short, tau_long, share_long)
    G = phi1.size
    P11, P22, P12 = s1.copy(), s2.copy(), np.zeros(G)
    a1, a2 = np.zeros((G, m)), np.zeros((G, m))
    v, tmp = np.empty((G, m)), np.empty((G, m))
    p1, p2 = phi1[:, None], phi2[:, None]
    block = max(1, min(FILTER_BLOCK, n))
    V = np.empty((G, block, m))
    C, product = np.zeros((G, m, m)), np.empty((G, m, m))
    f11, f22, f12 = phi1 ** 2, phi2 ** 2, phi1 * phi2
    logdet = np.zeros(G)
    j = 0
    for t in range(n):
        np.subtract(Y[t][None, :], a1, out=v)
        v -= a2
        F = P11 + P22 + 2.0 * P12 + r
        logdet += np.log(F)
        np.divide(v, np.sqrt(F)[:, None], out=V[:, j, :])
        j += 1
        if j == block or t == n - 1:
            W = V[:, :j, :]
            C += np.matmul(W.transpose(0, 2, 1), W, out=product)
            j = 0
        k1, k2 = (P11 + P12) / F, (P12 + P22) / F
        np.multiply(k1[:, None], v, out=tmp)
        a1 += tmp
        a1 *= p1
        np.multiply(k2[:, None], v, out=tmp)
        a2 += tmp
        a2 *= p2
        u11, u22, u12 = P11 - k1 * k1 * F, P22 - k2 * k2 * F, P12 - k1 * k2 * F
        P11, P22, P12 = f11 * u11 + q1, f22 * u22 + q2, f12 * u12
    return _restricted(C, logdet, n)


def _reml_filter_compiled(kernel, u, X, tau_short, share_short, tau_long, share_long):
    """:func:`_reml_filter`'s steps by ``mg_reml_steps``, :data:`FILTER_BLOCK` at a time."""
    n = u.size
    Y = np.ascontiguousarray(np.column_stack([u, X]), dtype=np.float64)
    m = Y.shape[1]
    phi1, phi2, s1, s2, r, q1, q2 = _state_space(tau_short, share_short, tau_long, share_long)
    G = phi1.size
    zero = np.zeros(G)
    c = np.ascontiguousarray(np.stack([phi1, phi2, r, q1, q2, phi1 ** 2, phi2 ** 2, phi1 * phi2, zero, zero]),
                             dtype=np.float64)
    P = np.ascontiguousarray(np.stack([s1, s2, zero]), dtype=np.float64)
    a1, a2 = np.zeros((G, m)), np.zeros((G, m))
    block = max(1, min(FILTER_BLOCK, n))
    V = np.empty((G, block, m))
    F = np.empty((block, G))
    C, product = np.zeros((G, m, m)), np.empty((G, m, m))
    logdet = np.zeros(G)
    for t0 in range(0, n, block):
        steps = min(block, n - t0)
        kernel(G, m, t0, steps, block, Y.ctypes.data, c.ctypes.data, P.ctypes.data, a1.ctypes.data,
               a2.ctypes.data, V.ctypes.data, F.ctypes.data)
        for row in np.log(F[:steps]):
            logdet += row
        W = V[:, :steps, :]
        C += np.matmul(W.transpose(0, 2, 1), W, out=product)
    return _restricted(C, logdet, n)


def reml_loglik_reference(u: np.ndarray, X: np.ndarray, tau_short, share_short, tau_long, share_long):
    """The previous :func:`reml_loglik`, kept as the reference it is tested against: the same filter
    with one (G, m, m) outer product per step (about 1.5 s and 1.2 GB of temporaries on the default
    study). Restricted log-likelihood (up to a constant) of ``u = X b + a + l + w`` for a vector of models.

    ``a``, ``l``: independent stationary AR(1) with memory ``tau_*`` (lag-1 coefficient
    ``exp(-1/tau)``) and variance ``share_* s2``; ``w``: white noise of variance
    ``(1 - share_short - share_long) s2``; ``b`` integrated out (REML), ``s2`` profiled. One
    Kalman filter over all models and all columns of ``[u, X]`` at once. Returns
    ``(loglik (G,), s2 (G,))``.
    """
    u = np.asarray(u, dtype=np.float64)
    n = u.size
    Y = np.column_stack([u, X])
    m = Y.shape[1]
    phi1, phi2, s1, s2, r, q1, q2 = _state_space(tau_short, share_short, tau_long, share_long)
    G = phi1.size
    P11, P22, P12 = s1.copy(), s2.copy(), np.zeros(G)
    a1, a2 = np.zeros((G, m)), np.zeros((G, m))
    C = np.zeros((G, m, m))
    logdet = np.zeros(G)
    for t in range(n):
        v = Y[t][None, :] - a1 - a2
        F = P11 + P22 + 2.0 * P12 + r
        logdet += np.log(F)
        vs = v / np.sqrt(F)[:, None]
        C += vs[:, :, None] * vs[:, None, :]
        k1, k2 = (P11 + P12) / F, (P12 + P22) / F
        a1 = phi1[:, None] * (a1 + k1[:, None] * v)
        a2 = phi2[:, None] * (a2 + k2[:, None] * v)
        u11, u22, u12 = P11 - k1 * k1 * F, P22 - k2 * k2 * F, P12 - k1 * k2 * F
        P11, P22, P12 = phi1 ** 2 * u11 + q1, phi2 ** 2 * u22 + q2, phi1 * phi2 * u12
    return _restricted(C, logdet, n)


def model_grid(n: int) -> np.ndarray:
    """The grid of models (G, 4): tau_short, share_short, tau_long, share_long."""
    long_taus = np.geomspace(LONG_MEMORY_MIN, max(LONG_MEMORY_MIN * 1.5, MAX_MEMORY * n), LONG_MEMORY_POINTS)
    steps = int(round(1.0 / SHARE_STEP))
    rows = [(a, i * SHARE_STEP, b, j * SHARE_STEP) for a in SHORT_MEMORY for b in long_taus
            for i in range(steps + 1) for j in range(steps + 1 - i)]
    g = np.array(rows)
    g[:, 1] = np.minimum(g[:, 1], 1.0 - 1e-6)
    g[:, 3] = np.minimum(g[:, 3], 1.0 - 1e-6 - g[:, 1])
    return g


def model_prior(grid: np.ndarray) -> np.ndarray:
    """Prior weight of each grid model (G,): uniform in the lag-1 coefficients (the memory grid is
    geometric, so ``d phi = phi / tau d log tau``) and over the shares, with prior probability
    ``NO_LONG_MEMORY`` that the long component is absent."""
    ts, _, tl, sl = grid.T
    w = np.exp(-1.0 / ts) / ts * np.exp(-1.0 / tl) / tl
    none = sl < 1e-9
    w = np.where(none, NO_LONG_MEMORY * w / w[none].sum(), (1.0 - NO_LONG_MEMORY) * w / w[~none].sum())
    return w / w.sum()


def _simulate(tau_short, share_short, tau_long, share_long, n, draws, rng) -> np.ndarray:
    """``draws`` unit-variance series of one two-scale model."""
    out = math.sqrt(max(1.0 - share_short - share_long, 0.0)) * rng.standard_normal((draws, n))
    for tau, share in ((tau_short, share_short), (tau_long, share_long)):
        if share <= 0.0:
            continue
        phi = math.exp(-1.0 / tau)
        e = rng.standard_normal((draws, n))
        e[:, 1:] *= math.sqrt(1.0 - phi * phi)
        a = e.T.copy()                                  # (n, draws): each step one contiguous row
        for t in range(1, n):
            a[t] += phi * a[t - 1]                      # a_t = phi a_(t-1) + e_t
        out += math.sqrt(share) * a.T
    return out


def design_features(normal_force: list, velocity: list, time: list | None = None) -> np.ndarray:
    """Design covariates (n, k) of the applications from their controlled inputs.

    ``normal_force``/``velocity``/``time``: per application the loaded-phase samples (N, m/s,
    s). The columns are what the rig was set to do, not how the friction answered: log mean
    normal force and speed, their squares and product, the relative change of the speed from
    the first to the last tenth (stop vs drag), the relative range of the normal force
    (pressure steps); with ``time``, also the log of the application's work ``int F |v| dt``
    and, per cooling time constant in ``COOLING_TIMES``, the log of the work of all earlier
    applications decayed by the time since each ended (the schedule's thermal history, which
    every repetition shares), with their products with the log force and speed and their
    squares (:func:`thermal_interactions`). Non-finite entries become the column mean;
    constant columns are dropped; columns are standardised.
    """
    rows, work, t0, t1 = [], [], [], []
    for i, (f, v) in enumerate(zip(normal_force, velocity)):
        f = np.asarray(f, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        if time is not None:
            t = np.asarray(time[i], dtype=np.float64)
            ok = np.isfinite(f) & np.isfinite(v) & np.isfinite(t)
            dt = float(np.median(np.diff(t[ok]))) if ok.sum() > 1 else float("nan")
            work.append(float(np.sum(np.abs(f[ok] * v[ok]))) * dt if ok.any() else float("nan"))
            t0.append(float(t[ok][0]) if ok.any() else float("nan"))
            t1.append(float(t[ok][-1]) if ok.any() else float("nan"))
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
    if time is not None and len(rows):
        X = np.column_stack([X, _thermal_history(np.array(work), np.array(t0), np.array(t1))])
    width = X.shape[1]
    mean = np.nanmean(np.where(np.isfinite(X), X, np.nan), axis=0) if len(rows) else np.zeros(width)
    X = np.where(np.isfinite(X), X, np.nan_to_num(mean)[None, :])
    keep = (np.ptp(X, axis=0) > 1e-9 * np.maximum(1.0, np.abs(X).max(axis=0)) if len(rows)
            else np.zeros(width, bool))
    X = X[:, keep]
    X = (X - X.mean(axis=0)) / X.std(axis=0) if X.shape[1] else X
    return thermal_interactions(X, [name for name, k in zip(DESIGN_COLUMNS, keep) if k])


#: names of the design columns before the interactions (the last four only with the times)
DESIGN_COLUMNS = ("log_force", "log_speed", "log_force^2", "log_speed^2", "log_force*log_speed", "speed_change",
                  "force_range", "log_work") + tuple(f"heat_{tc:g}s" for tc in COOLING_TIMES)


def thermal_interactions(X: np.ndarray, names: list) -> np.ndarray:
    """``X`` (standardised columns ``names``) with each carried-heat column's products with the log
    force and the log speed and its square appended (how the thermal state acts depends on the
    load), all columns standardised; ``X`` unchanged when it holds no heat column."""
    heat = [i for i, name in enumerate(names) if name.startswith("heat_")]
    if not heat:
        return X
    extra = []
    for other in ("log_force", "log_speed"):
        if other in names:
            extra += [X[:, i] * X[:, names.index(other)] for i in heat]
    extra += [X[:, i] ** 2 for i in heat]
    E = np.column_stack(extra)
    E = E[:, np.ptp(E, axis=0) > 1e-9]
    return np.column_stack([X, (E - E.mean(axis=0)) / E.std(axis=0)]) if E.shape[1] else X


def _thermal_history(work: np.ndarray, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """(n, 1 + len(COOLING_TIMES)): log work of each application and log(1 + carried heat / mean
    work) per cooling time (missing work or times count as none / as the previous gap)."""
    n = work.size
    w = np.where(np.isfinite(work) & (work > 0), work, np.nan)
    scale = float(np.nanmean(w)) if np.isfinite(w).any() else 1.0
    w = np.nan_to_num(w)
    gaps = np.r_[0.0, t0[1:] - t1[:-1]]
    gaps = np.where(np.isfinite(gaps) & (gaps >= 0), gaps, 0.0)
    cols = [np.log(np.where(w > 0, w, np.nan))]
    for tc in COOLING_TIMES:
        heat, h = np.zeros(n), 0.0
        for i in range(1, n):
            h = (h + w[i - 1]) * math.exp(-gaps[i] / tc)
            heat[i] = h
        cols.append(np.log1p(heat / scale))
    return np.column_stack(cols)


#: applications per design column at least: a short record keeps only the design's leading
#: columns (log force and speed first), so the residuals keep most of their degrees of freedom
APPLICATIONS_PER_DESIGN_COLUMN = 4


def _residual_model(z: np.ndarray, design: np.ndarray | None):
    """OLS of the scores on the design (with a constant; at most n / 4 of the design's leading
    columns); returns (fitted (n,), residuals (n,), X)."""
    n = z.size
    columns = n // APPLICATIONS_PER_DESIGN_COLUMN
    if design is not None and design.ndim == 2:
        design = design[:, :columns]
    X = np.ones((n, 1)) if design is None or design.size == 0 else np.column_stack([np.ones(n), design])
    beta, *_ = np.linalg.lstsq(X, z, rcond=None)
    fitted = X @ beta
    return fitted, z - fitted, X


def _full_rank(X: np.ndarray) -> np.ndarray:
    """The columns of X that are not linear combinations of earlier ones (pivot-free QR)."""
    r = np.abs(np.linalg.qr(X, mode="r").diagonal())
    keep = np.zeros(X.shape[1], dtype=bool)           # beyond the number of rows: dependent
    keep[:r.size] = r > 1e-9 * max(float(r.max()), 1e-300)
    return X[:, keep]


def _score_of(sample: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Normal scores of ``values`` under the empirical distribution of ``sample`` (plotting
    positions (rank - 1/2) / n, linear between them, clipped to the outermost)."""
    n = sample.size
    order = np.sort(sample)
    levels = np.interp(values, order, (np.arange(1, n + 1) - 0.5) / n)
    return special.ndtri(levels)


def _weighted_quantile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    order = np.argsort(values)
    cw = np.cumsum(weights[order])
    return float(values[order][min(int(np.searchsorted(cw, q * cw[-1])), values.size - 1)])


#: degrees of freedom of the t interval at least this (t quantile 12.7 at 95 %)
MIN_DOF = 1.0


def variance_dof(variance: np.ndarray, weight: np.ndarray) -> float:
    """Effective degrees of freedom of the variance of P the record determines: ``2 / Var(log V)``
    over the posterior (a variance estimated with ``nu`` degrees of freedom, ``nu s^2 / sigma^2 ~
    chi2_nu``, has ``Var(log s^2) ~= 2 / nu``), at least ``MIN_DOF``; infinite (the normal interval)
    when the posterior fixes the variance. The interval is ``P +- t_nu s.e.``: a standard error
    that rests on a few effective memories of the record is itself uncertain, and the normal
    quantile would treat it as known."""
    keep = (weight > 0) & (variance > 0)
    if not keep.any():
        return float("inf")
    w = weight[keep] / weight[keep].sum()
    lv = np.log(variance[keep])
    spread = float(np.dot(w, (lv - np.dot(w, lv)) ** 2))
    return max(2.0 / spread, MIN_DOF) if spread > 0 else float("inf")


#: models per batch of the finite-n variance (bounds its (batch, n) temporaries)
VARIANCE_BATCH = 256


def _grid_variance(ts, ss, tl, sl, n: int, q: float) -> np.ndarray:
    """``mean_indicator_variance(two_scale_acf(...), q)`` of every grid model (G,), computed once
    per distinct model and in batches of ``VARIANCE_BATCH`` rows (the same numbers)."""
    unique, inverse = distinct_models(ts, ss, tl, sl)
    out = np.empty(unique.shape[0])
    for start in range(0, unique.shape[0], VARIANCE_BATCH):
        rows = unique[start:start + VARIANCE_BATCH].T
        out[start:start + VARIANCE_BATCH] = mean_indicator_variance(two_scale_acf(*rows, n), q)
    return out[inverse]


def posterior(x: np.ndarray, D: np.ndarray | None, seed: int = 0) -> dict:
    """The posterior over the model grid of the finite margins ``x`` (n,) with design ``D``:
    ``grid`` (G, 4), ``weight`` (G,), ``variance`` (G,) of P(stable) under each model, ``q``
    (P clipped to [1/2n, 1 - 1/2n]), ``best`` (index of the most likely model),
    ``threshold_factor`` and ``loglik`` (G,), the restricted log-likelihood of each model (no
    prior; records of the same procedure can be pooled by adding theirs)."""
    inputs = _posterior_inputs(x, D)
    return _posterior_from(inputs, reml_loglik(inputs["u"], inputs["X"], *inputs["grid"].T)[0], seed)


def _posterior_inputs(x: np.ndarray, D: np.ndarray | None) -> dict:
    """:func:`posterior`'s steps before the restricted likelihoods: the compressed margins'
    design residuals, their normal scores ``u`` and thresholds (``scipy.special``), the
    design ``X`` of full rank and the model ``grid``."""
    n = x.size
    scale = float(np.median(np.abs(x)))
    y = np.arcsinh(x / scale) if scale > 0 else x       # monotone, keeps the sign: tames the tails
    fitted, resid, X = _residual_model(y, D)
    X = _full_rank(X)
    u = normal_scores(resid)
    thresholds = _score_of(resid, -fitted)               # stable <=> resid < -fitted <=> u < threshold
    return {"n": n, "p": float(np.mean(x < 0.0)), "u": u, "X": X, "thresholds": thresholds, "grid": model_grid(n)}


def _posterior_from(inputs: dict, loglik: np.ndarray, seed: int) -> dict:
    """:func:`posterior` from its inputs (:func:`_posterior_inputs`) and the grid models'
    restricted log-likelihoods ``loglik`` (G,)."""
    n, p, thresholds, grid = inputs["n"], inputs["p"], inputs["thresholds"], inputs["grid"]
    ts, ss, tl, sl = grid.T
    lw = loglik + np.log(model_prior(grid))
    w = np.exp(lw - lw.max())
    w /= w.sum()
    q = min(max(p, 0.5 / n), 1.0 - 0.5 / n)
    var_common = _grid_variance(ts, ss, tl, sl, n, q)
    best = int(np.argmax(lw))
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x10A6]))
    sims = _simulate(ts[best], ss[best], tl[best], sl[best], n, MC_DRAWS, rng)
    het = float(np.var((sims < thresholds[None, :]).mean(axis=1), ddof=1))
    common = float(np.var((sims < special.ndtri(q)).mean(axis=1), ddof=1))
    factor = het / common if common > 0 else 1.0
    V = np.minimum(var_common * factor, q * (1.0 - q))
    return {"grid": grid, "weight": w, "variance": V, "q": q, "best": best, "threshold_factor": factor,
            "loglik": loglik}


def reml_loglik_task(u: np.ndarray, X: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The restricted log-likelihoods (G,) of the ``grid`` models (:func:`reml_loglik`) as an
    executor task (a worker process): with one BLAS thread, as the study's own process runs
    it, so the numbers do not depend on where it ran. It needs NumPy and the compiled filter
    only, not ``scipy.special`` (0.25-0.3 s of a worker's CPU to import)."""
    from ..runtime.blas import blas_threads

    with blas_threads(1):
        return reml_loglik(u, X, *grid.T)[0]


class PendingLongRun:
    """A :func:`long_run` whose restricted likelihoods (the Kalman filter of every grid model,
    most of its cost) may run in a worker process meanwhile (:func:`long_run_soon`);
    :meth:`result` finishes it here."""

    def __init__(self, done: LongRun | None = None, inputs: dict | None = None, future=None,
                 level: float = 0.95, seed: int = 0):
        self.done, self.inputs, self.future, self.level, self.seed = done, inputs, future, level, seed

    def result(self) -> LongRun:
        """The :class:`LongRun` (the same numbers wherever the likelihoods ran; computed here
        where no worker took them or the worker failed)."""
        if self.done is None:
            loglik = None
            if self.future is not None:
                try:
                    loglik = self.future.result()
                except Exception:  # noqa: BLE001 - a lost worker: the likelihoods are computed here
                    loglik = None
            if loglik is None:
                inputs = self.inputs
                loglik = reml_loglik(inputs["u"], inputs["X"], *inputs["grid"].T)[0]
            self.done = _long_run_from(_posterior_from(self.inputs, loglik, self.seed), self.inputs, self.level)
        return self.done


def long_run(margins, *, level: float = 0.95, seed: int = 0, design: np.ndarray | None = None) -> LongRun:
    """Model-based standard error and interval of P(stable) = mean(margins < 0).

    ``margins``: max Re (1/s) per application in procedure order; NaN entries (failed
    applications) are left out and their neighbours become adjacent. ``design`` (n, k):
    covariates of the applications that every repetition of the procedure would share
    (:func:`design_features`); their effect on the margins is part of the procedure, not
    of its sampling uncertainty.
    """
    return long_run_soon(margins, level=level, seed=seed, design=design).result()


def long_run_soon(margins, *, level: float = 0.95, seed: int = 0, design: np.ndarray | None = None,
                  submit=None) -> PendingLongRun:
    """:func:`long_run` of the same arguments, its restricted likelihoods started by
    ``submit(fn)`` (:meth:`~modelgen.runtime.executor.Executor.submit`: a future, or None to
    compute them in :meth:`PendingLongRun.result`); the normal scores and everything after
    the likelihoods are computed in this process, so a worker needs no ``scipy.special``."""
    x = np.asarray(margins, dtype=np.float64).ravel()
    keep = np.isfinite(x)
    x = x[keep]
    n = int(x.size)
    if n < MIN_APPLICATIONS:
        p = float(np.mean(x < 0.0)) if n else float("nan")
        nan = float("nan")
        return PendingLongRun(LongRun(p, nan, nan, nan, level, n, nan, nan, available=False,
                                      reason=f"fewer than {MIN_APPLICATIONS} usable applications"))
    inputs = _posterior_inputs(x, None if design is None else np.asarray(design, dtype=np.float64)[keep])
    future = None
    if submit is not None:
        from functools import partial

        future = submit(partial(reml_loglik_task, inputs["u"], inputs["X"], inputs["grid"]))
    return PendingLongRun(None, inputs, future, level, seed)


def _long_run_from(post: dict, inputs: dict, level: float) -> LongRun:
    """The :class:`LongRun` of a record's posterior over the model grid (:func:`posterior`)."""
    p, n = inputs["p"], inputs["n"]
    V, w, q = post["variance"], post["weight"], post["q"]
    ts, ss, tl, sl = post["grid"].T
    best, factor = post["best"], post["threshold_factor"]
    band = (math.sqrt(_weighted_quantile(V, w, 0.1)), math.sqrt(_weighted_quantile(V, w, 0.9)))
    determined = bool(band[0] > 0 and band[1] / band[0] <= MAX_SE_BAND)
    var = _weighted_quantile(V, w, SUMMARY_QUANTILE if determined else UPPER_QUANTILE)
    std = math.sqrt(var) if 0.0 < p < 1.0 else 0.0
    dof = variance_dof(V, w)
    half = float(special.stdtrit(dof, 0.5 + level / 2.0)) * math.sqrt(var)
    lo, hi = max(0.0, p - half), min(1.0, p + half)
    n_eff = float(q * (1.0 - q) / var) if var > 0 else float(n)
    share = w * sl
    memory = _weighted_quantile(tl, share, 0.5) if share.sum() > 0 else 0.0
    comps = {"short": [float(ts[best]) if ss[best] > 0 else 0.0, float(ss[best])],
             "long": [float(tl[best]) if sl[best] > 0 else 0.0, float(sl[best])],
             "scatter": float(max(0.0, 1.0 - ss[best] - sl[best]))}
    return LongRun(p, std, lo, hi, level, n, n_eff, float(memory), comps, band, factor, determined=determined,
                   dof=dof)
