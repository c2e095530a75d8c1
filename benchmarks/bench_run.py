"""Wall time of the default study: 461 applications, both models, 5 alpha-levels, bootstrap.

Runs ``modelgen run`` in fresh processes:

* cold: an empty cache (``MODELGEN_CACHE_DIR``), so the synthetic procedure, the symbolic
  derivation and the compiled evaluators are all rebuilt;
* warm: the same cache again (what a user sees from the second run on).

Prints per-stage times from summary.json and the ratio to the targets (warm <= 20 s,
cold <= 60 s on a 2-core machine). Usage::

    python benchmarks/bench_run.py [--workers N] [--repeat K]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGETS = {"cold": 60.0, "warm": 20.0}


def run_once(cache: Path, out: Path, workers: int | None) -> tuple[float, dict]:
    env = dict(os.environ, MODELGEN_CACHE_DIR=str(cache))
    cmd = [sys.executable, "-m", "modelgen", "run", "--out", str(out), "--quiet"]
    if workers:
        cmd += ["--workers", str(workers)]
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True)
    wall = time.perf_counter() - t0
    return wall, json.loads((out / "summary.json").read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=None, help="local worker processes (default: in-process)")
    parser.add_argument("--repeat", type=int, default=2, help="warm runs (the best is reported)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="modelgen-bench-") as tmp:
        cache = Path(tmp) / "cache"
        rows = []
        wall, summary = run_once(cache, Path(tmp) / "cold", args.workers)
        rows.append(("cold", wall, summary))
        warm = [run_once(cache, Path(tmp) / f"warm{k}", args.workers) for k in range(args.repeat)]
        wall, summary = min(warm, key=lambda x: x[0])
        rows.append(("warm", wall, summary))
    print(f"default study, executor: {'in-process' if not args.workers else f'{args.workers} processes'}")
    stages = list(rows[0][2]["provenance"]["timings"])
    print(f"{'stage':<38}" + "".join(f"{name:>10}" for name, _, _ in rows))
    for stage in stages:
        print(f"{stage:<38}" + "".join(f"{s['provenance']['timings'].get(stage, float('nan')):>10.2f}"
                                       for _, _, s in rows))
    print(f"{'wall (process)':<38}" + "".join(f"{wall:>10.2f}" for _, wall, _ in rows))
    for name, wall, _ in rows:
        print(f"{name}: {wall:.1f} s, target {TARGETS[name]:.0f} s, ratio {wall / TARGETS[name]:.2f}"
              f" ({'meets' if wall <= TARGETS[name] else 'misses'} the target)")
    r = rows[-1][2]["results"]
    for model, res in r.items():
        p = res["p_stable"]
        print(f"{model}: P(stable) {p['nominal']:.4f} [{p['min']:.4f}, {p['max']:.4f}], "
              f"{res['n_applications']} used, {res['n_failed']} excluded")
    return 0


if __name__ == "__main__":
    sys.exit(main())
