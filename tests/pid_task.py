"""Module-level tasks for the worker tests (picklable by reference from worker processes)."""

import os


def pid_of(_item) -> int:
    return os.getpid()


def pid_png(_i) -> bytes:
    return str(os.getpid()).encode()
