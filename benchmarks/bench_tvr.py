"""TV-regularised differentiation: modelgen.differentiate vs PyNumDiff's iterative_velocity.

Same signals (n = 5000, dt = 0.01 s, known derivative, white noise), each method at its
best regularisation weight from a grid (judged by RMSE against the true derivative);
PyNumDiff with 5 iterations as in its docs. Prints wall times (best of repeats), the speed
ratio (target >= 200x) and the RMSE ratio (target <= 1.5x PyNumDiff's). Usage::

    python benchmarks/bench_tvr.py [--repeat K]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
from timing import timed


def signals(n=5000, dt=0.01, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    smooth = np.sin(2 * np.pi * 0.2 * t) + 0.3 * np.sin(2 * np.pi * 0.05 * t)
    dsmooth = 2 * np.pi * 0.2 * np.cos(2 * np.pi * 0.2 * t) + 0.3 * 2 * np.pi * 0.05 * np.cos(2 * np.pi * 0.05 * t)
    kink = np.abs(t - 17.3) * 0.1 + np.where(t > 33.0, 0.05 * (t - 33.0), 0.0)   # piecewise linear (COF-like)
    dkink = np.sign(t - 17.3) * 0.1 + np.where(t > 33.0, 0.05, 0.0)
    return dt, [("two-tone sine, 5% noise", smooth + 0.05 * rng.standard_normal(n), dsmooth),
                ("piecewise linear, 2% noise", kink + 0.02 * rng.standard_normal(n), dkink)]


def rmse(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    from pynumdiff.total_variation_regularization import iterative_velocity

    from modelgen import differentiate

    dt, cases = signals()
    ok = True
    for name, f, truth in cases:
        ours = {a: rmse(differentiate(f, dt, a), truth) for a in (1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1)}
        a_best = min(ours, key=ours.get)
        theirs = {g: rmse(iterative_velocity(f, dt, 5, g)[1], truth) for g in (1e-3, 3e-3, 1e-2, 3e-2, 1e-1)}
        g_best = min(theirs, key=theirs.get)
        t_ours, w = timed(lambda f=f, a=a_best: differentiate(f, dt, a), max(args.repeat, 5))
        t_theirs, (_, w_pnd) = timed(lambda f=f, g=g_best: iterative_velocity(f, dt, 5, g), args.repeat)
        speed = t_theirs / t_ours
        ratio = rmse(w, truth) / rmse(w_pnd, truth)
        ok &= speed >= 200 and ratio <= 1.5
        print(f"{name}: n={f.size}")
        print(f"  modelgen  alpha={a_best:g} s^2  {t_ours * 1e3:8.2f} ms  RMSE {rmse(w, truth):.4g}")
        print(f"  pynumdiff gamma={g_best:g}       {t_theirs * 1e3:8.2f} ms  RMSE {rmse(w_pnd, truth):.4g}")
        print(f"  speed ratio {speed:7.0f}x (target >= 200x)   RMSE ratio {ratio:.3f} (target <= 1.5)")
    print("PASS" if ok else "FAIL")


if __name__ == "__main__":
    main()
