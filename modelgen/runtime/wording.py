"""Counts in words for messages: ``count(1, "application") == "1 application"``."""

from __future__ import annotations

#: nouns whose plural is not the noun + "s"
_IRREGULAR = {"analysis": "analyses", "is": "are", "was": "were", "has": "have"}


def plural(n: int, noun: str, many: str | None = None) -> str:
    """``noun`` for a count of ``n`` (1: singular; any other count, 0 too: ``many`` or the regular plural)."""
    if n == 1:
        return noun
    return many or _IRREGULAR.get(noun) or (noun[:-1] + "ies" if noun.endswith("y") and noun[-2:-1] not in "aeiou"
                                            else noun + "s")


def count(n: int, noun: str, many: str | None = None, *, thousands: bool = True) -> str:
    """``"1 application"``, ``"2 applications"``, ``"12,961 rows"`` (``thousands``: with separators)."""
    return f"{n:,} {plural(n, noun, many)}" if thousands else f"{n} {plural(n, noun, many)}"
