"""The sequence model's restricted likelihood over the default grid: the filter against the
previous one (``longrun.reml_loglik_reference``), same inputs, same run.

A record of the default study's size (461 applications, a constant and 20 design columns, the
full grid of ``longrun.model_grid``) is filtered by both; prints the load average, the median
of ``--repeats`` interleaved timings of each, their ratio, the largest difference of the
log-likelihoods and the peak of traced allocations of each. One BLAS thread, as in a study.
Usage::

    python benchmarks/bench_longrun.py [--repeats 3] [--n 461] [--columns 20]
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc

import numpy as np
from scipy import signal
from threadpoolctl import threadpool_limits

from modelgen.uq import longrun
from timing import load_average


def _record(n: int, columns: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = np.column_stack([np.ones(n), rng.standard_normal((n, columns))])
    u = (0.6 * signal.lfilter([1.0], [1.0, -0.7], rng.standard_normal(n))
         + 0.5 * signal.lfilter([1.0], [1.0, -0.99], rng.standard_normal(n)) + rng.standard_normal(n))
    return longrun.normal_scores(u), X


def _peak(fn, *args) -> float:
    tracemalloc.start()
    fn(*args)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 1e6


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--n", type=int, default=461)
    ap.add_argument("--columns", type=int, default=20)
    args = ap.parse_args()
    print("load average at start: " + load_average())
    u, X = _record(args.n, args.columns)
    grid = longrun.model_grid(args.n)
    fns = {"reference": longrun.reml_loglik_reference, "filter": longrun.reml_loglik}
    times = {k: [] for k in fns}
    out = {}
    with threadpool_limits(limits=1, user_api="blas"):
        for _ in range(args.repeats):
            for name, fn in fns.items():
                t0 = time.perf_counter()
                out[name] = fn(u, X, *grid.T)
                times[name].append(time.perf_counter() - t0)
        peaks = {name: _peak(fn, u, X, *grid.T) for name, fn in fns.items()}
    med = {k: statistics.median(v) for k, v in times.items()}
    diff = np.abs(out["filter"][0] - out["reference"][0])
    print(f"{grid.shape[0]} models, n = {args.n}, a constant and {args.columns} design columns")
    for name in fns:
        print(f"{name:>9}: median {med[name]:.3f} s of {args.repeats}, traced peak {peaks[name]:.1f} MB")
    print(f"ratio reference / filter: {med['reference'] / med['filter']:.1f}x")
    print(f"log-likelihood: max |difference| {diff.max():.2e}, "
          f"max relative {np.max(diff / np.abs(out['reference'][0])):.2e}")


if __name__ == "__main__":
    main()
