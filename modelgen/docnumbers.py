"""Numbers in the project's docs rendered from a study run, never typed by hand.

A number in a docs page that comes from the default study is written between markers
naming where it comes from in ``summary.json`` and how it is printed::

    P(stable) = <!-- num results.hoffmann_ostermeyer.p_stable.nominal pct1 -->32.1 %<!-- /num -->

Markdown renderers hide the comments, the reader sees ``32.1 %``. The expression is a
dotted path into the summary (list items by index, ``results.X.fuzzy.lower.0``) or the
difference of two paths (``A - B``, for widths); the last word is the format:

| format | prints 0.32079 as |
|---|---|
| ``pctN`` | ``32.1 %`` (per cent, N decimals) |
| ``ppN`` | ``32.1`` (percentage points without the unit, for "… percentage points") |
| ``fN`` | ``0.321`` (fixed, N decimals) |
| ``gN`` | ``0.3208`` (N significant digits) |
| ``int`` | ``0`` (rounded integer) |

``python -m modelgen.docnumbers [--summary FILE] [--check] [FILES...]`` renders the
markers of FILES (default: every ``docs/*.md`` of the checkout that holds one) from a
study's ``summary.json``, or, without ``--summary``, from a fresh run of the default
study (about 10-20 s). ``--check`` writes nothing and exits 1 listing every number that
differs from the run (the slow default-study test runs it). A marker whose path is not in
the summary is an error naming the file and line.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from .errors import UserError

MARKER = re.compile(r"<!-- num (?P<expr>[^>]*?) (?P<fmt>[a-z]+\d*) -->(?P<value>.*?)<!-- /num -->")
_FORMAT = re.compile(r"^(pct|pp|f|g)(\d+)$|^int$")


def _lookup(summary: dict, path: str, where: str) -> float:
    node = summary
    for part in path.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            raise UserError(f"{where}: {path!r} is not in the summary (no {part!r})")
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        raise UserError(f"{where}: {path!r} is not a number in the summary ({type(node).__name__})")
    return float(node)


def value_of(expr: str, summary: dict, where: str = "docs") -> float:
    """The number an expression names: ``PATH`` or ``PATH - PATH``."""
    parts = [p.strip() for p in expr.split(" - ")]
    if len(parts) > 2 or not all(parts):
        raise UserError(f"{where}: cannot read {expr!r} (a dotted path or 'PATH - PATH')")
    values = [_lookup(summary, p, where) for p in parts]
    return values[0] - values[1] if len(values) == 2 else values[0]


def format_value(value: float, fmt: str, where: str = "docs") -> str:
    """``value`` printed in the format ``fmt`` (table in the module docstring)."""
    m = _FORMAT.match(fmt)
    if not m:
        raise UserError(f"{where}: unknown number format {fmt!r} (pctN, ppN, fN, gN, int)")
    if fmt == "int":
        return str(int(round(value)))
    kind, digits = m.group(1), int(m.group(2))
    if kind == "pct":
        return f"{100.0 * value:.{digits}f} %"
    if kind == "pp":
        return f"{100.0 * value:.{digits}f}"
    return f"{value:.{digits}{kind}}"


def render(text: str, summary: dict, source: str = "docs") -> tuple[str, list[tuple[int, str, str, str]]]:
    """``text`` with every marker's value rendered from ``summary``.

    Returns the new text and the changes ``(line, expression, old, new)``.
    """
    changes: list[tuple[int, str, str, str]] = []
    line_starts = [0] + [i + 1 for i, c in enumerate(text) if c == "\n"]

    def line_of(pos: int) -> int:
        lo, hi = 0, len(line_starts)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if line_starts[mid] <= pos:
                lo = mid
            else:
                hi = mid
        return lo + 1

    def replace(m: re.Match) -> str:
        line = line_of(m.start())
        where = f"{source}:{line}"
        new = format_value(value_of(m.group("expr"), summary, where), m.group("fmt"), where)
        if new != m.group("value"):
            changes.append((line, m.group("expr"), m.group("value"), new))
        return f"<!-- num {m.group('expr')} {m.group('fmt')} -->{new}<!-- /num -->"

    return MARKER.sub(replace, text), changes


def default_files() -> list[Path]:
    """Every ``docs/*.md`` of the checkout holding a marker (empty for an installed copy)."""
    from .paths import checkout_root

    root = checkout_root()
    if root is None:
        return []
    return sorted(p for p in (root / "docs").glob("*.md") if MARKER.search(p.read_text(encoding="utf-8")))


def stale(summary: dict, files) -> list[str]:
    """One line per number in ``files`` that differs from ``summary`` (nothing written)."""
    out = []
    for path in files:
        _, changes = render(Path(path).read_text(encoding="utf-8"), summary, str(path))
        out += [f"{path}:{line}: {expr}: {old!r} -> {new!r}" for line, expr, old, new in changes]
    return out


def _default_summary() -> dict:
    from .uq.study import run_study

    return run_study().summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m modelgen.docnumbers", description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", type=Path, help="docs pages (default: docs/*.md with markers)")
    parser.add_argument("--summary", type=Path, default=None,
                        help="summary.json of a run (default: run the default study now)")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 listing stale numbers")
    args = parser.parse_args(argv)
    files = args.files or default_files()
    try:
        if args.summary is not None:
            try:
                summary = json.loads(args.summary.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise UserError(f"cannot read the summary: {exc}", source=str(args.summary)) from None
        else:
            summary = _default_summary()
        if args.check:
            lines = stale(summary, files)
            for line in lines:
                print(line, file=sys.stderr)
            if lines:
                print(f"{len(lines)} stale number(s): run python -m modelgen.docnumbers", file=sys.stderr)
                return 1
            print(f"numbers up to date in {len(files)} file(s)")
            return 0
        from .runtime.atomic import write_text

        for path in files:
            new, changes = render(path.read_text(encoding="utf-8"), summary, str(path))
            if changes:
                write_text(path, new)
            print(f"{path}: {len(changes)} number(s) updated")
    except UserError as exc:
        print(f"modelgen: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
