"""Identification uncertainty propagated to max Re on a procedure, beside the model-error band.

Fits every application of the default synthetic procedure (or ``--data``) with the
Ostermeyer law, takes each application's delta-method parameter covariance
(``ApplicationFit.covariance``) and propagates it to max Re with
:mod:`modelgen.uq.propagation`: linearised and sampled (``--draws`` per application,
log-normal for the positive parameters). Prints the spread of max Re it causes, P(stable)
under it, the agreement of the linearisation, the model-error band's interval from the
same grid as the study, the two combined as intervals, and the time of each step against
the grid evaluation of the band (same run).

Usage (from the repository root)::

    python benchmarks/bench_identification.py [--data FILE] [--draws 200] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="procedure file (default: the built-in one)")
    parser.add_argument("--applications", type=int, default=None, help="use only the first N applications")
    parser.add_argument("--draws", type=int, default=200, help="draws per application (default 200)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from modelgen.identify.fit import BatchRefit
    from modelgen.uq import fuzzy, propagation
    from study_fits import fit_procedure

    fits, names, s, max_real, label = fit_procedure(args.data, args.applications)
    print(label)
    ok = [f for f in fits if f.status == "ok" and f.covariance is not None]
    mean = np.array([[f.params[k] for k in names] for f in ok])
    cov = np.array([f.covariance for f in ok])
    rel_se = np.sqrt(np.einsum("kii->ki", cov)) / np.abs(mean)
    print(f"{len(ok)} applications with a covariance; median relative standard error: "
          + ", ".join(f"{k} {100 * v:.1f} %" for k, v in zip(names, np.median(rel_se, axis=0))))

    grid = fuzzy.Grid(2)
    lo = np.minimum(np.array([[f.bands["mu"][0], f.bands["T_p"][0]] for f in ok]), 0.0)
    hi = np.maximum(np.array([[f.bands["mu"][1], f.bands["T_p"][1]] for f in ok]), 0.0)
    pts = grid.points
    shifts = np.where(pts[None] >= 0, pts[None] * hi[:, None], -pts[None] * lo[:, None])
    t0 = time.perf_counter()
    P = BatchRefit(ok)(np.repeat(np.arange(len(ok)), len(grid)), shifts.reshape(-1, 2))
    values = max_real(P).reshape(len(ok), len(grid))
    t_grid = time.perf_counter() - t0
    band_lo, band_hi = grid.envelope(values)

    t0 = time.perf_counter()
    sd_lin, _, nominal = propagation.linearised(max_real, mean, cov)
    t_lin = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = propagation.sampled(max_real, mean, cov, n_draws=args.draws, seed=args.seed,
                              log_mask=np.ones(len(names), dtype=bool))
    t_mc = time.perf_counter() - t0
    summary = propagation.summarise(nominal, sd_lin, res, grid, band_lo, band_hi)

    band_width = band_hi[0] - band_lo[0]
    print(f"times: band grid {t_grid:.2f} s, linearised {t_lin:.2f} s (ratio {t_lin / t_grid:.2f}), "
          f"sampled {t_mc:.2f} s (ratio {t_mc / t_grid:.2f})")
    sd = summary["max_real_sd"]
    lin = summary["linear_over_sampled_sd"]
    print(f"max Re: identification sd median {sd['median']:.4f} 1/s (mean {sd['mean']:.4f}); model-error band "
          f"width (alpha = 0) median {np.median(band_width):.4f} 1/s; linear/sampled sd median "
          f"{lin['median']:.2f}, within 30 % for {100 * lin['share_within_30_percent']:.0f} % of applications; "
          f"{summary['n_invalid_draws']} invalid draws")
    p = summary["p_stable"]
    p_lo, p_hi = fuzzy.p_stable_cuts(band_lo, band_hi)
    print(f"P(stable): nominal {p['nominal']:.4f}; expected under identification uncertainty {p['expected']:.4f}; "
          f"{100 * res.level:.0f} % per-application intervals {p['lo']:.4f} .. {p['hi']:.4f}; "
          f"model-error band (alpha = 0) {p_lo[0]:.4f} .. {p_hi[0]:.4f}")
    comb = summary["combined_with_band"]
    print("combined with the band (interval sum), per alpha: "
          + "; ".join(f"{a:.2f}: {lo_:.4f} .. {hi_:.4f}" for a, lo_, hi_ in
                      zip(comb["alpha"], comb["lower"], comb["upper"])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
