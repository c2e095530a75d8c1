"""One interface for spreading independent tasks: in-process, local processes, Dask.

Work is cut into chunks by :func:`chunks` (fixed size, independent of the executor), each
task sees only its own inputs (seeds travel with the task), and :meth:`Executor.map`
returns results in input order, so numbers are identical whichever executor runs them.

Failures: a task that raises, a worker process that dies and a Dask worker or
scheduler that is lost are passed to ``on_error(item, exception)`` when the caller gives
one (its return value stands in for the result: the study records the reason for the
applications of that chunk); without it, they end the map with one
:class:`~modelgen.errors.ExecutionError` line. A scheduler that cannot be reached is one
:class:`~modelgen.errors.UserError` line naming the address.
"""

from __future__ import annotations

import concurrent.futures
import concurrent.futures.process
import multiprocessing
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

from ..errors import ExecutionError, UserError
from .orphans import exit_with_parent


def describe_failure(exc: BaseException) -> str:
    """One line for a failed task: the exception's type and first line."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _failed(kind: str, exc: BaseException) -> ExecutionError:
    return ExecutionError(f"a task failed in the {kind} executor: {describe_failure(exc)}")


def chunks(items: Sequence, size: int) -> list[list]:
    """Consecutive chunks of ``size`` items (the last may be shorter); deterministic."""
    size = max(int(size), 1)
    items = list(items)
    return [items[i:i + size] for i in range(0, len(items), size)]


def iter_chunks(items: Iterable, size: int, into: list | None = None) -> Iterator[list]:
    """The chunks of :func:`chunks`, each yielded as soon as ``items`` (an iterator: the
    applications as a file is read) has produced it; ``into``: a list each item is also
    appended to as it comes (the caller keeps them all)."""
    size, part = max(int(size), 1), []
    for item in items:
        part.append(item)
        if into is not None:
            into.append(item)
        if len(part) == size:
            yield part
            part = []
    if part:
        yield part


class Executor:
    """Runs ``fn`` over items; subclasses choose where. Use as a context manager."""

    kind = "in-process"
    workers = 1
    #: whether tasks run in other processes (True for the process pool and Dask)
    spreads = False

    def map(self, fn: Callable[[Any], Any], items: Iterable, progress: Callable[[int], None] | None = None,
            on_error: Callable[[Any, BaseException], Any] | None = None) -> list:
        """``[fn(item) for item in items]`` in input order; ``progress(1)`` after each result.

        In this process an exception propagates as it is unless ``on_error`` is given.
        """
        out = []
        for item in items:
            try:
                out.append(fn(item))
            except Exception as exc:
                if on_error is None:
                    raise
                out.append(on_error(item, exc))
            if progress:
                progress(1)
        return out

    def map_soon(self, fn: Callable[[Any], Any], items: Iterable,
                 on_error: Callable[[Any, BaseException], Any] | None = None) -> Mapped:
        """:meth:`map` started now where the tasks run in other processes, each item handed to a
        worker as soon as ``items`` yields it (a generator's items are sent while it produces
        the next: the fits start while the file is read); here ``items`` is only consumed
        now and the work done by :meth:`Mapped.result`, as :meth:`map` does it."""
        items = list(items)
        return Mapped(lambda progress: self.map(fn, items, progress=progress, on_error=on_error))

    def warm(self, fn: Callable[[], Any]) -> None:
        """Let every worker run ``fn()`` (imports, caches) before the first :meth:`map`, while
        this process does other work; its result and errors are ignored. Nothing to do here."""

    def submit(self, fn: Callable[[], Any]) -> concurrent.futures.Future | None:
        """Start ``fn()`` in a worker now and return its future, or None where this executor
        has no worker of its own to spare (in-process, Dask): the caller then does it itself."""
        return None

    def describe(self) -> dict:
        """Kind and worker count, for provenance."""
        return {"kind": self.kind, "workers": self.workers}

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class ProcessExecutor(Executor):
    """Local worker processes (``spawn`` start method: safe with threads in the parent)."""

    kind = "processes"
    spreads = True

    def __init__(self, workers: int):
        self.workers = int(workers)
        self._pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"), initializer=exit_with_parent)

    def warm(self, fn):
        """Start the worker processes now, each running ``fn()`` once (one task per worker: a
        worker busy with one does not take the next, so each starts and takes one)."""
        try:
            for _ in range(self.workers):
                self._pool.submit(fn)
        except (concurrent.futures.process.BrokenProcessPool, RuntimeError, OSError):
            pass  # map then reports the broken pool per task

    def submit(self, fn):
        try:
            return self._pool.submit(fn)
        except (concurrent.futures.process.BrokenProcessPool, RuntimeError, OSError):
            return None

    def map(self, fn, items, progress=None, on_error=None):
        return self.map_soon(fn, items, on_error).result(progress)

    def map_soon(self, fn, items, on_error=None):
        kept, futures = [], []
        for item in items:       # each submitted as it comes: a worker starts on it at once
            kept.append(item)
            try:
                futures.append(self._pool.submit(fn, item))
            except concurrent.futures.process.BrokenProcessPool as exc:
                futures.append(_failed_future(exc))

        def collect(progress):
            if progress:
                for _ in concurrent.futures.as_completed(futures):
                    progress(1)
            out = []
            for item, future in zip(kept, futures):
                try:
                    out.append(future.result())
                except Exception as exc:  # the task raised, or its worker process died (BrokenProcessPool)
                    if on_error is None:
                        raise _failed(self.kind, exc) from None
                    out.append(on_error(item, exc))
            return out
        return Mapped(collect)

    def close(self):
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor(Executor):
    """Tasks on an existing ``dask.distributed`` scheduler (``tcp://host:port``)."""

    kind = "dask"
    spreads = True

    def __init__(self, address: str, timeout: float = 10.0):
        from dask.distributed import Client

        try:
            self._client = Client(address, timeout=timeout, set_as_default=False)
            self.workers = len(self._client.scheduler_info().get("workers", {}))
        except Exception as exc:  # OSError, TimeoutError, ValueError (bad address), CommClosedError, ...
            raise UserError(f"cannot connect to the Dask scheduler within {timeout:g} s: "
                            f"{describe_failure(exc)}", source=address) from None
        self.address = address

    def map(self, fn, items, progress=None, on_error=None):
        items = list(items)
        try:
            futures = self._client.map(fn, items, pure=False)
        except Exception as exc:
            raise _failed(self.kind, exc) from None
        out = []
        for item, future in zip(items, futures):  # in input order; later results are computed meanwhile
            try:
                out.append(future.result())
            except Exception as exc:  # the task raised, or its worker/the scheduler was lost
                if on_error is None:
                    raise _failed(self.kind, exc) from None
                out.append(on_error(item, exc))
            if progress:
                progress(1)
        return out

    def describe(self):
        return {"kind": self.kind, "workers": self.workers, "scheduler": self.address}

    def close(self):
        self._client.close()


class Mapped:
    """The results of :meth:`Executor.map_soon`: :meth:`result` (called once) waits for them
    (in input order, ``progress(1)`` after each) and returns them, as :meth:`Executor.map`
    does; it then lets go of the items (the study's sample arrays are freed after the fits)."""

    def __init__(self, collect: Callable[[Callable[[int], None] | None], list]):
        self._collect = collect

    def result(self, progress: Callable[[int], None] | None = None) -> list:
        collect, self._collect = self._collect, None
        if collect is None:
            raise RuntimeError("the results of this map were taken already")
        return collect(progress)


def _failed_future(exc: BaseException) -> concurrent.futures.Future:
    future: concurrent.futures.Future = concurrent.futures.Future()
    future.set_exception(exc)
    return future


#: work counted as large enough for a default second worker: this many applications (``modelgen
#: fit``), or this many bytes of measurement files (``modelgen run``, decided before the file is
#: read; the built-in procedure, 461 applications in 83 MB, is large). Two spawned workers cost
#: about 0.6 s of start-up against about 10 ms per application and model on one core
AUTO_MIN_APPLICATIONS = 100
AUTO_MIN_BYTES = 16 << 20
#: a default second worker only where the other programs leave a CPU free: they use less than
#: the CPUs minus this (on 2 CPUs: less than half a CPU). Measured on 2 cores (docs/study.md):
#: two workers won where no other program ran, and lost with one other CPU-bound program
#: running (load 1.2-2.3) and at load 2.5-7.7
AUTO_IDLE_MARGIN = 1.5


def _cpu_sample():
    """``(monotonic s, busy CPU-seconds of the machine, CPU-seconds of this process)`` from
    ``/proc/stat`` and ``os.times``, or None where there is no ``/proc/stat``."""
    import os
    import time

    try:
        with open("/proc/stat") as fh:
            fields = fh.readline().split()
        if not fields or fields[0] != "cpu":
            return None
        ticks = [int(x) for x in fields[1:9]]
        idle = ticks[3] + (ticks[4] if len(ticks) > 4 else 0)          # idle + iowait
        own = os.times()
        return time.monotonic(), (sum(ticks) - idle) / os.sysconf("SC_CLK_TCK"), own.user + own.system
    except (OSError, ValueError, IndexError, AttributeError):
        return None


#: the machine's CPU counters when this module was imported (a command imports it first): the
#: start of the window :func:`others_busy` measures
_STARTED = _cpu_sample()


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the platform has one)."""
    import os

    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def others_busy(since=None) -> float | None:
    """How many CPUs the other programs kept busy since ``since`` (a :func:`_cpu_sample`;
    default: this module's import, the command's start): the machine's busy CPU time less this
    process's, over the wall time. Unlike the load average it does not count this user's
    previous runs that have ended. None without ``/proc/stat`` or for a window under 0.1 s."""
    a, b = since or _STARTED, _cpu_sample()
    if a is None or b is None or b[0] - a[0] < 0.1:
        return None
    return max(0.0, ((b[1] - a[1]) - (b[2] - a[2])) / (b[0] - a[0]))


def auto_workers(large: bool, cpus: int | None = None, load: float | None = None,
                 busy: float | None = None) -> int:
    """The number of local worker processes when none is given: two when the work is
    ``large`` and the other programs leave a CPU free — at least two usable CPUs, and the
    CPUs the other programs kept busy since the command started (:func:`others_busy`;
    ``busy`` overrides it) below ``cpus - AUTO_IDLE_MARGIN``, on two CPUs below half a CPU;
    where that is not measurable, the one-minute load average (``os.getloadavg``; ``load``
    overrides it) below the same bound — else 1 (in this process). Never more than two: the
    fits' chunks are small, and a third worker on a machine with more CPUs gains less than
    its start-up. The numbers do not depend on it (every executor gives the same results)."""
    import os

    if not large:
        return 1
    if cpus is None:
        cpus = usable_cpus()
    if cpus < 2:
        return 1
    if busy is None and load is None:
        busy = others_busy()
    if busy is not None:
        return 2 if busy < cpus - AUTO_IDLE_MARGIN else 1
    if load is None:
        try:
            load = os.getloadavg()[0]
        except (AttributeError, OSError):   # no load average on this platform: stay in this process
            return 1
    return 2 if load < cpus - AUTO_IDLE_MARGIN else 1


def auto_executor(large: bool) -> Executor:
    """The executor when none is asked for: :func:`auto_workers` local processes, or this
    process where that is one or where worker processes cannot be created here (no
    semaphores in a sandbox: the work then runs here instead of failing)."""
    if auto_workers(large) < 2:
        return Executor()
    try:
        return ProcessExecutor(2)
    except (OSError, ImportError, NotImplementedError):
        return Executor()


def make_executor(workers: int | None = None, scheduler: str | None = None, timeout: float = 10.0) -> Executor:
    """In-process (default), ``workers`` > 1 local processes, or a Dask scheduler address."""
    if workers is not None and scheduler is not None:
        raise UserError("give either --workers or --scheduler, not both")
    if scheduler:
        return DaskExecutor(scheduler, timeout=timeout)
    if workers is not None and int(workers) < 1:
        raise UserError(f"--workers must be at least 1, got {workers}")
    if workers and int(workers) > 1:
        return ProcessExecutor(int(workers))
    return Executor()


def map_or_here(executor: Executor | None, fn: Callable[[Any], Any], tasks: list) -> list:
    """``[fn(task) for task in tasks]`` over ``executor`` (None, or no tasks: in this
    process); a task whose worker failed runs again here, so the results are the same
    wherever each ran (``fn`` must give the same numbers in any process)."""
    if executor is None or not tasks:
        return [fn(task) for task in tasks]
    return executor.map(fn, tasks, on_error=lambda task, exc: fn(task))
