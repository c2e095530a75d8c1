"""``modelgen fit`` on the default synthetic procedure (461 applications x 5000 samples).

Runs the command in a fresh process (the procedure file is generated into the cache
first, outside the timing) and prints wall time and peak resident memory against the
targets (<= 15 s, <= 1 GB on a 2-core machine), plus the status counts. Usage::

    python benchmarks/bench_fit.py [--jobs N] [--refine]
"""

from __future__ import annotations

import argparse
import csv
import resource
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

TARGET_S = 15.0
TARGET_BYTES = 1 << 30


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--model", default="hoffmann_ostermeyer")
    ap.add_argument("--refine", action="store_true")
    args = ap.parse_args()
    from modelgen.data import default_procedure

    data = default_procedure()
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "modelgen", "fit", "--data", str(data), "--model", args.model,
               "--out", tmp, "--jobs", str(args.jobs)] + (["--refine"] if args.refine else [])
        t0 = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if done.returncode != 0:
            sys.exit(f"modelgen fit failed ({done.returncode}): {done.stderr.strip()}")
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
        with open(Path(tmp) / "parameters.csv") as fh:
            statuses = Counter(row["status"] for row in csv.DictReader(fh))
    print(done.stdout.strip())
    print(f"wall time   {wall:6.2f} s   (target <= {TARGET_S:g} s: ratio {wall / TARGET_S:.2f})")
    print(f"peak memory {peak / 2**20:6.0f} MB  (target <= 1024 MB: ratio {peak / TARGET_BYTES:.2f})")
    print(f"status      {dict(statuses)}")
    print("PASS" if wall <= TARGET_S and peak <= TARGET_BYTES else "FAIL")


if __name__ == "__main__":
    main()
