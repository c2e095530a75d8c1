"""Failure reasons of applications, grouped: for the one-line whole-file error and the tables.

A reason is one or more problems joined by ``"; "``; each problem starts with its kind
(``"negative normal force: -5 at row 21 ..."``). The kind is the text before the first
colon or opening parenthesis with every number replaced by ``N``, so the same problem in many applications (at
different rows and times) counts as one kind.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable

from ..errors import DataFileError

#: a number, not the digits of a name (``T0``, ``mu_0``, ``x2`` stay as they are)
_NUMBER = re.compile(r"(?<![A-Za-z_\d.])[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")
#: kinds shown in the one-line message
SHOWN_KINDS = 3


def split_reason(reason: str) -> list[str]:
    """The problems of one reason: split at ``"; "`` outside parentheses."""
    parts, depth, start = [], 0, 0
    for i, char in enumerate(reason):
        if char in "([":
            depth += 1
        elif char in ")]":
            depth = max(depth - 1, 0)
        elif char == ";" and depth == 0 and reason.startswith("; ", i):
            parts.append(reason[start:i])
            start = i + 2
    parts.append(reason[start:])
    return [p for p in parts if p.strip()]


def reason_kind(problem: str) -> str:
    """The kind of one problem: its text before the first colon or " (", numbers as ``N``."""
    head = problem.split(":", 1)[0].split(" (", 1)[0].strip()
    return _NUMBER.sub("N", head)[:120] or "no reason given"


def reason_counts(reasons: Iterable[str]) -> list[tuple[str, int]]:
    """(kind, number of applications) pairs, most frequent first (a kind counts once per
    application)."""
    counts: Counter = Counter()
    for reason, n in Counter(reasons).items():       # each distinct reason split once
        parts = split_reason(reason or "") or [""]
        for kind in {reason_kind(p) for p in parts}:
            counts[kind] += n
    return counts.most_common()


#: application ids named per failure reason (``failure_applications``); the rest are counted
NAMED_IDS = 20


def reason_applications(pairs: Iterable[tuple[str, int]], by_kind: bool = True) -> dict:
    """``{reason: {"ids": [first NAMED_IDS application ids, in order], "n_more": the rest}}``
    of ``(reason, application id)`` pairs: beside a ``failure_reasons`` count, which
    applications it counts. ``by_kind``: keyed like :func:`reason_counts` (a kind once per
    application, most frequent first); else by the reason as it is, in order of first
    occurrence."""
    ids: dict = {}
    for reason, app in pairs:
        keys = ({reason_kind(p) for p in split_reason(reason or "") or [""]} if by_kind else [reason])
        for key in sorted(keys):
            ids.setdefault(key, []).append(int(app))
    keys = sorted(ids, key=lambda k: -len(ids[k])) if by_kind else list(ids)
    return {k: {"ids": ids[k][:NAMED_IDS], "n_more": max(len(ids[k]) - NAMED_IDS, 0)} for k in keys}


def no_usable(n: int, reasons: Iterable[str], source: str | None = None, prefix: str = "",
              suffix: str = "") -> DataFileError:
    """The whole-file error: ``no usable application out of N (reasons: kind ×k, ...)``
    (``prefix`` and ``suffix`` are put around it, e.g. the model's name)."""
    counts = reason_counts(reasons)
    shown = "; ".join(f"{kind} ×{count}" for kind, count in counts[:SHOWN_KINDS])
    more = len(counts) - SHOWN_KINDS
    if more > 0:
        shown += f"; {more} other kind(s)"
    text = f"no usable application out of {n}" + (f" (reasons: {shown})" if n else " (the file has none)")
    return DataFileError(prefix + text + suffix, source=source)
