"""M0 disc brake (4669 DOF): full CEA, POD reduction and the (Omega, mu) stability map.

Measures, on this machine and in this run (medians of --repeat runs where timed):

* full solve at Omega = 4 pi, region -50 < Re < 1000, 0 < Im < 40000: time, shifts,
  solves, coverage; every eigenvalue with Re > 0 and its stability under a change of
  shifts (k = 16, 24, 32 per shift, another start vector);
* POD reduction from 3 speed snapshots (Omega = 2 pi, 5 pi, 8 pi): reduction time, d,
  the singular-value error estimate, reduced time per point, relative eigenvalue error
  (max over region eigenvalues, relative to the largest modulus) and stability verdict
  at three held-back speeds (3 pi, 4 pi, 7 pi), and the speed-up per point;
* a 50 x 50 (Omega, mu) stability map with a reduced model from snapshots over speed and
  coefficient, checked against full solves at three map points;

printed against the published table (Graebner et al., ZAMM 2016, Table 2; MATLAB,
4-core i7): full 7.1 s per Omega; POD (5 snapshots, d = 75) 17.3 s to reduce, 0.07 s per
Omega, relative error <~ 1e-6. Needs the M0 matrices (see modelgen/fe/m0.py). Usage::

    python benchmarks/bench_fe.py [--repeat 3] [--map 50] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile

import numpy as np
from timing import timed

import modelgen
from modelgen.fe import m0
from modelgen.fe.cea import CEAOptions
from modelgen.fe.reduce import compare
from modelgen.fe.stability import map_figure, stability_map

PI = np.pi
REGION = (-50.0, 1000.0, 0.0, 40000.0)
PUBLISHED = {"full": 7.1, "reduce": 17.3, "per_point": 0.07}


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--map", type=int, default=50, help="points per axis of the stability map")
    ap.add_argument("--map-dimension", type=int, default=100, help="basis dimension of the map's reduced model")
    ap.add_argument("--out", default=None, help="folder for the map figure (PNG)")
    args = ap.parse_args()
    folder = m0.locate()
    if folder is None:
        raise SystemExit("M0 matrices not found: set MODELGEN_M0_DIR (see modelgen/fe/m0.py)")
    work = tempfile.mkdtemp(prefix="bench_fe_")
    print(f"load average at start: {load()}  (2 cores; timings are medians of {args.repeat})")
    t_load, model = timed(lambda: modelgen.load_model(m0.write_model(folder, work)))
    print(f"M0: n = {model.system.n}, matrices read and checked in {t_load:.2f} s")

    full = model.evaluator()
    at = {"Omega": 4 * PI}
    times, result = [], None
    for _ in range(args.repeat):
        t, out = timed(lambda: full.solve(at, REGION)[0])
        times.append(t)
        result = out
    t_full = statistics.median(times)
    print(f"\nfull solve, Omega = 4 pi: {t_full:.2f} s (runs {', '.join(f'{x:.2f}' for x in times)}); "
          f"{len(result.shifts)} shifts, {result.solves} solves, {result.eigenvalues.size} eigenvalues in the "
          f"region, coverage {100 * result.coverage:.1f} % ({'complete' if result.complete else 'INCOMPLETE'}), "
          f"max residual {result.residuals.max():.1e}, rejected {result.rejected}")
    unstable = result.eigenvalues[result.eigenvalues.real > 0]
    variants = []
    for k, seed in ((16, 1), (32, 2)):
        ev = model.evaluator(options=CEAOptions(per_shift=k, seed=seed))
        other = ev.solve(at, REGION)[0]
        variants.append((k, other))
    print("eigenvalues with Re > 0 (1/s, rad/s, Hz), and the largest relative change under other shifts:")
    worst = 0.0
    for lam in unstable:
        change = max(np.abs(v.eigenvalues - lam).min() / abs(lam) for _, v in variants)
        worst = max(worst, change)
        print(f"  {lam.real:12.6f} {lam.imag:+14.6f}j  f = {lam.imag / (2 * PI):9.2f} Hz  change {change:.1e}")
    print(f"  shifts k = 16: {len(variants[0][1].shifts)}, k = 32: {len(variants[1][1].shifts)}; "
          f"worst relative change {worst:.1e} (target 1e-8)")

    snapshots = {"Omega": [2 * PI, 5 * PI, 8 * PI]}
    t_reduce, reduced = timed(lambda: model.reduced(snapshots, REGION))
    basis = reduced.basis
    print(f"\nPOD from 3 speed snapshots: {t_reduce:.2f} s (snapshots {basis.seconds['snapshots']:.2f} s, "
          f"SVD {basis.seconds['svd']:.2f} s, projection {basis.seconds['projection']:.2f} s); "
          f"{basis.vectors} snapshot vectors, d = {reduced.d}, error estimate sigma_d+1/sigma_1 = "
          f"{basis.error_estimate:.1e}")
    held = {"Omega": np.array([3 * PI, 4 * PI, 7 * PI])}
    for c, omega in zip(compare(reduced, full, held, REGION), held["Omega"]):
        print(f"  held-back Omega = {omega / PI:.0f} pi: relative error {c['error']:.1e}, "
              f"{c['n_full']} eigenvalues (missing {c['missing']}, extra {c['extra']}), stable full/reduced "
              f"{c['stable_full']}/{c['stable_reduced']}, max Re {c['max_real_full']:.4f} / "
              f"{c['max_real_reduced']:.4f}")
    points = {"Omega": np.linspace(2 * PI, 8 * PI, 40)}
    t_batch = statistics.median(timed(lambda: reduced.eigenvalues(points, REGION))[0] for _ in range(args.repeat))
    per_point = t_batch / 40
    print(f"  reduced time per point {1e3 * per_point:.1f} ms (batch of 40); speed-up vs full "
          f"{t_full / per_point:.0f}x (target >= 50x)")

    n = args.map
    t_map_reduce, map_model = timed(lambda: model.reduced({"Omega": [2 * PI, 5 * PI, 8 * PI], "mu": [0.2, 0.6]},
                                                          REGION, keep="region", dimension=args.map_dimension))
    grid = {"Omega": np.linspace(2 * PI, 8 * PI, n), "mu": np.linspace(0.2, 0.6, n)}
    t_map, smap = timed(lambda: stability_map(map_model, grid, REGION))
    print(f"\n{n} x {n} (Omega, mu) map: reduced model (3 x 2 snapshots, region vectors, d = {map_model.d}, "
          f"estimate {map_model.basis.error_estimate:.1e}) in {t_map_reduce:.2f} s, "
          f"map in {t_map:.2f} s, total {t_map_reduce + t_map:.2f} s (target <= 120 s); stable at "
          f"{100 * smap.stable_fraction:.1f} % of the grid; unstable modes at "
          f"{', '.join(f'{f:.0f}' for f in np.unique(np.round(smap.unstable_frequencies(), -2)))} Hz (to 100 Hz)")
    check = {"Omega": np.array([2.7 * PI, 4.4 * PI, 6.9 * PI]), "mu": np.array([0.27, 0.51, 0.33])}
    for c in compare(map_model, full, check, REGION):
        print(f"  map model vs full off the grid: relative error {c['error']:.1e}, missing {c['missing']}, extra "
              f"{c['extra']}, stable full/reduced {c['stable_full']}/{c['stable_reduced']}")
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "m0_stability_map.png"), "wb") as handle:
            handle.write(map_figure(smap, "M0: max Re λ over disc speed and friction coefficient"))

    print("\n| quantity | published (MATLAB, 4-core i7) | here | ratio here/published |")
    print("|---|---|---|---|")
    print(f"| full solve per Omega | {PUBLISHED['full']} s | {t_full:.2f} s | {t_full / PUBLISHED['full']:.2f} |")
    print(f"| POD reduce | {PUBLISHED['reduce']} s (5 snapshots, d = 75) | {t_reduce:.2f} s (3 snapshots, "
          f"d = {reduced.d}) | {t_reduce / PUBLISHED['reduce']:.2f} |")
    print(f"| reduced per Omega | {PUBLISHED['per_point']} s | {per_point:.3f} s | "
          f"{per_point / PUBLISHED['per_point']:.2f} |")
    print(f"\nload average at end: {load()}")


if __name__ == "__main__":
    main()
