"""Bootstrap confidence interval of P(stable) from a finite number of applications.

The applications are resampled with replacement; the same resampled index sets are used
for every curve passed in (nominal and the two bounding curves), so their intervals are
comparable. Seeded: identical numbers for one seed. Resamples are drawn in blocks of at
most :data:`BLOCK` indices, so memory stays bounded for any number of resamples.
"""

from __future__ import annotations

import numpy as np

#: most resample indices held at once (n_boot x n applications); 2^24 int64 = 128 MB
BLOCK = 1 << 24


def bootstrap_p_stable(curves: dict[str, np.ndarray], *, n_boot: int = 2000, seed: int = 0,
                       level: float = 0.95) -> dict[str, dict[str, float]]:
    """Percentile bootstrap of P(stable) = fraction of max Re < 0 for each curve.

    ``curves`` maps a name to max Re values (n,) over the same applications, in 1/s; an
    application is dropped from every curve when any curve has NaN there. Returns
    ``{name: {"lo", "hi", "std", "estimate"}}`` plus ``"_meta": {"n_boot", "level", "n"}``.
    """
    names = list(curves)
    stacked = np.vstack([np.asarray(curves[k], dtype=np.float64).ravel() for k in names])
    keep = np.all(np.isfinite(stacked), axis=0)
    stable = stacked[:, keep] < 0.0                       # (n_curves, n)
    n = stable.shape[1]
    out: dict[str, dict[str, float]] = {"_meta": {"n_boot": int(n_boot), "level": float(level), "n": int(n)}}
    if n == 0:
        for name in names:
            out[name] = {"lo": float("nan"), "hi": float("nan"), "std": float("nan"), "estimate": float("nan")}
        return out
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xB007]))
    rows = max(1, BLOCK // n)  # resamples per block (all at once when they fit: the historical stream)
    draws = np.empty((len(names), int(n_boot)))             # (n_curves, n_boot)
    for start in range(0, int(n_boot), rows):
        stop = min(start + rows, int(n_boot))
        idx = rng.integers(0, n, size=(stop - start, n))
        for k, row in enumerate(stable):
            draws[k, start:stop] = row[idx].mean(axis=1)
    tail = 100.0 * (1.0 - level) / 2.0
    for k, (row, name) in enumerate(zip(stable, names)):
        lo, hi = np.percentile(draws[k], [tail, 100.0 - tail])
        out[name] = {"lo": float(lo), "hi": float(hi), "std": float(draws[k].std(ddof=1)),
                     "estimate": float(row.mean())}
    return out
