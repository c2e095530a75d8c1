"""Rate-and-state friction on fast velocity ramps: truth check of output error's comparison grid.

Each application slides at speeds between 1 and 4 m/s, changed by linear ramps of ``--ramp``
seconds (default 0.3 s: 10 m/s^2 at most) every 2 s, at constant normal force; the ageing
law ``theta' = 1 - v theta / D_c`` relaxes over ``D_c / v`` (0.125-0.5 s at the law file's
default D_c = 0.5 m), so each ramp excites a transient shorter than a few of output error's
0.1 s comparison windows. The records are made here, independently of the project's
simulator: the ageing law is integrated by scipy (DOP853, rtol 1e-10; ``integrate_theta``
of benchmarks/bench_slide_hold_slide.py) along the speed as sampled, linear between
samples; theta is carried over from one application to the next (1 s pauses that heal it
by 1 s). Noise per output as in that benchmark (coefficient 0.0025, speed 0.2 %, normal
force 0.3 %, temperature 0.3 K), 100 Hz, 20 s per application, five per seed.

Per parameter: the median relative error, the median z, the robust SD of ``z = (estimate -
truth) / se`` (1.4826 MAD) and the 95 % coverage, over every application; the same with the
coefficient's noise divided by ``--quiet`` (default 1000: a bias of the grid, which no noise
averages away, shows as the error itself), each for the current grid and for the grid of
before (no refinement where an input changes fast, ``grid.FINE = 1``), and the CPU time of
the fits, this grid over the previous one, in the same run, with the same ratio for a
smooth speed cycle (no refinement there: the ratio is the cost on smooth records).

    python benchmarks/bench_ramps.py [--seeds 20] [--first-seed 0] [--ramp 0.3] [--dc 0.5]

Targets (issue 16): every free parameter within 1 % of the truth at the quiet noise, robust
SD(z) in [0.8, 1.25] and coverage 90-98 % at the benchmark's noise, cost on smooth records
<= 1.1x.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_slide_hold_slide as shs  # noqa: E402

RATE_HZ = shs.RATE_HZ
LEVELS = (1.0, 2.0, 3.0, 4.0)
PARAMS = ("mu_0", "a", "b", "D_c")


def speed(rng, ramp: float, duration: float = 20.0, every: float = 2.0):
    """Sample times and the speed of one application: a level from LEVELS every ``every``
    seconds, reached by a linear ramp of ``ramp`` seconds."""
    n = int(round(duration * RATE_HZ))
    t = np.arange(n) / RATE_HZ
    k = int(duration / every)
    seq = [float(rng.choice(LEVELS))]
    for _ in range(k):
        seq.append(float(rng.choice([x for x in LEVELS if x != seq[-1]])))
    v = np.full(n, seq[0])
    for i in range(1, k):
        v = v + (seq[i] - seq[i - 1]) * np.clip((t - i * every - 0.0123) / ramp, 0.0, 1.0)
    return t, v


def procedure(seed: int, d_c: float, ramp: float, apps: int = 5, noise_scale: float = 1.0):
    """(applications, truth) of one continuous test (module doc)."""
    from modelgen.data import Application

    rng = np.random.default_rng(seed)
    theta = d_c / 2.0 * rng.uniform(0.5, 2.0)
    out = []
    for i in range(apps):
        t, v = speed(rng, ramp)
        th = shs.integrate_theta(t, v, theta, d_c)
        mu = shs.TRUTH["mu_0"] + shs.TRUTH["a"] * np.log(v / shs.V0) + shs.TRUTH["b"] * np.log(shs.V0 * th / d_c)
        n = t.size
        noise = shs.NOISE
        out.append(Application(id=i + 1, time=t, mu=mu + noise_scale * noise["mu"] * rng.standard_normal(n),
                               temperature=25.0 + noise["temperature"] * rng.standard_normal(n),
                               normal_force=200.0 * (1.0 + noise["normal_force"] * rng.standard_normal(n)),
                               velocity=v * (1.0 + noise["velocity"] * rng.standard_normal(n)), rate_hz=RATE_HZ))
        theta = th[-1] + 1.0                                # a 1 s pause heals theta
    return out, {**shs.TRUTH, "D_c": d_c}


def fits(apps, law, fine: int) -> tuple[list, float]:
    """(estimates and standard errors per application, CPU seconds) with ``grid.FINE``."""
    from modelgen.identify import grid
    from modelgen.identify.least_squares import OutputError

    keep, grid.FINE = grid.FINE, fine
    rows, cpu = [], 0.0
    try:
        for app in apps:
            t0 = time.process_time()
            est = OutputError(law).fit(app)
            cpu += time.process_time() - t0
            se = dict(zip(est.law.params, np.sqrt(np.abs(np.diag(est.covariance_))))) if est.status_ == "ok" else {}
            rows.append((est.status_, dict(est.params_), se, est.nodes_.size if hasattr(est, "nodes_") else 0))
    finally:
        grid.FINE = keep
    return rows, cpu


def summary(rows, truth) -> dict:
    ok = [r for r in rows if r[0] == "ok"]
    out = {"ok": len(ok), "n": len(rows), "nodes": float(np.mean([r[3] for r in rows]))}
    for p in PARAMS:
        est = np.array([r[1][p] for r in ok])
        se = np.array([r[2][p] for r in ok])
        z = (est - truth[p]) / se
        out[p] = {"err": float(np.median(np.abs(est / truth[p] - 1.0))), "median_z": float(np.median(z)),
                  "sd_z": float(1.4826 * np.median(np.abs(z - np.median(z)))),
                  "cover": float(np.mean(np.abs(z) <= 1.96))}
    return out


def smooth_cost(law, repeats: int = 5) -> float:
    """CPU time of an output-error fit of the smooth speed cycle of bench_slide_hold_slide
    (``_cost_records``), this grid over the previous one, interleaved, median of ``repeats``."""
    app = shs._cost_records()["smooth speed cycle"]
    times = {5: [], 1: []}
    for _ in range(repeats):
        for fine in times:
            times[fine].append(fits([app], law, fine)[1])
    return float(np.median(times[5]) / np.median(times[1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--ramp", type=float, default=0.3)
    ap.add_argument("--dc", type=float, default=0.5)
    ap.add_argument("--quiet", type=float, default=1000.0)
    args = ap.parse_args(argv)
    from modelgen import load_model
    from modelgen.identify import grid

    law = load_model("hoffmann_ratestate").law
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"fast velocity ramps ({args.ramp:g} s between {LEVELS} m/s), rate-and-state, D_c {args.dc:g} m, "
          f"seeds {seeds.start}-{seeds.stop - 1}, 5 applications each; load {os.getloadavg()[0]:.2f}")
    print("| noise | grid | parameter | median rel. error | median z | robust SD(z) | 95 % cover | mean nodes |")
    print("|---|---|---|---|---|---|---|---|")
    cpu = {}
    for label, scale in (("benchmark", 1.0), (f"/{args.quiet:g}", 1.0 / args.quiet)):
        apps, truth = [], None
        for s in seeds:
            a, truth = procedure(s, args.dc, args.ramp, noise_scale=scale)
            apps += a
        for name, fine in (("previous", 1), ("refined", grid.FINE)):
            rows, cpu[(label, name)] = fits(apps, law, fine)
            res = summary(rows, truth)
            for p in PARAMS:
                r = res[p]
                print(f"| {label} | {name} | {p} | {100 * r['err']:.3f} % | {r['median_z']:+.2f} | {r['sd_z']:.2f} | "
                      f"{100 * r['cover']:.0f} % | {res['nodes']:.0f} ({res['ok']}/{res['n']} ok) |")
    ratio = cpu[("benchmark", "refined")] / cpu[("benchmark", "previous")]
    print(f"CPU of the ramp fits, refined / previous: {ratio:.2f} "
          f"({cpu[('benchmark', 'refined')]:.1f} / {cpu[('benchmark', 'previous')]:.1f} s)")
    print(f"CPU of a smooth speed cycle's fit, refined / previous (median of 5, interleaved): {smooth_cost(law):.2f}"
          f"; load {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
