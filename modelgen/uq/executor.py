"""One interface for spreading independent tasks: in-process, local processes, Dask.

Work is cut into chunks by :func:`chunks` (fixed size, independent of the executor), each
task sees only its own inputs (seeds travel with the task), and :meth:`Executor.map`
returns results in input order, so numbers are identical whichever executor runs them.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from ..errors import UserError


def chunks(items: Sequence, size: int) -> list[list]:
    """Consecutive chunks of ``size`` items (the last may be shorter); deterministic."""
    size = max(int(size), 1)
    items = list(items)
    return [items[i:i + size] for i in range(0, len(items), size)]


class Executor:
    """Runs ``fn`` over items; subclasses choose where. Use as a context manager."""

    kind = "in-process"
    workers = 1

    def map(self, fn: Callable[[Any], Any], items: Iterable, progress: Callable[[int], None] | None = None) -> list:
        """``[fn(item) for item in items]`` in input order; ``progress(1)`` after each result."""
        out = []
        for item in items:
            out.append(fn(item))
            if progress:
                progress(1)
        return out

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

    def __init__(self, workers: int):
        self.workers = int(workers)
        self._pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"))

    def map(self, fn, items, progress=None):
        futures = [self._pool.submit(fn, item) for item in items]
        if progress:
            for _ in concurrent.futures.as_completed(futures):
                progress(1)
        return [f.result() for f in futures]

    def close(self):
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor(Executor):
    """Tasks on an existing ``dask.distributed`` scheduler (``tcp://host:port``)."""

    kind = "dask"

    def __init__(self, address: str, timeout: float = 10.0):
        from dask.distributed import Client

        try:
            self._client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise UserError(f"cannot connect to the Dask scheduler: {exc}", source=address) from None
        self.address = address
        self.workers = len(self._client.scheduler_info().get("workers", {}))

    def map(self, fn, items, progress=None):
        futures = self._client.map(fn, list(items), pure=False)
        out = []
        for future in futures:  # in input order; later results are computed meanwhile
            out.append(future.result())
            if progress:
                progress(1)
        return out

    def describe(self):
        return {"kind": self.kind, "workers": self.workers, "scheduler": self.address}

    def close(self):
        self._client.close()


def make_executor(workers: int | None = None, scheduler: str | None = None) -> Executor:
    """In-process (default), ``workers`` > 1 local processes, or a Dask scheduler address."""
    if workers is not None and scheduler is not None:
        raise UserError("give either --workers or --scheduler, not both")
    if scheduler:
        return DaskExecutor(scheduler)
    if workers is not None and int(workers) < 1:
        raise UserError(f"--workers must be at least 1, got {workers}")
    if workers and int(workers) > 1:
        return ProcessExecutor(int(workers))
    return Executor()
