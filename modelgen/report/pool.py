"""Figures drawn in worker processes, so the report does not wait for them one by one.

A figure is a :class:`_Drawing`: a module-level drawing function of :mod:`.figures` (or
another module) and its plain arguments (arrays, dicts, strings), which pickle. A
:class:`FigurePool` is started before the study (its workers import matplotlib while the
study runs on the other core) and draws every figure of the report at once; the PNG
bytes are the same as drawn in this process (the same code, the same Agg canvas, no
state shared between figures). Where worker processes cannot be started or die (or a
drawing does not pickle), the figure is drawn here instead; an error of a drawing
function itself then propagates as it would in this process.
"""

from __future__ import annotations

import concurrent.futures
import concurrent.futures.process
import multiprocessing
import os
import pickle
import threading
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class _Drawing:
    """``fn(*args)`` -> PNG bytes, not drawn yet (picklable when ``fn`` is module-level)."""

    fn: Callable
    args: tuple

    def __init__(self, fn: Callable, *args):
        object.__setattr__(self, "fn", fn)
        object.__setattr__(self, "args", args)

    def __call__(self) -> bytes:
        return self.fn(*self.args)


def _call(drawing: _Drawing) -> bytes:
    return drawing()


def _key(drawing: _Drawing) -> bytes | None:
    """The pickled bytes of a drawing (what a worker receives), or None if it does not pickle."""
    try:
        return pickle.dumps(drawing, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # a lambda, a local function: drawn here by submit's fallback
        return None


def _ready() -> bool:
    """Worker start-up: import the figure code (matplotlib) and draw a small figure (fonts,
    text layout caches) before the first figure of the report is asked for."""
    from . import figures

    figures.mean_cof_histogram([0.4, 0.5])
    return True


def _warm_worker() -> None:
    """The initializer of every figure worker: :func:`_ready`, whichever task the worker
    takes first; a failure here only costs the first figure that time."""
    try:
        _ready()
    except Exception:  # the figure's own error then shows where it is drawn
        pass


def _nothing() -> bool:
    return True


def usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


class _Pending:
    """The PNG bytes of submitted drawings, in submission order (:meth:`result`)."""

    def __init__(self, drawings: list, futures: list | None):
        self.drawings, self.futures = drawings, futures

    def result(self) -> list[bytes]:
        if self.futures is None:
            return [d() for d in self.drawings]
        out = []
        for drawing, future in zip(self.drawings, self.futures):
            try:
                out.append(future.result())
            except Exception:  # the worker died, or the drawing did not pickle: draw it here (a
                out.append(drawing())  # drawing's own error then propagates as it would here)
        return out


class FigurePool:
    """Worker processes (``spawn``) that draw figures; a context manager.

    ``workers``: number of processes (default: the usable CPUs, at most 2 — the report has
    about a dozen figures of 0.1–0.5 s each). With one usable CPU, or ``workers=0``, no
    process is started and :meth:`submit` draws in this process.

    ``start=False``: the processes start at :meth:`start` (or the first :meth:`submit`), e.g.
    once the work they would compete with for the CPUs is done.
    """

    def __init__(self, workers: int | None = None, start: bool = True):
        n = min(2, usable_cpus()) if workers is None else int(workers)
        self.workers = n if n > 1 or workers is not None else 0
        self._pool = None
        self._started = False
        self._prefetched: dict[bytes, concurrent.futures.Future] = {}
        if start:
            self.start()

    def start(self) -> None:
        """Start the worker processes (once; each imports matplotlib and draws a warm-up
        figure as it starts). They start one after the other, the next once the one before
        is warm: with two CPUs the study's own process keeps one to itself, instead of
        sharing both with two workers importing at once (which slowed its start-up and
        data stage by a third)."""
        if self._started:
            return
        self._started = True
        if self.workers > 0:
            try:
                self._pool = concurrent.futures.ProcessPoolExecutor(
                    max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                    initializer=_warm_worker)
                first = self._pool.submit(_nothing)   # starts the first worker
            except (OSError, RuntimeError):
                self._pool = None
                return
            if self.workers > 1:
                threading.Thread(target=self._grow, args=(first,), daemon=True).start()

    def _grow(self, first: concurrent.futures.Future) -> None:
        """Once the first worker is warm, start the others: a pool starts a process for a
        task only when no worker is idle, so ``workers`` tasks at once start ``workers - 1``
        more (each warmed by its initializer)."""
        try:
            first.result()
            pool = self._pool
            if pool is not None:
                for _ in range(self.workers):
                    pool.submit(_nothing)
        except Exception:  # a broken or closed pool: the figures are drawn here (see submit)
            pass

    def prefetch(self, drawings: list[_Drawing]) -> None:
        """Start drawing ``drawings`` now, before the report asks for them (while the study
        computes what the other figures need). :meth:`submit` takes a prefetched figure's
        result when its drawing is the same (the same function and arguments, compared by
        their pickled bytes), and draws it again otherwise."""
        self.start()
        if self._pool is None:
            return
        for drawing in drawings:
            key = _key(drawing)
            if key is None or key in self._prefetched:
                continue
            try:
                self._prefetched[key] = self._pool.submit(_call, drawing)
            except (concurrent.futures.process.BrokenProcessPool, RuntimeError, OSError):
                return

    def submit(self, drawings: list[_Drawing]) -> _Pending:
        """Start drawing ``drawings``; ``.result()`` gives their PNG bytes in order."""
        drawings = list(drawings)
        self.start()
        if self._pool is None:
            return _Pending(drawings, None)
        try:
            return _Pending(drawings, [self._prefetched.pop(_key(d), None) or self._pool.submit(_call, d)
                                       for d in drawings])
        except (concurrent.futures.process.BrokenProcessPool, RuntimeError, OSError):
            return _Pending(drawings, None)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def draw(items: list, pool: FigurePool | None = None) -> list:
    """``items`` (:class:`~.html.FigureItem` whose ``png`` is a :class:`_Drawing`) with their PNG bytes."""
    from dataclasses import replace

    pending = pool.submit([it.png for it in items]) if pool is not None else _Pending([it.png for it in items], None)
    return [replace(it, png=png) for it, png in zip(items, pending.result())]
