"""Identification uncertainty of the friction-law parameters propagated to max Re.

Every application's identified parameters are estimates with a covariance (the
regression's delta-method covariance today, the Gauss-Newton covariance of an
output-error fit later). That scatter is a third uncertainty, beside the aleatory spread
over applications and the model-error band: the same data, identified again with other
noise, would give other parameters. This module turns per-application means ``(n, p)``
and covariances ``(n, p, p)`` into an uncertainty on max Re per application, two ways:

* **linearised** (:func:`linearised`): central finite-difference gradient ``g`` of max Re
  with respect to the parameters (relative step 1e-5) and ``sd = sqrt(g^T C g)``;
  one batched evaluator call of ``n * 2p`` sets;
* **sampled** (:func:`sampled`): ``n_draws`` (default 200) seeded draws per application
  from the normal law ``N(mean, C)`` (or log-normal for parameters flagged positive:
  ``log(p) ~ N(log m, C / (m m^T))``, the same covariance to first order, never a
  negative rate), all ``n * n_draws`` sets in one batched call; the standard deviation,
  the central ``level`` quantiles of max Re, the probability that the application is
  stable under its own parameter uncertainty, and the count of draws without a valid
  equilibrium (NaN, left out and counted). 200 draws give a quantile at 2.5 % to about
  +-1 % in probability and a standard deviation to +-5 %.

The parameters go in the estimator's units; ``max_real`` is the caller's composition of
the unit transformation and the evaluator (``params (N, p) -> max Re (N,)``), e.g. for a
law identified in tribometer units::

    max_real = lambda P: ev.max_real(scaling.to_model_units(dict(zip(names, P.T)), s, law))

**Reporting rule** (:func:`summarise`). Beside the model-error band, per friction model:
the median and mean sampled standard deviation of max Re; P(stable) under identification
uncertainty alone, as the expected fraction of stable draws (``expected``) and the
interval from per-application ``level`` intervals of max Re (``lo``: applications whose
upper quantile is below 0, ``hi``: those whose lower quantile is); and how far the linear
and the sampled standard deviations agree (where they differ by more than 30 % the
linearisation does not hold and only the sampled numbers mean something).

**Combining with the model-error band** (:func:`combine_with_band`). The band is an
epistemic interval (a possibility distribution, no probabilities inside), the
identification uncertainty a statistical one. They combine soundly as intervals, not in
quadrature: at every alpha-level the cut's min and max of max Re are extended by the
application's identification interval (lower quantile offset below, upper above), so
the combined cut holds max Re with at least the per-application ``level`` whenever the
band holds the truth. It assumes that the identification interval measured at the fitted
law applies across the band (checked by the linear/sampled agreement, and it is the
same linearisation the band's refits use); it is **not** sound where an application's
parameters are not identifiable (no covariance: left out and counted), where the
linearisation fails, or when read as a probability of the combined result. It is
conservative (wider than needed) where the covariance already contains the model error:
the regression covariance is inflated by the residuals' correlation time, and those
residuals are partly the law's bias the band already covers.

Integration hook (what the study calls per model whose fits carry a covariance; ``mean``
and ``cov`` in application order, NaN rows for applications without one)::

    sd_lin, _, nominal = linearised(max_real, mean, cov)
    result = sampled(max_real, mean, cov, seed=streams.seed_words(options.seed, 0x1D, model),
                     log_mask=np.all(mean > 0, axis=0))
    summary["identification"] = summarise(nominal, sd_lin, result, grid, band_lower, band_upper)

with ``band_lower``/``band_upper`` (m, n) the per-level envelopes of max Re over the band
(:meth:`.fuzzy.Grid.envelope`, or the refined ones of :func:`.extremes.refine_extremes`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import fuzzy

DEFAULT_DRAWS = 200
_REL_STEP = 1e-5


def _usable(mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Applications (n,) with finite parameters and a finite covariance."""
    return np.all(np.isfinite(mean), axis=1) & np.all(np.isfinite(cov), axis=(1, 2))


def _check(mean, cov) -> tuple[np.ndarray, np.ndarray]:
    mean = np.atleast_2d(np.asarray(mean, dtype=np.float64))
    cov = np.asarray(cov, dtype=np.float64)
    n, p = mean.shape
    if cov.shape != (n, p, p):
        raise ValueError(f"covariances must have shape {(n, p, p)}, got {cov.shape}")
    return mean, cov


def _evaluate(max_real, P: np.ndarray) -> np.ndarray:
    out = np.asarray(max_real(P), dtype=np.float64).reshape(P.shape[0]) if P.shape[0] else np.empty(0)
    return out


def linearised(max_real, mean, cov) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Delta-method standard deviation of max Re per application.

    ``mean`` (n, p), ``cov`` (n, p, p) in the estimator's units; ``max_real`` maps
    parameters (N, p) -> max Re (N,) in 1/s. Returns ``(sd (n,) 1/s, gradient (n, p) in
    1/s per parameter unit, nominal max Re (n,))``; NaN rows where the application has no
    covariance or a stencil point has no valid equilibrium.
    """
    mean, cov = _check(mean, cov)
    n, p = mean.shape
    ok = _usable(mean, cov)
    h = _REL_STEP * np.maximum(np.abs(mean), 1e-12)                       # (n, p)
    stencil = np.repeat(mean[:, None, :], 1 + 2 * p, axis=1)              # (n, 1 + 2p, p)
    for j in range(p):
        stencil[:, 1 + 2 * j, j] += h[:, j]
        stencil[:, 2 + 2 * j, j] -= h[:, j]
    vals = np.full((n, 1 + 2 * p), np.nan)
    if ok.any():
        vals[ok] = _evaluate(max_real, stencil[ok].reshape(-1, p)).reshape(-1, 1 + 2 * p)
    grad = (vals[:, 1::2] - vals[:, 2::2]) / (2.0 * h)
    with np.errstate(invalid="ignore"):
        var = np.einsum("ki,kij,kj->k", grad, np.where(ok[:, None, None], cov, 0.0), grad)
    sd = np.sqrt(np.maximum(var, 0.0))
    sd[~ok] = np.nan
    return sd, grad, vals[:, 0]


@dataclass
class Sampled:
    """Sampled identification uncertainty per application (arrays (n,), max Re in 1/s).

    ``sd``: standard deviation of max Re over the valid draws; ``lo``/``hi``: the central
    ``level`` quantiles; ``p_stable``: fraction of valid draws with max Re < 0;
    ``n_invalid``: draws without a valid equilibrium; NaN where no covariance.
    """

    sd: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    p_stable: np.ndarray
    n_invalid: np.ndarray
    n_draws: int
    level: float


def draw(mean, cov, n_draws: int = DEFAULT_DRAWS, seed=0, log_mask=None) -> np.ndarray:
    """Seeded draws (n, n_draws, p) from ``N(mean, cov)`` per application.

    ``log_mask`` (p,) bool: those parameters are drawn log-normally with the covariance
    mapped to logarithms (``C_ij / (m_i m_j)``), which requires their mean to be positive
    (elsewhere the draw falls back to normal). A covariance that is not positive
    semi-definite by rounding is projected onto its non-negative eigenvalues. ``seed``: an
    int or a tuple of ints (e.g. :func:`.streams.seed_words`: the study's seed, a tag and
    the model's content key).
    """
    mean, _ = _check(mean, cov)
    return np.concatenate([x for _, x in draw_blocks(mean, cov, n_draws, seed, log_mask, rows=max(len(mean), 1))]) \
        if len(mean) else np.empty((0, int(n_draws), mean.shape[1]))


def draw_blocks(mean, cov, n_draws: int = DEFAULT_DRAWS, seed=0, log_mask=None, rows: int = 256):
    """The draws of :func:`draw` in blocks of ``rows`` applications: yields ``(start, x)``
    with ``x`` (b, n_draws, p) the draws of applications ``start .. start + b``, the same
    numbers as one :func:`draw` call (one random stream, consumed in order), so a caller
    never holds all draws at once."""
    mean, cov = _check(mean, cov)
    n, p = mean.shape
    log_mask = np.zeros(p, dtype=bool) if log_mask is None else np.asarray(log_mask, dtype=bool)
    words = [int(w) for w in np.atleast_1d(seed)]
    rng = np.random.default_rng(np.random.SeedSequence(words + [0x1D]))
    for start in range(0, n, max(int(rows), 1)):
        stop = min(start + max(int(rows), 1), n)
        yield start, _transform(mean[start:stop], cov[start:stop], rng.standard_normal((stop - start, int(n_draws), p)),
                                log_mask)


def _transform(mean: np.ndarray, cov: np.ndarray, z: np.ndarray, log_mask: np.ndarray) -> np.ndarray:
    """Standard normal draws ``z`` (b, k, p) mapped to ``N(mean, cov)`` per application (log-normal
    where ``log_mask`` and the mean is positive)."""
    as_log = log_mask[None, :] & (mean > 0)                                # (b, p)
    centre = np.where(as_log, np.log(np.where(as_log, mean, 1.0)), mean)
    scale = np.where(as_log, np.where(as_log, mean, 1.0), 1.0)
    c = cov / scale[:, :, None] / scale[:, None, :]
    c = np.where(np.isfinite(c), c, 0.0)
    w, V = np.linalg.eigh(0.5 * (c + c.transpose(0, 2, 1)))
    L = V * np.sqrt(np.maximum(w, 0.0))[:, None, :]
    x = centre[:, None, :] + np.einsum("kij,ksj->ksi", L, z)
    return np.where(as_log[:, None, :], np.exp(np.where(as_log[:, None, :], x, 0.0)), x)


def sampled(max_real, mean, cov, *, n_draws: int = DEFAULT_DRAWS, seed=0, level: float = 0.95,
            log_mask=None) -> Sampled:
    """Monte Carlo of max Re under each application's parameter law (see :func:`draw`)."""
    mean, cov = _check(mean, cov)
    n, p = mean.shape
    ok = _usable(mean, cov)
    values = np.full((n, int(n_draws)), np.nan)
    if ok.any():
        X = draw(mean[ok], cov[ok], n_draws, seed, log_mask)
        values[ok] = _evaluate(max_real, X.reshape(-1, p)).reshape(-1, int(n_draws))
    finite = np.isfinite(values)
    counts = finite.sum(axis=1)
    tail = (1.0 - level) / 2.0
    sd, lo, hi, ps = (np.full(n, np.nan) for _ in range(4))
    for k in np.flatnonzero(ok & (counts > 1)):
        v = values[k, finite[k]]
        sd[k] = v.std(ddof=1)
        lo[k], hi[k] = np.quantile(v, [tail, 1.0 - tail])
        ps[k] = float(np.mean(v < 0.0))
    n_invalid = np.where(ok, int(n_draws) - counts, 0)
    return Sampled(sd, lo, hi, ps, n_invalid, int(n_draws), float(level))


def combine_with_band(grid_lower, grid_upper, nominal, sampled_result: Sampled) -> dict:
    """Alpha-cuts of P(stable) with the band's cuts extended by the identification interval.

    ``grid_lower``/``grid_upper`` (m, n): per level the min/max of max Re over the band
    cut (:meth:`.fuzzy.Grid.envelope` or the refined extremes of :mod:`.extremes`);
    ``nominal`` (n,): max Re of the fitted law. Per application the cut becomes
    ``[min - (nominal - q_lo), max + (q_hi - nominal)]``. Applications without a sampled
    interval are left out (and counted). Returns ``{"lower", "upper"}`` (m,) and
    ``"n_left_out"``.
    """
    lo_off = np.asarray(nominal, dtype=np.float64) - sampled_result.lo
    hi_off = sampled_result.hi - np.asarray(nominal, dtype=np.float64)
    keep = np.isfinite(lo_off) & np.isfinite(hi_off)
    lower = np.where(keep[None, :], np.asarray(grid_lower) - np.maximum(lo_off, 0.0)[None, :], np.nan)
    upper = np.where(keep[None, :], np.asarray(grid_upper) + np.maximum(hi_off, 0.0)[None, :], np.nan)
    p_lo, p_hi = fuzzy.p_stable_cuts(lower, upper)
    return {"lower": [float(x) for x in p_lo], "upper": [float(x) for x in p_hi],
            "n_left_out": int(np.sum(~keep & np.isfinite(np.asarray(nominal, dtype=np.float64))))}


def summarise(nominal, sd_linear, result: Sampled, grid=None, grid_lower=None, grid_upper=None) -> dict:
    """The summary.json entry ``identification`` of one model (see the module docstring).

    ``nominal`` (n,): max Re of the fitted laws; ``sd_linear`` (n,) from :func:`linearised`;
    ``result`` from :func:`sampled`; with ``grid`` and the band envelopes (m, n) the
    combined alpha-cuts are added.
    """
    nominal = np.asarray(nominal, dtype=np.float64)
    has = np.isfinite(result.sd) & np.isfinite(nominal)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.asarray(sd_linear, dtype=np.float64)[has] / result.sd[has]
        agree = np.abs(np.log(ratio)) <= np.log(1.3)
    p_lo = float(np.mean(result.hi[has] < 0.0)) if has.any() else float("nan")
    p_hi = float(np.mean(result.lo[has] < 0.0)) if has.any() else float("nan")
    out = {
        "n_applications": int(has.sum()),
        "n_without_covariance": int(np.sum(np.isfinite(nominal) & ~has)),
        "n_draws": result.n_draws, "level": result.level,
        "n_invalid_draws": int(result.n_invalid[has].sum()),
        "max_real_sd": {"median": float(np.median(result.sd[has])) if has.any() else float("nan"),
                        "mean": float(np.mean(result.sd[has])) if has.any() else float("nan")},
        "linear_over_sampled_sd": {"median": float(np.median(ratio)) if ratio.size else float("nan"),
                                   "share_within_30_percent": float(np.mean(agree)) if ratio.size else float("nan")},
        "p_stable": {"expected": float(np.mean(result.p_stable[has])) if has.any() else float("nan"),
                     "lo": p_lo, "hi": p_hi,
                     "nominal": float(np.mean(nominal[has] < 0.0)) if has.any() else float("nan")},
        "method": (f"{result.n_draws} draws per application from its parameter covariance "
                   f"(normal, log-normal for flagged positive parameters), {100 * result.level:.0f} % "
                   "intervals of max Re; linearised sd by central differences"),
    }
    if grid is not None and grid_lower is not None and grid_upper is not None:
        comb = combine_with_band(grid_lower, grid_upper, nominal, result)
        out["combined_with_band"] = {"alpha": [float(a) for a in grid.alphas], **comb,
                                     "rule": "each alpha-cut of max Re extended by the application's "
                                             "identification interval (interval sum, not quadrature)"}
    return out
