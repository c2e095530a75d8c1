"""Does the fitted law describe one application? Explained variance and a residual check.

For every compared output of a fitted law, over the application's observed samples:

* ``adequacy_r2_<output>``: explained variance of the simulated law over the (TV-smoothed)
  measurement, ``1 - sum((m_s - h)^2) / sum((m_s - mean(m_s))^2)`` — what share of the
  output's variation within the application the law reproduces;
* ``adequacy_structured_<output>``: the share of the residual ``raw - h`` that is not
  sensor noise, ``1 - sum((raw - m_s)^2) / sum((raw - h)^2)`` (0: the residual is as
  small as the noise; near 1: the residual is a systematic departure);
* ``adequacy_runs_<output>``: a runs test of the residual relative to its expected
  correlation: the number of sign runs of ``raw - h`` over the number of sign runs of
  the noise ``raw - m_s`` (about 1 when the residual is noise; far below 1 when it is
  structured: long stretches of one sign).

``m_s`` is the smoothed measurement and ``h`` the simulated law as the fit's trace holds
them (interpolated onto the sample times), ``raw`` the measured column. Samples next to a
trace point that is NaN (where the law's output is not defined, a hold the fit left out)
are not compared. Nothing here knows a particular law.
"""

from __future__ import annotations

import numpy as np

PREFIX = "adequacy_"
STATISTICS = ("r2", "structured", "runs")


def _median(x: np.ndarray) -> float:
    """``numpy.median`` of a 1-D ``x`` (the same number: the middle order statistic, or the mean
    of the two middle ones), by one partition without its generic axis handling, which cost
    more than the partition (two calls per fitted output)."""
    n = x.size
    if n == 0 or np.isnan(x).any():
        return np.median(x)
    h = n // 2
    if n % 2:
        return np.partition(x, h)[h]
    part = np.partition(x, [h - 1, h])
    return (part[h - 1] + part[h]) / 2.0


def _runs(x: np.ndarray) -> int:
    """Number of runs of one sign in ``x`` about its median (zeros dropped)."""
    s = np.sign(x - _median(x))
    s = s[s != 0]
    return int(1 + np.count_nonzero(s[1:] != s[:-1])) if s.size else 0


def statistics(trace: dict | None, raw: dict, time: np.ndarray) -> dict:
    """``{adequacy_<stat>_<output>: value}`` from a fit's ``trace`` ({"time", "measured",
    "simulated"}), the raw measured columns (output -> (n,)) and their sample times (n,)."""
    out = {}
    if not trace or len(trace.get("time", ())) < 3:
        return out
    t = np.asarray(trace["time"], dtype=np.float64)
    inside = (time >= t[0]) & (time <= t[-1])
    for name, y in raw.items():
        if name not in trace["measured"] or name not in trace["simulated"]:
            continue
        y = np.asarray(y, dtype=np.float64)
        seen = inside & np.isfinite(y)
        if np.count_nonzero(seen) < 10:
            continue
        m = np.interp(time[seen], t, np.asarray(trace["measured"][name], dtype=np.float64))
        h = np.interp(time[seen], t, np.asarray(trace["simulated"][name], dtype=np.float64))
        compared = np.isfinite(m) & np.isfinite(h)      # NaN in the trace: the law is not defined there
        if np.count_nonzero(compared) < max(10, compared.size // 10):
            continue
        m, h, yy = m[compared], h[compared], y[seen][compared]
        ss = float(np.sum((m - m.mean()) ** 2))
        resid, noise = yy - h, yy - m
        sr, sn = float(resid @ resid), float(noise @ noise)
        out[f"{PREFIX}r2_{name}"] = float(1.0 - np.sum((m - h) ** 2) / ss) if ss > 0 else float("nan")
        out[f"{PREFIX}structured_{name}"] = float(max(0.0, 1.0 - sn / sr)) if sr > 0 else 0.0
        noise_runs = _runs(noise)
        out[f"{PREFIX}runs_{name}"] = float(_runs(resid) / noise_runs) if noise_runs else float("nan")
    return out
