"""Sparse regression: modelgen's SparseRegression vs PySINDy's STLSQ, same library and data.

Data: 200 s (n = 20000) of the Ostermeyer law under a varying friction power, noise-free,
derivatives by modelgen.differentiate; library: full polynomial of degree 2 in
(mu, T_p, r = F_n v). Both estimators get the same matrix. PySINDy's STLSQ runs with
column normalisation over a threshold grid; the support is compared with the Ostermeyer
support. Prints the supports, wall times and speed ratios (fixed threshold and with the
eq. (21) threshold search, against an equally long STLSQ grid). Usage::

    python benchmarks/bench_sparse.py [--repeat K]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
from timing import timed

TRUE = np.array([1e-4, 3000.0, 10.7, 0.08, 0.04, 110.0])
SUPPORT = [{"mu", "T_p", "mu*r"}, {"1", "T_p", "r"}]


def data():
    import modelgen
    from modelgen.identify.bands import simulator
    from modelgen.identify.library import polynomial
    from modelgen.identify.tvr import smooth

    law = modelgen.load_model("hoffmann_ostermeyer").symbolic.friction_law
    dt = 0.01
    t = np.arange(0.0, 200.0, dt)
    r = 250 + 2250 * (0.5 - 0.5 * np.cos(2 * np.pi * t / 80)) ** 2 + 300 * np.sin(2 * np.pi * t / 13) ** 2
    Fn = np.full_like(t, 300.0)
    mu, T = simulator(law).simulate(TRUE, [0.3, 60.0], np.array([Fn, r / Fn]), dt)
    mus, dmu = smooth(mu, dt, 1e-5, tol=1e-6)
    Ts, dT = smooth(T, dt, 1e-5, tol=1e-6)
    lib = polynomial(("mu", "T_p"), "r", degree=2)
    return lib.term_names(0), lib.evaluate({"mu": mus, "T_p": Ts, "r": r}, 0), np.column_stack([dmu, dT])


def support(names, coef):
    return [{names[k] for k in np.flatnonzero(row)} for row in np.atleast_2d(coef)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    import pysindy as ps

    from modelgen.identify.sparse import SparseRegression

    names, Theta, Y = data()
    t_search, ours = timed(lambda: SparseRegression().fit(Theta, Y), args.repeat)
    tau = ours.threshold_
    # a single threshold reproducing the searched supports for both targets
    fixed = float(np.min(tau))
    t_fixed, ours_fixed = timed(lambda: SparseRegression(threshold=fixed).fit(Theta, Y), args.repeat)
    grid = np.geomspace(1e-4, 1e3, len(ours.thresholds_[0]))
    best = None
    for th in grid:
        opt = ps.STLSQ(threshold=th, alpha=1e-9, normalize_columns=True).fit(Theta, Y)
        if support(names, opt.coef_) == SUPPORT:
            best = th
            break
    th = best if best is not None else 1e-4
    t_sindy, sindy = timed(lambda: ps.STLSQ(threshold=th, alpha=1e-9, normalize_columns=True).fit(Theta, Y),
                           args.repeat)
    t_grid, _ = timed(lambda: [ps.STLSQ(threshold=g, alpha=1e-9, normalize_columns=True).fit(Theta, Y)
                               for g in grid], 1)
    s_ours, s_sindy = support(names, ours.coef_), support(names, sindy.coef_)
    print(f"data: {Theta.shape[0]} rows, {Theta.shape[1]} candidate terms, kappa = {ours.condition_number_:.3g}")
    print(f"modelgen support (eq. 21 search): {[sorted(s) for s in s_ours]}  exact: {s_ours == SUPPORT}")
    print(f"pysindy  support (threshold {th:.3g}): {[sorted(s) for s in s_sindy]}  exact: {s_sindy == SUPPORT}"
          + ("" if best is not None else "  (no threshold in the grid gave the exact support)"))
    print(f"fixed threshold:   modelgen {t_fixed * 1e3:7.2f} ms   pysindy STLSQ {t_sindy * 1e3:7.2f} ms   "
          f"ratio {t_sindy / t_fixed:5.1f}x")
    print(f"threshold search:  modelgen {t_search * 1e3:7.2f} ms (5 hold-out blocks, {len(ours.thresholds_[0])} "
          f"thresholds)   pysindy grid {t_grid * 1e3:7.2f} ms (no hold-out)   ratio {t_grid / t_search:5.1f}x")
    diff = np.max(np.abs(ours_fixed.coef_ - sindy.coef_) / np.maximum(np.abs(sindy.coef_), 1e-300) * (sindy.coef_ != 0))
    print(f"max relative coefficient difference on the common support: {diff:.2e}")


if __name__ == "__main__":
    main()
