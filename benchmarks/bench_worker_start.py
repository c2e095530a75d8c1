"""A fit worker's first evaluation of a law's functions: the namespace they run in.

Each run is a fresh interpreter that imports what a fit worker imports (the identification
driver; no scipy) and then builds the namespace of the laws' NumPy functions once, either as
the previous implementation did (``from numpy import *``, which imports numpy's submodules:
numpy.f2py, numpy.testing, ...) or as :func:`modelgen.lawsim.facts._namespace` does now.
Prints the medians of the process CPU time of that step and of the number of modules it
imported, and the ratio previous / now (a fresh process each, alternating).

    python benchmarks/bench_worker_start.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

from timing import load_average

_PROBE = """
import json, sys, time
import modelgen.uq.tasks, modelgen.identify.fit
before = len(sys.modules)
t0 = time.process_time()
if {previous!r}:
    namespace = {{}}
    exec("import numpy\\nfrom numpy import *\\nfrom numpy.linalg import *\\nI = 1j\\nfrom functools import reduce\\n",
         namespace)
else:
    from modelgen.lawsim.facts import _namespace
    namespace = _namespace()
print(json.dumps({{"cpu": time.process_time() - t0, "modules": len(sys.modules) - before}}))
"""


def _one(previous: bool) -> dict:
    done = subprocess.run([sys.executable, "-c", _PROBE.format(previous=previous)], capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    print(f"load average at the start: {load_average()}")
    runs: dict[bool, list] = {True: [], False: []}
    for _ in range(args.repeat):
        for previous in (True, False):
            runs[previous].append(_one(previous))
    med = {k: (statistics.median(r["cpu"] for r in v), statistics.median(r["modules"] for r in v))
           for k, v in runs.items()}
    print(f"previous (from numpy import *): {med[True][0] * 1e3:7.1f} ms CPU, {med[True][1]:.0f} modules imported")
    print(f"now (_namespace):               {med[False][0] * 1e3:7.1f} ms CPU, {med[False][1]:.0f} modules imported")
    print(f"ratio previous / now: {med[True][0] / max(med[False][0], 1e-9):.1f}x  (medians of {args.repeat})")


if __name__ == "__main__":
    main()
