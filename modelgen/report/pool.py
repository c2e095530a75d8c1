"""Figures drawn in worker processes, so the report does not wait for them one by one.

A figure is a :class:`_Drawing`: a module-level drawing function of :mod:`.figures` (or
another module) and its plain arguments (arrays, dicts, strings), which pickle. A
:class:`FigurePool` is started while the study runs (its workers import matplotlib on the
other core), draws figures as soon as their inputs are ready (:meth:`FigurePool.prefetch`)
and the rest of the report's at once; the PNG bytes are the same as drawn in this process
(the same code, the same Agg canvas, no state shared between figures). A figure drawn
before, by the same code from the same arguments, is read from the figure cache
(:mod:`.figcache`) instead: a warm run of an unchanged study draws none and starts no
worker. Where worker processes cannot be started or die (or a drawing does not pickle),
the figure is drawn here instead; an error of a drawing function itself then propagates
as it would in this process.
"""

from __future__ import annotations

import concurrent.futures
import concurrent.futures.process
import multiprocessing
import threading
from collections.abc import Callable
from dataclasses import dataclass

from ..runtime.executor import usable_cpus
from ..runtime.orphans import exit_with_parent
from . import figcache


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


def _done(value) -> concurrent.futures.Future:
    future: concurrent.futures.Future = concurrent.futures.Future()
    future.set_result(value)
    return future


def _ready() -> bool:
    """Worker start-up: import the figure code (matplotlib) and draw a small figure (fonts,
    text layout caches) before the first figure of the report is asked for."""
    from . import figures

    figures.mean_cof_histogram([0.4, 0.5])
    return True


def _warm_worker() -> None:
    """The initializer of every figure worker: :func:`_ready`, whichever task the worker
    takes first; a failure here only costs the first figure that time. The worker ends
    with the process that started it (:func:`~modelgen.runtime.orphans.exit_with_parent`)."""
    exit_with_parent()
    try:
        _ready()
    except Exception:  # the figure's own error then shows where it is drawn
        pass


def _nothing() -> bool:
    return True


class _Pending:
    """The PNG bytes of submitted drawings, in submission order (:meth:`result`).

    ``futures``: one per drawing (None: draw it here); ``keys``: the drawings' cache keys
    (:mod:`.figcache`), None for those read from the cache (nothing to store)."""

    def __init__(self, drawings: list, futures: list | None, keys: list | None = None):
        self.drawings = drawings
        self.futures = futures if futures is not None else [None] * len(drawings)
        self.keys = keys if keys is not None else [None] * len(drawings)

    def result(self) -> list[bytes]:
        out = []
        for drawing, future, name in zip(self.drawings, self.futures, self.keys):
            try:
                png = future.result() if future is not None else drawing()
            except Exception:  # the worker died, or the drawing did not pickle: draw it here (a
                png = drawing()  # drawing's own error then propagates as it would here)
            figcache.put(name, png)
            out.append(png)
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
        self._prefetched: dict[str, concurrent.futures.Future] = {}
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

    def start_unless_cached(self) -> None:
        """:meth:`start`, unless the figure cache holds figures already (:mod:`.figcache`): a
        study run before likely finds its figures there, and the workers then start only
        for the first figure that is not (:meth:`prefetch`, :meth:`submit`)."""
        if not figcache.any_cached():
            self.start()

    def prefetch(self, drawings: list[_Drawing]) -> None:
        """Start drawing ``drawings`` now, before the report asks for them (while the study
        computes what the other figures need). :meth:`submit` takes a prefetched figure's
        result when its drawing is the same (the same function and arguments, compared by
        their cache key), and draws it again otherwise. Figures in the cache are not drawn."""
        for drawing in drawings:
            name = figcache.key(drawing)
            if name is None or name in self._prefetched or figcache.has(name):
                continue
            self.start()
            if self._pool is None:
                return
            try:
                self._prefetched[name] = self._pool.submit(_call, drawing)
            except (concurrent.futures.process.BrokenProcessPool, RuntimeError, OSError):
                return

    def submit(self, drawings: list[_Drawing]) -> _Pending:
        """Start drawing ``drawings``; ``.result()`` gives their PNG bytes in order (those in
        the figure cache read from it, the others drawn and stored there)."""
        drawings = list(drawings)
        futures, keys = [], []
        for drawing in drawings:
            name = figcache.key(drawing)
            cached = figcache.get(name)
            if cached is not None:
                futures.append(_done(cached))
                keys.append(None)
            else:
                futures.append(self._prefetched.pop(name, None))
                keys.append(name)
        if any(f is None for f in futures):
            self.start()
        for i, drawing in enumerate(drawings):
            if futures[i] is None and self._pool is not None:
                try:
                    futures[i] = self._pool.submit(_call, drawing)
                except (concurrent.futures.process.BrokenProcessPool, RuntimeError, OSError):
                    break   # the rest are drawn here
        return _Pending(drawings, futures, keys)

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
