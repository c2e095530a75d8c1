"""Rate-and-state output error where the law relaxes faster than the sampling: a truth check.

On the fast velocity ramps of benchmarks/bench_ramps.py (1-4 m/s, theta carried over and
healed, the ageing law integrated by scipy's DOP853 at rtol 1e-10, independently of the
project's simulator) at D_c = 0.05 m the law relaxes in D_c / v = 12.5 ms at 4 m/s: even the
finest comparison grid (two samples of 100 Hz, 0.02 s) is h·|λ| = 1.6 relaxation times, where
one RK4 step misses the transient. Before: every such fit was ``ok`` on the 2-sample grid
(a, D_c up to 15 % off). Now (``least_squares.MAX_SUBSTEPS``, ``SUBSTEP_RELAXATIONS``) the
finest grid integrates with RK4 sub-steps between its nodes (the inputs linear between them)
until each step is at most 0.25 relaxation times, and a fit that would need more than
``MAX_SUBSTEPS`` is flagged ``not resolved`` (``FLAG_UNRESOLVED``), never ``ok``.

Per noise level and variant: ok / n, the median and largest relative error over the ok fits,
the robust SD of z = (estimate - truth) / se, the 95 % coverage and the ok fits with
|z| > 3, per parameter; the CPU of the fits, after over before, in the same run.

    python benchmarks/bench_stiff.py [--seeds 10] [--first-seed 100] [--dc 0.05] [--speed-noise 0.002]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_ramps as ramps  # noqa: E402

PARAMS = ramps.PARAMS


def run(apps, law, after: bool) -> tuple[list, float]:
    """(status, params, se) per application and the CPU seconds, before or after."""
    from modelgen.identify import least_squares as ls

    keep = ls.FLAG_UNRESOLVED, ls.MAX_SUBSTEPS
    ls.FLAG_UNRESOLVED, ls.MAX_SUBSTEPS = (True, keep[1]) if after else (False, 1)
    rows, cpu = [], 0.0
    try:
        for app in apps:
            t0 = time.process_time()
            est = ls.OutputError(law).fit(app)
            cpu += time.process_time() - t0
            se = dict(zip(est.law.params, np.sqrt(np.abs(np.diag(est.covariance_))))) if est.status_ == "ok" else {}
            rows.append((est.status_, dict(est.params_), se))
    finally:
        ls.FLAG_UNRESOLVED, ls.MAX_SUBSTEPS = keep
    return rows, cpu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--dc", type=float, default=0.05)
    ap.add_argument("--quiet", type=float, default=1000.0)
    ap.add_argument("--speed-noise", type=float, default=ramps.shs.NOISE["velocity"],
                    help="relative noise of the measured speed (0: exact inputs, the integration's error alone)")
    args = ap.parse_args(argv)
    from modelgen import load_model

    ramps.shs.NOISE["velocity"] = args.speed_noise

    law = load_model("hoffmann_ratestate").law
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"rate-and-state on fast ramps, D_c {args.dc:g} m, speed noise {args.speed_noise:g}, seeds {seeds.start}-"
          f"{seeds.stop - 1}, 5 applications each; load {os.getloadavg()[0]:.2f}")
    print("| noise | variant | parameter | ok | median rel. error | largest rel. error | robust SD(z) | 95 % cover "
          "| ok with abs(z) > 3 |")
    print("|---|---|---|---|---|---|---|---|---|")
    cpu = {}
    for label, scale in (("benchmark", 1.0), (f"COF /{args.quiet:g}", 1.0 / args.quiet)):
        apps, truth = [], None
        for s in seeds:
            a, truth = ramps.procedure(s, args.dc, 0.3, noise_scale=scale)
            apps += a
        for name in ("before", "after"):
            rows, cpu[(label, name)] = run(apps, law, name == "after")
            ok = [r for r in rows if r[0] == "ok"]
            for p in PARAMS:
                est = np.array([r[1][p] for r in ok])
                z = (est - truth[p]) / np.array([r[2][p] for r in ok]) if ok else np.zeros(0)
                err = np.abs(est / truth[p] - 1.0) if ok else np.full(1, np.nan)
                sd = 1.4826 * np.median(np.abs(z - np.median(z))) if z.size else np.nan
                print(f"| {label} | {name} | {p} | {len(ok)}/{len(rows)} | {100 * np.median(err):.3f} % | "
                      f"{100 * np.max(err):.2f} % | {sd:.2f} | {100 * np.mean(np.abs(z) <= 1.96):.0f} % | "
                      f"{int(np.sum(np.abs(z) > 3))} |")
    for label in ("benchmark", f"COF /{args.quiet:g}"):
        print(f"CPU {label}: after / before {cpu[(label, 'after')] / cpu[(label, 'before')]:.2f} "
              f"({cpu[(label, 'after')]:.1f} / {cpu[(label, 'before')]:.1f} s)")
    print(f"load {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
