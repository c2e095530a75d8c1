"""Wall time, CPU time and peak memory of ``modelgen fit --discover`` on the default
procedure (461 applications, the Ostermeyer law), against a baseline, and whether the
outputs are the baseline's byte for byte.

Each implementation runs ``--repeat`` times (default 3) in fresh processes on a warm cache,
interleaved with the baseline so both see the same load; the medians are printed with the
ratios baseline / current and the load average at the start and the end (on a busy machine
the wall time measures the other programs too, the CPU time much less so). The SHA-256 of
``discovery.csv``, ``discovery_terms.csv`` and ``parameters.csv`` of every run must agree.

``--baseline-python PY``: another installation of modelgen (e.g. the virtual environment of
the previous implementation); ``--baseline-rev REV``: git revision REV of this repository
(exported, run by this interpreter with it first on ``PYTHONPATH``). ``--jobs N`` is passed
on (default: the command's own choice).

Target (issue 21): <= 60 s. Usage (from the repository root)::

    python benchmarks/bench_fit_discover.py [--repeat 3] [--baseline-rev main | --baseline-python PY] [--jobs 1]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_run import _env, _implementations, _load, _python, _source_path

TARGET = 60.0
OUTPUTS = ("discovery.csv", "discovery_terms.csv", "parameters.csv")


def discover_once(python: str, out: Path, jobs: int | None) -> dict:
    """One ``modelgen fit --discover`` in a child process: wall, CPU (children included), peak
    RSS, and the digests of its outputs."""
    env = _env(MPLBACKEND="Agg", **_source_path(python))
    cmd = [_python(python), "-m", "modelgen", "fit", "--discover", "--out", str(out), "--quiet"]
    if jobs is not None:
        cmd += ["--jobs", str(jobs)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, cwd=tempfile.gettempdir(), stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed with status {os.waitstatus_to_exitcode(status)}")
    digests = tuple(hashlib.sha256((out / name).read_bytes()).hexdigest() for name in OUTPUTS)
    return {"wall": time.perf_counter() - t0, "cpu": usage.ru_utime + usage.ru_stime,
            "rss_mb": usage.ru_maxrss / 1024.0, "digests": digests}


def _line(name: str, runs: list[dict]) -> tuple[str, float, float]:
    wall, cpu = statistics.median(r["wall"] for r in runs), statistics.median(r["cpu"] for r in runs)
    rss = max(r["rss_mb"] for r in runs)
    return f"{name}: {wall:.1f} s wall, {cpu:.1f} s CPU, {rss:.0f} MB (median of {len(runs)})", wall, cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs of each implementation (medians; default 3)")
    parser.add_argument("--baseline-python", default=None, help="python of an installation of the previous version")
    parser.add_argument("--baseline-rev", default=None, metavar="REV", help="the baseline is this git revision")
    parser.add_argument("--jobs", type=int, default=None, help="`modelgen fit --jobs N` (default: the command's)")
    args = parser.parse_args()
    if args.baseline_python and args.baseline_rev:
        parser.error("give --baseline-python or --baseline-rev, not both")
    print(f"start: {_load()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="modelgen-bench-") as tmp:
        tmp = Path(tmp)
        impls = _implementations(args, tmp)
        runs = {name: [] for name in impls}
        for k in range(args.repeat):
            for name, python in impls.items():
                runs[name].append(discover_once(python, tmp / f"{name}-{k}", args.jobs))
    print(f"end: {_load()}")
    text, wall, cpu = _line("current", runs["current"])
    print(f"{text}; target {TARGET:g} s ({'meets' if wall <= TARGET else 'misses'} by the wall time)")
    if "baseline" in runs:
        text, b, bc = _line("baseline", runs["baseline"])
        print(f"{text}; ratio baseline/current {b / wall:.2f}x wall, {bc / cpu:.2f}x CPU")
    digests = {r["digests"] for rs in runs.values() for r in rs}
    print("outputs: " + ("identical across all runs" if len(digests) == 1 else
                         f"DIFFER ({len(digests)} distinct sets of {', '.join(OUTPUTS)})"))
    return 0 if len(digests) == 1 else 1


if __name__ == "__main__":
    sys.exit(main())
