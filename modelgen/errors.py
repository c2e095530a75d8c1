"""Errors that reach the user as one line and exit status 2 (never a traceback)."""

from __future__ import annotations


class UserError(Exception):
    """A mistake in something the user handed us: a file, a field, a row, an argument.

    The message must name the file, field or row. The CLI prints ``modelgen: <message>``
    on one line and exits with status 2.
    """

    exit_code = 2

    def __init__(self, message: str, *, source: str | None = None):
        self.source = source
        super().__init__(f"{source}: {message}" if source else message)


class ModelFileError(UserError):
    """A model-definition file is malformed, unsafe or inconsistent."""


class DataFileError(UserError):
    """A measurement file cannot be read or fails a file-level check."""


class ApplicationFailure(ValueError):
    """One application cannot be fitted, for a reason its message states in words: the
    application is failed with that reason (no exception name, no source line) and the
    study goes on with the others."""


class BuildError(RuntimeError):
    """Compiling generated C code failed; carries the compiler's message."""


class ExecutionError(UserError):
    """The machinery failed, not the input: a worker process died, a scheduler went away.

    Reported like a :class:`UserError` (one line) but with exit status 1.
    """

    exit_code = 1


#: why a file name that is not UTF-8 text is refused: a Latin-1 name on a mounted share
#: arrives as surrogates, which the Parquet reader, the content hashes and the outputs cannot
#: encode (each ended in a traceback)
NOT_TEXT_NAME = ("the file name is not UTF-8 text (its other bytes shown as \\x..): the readers and the outputs "
                 "(summary.json, report.html) name files as text; rename it, or give a link to it with a UTF-8 name")

