"""Whether two ``modelgen run`` output folders hold the same numbers.

``applications.csv`` must be byte-identical; ``summary.json`` identical (values and key order)
apart from what differs between runs by design: the provenance's ``timings``,
``cpu_timings`` and ``executor`` (and, with ``--ignore-data-path``, where the procedure file
lay and its bytes' hash: two caches hold the same procedure in files written separately).
Prints every difference (its path in the JSON) and exits 1 when there is one. Usage::

    python benchmarks/compare_runs.py OUT_A OUT_B [--ignore-data-path]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

#: provenance entries that differ between runs of the same numbers
RUN_ENTRIES = ("timings", "cpu_timings", "executor")
#: entries naming the procedure file (``--ignore-data-path``)
DATA_PATH_ENTRIES = (("data", "path"), ("data", "name"), ("data", "sha256"), ("data", "info", "path"))


def _summary(folder: Path, ignore_data_path: bool) -> dict:
    summary = json.loads((folder / "summary.json").read_text())
    for key in RUN_ENTRIES:
        summary.get("provenance", {}).pop(key, None)
    for path in DATA_PATH_ENTRIES if ignore_data_path else ():
        node = summary
        for key in path[:-1]:
            node = node.get(key, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(path[-1], None)
    return summary


def differences(a, b, path: str = "") -> list[str]:
    """Where the JSON values ``a`` and ``b`` differ (NaN equals NaN; dict key order counts)."""
    if type(a) is not type(b):
        return [f"{path or '.'}: {type(a).__name__} against {type(b).__name__}"]
    if isinstance(a, dict):
        out = [] if list(a) == list(b) else [f"{path or '.'}: keys {list(a)} against {list(b)}"]
        return out + [d for k in a if k in b for d in differences(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items against {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{path}[{i}]")]
    if a != b and not (isinstance(a, float) and math.isnan(a) and math.isnan(b)):
        return [f"{path}: {a!r} against {b!r}"]
    return []


def compare(a: Path, b: Path, ignore_data_path: bool = False) -> list[str]:
    """Every difference between the outputs in folders ``a`` and ``b`` (empty: the same numbers)."""
    out = []
    if (a / "applications.csv").read_bytes() != (b / "applications.csv").read_bytes():
        out.append("applications.csv: the bytes differ")
    return out + [f"summary.json {d}" for d in differences(_summary(a, ignore_data_path),
                                                             _summary(b, ignore_data_path))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--ignore-data-path", action="store_true",
                        help="also ignore where the procedure file lay and its hash (runs on two caches)")
    args = parser.parse_args()
    found = compare(args.a, args.b, args.ignore_data_path)
    for line in found:
        print(line)
    print(f"applications.csv byte-identical and summary.json identical apart from {', '.join(RUN_ENTRIES)}: "
          f"{not found}")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
