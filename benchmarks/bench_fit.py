"""``modelgen fit`` on the default synthetic procedure (461 applications), against a baseline.

Runs the command in fresh processes (the procedure file is generated into the cache first,
outside the timing), ``--repeat`` times (default 3), and prints the median wall time, CPU
time (worker processes included) and peak resident memory against the targets (<= 5 s,
<= 1 GB on a 2-core machine), plus the status counts. The load average is printed at the
start and the end: on a busy machine the wall time measures the other programs too, the
CPU time much less so.

``--baseline-python PY``: the same runs with another installation of modelgen (e.g. a
virtual environment holding the previous implementation, or a script that runs this
environment's python on another checkout), interleaved with the current one so that both
see the same load; prints the ratios baseline / current and whether both wrote the same
``parameters.csv``. ``--jobs N``: every run with ``--jobs N`` (default: the command's
default, which starts a second worker process only when a CPU is free). Usage::

    python benchmarks/bench_fit.py [--repeat 3] [--jobs N] [--baseline-python PY] [--refine]
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

TARGET_S = 5.0
TARGET_BYTES = 1 << 30


def _load() -> str:
    try:
        return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "load average unknown"


def fit_once(python: str, data: Path, out: Path, args) -> dict:
    """One ``modelgen fit`` in a child process: wall, CPU (children included), peak RSS, output."""
    cmd = [python, "-m", "modelgen", "fit", "--data", str(data), "--model", args.model, "--out", str(out),
           "--quiet"] + (["--jobs", str(args.jobs)] if args.jobs is not None else []) \
        + (["--refine"] if args.refine else [])
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, cwd=tempfile.gettempdir(), stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"{' '.join(cmd)} failed with status {os.waitstatus_to_exitcode(status)}")
    text = (out / "parameters.csv").read_text()
    with open(out / "parameters.csv") as fh:
        statuses = Counter(row["status"] for row in csv.DictReader(fh))
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime, "rss": usage.ru_maxrss * 1024,
            "statuses": dict(statuses), "text": text}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=None, help="`modelgen fit --jobs N` (default: the command's)")
    ap.add_argument("--model", default="hoffmann_ostermeyer")
    ap.add_argument("--refine", action="store_true")
    ap.add_argument("--repeat", type=int, default=3, help="runs per implementation (medians; default 3)")
    ap.add_argument("--baseline-python", default=None, help="python of an installation of the previous version")
    args = ap.parse_args()
    from modelgen.data import default_procedure

    data = default_procedure()
    impls = {"current": sys.executable}
    if args.baseline_python:
        impls["baseline"] = args.baseline_python
    runs = {name: [] for name in impls}
    print(f"start: {_load()}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):                 # the implementations interleaved
            for name, python in impls.items():
                runs[name].append(fit_once(python, data, Path(tmp) / f"{name}-{k}", args))
    print(f"end: {_load()}")
    med = {name: {key: statistics.median(r[key] for r in rs) for key in ("wall", "cpu", "rss")}
           for name, rs in runs.items()}
    cur = med["current"]
    walls = {name: ", ".join(f"{r['wall']:.2f}" for r in rs) for name, rs in runs.items()}
    print(f"wall time   {cur['wall']:6.2f} s   (runs {walls['current']}; "
          f"target <= {TARGET_S:g} s: ratio {cur['wall'] / TARGET_S:.2f})")
    print(f"CPU time    {cur['cpu']:6.2f} s   (worker processes included)")
    print(f"peak memory {cur['rss'] / 2**20:6.0f} MB  (target <= 1024 MB: ratio {cur['rss'] / TARGET_BYTES:.2f})")
    print(f"status      {runs['current'][0]['statuses']}")
    if "baseline" in med:
        base = med["baseline"]
        same = all(r["text"] == runs["current"][0]["text"] for r in runs["baseline"] + runs["current"])
        print(f"baseline    {base['wall']:6.2f} s wall (runs {walls['baseline']}),"
              f" {base['cpu']:.2f} s CPU: {base['wall'] / cur['wall']:.2f}x wall, {base['cpu'] / cur['cpu']:.2f}x CPU; "
              f"parameters.csv {'identical' if same else 'DIFFERENT'}")
    print("PASS" if cur["wall"] <= TARGET_S and cur["rss"] <= TARGET_BYTES else "FAIL")


if __name__ == "__main__":
    main()
