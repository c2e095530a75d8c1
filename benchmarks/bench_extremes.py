"""Global check of the alpha-cut extremes on a procedure: what the local optimisation adds.

Fits every application of the default synthetic procedure (or ``--data``) for the shipped
models, evaluates max Re on the transformation-method grid as the study does, then runs
:func:`modelgen.uq.extremes.refine_extremes` from the best grid point of every cut and
prints per model and alpha-level how many applications' extremes moved and whether a
stable/unstable verdict changed, the time against the grid evaluation (same run), and an
audit: for the applications whose grid extreme lies off the corners, a dense 101 x 101
scan of the alpha = 0 box against the optimised value (local method: it can stop at a
kink of max Re where two eigenvalue branches cross).

This is also the thin integration the study will make once the fits reach the driver:
the objective of a law with states is ``BatchRefit(fits)`` -> model units -> ``max_real``.

Usage (from the repository root)::

    python benchmarks/bench_extremes.py [--data FILE] [--applications N]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def grid_shifts(grid, lo, hi):
    pts = grid.points
    return np.where(pts[None] >= 0, pts[None] * hi[:, None], -pts[None] * lo[:, None])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="procedure file (default: the built-in one)")
    parser.add_argument("--applications", type=int, default=None, help="use only the first N applications")
    args = parser.parse_args()

    from modelgen import load_model
    from modelgen.identify.fit import BatchRefit
    from modelgen.uq import extremes, fuzzy
    from study_fits import PLAIN, STATEFUL, fit_procedure

    fits, names, s, max_real_law, label = fit_procedure(args.data, args.applications)
    print(label)
    stateful, plain = STATEFUL, PLAIN
    problems = {}
    ok = [f for f in fits if f.status == "ok"]
    refit = BatchRefit(ok)

    problems[stateful] = (extremes.refit_objective(refit, max_real_law), fuzzy.Grid(2),
                          np.array([[f.bands["mu"][0], f.bands["T_p"][0]] for f in ok]),
                          np.array([[f.bands["mu"][1], f.bands["T_p"][1]] for f in ok]))
    cfits = [f for f in fits if f.coulomb and np.isfinite(f.coulomb.get("mu_mean", np.nan))]
    mean = np.array([f.coulomb["mu_mean"] for f in cfits])
    ev_c = load_model(plain).evaluator("auto")
    problems[plain] = (lambda a, d: ev_c.max_real({"mu": mean[a] + d[:, 0]}), fuzzy.Grid(1),
                       np.array([[f.coulomb["mu_min"] - f.coulomb["mu_mean"]] for f in cfits]),
                       np.array([[f.coulomb["mu_max"] - f.coulomb["mu_mean"]] for f in cfits]))

    for name, (objective, grid, lo, hi) in problems.items():
        lo, hi = np.minimum(lo, 0.0), np.maximum(hi, 0.0)
        n = lo.shape[0]
        t0 = time.perf_counter()
        values = objective(np.repeat(np.arange(n), len(grid)),
                           grid_shifts(grid, lo, hi).reshape(-1, grid.dim)).reshape(n, len(grid))
        t_grid = time.perf_counter() - t0
        t0 = time.perf_counter()
        check = extremes.refine_extremes(objective, lo, hi, grid, values)
        t_check = time.perf_counter() - t0
        summary = check.summary()
        interior = fuzzy.interior_more_extreme(grid, values)
        print(f"\n{name}: {n} applications, band dimension {grid.dim}, {len(grid)} grid points each")
        print(f"  grid evaluation {t_grid:.2f} s, local optimisation {t_check:.2f} s "
              f"(ratio {t_check / t_grid:.2f}), {summary['evaluations']} objective rows")
        print(f"  {'alpha':>6}{'grid interior':>15}{'moved min':>11}{'moved max':>11}{'verdicts':>10}"
              f"{'P lo grid':>11}{'P lo opt':>10}{'P hi grid':>11}{'P hi opt':>10}")
        p_lo, p_hi = fuzzy.p_stable_cuts(check.grid_lower, check.grid_upper)
        for j, a in enumerate(check.alphas):
            print(f"  {a:>6.2f}{interior[j]:>15d}{check.moved_min[j]:>11d}{check.moved_max[j]:>11d}"
                  f"{check.verdicts_changed[j]:>10d}{p_lo[j]:>11.4f}{check.p_lo[j]:>10.4f}"
                  f"{p_hi[j]:>11.4f}{check.p_hi[j]:>10.4f}")
        clo, chi = grid.corner_envelope(values)
        glo, ghi = check.grid_lower[0], check.grid_upper[0]
        audit = np.flatnonzero((glo < clo[0] - 1e-9 * (1 + np.abs(glo))) | (ghi > chi[0] + 1e-9 * (1 + np.abs(ghi))))
        if audit.size:
            u = np.linspace(-1.0, 1.0, 101)
            U = np.array(np.meshgrid(*([u] * grid.dim))).reshape(grid.dim, -1).T
            worst = 0.0
            for k in audit:
                centre, half = 0.5 * (lo[k] + hi[k]), 0.5 * (hi[k] - lo[k])
                v = objective(np.full(len(U), k), centre + U * half)
                worst = max(worst, check.lower[0, k] - np.nanmin(v), np.nanmax(v) - check.upper[0, k])
            print(f"  audit (alpha = 0, {audit.size} application(s) with off-corner grid extremes): "
                  f"dense scan beats the optimised extreme by at most {worst:.2e} 1/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
