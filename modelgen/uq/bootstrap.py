"""Bootstrap confidence intervals of P(stable) from a serially correlated sequence of applications.

A tribometer procedure is a designed sequence, not a random sample: neighbouring
applications share the disc temperature, the wear and patch state of the pad and the
power block of the schedule, so their stability verdicts are correlated. Resampling the
applications as if they were independent (the ``"iid"`` bootstrap) then understates the
sampling uncertainty of P(stable). Three resampling schemes, all over the applications in
procedure order:

* ``"moving-block"`` (Künsch 1989, the default): the resample is a concatenation of
  ``ceil(n / b)`` blocks of ``b`` consecutive applications whose starts are drawn
  uniformly from the ``n - b + 1`` possible ones, cut to length ``n``; dependence
  inside a block is kept, blocks are independent.
* ``"stationary"`` (Politis & Romano 1994): blocks of geometric random length with mean
  ``b``, wrapping around the end of the sequence; the resampled series is stationary.
* ``"iid"`` (Efron): every application drawn independently (``b = 1``, the former
  behaviour, numbers unchanged for one seed).

The block length is chosen from the data (:func:`optimal_block_length`): the automatic
rule of Politis & White (2004) with the correction of Patton, Politis & White (2009),
which minimises the asymptotic mean squared error of the bootstrap variance of a sample
mean. P(stable) is the sample mean of the stability indicator ``1[max Re < 0]``; the
length is the largest over the indicators and the max Re series of the curves
(:func:`block_length_for` says why both).

The same resampled index sets serve every curve passed in (nominal and the two bounding
curves), so their intervals are comparable. Seeded: identical numbers for one seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserError

METHODS = ("moving-block", "stationary", "iid")
#: resample indices are drawn in blocks of at most this many, so memory stays bounded for
#: any number of resamples (all at once when they fit: the historical random stream)
BLOCK = 1 << 24
DEFAULT_METHOD = "moving-block"


def autocorrelation(x, max_lag: int) -> np.ndarray:
    """Sample autocorrelation rho(0..max_lag) of a 1-D series (biased estimator, divides by n).

    A constant series (zero variance) gives 1 at lag 0 and 0 elsewhere.
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    n = x.size
    e = x - x.mean()
    acov = np.array([e[: n - k] @ e[k:] / n for k in range(min(max_lag, n - 1) + 1)])
    out = np.zeros(max_lag + 1)
    if acov[0] > 0:
        out[: acov.size] = acov / acov[0]
    out[0] = 1.0
    return out


def lag1_autocorrelation(x) -> float:
    """Lag-1 sample autocorrelation of the finite entries of ``x`` in their order (NaN if < 3)."""
    x = np.asarray(x, dtype=np.float64).ravel()
    x = x[np.isfinite(x)]
    return float(autocorrelation(x, 1)[1]) if x.size >= 3 else float("nan")


@dataclass(frozen=True)
class BlockLength:
    """Data-driven block lengths of one series (in applications).

    ``moving_block``: optimal length of the moving-block (and circular) bootstrap;
    ``stationary``: optimal mean block length of the stationary bootstrap; ``bandwidth``:
    the lag ``M`` of the flat-top window that estimated the spectral quantities; ``cap``:
    the upper limit ``min(3 sqrt(n), n / 3)`` applied to both. Lengths are >= 1.
    """

    moving_block: float
    stationary: float
    bandwidth: int
    cap: float


def optimal_block_length(x, c: float = 2.0) -> BlockLength:
    """Politis & White (2004) block length, with the Patton, Politis & White (2009) correction.

    ``x``: 1-D series in its natural (procedure) order, no NaN. The bandwidth follows
    Politis (2003): ``m`` is the smallest positive lag after which ``K_n = max(5,
    sqrt(log10 n))`` consecutive autocorrelations are insignificant, ``|rho| < c
    sqrt(log10 n / n)``, and ``M = 2 m`` (at most ``sqrt(n) + K_n``). With the flat-top
    (trapezoid) window ``lambda``::

        G    = sum_{|k| <= M} lambda(k/M) |k| R(k)
        g(0) = sum_{|k| <= M} lambda(k/M) R(k)
        b    = (2 G^2 / D)^(1/3) n^(1/3),   D = 4/3 g(0)^2 (moving block),  2 g(0)^2 (stationary)

    The stationary bootstrap's ``D`` is the corrected one of the 2009 note. An AR(1)
    series with coefficient ``phi`` has ``G / g(0) = 2 phi / (1 - phi^2)``; an
    uncorrelated series gives ``b`` close to 1. A series whose estimated long-run variance
    ``g(0)`` is not positive (strong negative correlation) or that is constant gets
    ``b = 1``: blocks would not help there.
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    n = x.size
    if n < 4:
        return BlockLength(1.0, 1.0, 0, 1.0)
    cap = float(max(1.0, math.ceil(min(3.0 * math.sqrt(n), n / 3.0))))
    k_n = max(5, math.ceil(math.sqrt(math.log10(n))))
    m_max = min(math.ceil(math.sqrt(n)) + k_n, n - 1)
    e = x - x.mean()
    acov = np.array([e[: n - k] @ e[k:] / n for k in range(min(m_max + k_n, n - 1) + 1)])
    if acov[0] <= 0:
        return BlockLength(1.0, 1.0, 0, cap)
    rho = np.abs(acov / acov[0])
    threshold = c * math.sqrt(math.log10(n) / n)
    m = None
    for cand in range(1, m_max + 1):
        window = rho[cand + 1: cand + 1 + k_n]
        if window.size == k_n and np.all(window < threshold):
            m = cand
            break
    M = min(2 * m, m_max) if m is not None else m_max
    k = np.arange(1, M + 1)
    t = k / M
    lam = np.where(t <= 0.5, 1.0, 2.0 * (1.0 - t))
    g0 = acov[0] + 2.0 * np.sum(lam * acov[1: M + 1])
    G = 2.0 * np.sum(lam * k * acov[1: M + 1])
    if not g0 > 0:
        return BlockLength(1.0, 1.0, int(M), cap)
    ratio = G * G / (g0 * g0)
    b_mbb = (2.0 * ratio / (4.0 / 3.0)) ** (1.0 / 3.0) * n ** (1.0 / 3.0)
    b_sb = (2.0 * ratio / 2.0) ** (1.0 / 3.0) * n ** (1.0 / 3.0)
    return BlockLength(float(min(max(b_mbb, 1.0), cap)), float(min(max(b_sb, 1.0), cap)), int(M), cap)


def block_length_for(method: str, series: list) -> float:
    """Block length of ``method`` for a set of series of the same applications.

    ``series``: 1-D arrays in procedure order (no NaN). The study passes, for every curve
    being bootstrapped, its max Re and its stability indicator ``1[max Re < 0]``, and
    the largest data-driven length over all of them is used:

    * the indicator is the series whose mean is P(stable), so its dependence is the one
      that matters; but binarising throws most of the information away, its estimated
      autocorrelations are smaller and noisier (about ``2/pi arcsin(rho)`` of the
      underlying ones near the median), and the bandwidth test stops at shorter lags;
    * max Re carries the same dependence *shape* (the block length depends only on the
      ratio ``G / g(0)``, not on the scale) with far more signal, so it sees slow
      components (a wear or patch memory of the pad) that the indicator misses;
    * one set of resampled indices serves every curve, and a block too short for one of
      them understates its interval, while a longer block only adds some variance to
      the variance estimate.

    Moving block: rounded to an integer >= 1; stationary: the mean length itself; iid: 1.
    """
    if method == "iid":
        return 1.0
    lengths = [optimal_block_length(s) for s in series if np.asarray(s).size]
    if not lengths:
        return 1.0
    if method == "moving-block":
        return float(max(1, round(max(b.moving_block for b in lengths))))
    return float(max(b.stationary for b in lengths))


def procedure_block_length(method: str, series: dict) -> tuple[float, str]:
    """One block length for every curve of a procedure, and the name of the series that set it.

    ``series``: name -> 1-D values in procedure order (NaN entries are dropped, their
    neighbours become adjacent). The study passes every model's max Re and stability
    indicators of its three curves and the measured per-application summaries of the
    coefficient of friction (mean, min, max of the smoothed COF): the dependence between
    applications (the pad's state, the carried-over temperature, the schedule) belongs to
    the procedure, not to the law it is read with, and the measured summaries carry it
    without the scatter that each application's identification adds to max Re. A block
    too short for one of the series would understate its interval; a longer one only adds
    some variance to the variance estimate (:func:`block_length_for`). Returns ``(length,
    name)``: an integer >= 1 for the moving block, the mean length for the stationary
    bootstrap, ``(1.0, "")`` for iid.
    """
    if method == "iid":
        return 1.0, ""
    best, name = 1.0, ""
    for key, values in series.items():
        x = np.asarray(values, dtype=np.float64).ravel()
        x = x[np.isfinite(x)]
        if x.size < 4:
            continue
        b = optimal_block_length(x)
        length = b.moving_block if method == "moving-block" else b.stationary
        if length > best:
            best, name = length, key
    if method == "moving-block":
        best = float(max(1, round(best)))
    return float(best), name


def resample_indices(rng: np.random.Generator, n: int, n_boot: int, method: str,
                     block_length: float = 1.0) -> np.ndarray:
    """Bootstrap index sets (n_boot, n) into a sequence of length ``n`` for ``method``."""
    if method not in METHODS:
        raise UserError(f"unknown bootstrap method {method!r} (use {', '.join(METHODS)})")
    if method == "iid":
        return rng.integers(0, n, size=(int(n_boot), n))
    if method == "moving-block":
        b = int(min(max(1, round(block_length)), n))
        n_blocks = -(-n // b)
        starts = rng.integers(0, n - b + 1, size=(int(n_boot), n_blocks))
        return (starts[:, :, None] + np.arange(b)).reshape(int(n_boot), n_blocks * b)[:, :n]
    p_new = 1.0 / max(float(block_length), 1.0)
    starts = rng.integers(0, n, size=(int(n_boot), n))
    new = rng.random((int(n_boot), n)) < p_new
    new[:, 0] = True
    t = np.arange(n)
    last = np.maximum.accumulate(np.where(new, t, 0), axis=1)        # start of the current block
    return (np.take_along_axis(starts, last, axis=1) + (t - last)) % n


def bootstrap_p_stable(curves: dict[str, np.ndarray], *, n_boot: int = 2000, seed: int = 0,
                       level: float = 0.95, method: str = DEFAULT_METHOD,
                       block_length: float | None = None) -> dict[str, dict[str, float]]:
    """Percentile bootstrap of P(stable) = fraction of max Re < 0 for each curve.

    ``curves`` maps a name to max Re values (n,) over the same applications in procedure
    order, in 1/s; an application is dropped from every curve when any curve has NaN
    there (its neighbours then become adjacent). ``method``: one of :data:`METHODS`;
    ``block_length``: None chooses it from the data (:func:`block_length_for` on the
    curves' max Re and stability indicators). Returns ``{name: {"lo", "hi", "std", "estimate"}}``
    plus ``"_meta": {"n_boot", "level", "n", "method", "block_length",
    "lag1_autocorrelation": {name: lag-1 autocorrelation of max Re},
    "lag1_autocorrelation_indicator": {name: same of the indicator}}``.
    """
    if method not in METHODS:
        raise UserError(f"unknown bootstrap method {method!r} (use {', '.join(METHODS)})")
    names = list(curves)
    stacked = np.vstack([np.asarray(curves[k], dtype=np.float64).ravel() for k in names])
    keep = np.all(np.isfinite(stacked), axis=0)
    values = stacked[:, keep]
    stable = values < 0.0                                  # (n_curves, n)
    n = stable.shape[1]
    meta = {"n_boot": int(n_boot), "level": float(level), "n": int(n), "method": method,
            "block_length": float("nan"),
            "lag1_autocorrelation": {k: lag1_autocorrelation(v) for k, v in zip(names, values)},
            "lag1_autocorrelation_indicator": {k: lag1_autocorrelation(s) for k, s in zip(names, stable)}}
    out: dict[str, dict] = {"_meta": meta}
    if n == 0:
        for name in names:
            out[name] = {"lo": float("nan"), "hi": float("nan"), "std": float("nan"), "estimate": float("nan")}
        return out
    if block_length is None:
        block_length = block_length_for(method, list(values) + list(stable.astype(np.float64)))
    b = 1.0 if method == "iid" else float(block_length)
    meta["block_length"] = float(round(b)) if method == "moving-block" else b
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xB007]))
    rows = max(1, BLOCK // n)
    draws = np.empty((len(names), int(n_boot)))             # (n_curves, n_boot)
    for start in range(0, int(n_boot), rows):
        stop = min(start + rows, int(n_boot))
        idx = resample_indices(rng, n, stop - start, method, b)
        for k, row in enumerate(stable):
            draws[k, start:stop] = row[idx].mean(axis=1)
    tail = 100.0 * (1.0 - level) / 2.0
    for k, (row, name) in enumerate(zip(stable, names)):
        lo, hi = np.percentile(draws[k], [tail, 100.0 - tail])
        out[name] = {"lo": float(lo), "hi": float(hi), "std": float(draws[k].std(ddof=1)),
                     "estimate": float(row.mean())}
    return out
