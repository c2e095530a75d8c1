"""Stage timing and progress: a tqdm bar on a terminal, periodic log lines otherwise.

``Stages`` records wall time per stage (seconds) for the summary's provenance, and the
CPU time of this process per stage (``cpu``: on a busy machine the wall time measures the
other programs too). Its lines go
through the ``modelgen.progress`` logger (:mod:`modelgen.runtime.logs`): at INFO the start
(``<stage>: <n> <unit>s``) and end (``<stage>: done in <t> s``) of each stage and, off a
terminal, a progress line (``<stage>: <k>/<n> <unit>s (<p> %)``) when at least
:data:`PROGRESS_INTERVAL` seconds have passed since the stage's last line; at DEBUG also a
line at each further tenth of the stage.
"""

from __future__ import annotations

import logging
import sys
import time
from contextlib import contextmanager

from .wording import plural

_log = logging.getLogger("modelgen.progress")

#: seconds between two progress lines of one stage off a terminal
PROGRESS_INTERVAL = 2.0


class Stages:
    """Times named stages; reports progress unless ``quiet``.

    ``stream`` (default stderr) is where a bar is drawn, only when it is a TTY and the
    ``modelgen`` logger shows INFO; ``announce`` is the level of the start and end lines
    (``logging.DEBUG`` keeps a command's default output to its result and the progress of
    the steps that last).
    """

    def __init__(self, quiet: bool = False, stream=None, announce: int = logging.INFO,
                 interval: float | None = None):
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.announce = announce
        self.interval = PROGRESS_INTERVAL if interval is None else float(interval)
        self.timings: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self._start = time.perf_counter()
        self._after: dict[str, list] = {}
        self.published: dict = {}

    def after(self, name: str, fn) -> None:
        """Call ``fn()`` once, when the stage ``name`` next ends without an error (e.g. start
        work that would compete with that stage for the CPUs)."""
        self._after.setdefault(name, []).append(fn)

    def publish(self, key: str, value) -> None:
        """Make an intermediate result of the work available under ``published[key]`` (for
        an :meth:`after` callback that starts work on it early, e.g. drawing figures)."""
        self.published[key] = value

    @property
    def tty(self) -> bool:
        isatty = getattr(self.stream, "isatty", None)
        return bool(isatty and isatty())

    def log(self, message: str, level: int = logging.INFO) -> None:
        if not self.quiet:
            _log.log(level, message)

    @contextmanager
    def stage(self, name: str, total: int | None = None, unit: str = "task"):
        """Context yielding ``advance(k)`` (``k`` more of ``total`` items of ``unit`` done); the
        elapsed time is stored under ``name``."""
        t0, c0 = time.perf_counter(), time.process_time()
        bar = None
        state = {"done": 0, "last": t0, "tenth": 0}
        if not self.quiet and self.tty and total and _log.isEnabledFor(logging.INFO):
            from tqdm import tqdm

            bar = tqdm(total=total, desc=name, file=self.stream, leave=False, unit=unit)
        elif total:
            self.log(f"{name}: {total} {plural(total, unit)}", self.announce)

        def advance(k: int = 1) -> None:
            state["done"] += k
            if bar is not None:
                bar.update(k)
            elif total and not self.quiet and state["done"] < total:
                self._progress(name, total, unit, state)

        try:
            yield advance
        finally:
            if bar is not None:
                bar.close()
            dt = time.perf_counter() - t0
            self.timings[name] = self.timings.get(name, 0.0) + dt
            self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c0
        self.log(f"{name}: done in {dt:.2f} s", self.announce)
        for fn in self._after.pop(name, ()):
            fn()

    def _progress(self, name: str, total: int, unit: str, state: dict) -> None:
        now = time.perf_counter()
        done = state["done"]
        tenth = 10 * done // total
        level = None
        if now - state["last"] >= self.interval:
            level = logging.INFO
        elif tenth > state["tenth"]:
            level = logging.DEBUG
        if level is not None and _log.isEnabledFor(level):
            _log.log(level, f"{name}: {done}/{total} {plural(total, unit)} ({100 * done / total:.0f} %)")
            state["last"] = now
        state["tenth"] = max(state["tenth"], tenth)

    def total(self) -> float:
        """Seconds since construction."""
        return time.perf_counter() - self._start
