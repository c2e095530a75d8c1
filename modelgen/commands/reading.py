"""The reader's options shared by ``run``, ``fit`` and ``data info`` (see ``docs/data.md``)."""

from __future__ import annotations

import click

from ..data.options import CONTACT_FRACTION, MAX_GAP_S, ReadOptions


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
