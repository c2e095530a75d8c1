"""``modelgen data synth`` on the default procedure against the previous generator.

The baseline is the generator of commit ``BASELINE`` (identical 50 s drags, the
Ostermeyer law integrated in closed form), read from git and run from a temporary copy.
Each variant runs in a fresh process (imports included, as a user runs the command),
alternating, ``--repeat`` times; the script prints median wall time and peak resident
memory, CPU time (user + system, less sensitive to a busy machine) and their ratios
to the baseline, and checks the targets (<= 3 s and <= 400 MB
on a quiet machine; on a busy one the ratios are what to compare). Usage::

    python benchmarks/bench_synth.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

BASELINE = "47105f0"
TARGET_S = 3.0
TARGET_MB = 400.0
ROOT = Path(__file__).resolve().parent.parent

_RUN_BASELINE = """
import importlib.util, sys
spec = importlib.util.spec_from_file_location("modelgen.data._baseline_synth", sys.argv[1])
module = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = module
spec.loader.exec_module(module)
module.synthesize(sys.argv[2])
"""


_WRAPPER = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
            "done = subprocess.run(sys.argv[1:], capture_output=True, text=True); "
            "wall = time.perf_counter() - t; sys.stderr.write(done.stderr); "
            "r = resource.getrusage(resource.RUSAGE_CHILDREN); "
            "print(done.returncode, wall, r.ru_utime + r.ru_stime, r.ru_maxrss)")


def _measure(cmd) -> tuple[float, float, float]:
    """(wall s, CPU s, peak resident MB) of one command in a fresh process of its own."""
    done = subprocess.run([sys.executable, "-c", _WRAPPER, *map(str, cmd)], capture_output=True, text=True,
                          cwd=ROOT)
    code, wall, cpu, peak = done.stdout.split()
    if int(code) != 0:
        sys.exit(f"failed ({code}): {' '.join(map(str, cmd))}\n{done.stderr.strip()}")
    return float(wall), float(cpu), int(peak) / 1024.0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        source = subprocess.run(["git", "show", f"{BASELINE}:modelgen/data/synth.py"], capture_output=True,
                                text=True, cwd=ROOT)
        if source.returncode != 0:
            sys.exit(f"cannot read the baseline generator from git ({source.stderr.strip()})")
        baseline = tmp / "baseline_synth.py"
        baseline.write_text(source.stdout)
        variants = {
            "baseline (drags, closed form)": [sys.executable, "-c", _RUN_BASELINE, baseline, tmp / "old.parquet"],
            "new --artefacts none": [sys.executable, "-m", "modelgen", "data", "synth", "--out",
                                     tmp / "none.parquet", "--artefacts", "none"],
            "new --artefacts realistic": [sys.executable, "-m", "modelgen", "data", "synth", "--out",
                                          tmp / "real.parquet", "--artefacts", "realistic"],
        }
        walls = {name: [] for name in variants}
        cpus = {name: [] for name in variants}
        peaks = {name: [] for name in variants}
        for _ in range(args.repeat):
            for name, cmd in variants.items():
                wall, cpu, peak = _measure(cmd)
                walls[name].append(wall)
                cpus[name].append(cpu)
                peaks[name].append(peak)
    base = "baseline (drags, closed form)"
    base_wall, base_cpu = statistics.median(walls[base]), statistics.median(cpus[base])
    base_peak = statistics.median(peaks[base])
    print(f"{'variant':30s} {'wall s':>8s} {'ratio':>6s} {'CPU s':>7s} {'ratio':>6s} {'peak MB':>8s} {'ratio':>6s}")
    ok = True
    for name in variants:
        wall, cpu, peak = (statistics.median(d[name]) for d in (walls, cpus, peaks))
        print(f"{name:30s} {wall:8.2f} {wall / base_wall:6.2f} {cpu:7.2f} {cpu / base_cpu:6.2f} "
              f"{peak:8.0f} {peak / base_peak:6.2f}")
        if name.startswith("new"):
            ok &= wall <= TARGET_S and peak <= TARGET_MB
    print(f"targets: <= {TARGET_S:g} s and <= {TARGET_MB:g} MB on a quiet machine "
          f"(baseline measured {base_wall:.2f} s, {base_peak:.0f} MB here)")
    print("PASS" if ok else "FAIL (absolute targets; compare the ratios on a busy machine)")


if __name__ == "__main__":
    main()
