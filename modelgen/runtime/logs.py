"""The project's console messages go through :mod:`logging` (logger ``modelgen``).

The library only logs; the command line decides what is shown (:func:`configure`):
``--quiet`` shows warnings only, the default shows the stage lines (INFO), ``-v`` adds
details (DEBUG). Lines are written to the current ``sys.stderr`` as ``modelgen: <message>``,
the form the stage lines always had.
"""

from __future__ import annotations

import logging
import sys

#: the project's logger; modules log to children of it (``modelgen.progress``, ...)
logger = logging.getLogger("modelgen")

#: verbosity -> level: -1 --quiet, 0 default, 1 -v and more
LEVELS = {-1: logging.WARNING, 0: logging.INFO, 1: logging.DEBUG}


class _StderrHandler(logging.StreamHandler):
    """Writes to ``sys.stderr`` as it is when a record is emitted (so a redirected or
    captured stderr receives the lines), or to a fixed stream when given."""

    def __init__(self, stream=None):
        super().__init__(stream)
        self._fixed = stream

    @property
    def stream(self):
        return self._fixed if self._fixed is not None else sys.stderr

    @stream.setter
    def stream(self, value):
        self._fixed = value


_handler: _StderrHandler | None = None


def level_of(verbosity: int) -> int:
    return LEVELS[max(-1, min(1, int(verbosity)))]


def configure(verbosity: int = 0, stream=None) -> None:
    """Show the ``modelgen`` logger's records from the level of ``verbosity`` on ``stream``
    (default: the current stderr). Calling it again replaces the previous setting."""
    global _handler
    if _handler is not None:
        logger.removeHandler(_handler)
    _handler = _StderrHandler(stream)
    _handler.setFormatter(logging.Formatter("modelgen: %(message)s"))
    logger.addHandler(_handler)
    logger.setLevel(level_of(verbosity))


def verbosity() -> int:
    """The verbosity currently in effect (-1 quiet, 0 default, 1 debug)."""
    level = logger.getEffectiveLevel()
    return -1 if level > logging.INFO else (0 if level > logging.DEBUG else 1)
