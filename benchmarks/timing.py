"""Timing helper shared by the benchmark scripts (run them from the repository root)."""

from __future__ import annotations

import os
import time


def timed(fn, repeat: int = 1):
    """``(best wall seconds, last result)`` of ``repeat`` calls of ``fn()``."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def load_average() -> str:
    """The 1-, 5- and 15-minute load averages, ``"0.52 0.61 0.70"`` (``"unknown"`` where the
    platform has none): benchmarks print it beside their timings."""
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"
