"""The time axis of one loaded phase: order, uniform grid, missing rows, missing stamps.

Inside an application the samples lie on a uniform grid ``t0 + k h`` (the file
contract). Within the loaded phase:

* time running backwards or a repeated stamp fails the application (rows cannot be
  ordered without guessing);
* a step of ``m`` grid steps between consecutive stamps (more than 1.5 steps) means
  ``m - 1`` rows are missing: they are inserted as missing samples (all values NaN, time
  from the grid) and bridged like dropouts, when the gap is no longer than ``max_gap``;
  a longer gap fails the application;
* a missing (NaN/inf) time stamp between valid ones is taken from the grid: the grid is
  known, so nothing is invented (the row's measured values are kept); counted;
* the stamps must then lie on the least-squares uniform grid within a quarter step
  (time stamps rounded to at most half a step pass).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: a step longer than this many grid steps between consecutive stamps is a gap
GAP_FACTOR = 1.5
#: sample times may deviate from the fitted uniform grid by this fraction of a step
GRID_TOLERANCE = 0.25


def where(rows: np.ndarray, time: np.ndarray, k: int) -> str:
    """``row R (t=T s)`` of sample ``k`` for messages (file rows counted from 1)."""
    t = time[k] if np.isfinite(time[k]) else float("nan")
    return f"row {int(rows[k])} (t={t:.6g} s)"


@dataclass(frozen=True)
class TimeFrame:
    """Grid of a loaded phase: ``t0 + k h`` s over the expanded sample index ``k``.

    inserted_at (g,): phase-row positions before which ``inserted_count`` (g,) missing
    rows are inserted; n_filled: NaN/inf time stamps taken from the grid.
    """

    t0: float
    h: float
    inserted_at: np.ndarray
    inserted_count: np.ndarray
    n_filled: int


def sampling_step(time: np.ndarray) -> float:
    """Median step of the finite stamps of a time vector (n,), s; NaN when fewer than 2."""
    t = time[np.isfinite(time)]
    return float(np.median(np.diff(t))) if t.size >= 2 else float("nan")


def _order_problems(tk: np.ndarray, rows: np.ndarray) -> list[str]:
    dt = np.diff(tk)
    problems = []
    back = np.flatnonzero(dt < 0)
    if back.size:
        k = back[0] + 1
        problems.append(f"time runs backwards at {where(rows, tk, k)}: "
                        f"{tk[k - 1]:.6g} s -> {tk[k]:.6g} s ({back.size} time(s))")
    same = np.flatnonzero(dt == 0)
    if same.size:
        problems.append(f"time stamp repeated at {where(rows, tk, same[0] + 1)} ({same.size} time(s))")
    return problems


def _line(k: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares line ``y = t0 + h k`` -> (h, t0) (closed form, centred)."""
    kc, yc = k - k.mean(), y - y.mean()
    h = float(kc @ yc / (kc @ kc))
    return h, float(y.mean() - h * k.mean())


def time_frame(time: np.ndarray, rows: np.ndarray, max_gap: float) -> TimeFrame | list[str]:
    """The grid of a phase's time stamps (m,) (file rows ``rows`` (m,)), or the problems."""
    known = np.flatnonzero(np.isfinite(time))
    if known.size < 2:
        return [f"time: {known.size} finite time stamp(s) in the loaded phase, need at least 2"]
    tk, rk = time[known], rows[known]
    problems = _order_problems(tk, rk)
    if problems:
        return problems
    dt, dk = np.diff(tk), np.diff(known)
    h0 = float(np.median(dt / dk))
    steps = dt / h0
    gaps = np.flatnonzero(steps > dk + (GAP_FACTOR - 1.0))
    extra = np.rint(steps[gaps]).astype(np.int64) - dk[gaps]
    long = np.flatnonzero(extra * h0 > max_gap * (1.0 + 1e-9))
    if long.size:
        g = gaps[long[0]]
        return [f"gap of {dt[g]:.6g} s (sampling step {h0:.6g} s) before {where(rk, tk, g + 1)} "
                f"({long.size} gap(s)), longer than the longest bridged gap ({max_gap:g} s)"]
    positions = known[gaps + 1]
    expanded = np.arange(time.size, dtype=np.int64)
    if positions.size:
        shift = np.zeros(time.size, dtype=np.int64)
        np.add.at(shift, positions, extra)
        expanded += np.cumsum(shift)
    k = expanded[known].astype(np.float64)
    h, t0 = _line(k, tk - tk[0])
    resid = np.abs(tk - tk[0] - t0 - h * k)
    i = int(np.argmax(resid))
    if not (h > 0 and resid[i] <= GRID_TOLERANCE * h):
        return [f"sampling not uniform: sample times off the uniform grid by {resid[i]:.3g} s "
                f"({resid[i] / h:.2g} steps) at {where(rk, tk, i)}"]
    return TimeFrame(float(tk[0] + t0), float(h), positions, extra.astype(np.int64),
                     int(time.size - known.size))
