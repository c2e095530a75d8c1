"""The reader's options shared by ``run``, ``fit`` and ``data info`` (see ``docs/data.md``)."""

from __future__ import annotations

import click

from ..data.options import CONTACT_FRACTION, MAX_GAP_S, ReadOptions
from ..runtime.wording import count as plural_count


def reader_options(command):
    """Add ``--contact-threshold``, ``--max-gap`` and ``--force-offset`` to a click command."""
    command = click.option(
        "--force-offset", "force_offset", default="none", show_default=True, metavar="auto|none|N",
        help="Normal-force offset: none = estimate from the unloaded samples and report only; "
             "auto = subtract each application's estimate; a number = subtract that many newtons.")(command)
    command = click.option(
        "--max-gap", "max_gap", type=click.FloatRange(min=0.0), default=MAX_GAP_S, show_default=True,
        metavar="SECONDS",
        help="Longest run of missing samples (dropouts, spikes, missing rows) bridged inside the "
             "loaded phase, s; a longer one fails the application.")(command)
    command = click.option(
        "--contact-threshold", "contact", type=click.FloatRange(0.0, 1.0, min_open=True, max_open=True),
        default=CONTACT_FRACTION, show_default=True, metavar="FRACTION",
        help="The loaded phase is where the normal force exceeds this fraction of the application's "
             "plateau (95th percentile of |F_n|); samples outside it are trimmed and counted.")(command)
    return command


def read_options(contact: float, max_gap: float, force_offset: str) -> ReadOptions:
    """The :class:`~modelgen.data.options.ReadOptions` of the three CLI options (checked)."""
    return ReadOptions(contact=contact, max_gap=max_gap, force_offset=force_offset)


def refuse_empty(profile, columns) -> None:
    """``--profile ''`` and ``--columns ''`` (an unset shell variable) are one line each: they
    were taken as not given, and the file read without the profile or mapping meant."""
    from ..errors import UserError

    if profile is not None and not str(profile).strip():
        raise UserError("--profile: empty value; give a shipped profile name or a profile file (docs/data.md, "
                        "Reading profiles), or leave the option out")
    if columns is not None and not str(columns).strip(" ,"):
        raise UserError("--columns: empty mapping; give NAME=COLUMN pairs, e.g. mu=COF, or leave the option out")


def refuse_empty_files(files, option: str) -> None:
    """An empty measurement path (``--data ''``, ``data info ''``: an unset shell variable)
    is one line: ``fit --data ''`` fitted the built-in synthetic procedure without a word,
    as if no data had been given, and ``data info ''`` read the current folder."""
    from ..errors import UserError

    if any(not str(f).strip() for f in files or ()):
        raise UserError(f"{option}: empty file name; give a measurement file, folder or pattern"
                        + (", or leave the option out for the built-in procedure" if option == "--data" else ""))


def open_data(files, profile, columns, options: ReadOptions):
    """The procedure of ``files`` (one or more paths, folders, glob patterns): through the
    reading ``profile`` when given, else one plain measurement file with the ``--columns``
    shortcut. A one-line UserError for several files without a profile, or both options."""
    from ..errors import UserError

    refuse_empty(profile, columns)

    files = [files] if isinstance(files, str) else list(files or ())
    refuse_empty_files(files, "FILES")
    if profile:
        if columns:
            raise UserError("--columns and --profile: give the column mapping in the profile only")
        from ..data.profiled import open_profiled

        return open_profiled(profile, files, options)
    from ..data import open_procedure, parse_column_mapping

    if len(files) != 1:
        raise UserError(f"{len(files)} measurement files given: several files, folders and patterns are "
                        f"read through a reading profile (--profile; docs/data.md, Reading profiles)")
    return open_procedure(files[0], columns=parse_column_mapping(columns), options=options)


def data_source(data, profile, columns, options: ReadOptions):
    """What ``run``/``fit`` read: None (the built-in procedure), one file path (read later
    with ``--columns``) or an opened procedure (``--profile``, or several ``--data``)."""
    from ..errors import UserError

    refuse_empty(profile, columns)
    data = list(data or ())
    refuse_empty_files(data, "--data")
    if profile and not data:
        raise UserError("--profile needs the exports to read: --data FILE|FOLDER|PATTERN")
    if not profile and len(data) <= 1:
        return data[0] if data else None
    return open_data(data, profile, columns, options)


def time_unit_lines(notes: dict) -> list[str]:
    """Console lines for the reader's notes (note -> applications) that the time column may
    not be in seconds (a sampling step of 1 s or more: a millisecond column read as seconds;
    a fit of a law with dynamics on such a record is `ok` with every time constant 1000
    times too long; a loaded phase shorter than 1 s: a column in minutes or hours, every
    time constant 60 or 3600 times too short)."""
    from ..data.validate import TIME_UNIT_NOTE_STARTS

    return [f"reader: {plural_count(count, 'application')}: {note}" for note, count in (notes or {}).items()
            if note.startswith(TIME_UNIT_NOTE_STARTS)]
