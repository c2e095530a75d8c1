"""Bootstrap confidence interval of P(stable) from a finite number of applications.

The applications are resampled with replacement; the same resampled index sets are used
for every curve passed in (nominal and the two bounding curves), so their intervals are
comparable. Seeded: identical numbers for one seed.
"""

from __future__ import annotations

import numpy as np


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
    idx = rng.integers(0, n, size=(int(n_boot), n))
    tail = 100.0 * (1.0 - level) / 2.0
    for row, name in zip(stable, names):
        draws = row[idx].mean(axis=1)                     # (n_boot,)
        lo, hi = np.percentile(draws, [tail, 100.0 - tail])
        out[name] = {"lo": float(lo), "hi": float(hi), "std": float(draws.std(ddof=1)),
                     "estimate": float(row.mean())}
    return out
