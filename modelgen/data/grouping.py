"""Numbers written with a thousands separator (``1,234.5``, ``1.234,5``, ``1 234.5``, ``1'234.5``).

Spreadsheets and rig software group the digits of large values (a normal force of
``1,234.5`` N, a time of ``1.234,56`` s): the plain CSV reader's number parser refused them.
A field is read when its grouping is unambiguous: one separator, used between groups of
exactly three digits after a first group of one to three (not starting with 0), followed by
the file's decimal mark and digits, or a separator that no file uses as a decimal mark (a
space, a no-break or thin space, an apostrophe), or two or more groups. ``1,234`` in a file
with a decimal point is 1234 or 1.234 written with a decimal comma: that cannot be told,
and the field is refused naming it (as is a grouping of other than three digits).
"""

from __future__ import annotations

import re

#: separators no file uses as a decimal mark: a space, no-break space, thin space, narrow
#: no-break space, an apostrophe (Swiss) and the typographic one
NEUTRAL_SEPARATORS = " \u00a0\u2009\u202f'\u2019"
#: characters that may group digits in a file whose decimal mark is the key
_SEPARATORS = {".": "," + NEUTRAL_SEPARATORS, ",": "." + NEUTRAL_SEPARATORS}


def _pattern(decimal: str) -> re.Pattern:
    seps = "".join(re.escape(c) for c in _SEPARATORS[decimal])
    return re.compile(rf"^[-+]?[1-9]\d{{0,2}}(?P<s>[{seps}])\d{{3}}(?:(?P=s)\d{{3}})*(?P<f>{re.escape(decimal)}\d+)?$")


_GROUPED = {d: _pattern(d) for d in _SEPARATORS}
#: a field of digits, separators and the decimal mark only, a separator among its digits
#: (the refusal's hint; a clock time or a date is not one)
_HOLDS_SEPARATOR = {d: re.compile(rf"^[-+]?(?=.*\d[{re.escape(s)}]\d)[\d{re.escape(s + d)}]+$")
                    for d, s in _SEPARATORS.items()}


def grouped_value(text: str, decimal: str) -> float | str | None:
    """The value of ``text`` written with a thousands separator in a file whose decimal mark
    is ``decimal``; a str (the refusal's hint) when it holds a separator that cannot be read
    unambiguously; None when it holds none (not a number of this kind)."""
    field = text.strip().strip('"').strip()
    found = _GROUPED[decimal].match(field)
    if found is None:
        held = _HOLDS_SEPARATOR[decimal].match(field)
        other = "," if decimal == "." else "."
        if held and (any(c in field for c in NEUTRAL_SEPARATORS) or field.count(other) > 1):
            return (" (a thousands separator groups three digits after a first group of one to three: this "
                    "grouping is not one; write the number without it)")
        return None       # one other decimal mark (3.00 in a file with a decimal comma): the reader's own hint
    sep = found.group("s")
    if sep in ".," and field.count(sep) == 1 and found.group("f") is None:
        other = "comma" if sep == "," else "point"
        return (f" (a thousands separator or a decimal {other}: the two cannot be told apart in a file read with "
                f"a decimal {'point' if decimal == '.' else 'comma'}; write the number without the thousands "
                "separator, or with its decimal part)")
    return float(field.replace(sep, "").replace(decimal, "."))
