"""Read whole folders of real rig exports through a reading profile and compare every
number read with an independent parse (Python's csv module / numpy.loadtxt).

    python benchmarks/real_exports.py --profile cetr_umt_linear --cetr FOLDER
    python benchmarks/real_exports.py --profile velocity_step_rig --table FOLDER

``--cetr``: CETR UMT-2 exports (blocks under ``Fx,Fz,...`` headers, units row);
``--table``: one header line and numeric rows (tab separated). Prints per file the
applications read and usable, and the largest difference between the numbers read and
the independent parse (0 means bitwise equal). The data are not in the repository (the
test suite holds a few of them, tests/data/real); see its README for the sources.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

from modelgen.data import open_profiled


def cetr_blocks(path: Path) -> list[dict]:
    lines = path.read_text().splitlines()
    out = []
    for i, line in enumerate(lines):
        if line.startswith("Fx,Fz,"):
            header, rows = line.split(","), []
            for text in lines[i + 2:]:
                if not text.strip():
                    if rows:
                        break
                    continue
                rows.append([float(v) for v in next(csv.reader([text]))])
            data = np.array(rows)
            out.append({"time": data[:, header.index("T")], "mu": data[:, header.index("COF")],
                        "normal_force": -data[:, header.index("Fz")] * 9.80665e-3})
    return out


def table_blocks(path: Path) -> list[dict]:
    data = np.loadtxt(path, skiprows=1)
    return [{"time": data[:, 0], "mu": data[:, 2]}]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", required=True)
    kind = ap.add_mutually_exclusive_group(required=True)
    kind.add_argument("--cetr", type=Path)
    kind.add_argument("--table", type=Path)
    args = ap.parse_args()
    folder = args.cetr or args.table
    parse = cetr_blocks if args.cetr else table_blocks
    start = time.perf_counter()
    proc = open_profiled(args.profile, folder)
    seconds = time.perf_counter() - start
    apps = list(proc.applications(analysed=False))
    by_file: dict = {}
    for app, summary in zip(apps, proc.index):
        name = next(f.name for f in proc.files if summary.source.startswith(f.name))
        by_file.setdefault(name, []).append((app, summary))
    worst_all = 0.0
    for f in proc.files:
        expected = parse(f)
        got = by_file.get(f.name, [])
        worst = 0.0
        assert len(expected) == len(got), (f.name, len(expected), len(got))
        for (app, _), ref in zip(got, expected):
            for key, values in ref.items():
                read = getattr(app, key)
                assert read.shape == values.shape, (f.name, key)
                worst = max(worst, float(np.max(np.abs(read - values))))
        worst_all = max(worst_all, worst)
        ok = sum(s.status == "ok" for _, s in got)
        resampled = sum(s.decisions()["n_resampled"] for _, s in got)
        print(f"{f.name}: {len(got)} application(s) read, {ok} usable, {resampled} samples interpolated, "
              f"max |read - independent| = {worst:.3g}")
    n_ok = proc.n_ok
    print(f"total: {len(proc.files)} files, {len(proc)} applications, {n_ok} usable "
          f"({100 * n_ok / max(len(proc), 1):.1f} %), max |read - independent| = {worst_all:.3g}, "
          f"opened in {seconds:.2f} s")


if __name__ == "__main__":
    main()
