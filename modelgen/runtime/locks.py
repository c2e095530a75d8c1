"""One builder per cache entry across processes.

Cache entries are written atomically (:mod:`modelgen.runtime.atomic`), so two processes
that build the same entry at once never corrupt it; but both pay for it. Two pytest-xdist
workers starting on the same shipped model each derived it (1-3 s of sympy) and compiled
the eigen kernel's object (2-3 s of ``cc``) at the same moment, and a study's worker
processes can do the same. :func:`entry_lock` makes the second one wait for the first and
then read what it wrote.

The lock is an advisory ``flock`` on a file of its own under ``<cache>/locks/``: the
kernel releases it when its holder exits or dies, so a killed builder never leaves a lock
behind, and the entry itself is never touched by the lock. Where no lock can be taken (no
``fcntl``, a read-only or full cache folder, a file system without ``flock``) the block
runs without one: the atomic writes keep the entry whole, and the only cost is the work
done twice, as before.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no flock, the atomic writes alone
    fcntl = None


def lock_path(entry: Path) -> Path:
    """The lock file of cache entry ``<cache>/<folder>/<name>``: ``<cache>/locks/<folder>-<name>.lock``
    (the entries' own folders hold entries only)."""
    entry = Path(entry)
    return entry.parent.parent / "locks" / f"{entry.parent.name}-{entry.name}.lock"


@contextlib.contextmanager
def entry_lock(entry: Path) -> Iterator[bool]:
    """Hold the lock of cache entry ``entry`` for the block (waiting for another process
    that holds it); yields whether a lock is held (False: none could be taken)."""
    handle = _open(lock_path(entry))
    if handle is None:
        yield False
        return
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX)
        except OSError:
            yield False
            return
        try:
            yield True
        finally:
            with contextlib.suppress(OSError):
                fcntl.flock(handle, fcntl.LOCK_UN)
    finally:
        os.close(handle)


def _open(path: Path) -> int | None:
    if fcntl is None:
        return None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        return None
