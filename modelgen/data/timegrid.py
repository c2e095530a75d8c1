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

Irregular sampling is data, not an error: when the stamps do not lie on one uniform grid
(jitter, a shorter first interval, a logger that switches from 10 Hz to 100 Hz, three or
more consecutive steps longer than 1.5 grid steps), the phase is **resampled** onto a
uniform grid of the finest sampling step (the median of the steps up to twice the 1st
percentile step, refined to the median of the steps within half a step of itself),
phased with the majority of the stamps (the median of their phases modulo the
step), from the first grid point at or after the first stamp to the last one at or before
the last stamp; every signal is interpolated linearly between the two stamps around each
grid point (a grid point on a stamp takes its value exactly; a missing value on either
side makes the grid value missing). On the uniform grid every second counts the same in
the fits: the fits are weighted by interval. The number of interpolated grid samples is
reported (``n_resampled``). A step longer than ``max_gap`` still fails the application.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: a step longer than this many grid steps between consecutive stamps is a gap
GAP_FACTOR = 1.5
#: sample times may deviate from the fitted uniform grid by this fraction of a step
GRID_TOLERANCE = 0.25
#: refinements of the finest sampling step at most (:func:`fine_step`; it settles in a few)
FINE_STEP_ITERATIONS = 50


class FileLines:
    """The file line of each row of an application (int64 (n,)) and, for an application read
    from more than one file (an export cut into files in the middle of a braking), the file
    of each row: a message then names the file and its own line (``row 5 of b.csv``), where
    counting on from the first file's line gave a row that is in no file. Indexed like an
    array (a slice or an index array gives the lines of those rows)."""

    #: lines below 2**40 per file (a key is file index * SPAN + line)
    SPAN = 1 << 40

    def __init__(self, keys: np.ndarray, files: tuple = ()):
        self.keys = np.asarray(keys, dtype=np.int64)
        self.files = tuple(files)

    @classmethod
    def join(cls, parts) -> FileLines:
        """One application of ``parts``: (file name, lines (n,)) in order."""
        names = tuple(name for name, _ in parts)
        keys = np.concatenate([k * cls.SPAN + np.asarray(lines, dtype=np.int64)
                               for k, (_, lines) in enumerate(parts)])
        return cls(keys, names if len(names) > 1 else ())

    @property
    def size(self) -> int:
        return int(self.keys.size)

    @property
    def first(self) -> int:
        """The first row's line in its file."""
        return int(self.keys[0] % self.SPAN) if self.keys.size else 0

    def __len__(self) -> int:
        return self.size

    def __getitem__(self, index):
        out = self.keys[index]
        return FileLines(out, self.files) if isinstance(out, np.ndarray) else int(out)

    def label(self, k: int) -> str:
        """``row L`` (one file) or ``row L of FILE`` of row ``k``."""
        key = int(self.keys[k])
        if not self.files:
            return f"row {key}"
        return f"row {key % self.SPAN} of {self.files[key // self.SPAN]}"


def row_numbers(first_row, lo: int, hi: int):
    """The rows ``[lo, hi)`` of an application in messages: ``first_row`` (the first row's
    number) plus the index, or the :class:`FileLines` of those rows."""
    if isinstance(first_row, FileLines):
        return first_row[lo:hi]
    return first_row + np.arange(lo, hi, dtype=np.int64)


def where(rows, time: np.ndarray, k: int) -> str:
    """``row R (t=T s)`` of sample ``k`` for messages (file rows counted from 1; rows read
    from several files, :class:`FileLines`: ``row R of FILE (t=T s)``)."""
    t = time[k] if np.isfinite(time[k]) else float("nan")
    label = rows.label(k) if isinstance(rows, FileLines) else f"row {int(rows[k])}"
    return f"{label} (t={t:.6g} s)"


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
    n_grid: int = 0            # > 0: resampled onto t0 + k h, k < n_grid (irregular stamps)
    n_interpolated: int = 0    # grid samples between two stamps (not on a stamp)
    n_unstamped: int = 0       # rows without a time stamp left out of the resampling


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
        problems.append(f"time stamp repeated at {where(rows, tk, same[0] + 1)} ({same.size} time(s))"
                        f"{_resolution_hint(dt, same.size)}")
    return problems


#: a share of repeated stamps from which on the time column is coarser than the sampling
COARSE_STAMP_SHARE = 0.1


def _resolution_hint(dt: np.ndarray, n_same: int) -> str:
    """For a time column whose stamps repeat in more than :data:`COARSE_STAMP_SHARE` of the
    steps (an export that rounds the time to 0.1 s at 100 Hz): that the column's resolution,
    its smallest step, is coarser than the sampling, and the way out. Without it the failure
    said "time stamp repeated at row 2 (578 time(s))" in every application, not the cause."""
    if n_same <= COARSE_STAMP_SHARE * dt.size:
        return ""
    steps = dt[dt > 0]
    resolution = f", resolution {float(np.min(steps)):.6g} s" if steps.size else ""
    return (f"; the time column is coarser than the sampling ({n_same} of {dt.size} steps 0{resolution}: the time "
            "rounded by the export): export it with more decimals")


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
    if _rate_switch(gaps):
        return _resampled(tk, time.size - known.size)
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
        return _resampled(tk, time.size - known.size)
    return TimeFrame(float(tk[0] + t0), float(h), positions, extra.astype(np.int64),
                     int(time.size - known.size))


#: this many consecutive long steps are a change of the sampling rate, not lost rows
RATE_SWITCH_RUN = 3
#: a grid point within this fraction of a step of a stamp takes the stamp's value exactly
ON_STAMP = 1e-6


def _rate_switch(gaps: np.ndarray) -> bool:
    """True when RATE_SWITCH_RUN or more consecutive steps are gaps (a slower rate)."""
    if gaps.size < RATE_SWITCH_RUN:
        return False
    runs = np.diff(gaps) == 1
    count = 0
    for step in runs:
        count = count + 1 if step else 0
        if count >= RATE_SWITCH_RUN - 1:
            return True
    return False


def fine_step(tk: np.ndarray) -> float:
    """The finest sampling step of increasing stamps (m,), s: the median of the steps up to
    twice the 1st-percentile step, then refined to the fixed point ``h = median of the steps
    from (2 - GAP_FACTOR) h to GAP_FACTOR h`` (the steps of the finest rate, a window
    symmetric about h, so a symmetric jitter keeps its median; a slower rate's steps and lost
    rows left out). Without the refinement a jittered clock's step came out short: stamps of a 100 Hz
    logger with a jitter of +-3 ms (steps 4-16 ms) have a 1st-percentile step of 4.9 ms, and
    the median of the steps up to 9.7 ms is 8.0 ms (a 125 Hz grid, a fifth of its samples
    invented between stamps); the fixed point is 10.0 ms."""
    dt = np.diff(tk)
    low = float(np.quantile(dt, 0.01))
    h = float(np.median(dt[dt <= 2.0 * low]))
    for _ in range(FINE_STEP_ITERATIONS):
        refined = float(np.median(dt[((2.0 - GAP_FACTOR) * h <= dt) & (dt <= GAP_FACTOR * h)]))
        if refined == h:
            break
        h = refined
    return h


def resample_grid(tk: np.ndarray) -> tuple[float, float, int]:
    """(t0, h, m) of the uniform grid an irregular phase is resampled onto (module docstring)."""
    h = fine_step(tk)
    cycles = (tk - tk[0]) / h
    centre = float(np.angle(np.mean(np.exp(2j * np.pi * cycles))) / (2.0 * np.pi))
    offset = (cycles - centre + 0.5) % 1.0 - 0.5          # each stamp's phase about the circular mean
    phase = (float(np.median(offset)) + centre) * h % h   # the majority's phase (robust to outliers)
    if h - phase < ON_STAMP * h:
        phase = 0.0
    t0 = float(tk[0] + phase)
    m = int(np.floor((tk[-1] - t0) / h + ON_STAMP)) + 1
    return t0, h, m


def interpolation(tk: np.ndarray, t0: float, h: float, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(left index (m,), weight of the right neighbour (m,)) of each grid point in the stamps
    ``tk``; weight 0 means the grid point is on stamp ``left``."""
    grid = t0 + h * np.arange(m)
    right = np.clip(np.searchsorted(tk, grid, side="right"), 1, tk.size - 1)
    left = right - 1
    weight = (grid - tk[left]) / (tk[right] - tk[left])
    weight = np.clip(weight, 0.0, 1.0)
    on_left = np.abs(grid - tk[left]) <= ON_STAMP * h
    on_right = np.abs(tk[right] - grid) <= ON_STAMP * h
    weight[on_left] = 0.0
    left = np.where(on_right & ~on_left, right, left)
    weight[on_right & ~on_left] = 0.0
    return left, weight


def interpolate(values: np.ndarray, left: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values`` (stamps) onto the grid of :func:`interpolation`;
    exact on stamps, NaN where a neighbour that takes part is NaN."""
    a = values[left]
    b = values[np.minimum(left + 1, values.size - 1)]
    with np.errstate(invalid="ignore"):
        mixed = (1.0 - weight) * a + weight * b
    return np.where(weight == 0.0, a, mixed)


def _resampled(tk: np.ndarray, n_unstamped: int) -> TimeFrame:
    t0, h, m = resample_grid(tk)
    _, weight = interpolation(tk, t0, h, m)
    empty = np.zeros(0, dtype=np.int64)
    return TimeFrame(t0, h, empty, empty, 0, n_grid=m, n_interpolated=int(np.count_nonzero(weight)),
                     n_unstamped=n_unstamped)
