"""Single-sample spikes: a Hampel test against a running median.

A sample ``x_i`` is a spike when ``|x_i - m_i| > k * s_i`` with

* ``m_i`` the median of the ``2h + 1`` samples centred on ``i`` (``h`` = 5; within ``h``
  samples of an end, the first or last ``2h + 1`` samples);
* ``s_i = max(1.4826 * median_j |x_j - m_i|, s_floor)`` the window's robust standard
  deviation (the classic Hampel scale), floored by ``s_floor`` = the larger of the
  application's robust noise level ``1.4826 * median |x_{j+1} - x_j| / sqrt(2)`` and the
  signal's resolution (the smallest non-zero step between samples), so that a flat or
  quantised signal (zero local spread) does not turn every one-count step into a spike;
* ``k`` = 8.

A running median follows steps and ramps, so a change of level is never a spike; an
isolated excursion of up to ``h`` samples is. Spikes are returned as a mask and treated
by the reader as missing samples (counted, never silently replaced).

Cost: only samples whose window spans more than ``k * s_floor`` can be spikes (the span,
max - min of each window, by log2(2h + 1) vectorised doubling steps); the medians are
taken for those alone, so a noisy signal costs a few passes over its samples; they are
taken :data:`CANDIDATE_CHUNK` candidates at a time, so the memory does not grow with the
application.
"""

from __future__ import annotations

import numpy as np

from .contact import MAD_SIGMA


#: candidates whose windows are taken at once: a signal where every sample is a candidate (a
#: noise-free ramp, a set-point written as exact values) copied (n, 2h + 1) windows three
#: times, 380 MB for one application of 1.2 million samples; in chunks a few MB
CANDIDATE_CHUNK = 1 << 16


def _median(values: np.ndarray) -> float:
    """Median of a non-empty vector (upper middle for an even count), by partition."""
    k = values.size // 2
    return float(np.partition(values, k)[k])


def spikes(values: np.ndarray, half_width: int, sigmas: float) -> np.ndarray:
    """Boolean mask (n,) of the spikes among the finite samples of ``values`` (n,)."""
    with np.errstate(over="ignore", invalid="ignore"):   # values near the float range: no warnings
        return _spikes(values, half_width, sigmas)


def _floor(filled: np.ndarray, finite: np.ndarray) -> float:
    steps = np.abs(np.diff(filled[finite]))
    positive = steps[steps > 0]
    if not positive.size:
        return 0.0
    return max(MAD_SIGMA * _median(steps) / np.sqrt(2.0), float(positive.min()))


def _window_span(x: np.ndarray, width: int) -> np.ndarray:
    """max - min of the ``width`` (odd) samples centred on each sample of ``x`` (n,), ends
    padded with the end values. Sparse-table doubling: a few array passes (about 1.5x
    faster than two scipy.ndimage running filters on 5000 samples)."""
    padded = np.pad(x, width // 2, mode="edge")
    hi, lo, span = padded, padded, 1
    while 2 * span <= width:
        hi, lo = np.maximum(hi[:-span], hi[span:]), np.minimum(lo[:-span], lo[span:])
        span *= 2
    rest = width - span
    if rest:
        hi, lo = np.maximum(hi[:-rest], hi[rest:]), np.minimum(lo[:-rest], lo[rest:])
    return hi - lo


def _spikes(values: np.ndarray, half_width: int, sigmas: float) -> np.ndarray:
    n = values.size
    finite = np.isfinite(values)
    out = np.zeros(n, dtype=bool)
    width = 2 * half_width + 1
    if not np.isfinite(sigmas) or np.count_nonzero(finite) < width:
        return out
    k = np.arange(n)
    filled = values if finite.all() else np.interp(k, k[finite], values[finite])
    floor = _floor(filled, finite)
    candidate = finite & (_window_span(filled, width) > sigmas * floor)
    candidate[:half_width] = finite[:half_width]          # the end windows are shifted, not centred
    candidate[n - half_width:] = finite[n - half_width:]
    idx = np.flatnonzero(candidate)
    if not idx.size:
        return out
    view = np.lib.stride_tricks.sliding_window_view(filled, width)
    for lo in range(0, idx.size, CANDIDATE_CHUNK):     # the windows of a chunk at a time: bounded memory
        part = idx[lo:lo + CANDIDATE_CHUNK]
        windows = view[np.clip(part - half_width, 0, n - width)]
        median = np.median(windows, axis=1)
        local = MAD_SIGMA * np.median(np.abs(windows - median[:, None]), axis=1)
        out[part] = np.abs(filled[part] - median) > sigmas * np.maximum(local, floor)
    return out
