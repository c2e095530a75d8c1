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
default, which starts a second worker process only when a CPU is free).

``--identification``: instead, the study's identification stage in one process — both
default models (Coulomb and Ostermeyer) fitted to every application with the band refits,
the study's tasks of 16 applications (``modelgen.uq.tasks.fit_chunk``) — timed by the CPU
time of that process (best of 3 passes; the import and the data are not in it), which a
busy machine disturbs far less than the wall time; with ``--baseline-python`` interleaved,
with the ratio and whether every record (status, parameters, band refits, covariance,
adequacy) is the same to the last bit. Usage::

    python benchmarks/bench_fit.py [--repeat 3] [--jobs N] [--baseline-python PY] [--refine] [--identification]
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from timing import load_average

TARGET_S = 5.0
TARGET_BYTES = 1 << 30


def _load() -> str:
    return "load average " + load_average()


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
    statuses = Counter(row["status"] for row in csv.DictReader(io.StringIO(text)))
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime, "rss": usage.ru_maxrss * 1024,
            "statuses": dict(statuses), "text": text}


_IDENTIFICATION = r"""
import hashlib, pickle, sys, time
from modelgen.data import default_procedure, open_procedure
from modelgen.runtime.executor import chunks
from modelgen.uq.tasks import fit_chunk, prepared_law
from modelgen.workspace import Workspace
names = ("hoffmann_coulomb", "hoffmann_ostermeyer")
apps = list(open_procedure(default_procedure()).applications())
ws = Workspace(names)
laws = {n: prepared_law(ws, ws.model(n)) for n in names}
tasks = [(laws, part, (0.0, 0.25, 0.5, 0.75, 1.0), None) for part in chunks(apps, 16)]
fit_chunk(tasks[0])
best = float("inf")
for _ in range(3):
    t = time.process_time()
    out = [rec for task in tasks for rec in fit_chunk(task)]
    best = min(best, time.process_time() - t)
key = [(r.model, r.application, r.status, r.reason, sorted(r.params.items()), sorted(r.coulomb.items()),
        sorted(r.bands.items()), sorted(r.adequacy.items()),
        None if r.grid_params is None else r.grid_params.tobytes(),
        None if r.covariance is None else r.covariance.tobytes()) for r in out]
print(best, len(apps), hashlib.sha256(pickle.dumps(key)).hexdigest())
"""


def identification_once(python: str) -> dict:
    """The identification stage's CPU time in one child process, and its records' digest."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    done = subprocess.run([python, "-c", _IDENTIFICATION], env=env, cwd=tempfile.gettempdir(),
                          capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{python}: the identification failed: {done.stderr.strip()[-500:]}")
    cpu, n, digest = done.stdout.split()[-3:]
    return {"cpu": float(cpu), "n": int(n), "digest": digest}


def identification(args) -> None:
    impls = {"current": sys.executable}
    if args.baseline_python:
        impls["baseline"] = args.baseline_python
    runs = {name: [] for name in impls}
    print(f"start: {_load()}", flush=True)
    for _ in range(args.repeat):
        for name, python in impls.items():
            runs[name].append(identification_once(python))
    print(f"end: {_load()}")
    cur = statistics.median(r["cpu"] for r in runs["current"])
    each = ", ".join(f"{r['cpu']:.2f}" for r in runs["current"])
    print(f"identification in one process, {runs['current'][0]['n']} applications x 2 models: {cur:.2f} s CPU "
          f"(median of {args.repeat}: {each}; each the best of 3 passes)")
    if "baseline" in runs:
        base = statistics.median(r["cpu"] for r in runs["baseline"])
        pairs = ", ".join(f"{b['cpu'] / c['cpu']:.2f}" for b, c in zip(runs["baseline"], runs["current"]))
        same = len({r["digest"] for rs in runs.values() for r in rs}) == 1
        print(f"baseline {base:.2f} s CPU: {base / cur:.2f}x (pairs {pairs}); records "
              f"{'identical' if same else 'DIFFERENT'}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=None, help="`modelgen fit --jobs N` (default: the command's)")
    ap.add_argument("--model", default="hoffmann_ostermeyer")
    ap.add_argument("--refine", action="store_true")
    ap.add_argument("--repeat", type=int, default=3, help="runs per implementation (medians; default 3)")
    ap.add_argument("--baseline-python", default=None, help="python of an installation of the previous version")
    ap.add_argument("--identification", action="store_true",
                    help="the study's identification stage in one process, by CPU time (module doc)")
    args = ap.parse_args()
    if args.identification:
        return identification(args)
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
