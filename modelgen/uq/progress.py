"""Stage timing and progress: a tqdm bar on a terminal, plain log lines otherwise.

``Stages`` records wall time per stage (seconds) for the summary's provenance, and the
CPU time of this process per stage (``cpu``: on a busy machine the wall time measures the
other programs too).
"""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager


class Stages:
    """Times named stages; reports progress unless ``quiet``.

    ``stream`` defaults to stderr; a bar is drawn only when it is a TTY.
    """

    def __init__(self, quiet: bool = False, stream=None):
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.timings: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self._start = time.perf_counter()

    @property
    def tty(self) -> bool:
        isatty = getattr(self.stream, "isatty", None)
        return bool(isatty and isatty())

    def log(self, message: str) -> None:
        if not self.quiet:
            print(f"modelgen: {message}", file=self.stream, flush=True)

    @contextmanager
    def stage(self, name: str, total: int | None = None, unit: str = "task"):
        """Context yielding ``advance(k)`` (``k`` more of ``total`` items of ``unit`` done); the
        elapsed time is stored under ``name``."""
        t0, c0 = time.perf_counter(), time.process_time()
        bar = None
        done = [0]
        if not self.quiet and self.tty and total:
            from tqdm import tqdm

            bar = tqdm(total=total, desc=name, file=self.stream, leave=False, unit=unit)
        elif total:
            self.log(f"{name}: {total} {unit}s")

        def advance(k: int = 1) -> None:
            done[0] += k
            if bar is not None:
                bar.update(k)

        try:
            yield advance
        finally:
            if bar is not None:
                bar.close()
            dt = time.perf_counter() - t0
            self.timings[name] = self.timings.get(name, 0.0) + dt
            self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c0
        self.log(f"{name}: done in {dt:.2f} s")

    def total(self) -> float:
        """Seconds since construction."""
        return time.perf_counter() - self._start
