"""Checks inside one application: finite values, uniform time, physical plausibility.

A problem found here never raises: the application is marked ``failed`` with a reason
naming the column, the file row and the time, and it stays in every output table.
File-level problems (columns, types, application ids) are checked in :mod:`.read`.
"""

from __future__ import annotations

import numpy as np

#: fewer samples than this and an application cannot be fitted
MIN_SAMPLES = 100
#: a time step longer than this many median steps is a gap
GAP_FACTOR = 1.5
#: sample times may deviate from the fitted uniform grid by this fraction of a step
#: (covers time stamps rounded to a resolution of up to half a step)
GRID_TOLERANCE = 0.25
#: physically possible coefficient of friction
MU_RANGE = (0.0, 2.0)
#: absolute zero, °C
ABSOLUTE_ZERO_C = -273.15

SIGNALS = ("time", "mu", "temperature", "normal_force", "velocity")


def _where(first_row: int, k: int, time: np.ndarray) -> str:
    t = time[k] if np.isfinite(time[k]) else float("nan")
    return f"row {first_row + k} (t={t:.6g} s)"


def _nonfinite(name: str, values: np.ndarray, first_row: int, time: np.ndarray) -> str | None:
    bad = ~np.isfinite(values)
    if not bad.any():
        return None
    idx = np.flatnonzero(bad)
    k = idx[0]
    run_end = k
    while run_end + 1 < len(values) and bad[run_end + 1]:
        run_end += 1
    return (f"NaN/inf in {name}: {len(idx)} sample(s), first run of {run_end - k + 1} "
            f"from {_where(first_row, k, time)}")


def sampling_step(time: np.ndarray) -> float:
    """Median sampling step of a time vector (n,), s; NaN when fewer than 2 samples."""
    if len(time) < 2:
        return float("nan")
    return float(np.median(np.diff(time)))


def grid_deviation(time: np.ndarray) -> tuple[int, float, float]:
    """Least-squares uniform grid t0 + k*h through time (n,): (index of the largest
    deviation, that deviation in s, fitted step h in s)."""
    k = np.arange(len(time), dtype=np.float64)
    h, t0 = np.polyfit(k, time - time[0], 1)
    resid = np.abs(time - time[0] - t0 - h * k)
    i = int(np.argmax(resid))
    return i, float(resid[i]), float(h)


def _time_problems(time: np.ndarray, first_row: int) -> list[str]:
    dt = np.diff(time)
    problems = []
    back = np.flatnonzero(dt < 0)
    if back.size:
        k = back[0] + 1
        problems.append(f"time runs backwards at {_where(first_row, k, time)}: "
                        f"{time[k - 1]:.6g} s -> {time[k]:.6g} s ({back.size} time(s))")
    same = np.flatnonzero(dt == 0)
    if same.size:
        k = same[0] + 1
        problems.append(f"time stamp repeated at {_where(first_row, k, time)} ({same.size} time(s))")
    h = sampling_step(time)
    if not h > 0:
        return problems
    gaps = np.flatnonzero(dt > GAP_FACTOR * h)
    if gaps.size:
        k = gaps[0] + 1
        problems.append(f"gap of {dt[gaps[0]]:.6g} s (sampling step {h:.6g} s) before "
                        f"{_where(first_row, k, time)} ({gaps.size} gap(s))")
    if not problems:
        k, dev, h_fit = grid_deviation(time)
        if dev > GRID_TOLERANCE * h_fit:
            problems.append(f"sampling not uniform: sample times off the uniform grid by "
                            f"{dev:.3g} s ({dev / h_fit:.2g} steps) at {_where(first_row, k, time)}")
    return problems


def _range_problems(arrays: dict, first_row: int) -> list[str]:
    time = arrays["time"]
    problems = []
    checks = (
        ("normal_force", lambda v: v < 0, "negative normal force"),
        ("mu", lambda v: (v < MU_RANGE[0]) | (v > MU_RANGE[1]),
         f"mu outside [{MU_RANGE[0]:g}, {MU_RANGE[1]:g}]"),
        ("temperature", lambda v: v < ABSOLUTE_ZERO_C, "temperature below absolute zero"),
    )
    for name, test, label in checks:
        values = arrays[name]
        bad = np.flatnonzero(test(values))
        if bad.size:
            k = bad[0]
            problems.append(f"{label}: {values[k]:.6g} at {_where(first_row, k, time)} "
                            f"({bad.size} sample(s))")
    return problems


def check_application(arrays: dict, first_row: int) -> tuple[str, str, float]:
    """Validate one application.

    arrays: column name -> float64 (n,) for :data:`SIGNALS`; first_row: 1-based file row
    of its first sample. Returns (status "ok" | "failed", reason ("" if ok; problems
    joined by "; "), sampling rate in Hz (NaN if it cannot be determined)).
    """
    time = arrays["time"]
    n = len(time)
    problems = []
    if n < MIN_SAMPLES:
        problems.append(f"too short: {n} sample(s), need at least {MIN_SAMPLES}")
    for name in SIGNALS:
        msg = _nonfinite(name, arrays[name], first_row, time)
        if msg:
            problems.append(msg)
    finite_time = bool(np.isfinite(time).all())
    if finite_time and n >= 2:
        problems += _time_problems(time, first_row)
    problems += _range_problems(arrays, first_row)
    if not problems and n >= 2:
        h = grid_deviation(time)[2]   # clean: the fitted step, robust to rounded stamps
    else:
        h = sampling_step(time[np.isfinite(time)])
    rate = 1.0 / h if h > 0 else float("nan")
    return ("failed" if problems else "ok"), "; ".join(problems), rate
