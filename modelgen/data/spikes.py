"""Single-sample spikes: a Hampel test against a running median.

A sample ``x_i`` is a spike when ``|x_i - m_i| > k * s_i`` with

* ``m_i`` the median of the ``2h + 1`` samples centred on ``i`` (``h`` = 5; within ``h``
  samples of an end, the first or last ``2h + 1`` samples);
* ``s_i = max(1.4826 * median_j |x_j - m_i|, s_floor)`` the window's robust standard
  deviation (the classic Hampel scale), floored by ``s_floor`` = the larger of the
  application's robust residual scale ``1.4826 * median |x - m|`` and the signal's
  resolution (the smallest non-zero step between samples), so that a flat or quantised
  signal (zero local spread) does not turn every one-count step into a spike;
* ``k`` = 8.

A running median follows steps and ramps, so a change of level is never a spike; an
isolated excursion of up to ``h`` samples is. Spikes are returned as a mask and treated
by the reader as missing samples (counted, never silently replaced).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import median_filter

from .contact import MAD_SIGMA


def spikes(values: np.ndarray, half_width: int, sigmas: float) -> np.ndarray:
    """Boolean mask (n,) of the spikes among the finite samples of ``values`` (n,)."""
    with np.errstate(over="ignore", invalid="ignore"):   # values near the float range: no warnings
        return _spikes(values, half_width, sigmas)


def _spikes(values: np.ndarray, half_width: int, sigmas: float) -> np.ndarray:
    n = values.size
    finite = np.isfinite(values)
    out = np.zeros(n, dtype=bool)
    if not np.isfinite(sigmas) or np.count_nonzero(finite) < 2 * half_width + 1:
        return out
    k = np.arange(n)
    filled = values if finite.all() else np.interp(k, k[finite], values[finite])
    width = 2 * half_width + 1
    median = median_filter(filled, size=width, mode="nearest")
    median[:half_width] = np.median(filled[:width])          # no padding: an edge value counted
    median[n - half_width:] = np.median(filled[n - width:])  # many times would make it "typical"
    resid = np.abs(filled - median)
    steps = np.abs(np.diff(filled[finite]))
    steps = steps[steps > 0]
    seen = resid[finite]
    typical = float(np.partition(seen, seen.size // 2)[seen.size // 2])   # median (upper middle)
    floor = max(MAD_SIGMA * typical, float(steps.min()) if steps.size else 0.0)
    candidates = np.flatnonzero(finite & (resid > sigmas * floor))
    if not candidates.size:
        return out
    starts = np.clip(candidates - half_width, 0, n - width)
    windows = np.lib.stride_tricks.sliding_window_view(filled, width)[starts]
    local = MAD_SIGMA * np.median(np.abs(windows - median[candidates, None]), axis=1)
    out[candidates] = resid[candidates] > sigmas * np.maximum(local, floor)
    return out
