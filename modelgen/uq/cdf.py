"""Empirical distribution of the largest real part max Re(lambda) over applications.

All functions take a 1-D float array of max Re values in 1/s (one per application);
NaN marks an application that failed upstream and is left out, never counted as stable.
"""

from __future__ import annotations

import numpy as np


def finite(values) -> np.ndarray:
    """The finite entries of ``values`` as a 1-D float64 array (NaN/inf dropped)."""
    values = np.asarray(values, dtype=np.float64).ravel()
    return values[np.isfinite(values)]


def ecdf(values) -> tuple[np.ndarray, np.ndarray]:
    """Empirical CDF as step points: sorted finite values ``x`` (n,) and ``F`` (n,) = (i+1)/n."""
    x = np.sort(finite(values))
    return x, np.arange(1, x.size + 1, dtype=np.float64) / max(x.size, 1)


def cdf_at(values, threshold: float) -> float:
    """Fraction of finite values strictly below ``threshold`` (NaN if there are none)."""
    x = finite(values)
    return float(np.mean(x < threshold)) if x.size else float("nan")


def p_stable(values) -> float:
    """Probability of stability: the empirical CDF at max Re = 0 (stable <=> max Re < 0)."""
    return cdf_at(values, 0.0)


def moments(values) -> dict[str, float]:
    """Mean and sample variance (ddof=1) of the finite values, as in the paper's section 3.3."""
    x = finite(values)
    if x.size == 0:
        return {"mean": float("nan"), "variance": float("nan")}
    var = float(np.var(x, ddof=1)) if x.size > 1 else 0.0
    return {"mean": float(np.mean(x)), "variance": var}
