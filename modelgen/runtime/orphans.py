"""Worker processes that end with the process that started them.

A ``concurrent.futures.ProcessPoolExecutor`` worker started by ``spawn`` waits for its next
task on a pipe whose both ends it holds itself (the task queue is pickled with both), so
when the parent is killed outright (SIGKILL, the out-of-memory killer) the pipe never
reaches end-of-file and the idle workers wait for ever. :func:`exit_with_parent`, run as a
worker's initializer, watches the parent's sentinel (a pipe only the parent writes to,
readable once the parent is gone in any way) and ends the worker then.

A Ctrl-C at the terminal sends SIGINT to every process of the group: the workers too, and
each printed the traceback of its ``KeyboardInterrupt`` below the parent's one line
(``modelgen: aborted``). A worker interrupted so ends at once, quietly, with status
128 + SIGINT; the parent reports the interrupt and leaves its outputs as they were.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import threading


def _watch(sentinel) -> None:
    multiprocessing.connection.wait([sentinel])
    os._exit(1)


def _interrupted(signum, frame) -> None:
    os._exit(128 + signum)


def exit_with_parent() -> None:
    """In a worker process: end it (exit status 1) as soon as its parent process is gone,
    and quietly (status 128 + SIGINT, no traceback) on SIGINT. In a process that has no
    multiprocessing parent: nothing."""
    parent = multiprocessing.parent_process()
    if parent is None or parent.sentinel is None:
        return
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _interrupted)
    threading.Thread(target=_watch, args=(parent.sentinel,), daemon=True, name="modelgen-parent-watch").start()
