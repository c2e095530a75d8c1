"""Rate-and-state friction on slide-hold-slide tests: truth check of ``modelgen fit``.

Slide-hold-slide (Dieterich 1972, 1979) is the standard experiment of rate-and-state friction:
the surface slides, is held at rest for a time ``t_h`` and slides again; during the hold the
ageing law heals the contact (``theta' = 1`` at ``v_r = 0``) and the friction peaks on
re-sliding by about ``b ln((theta_ss + t_h) / theta_ss)``. The law's coefficient
``mu = mu_0 + a ln(v_r/v_0) + b ln(v_0 theta/D_c)`` is not defined in the hold, so the fit
integrates ``theta`` through it and leaves the hold's samples out of the residual.

The records are made here, independently of the project's generator and simulator: the
ageing law is integrated by ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-10) along the
velocity as sampled, linear between samples. One procedure (a seed) is one continuous test
of five applications, one per hold duration (1, 3, 10, 30, 100 s, in a shuffled order),
each

    slide v1 for 8 s | step to v2 for 4 s | back to v1 for 4 s | hold t_h | slide v1 for 8 s

with ``v1 = 1``, ``v2 = 3`` m/s, and 3 s pauses between applications (not in the file), in
which theta also heals: theta is carried over, never at steady state where an application
starts (the law file's ``initial_state = {theta = "free"}``). During a hold the rig stays
loaded, the speed reads exactly 0 and the measured coefficient relaxes (a static level the
law does not describe). Noise per output: the coefficient 0.0025 (white), the speed 0.2 %,
the normal force 0.3 %, the temperature 0.3 K. Sampled at 100 Hz.

All procedures go into one rig file per D_c (applications numbered on), fitted by
``modelgen fit --model hoffmann_ratestate`` (output error, the law file's defaults). Per
parameter: the median relative error, the robust SD of ``z = (estimate - truth) / se``
(1.4826 MAD), the 95 % coverage of ``estimate ± 1.96 se``, over every application, and the
samples left out per application (``n_undefined``).

    python benchmarks/bench_slide_hold_slide.py [--seeds 20] [--dc 0.5 1.5] [--first-seed 0]
                                                [--oe-step S] [--hold-noise M_PER_S] [--cost N]

``--oe-step`` fits through the Python API with another comparison step (output error's grid
is split at the one-sample velocity steps, :mod:`modelgen.identify.grid`; on the regular
0.1 s grid, windows across the steps, a was a third of a standard error low);
``--hold-noise`` makes the speed sensor read noise in the holds instead of 0; ``--cost N``
only times output-error fits of a smooth and a slide-hold-slide record, the split grid
against the regular one, interleaved (median of N).

Targets (issue 16 item 3): median error <= 10 %, SD(z) in [0.8, 1.25], coverage 90-98 %.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

HOLDS = (1.0, 3.0, 10.0, 30.0, 100.0)
RATE_HZ = 100.0
TRUTH = {"mu_0": 0.4, "a": 0.012, "b": 0.018}        # the law file's defaults; D_c per run
V0 = 1.0
NOISE = {"mu": 0.0025, "velocity": 0.002, "normal_force": 0.003, "temperature": 0.3}
PARAMS = ("mu_0", "a", "b", "D_c")


def velocity_schedule(hold: float, v1: float = 1.0, v2: float = 3.0, dt: float = 1.0 / RATE_HZ):
    """Sample times (n,) and the sampled speed (n,) of one application (module doc); the
    speed is linear between samples, so a step takes one sampling interval."""
    parts = [(8.0, v1), (4.0, v2), (4.0, v1), (hold, 0.0), (8.0, v1)]
    v = np.concatenate([np.full(int(round(d / dt)), s) for d, s in parts])
    return np.arange(v.size) * dt, v


def integrate_theta(t: np.ndarray, v: np.ndarray, theta0: float, d_c: float) -> np.ndarray:
    """The ageing law ``theta' = 1 - v theta / D_c`` along ``v`` linear between the samples,
    solved piecewise between the samples where the speed's slope changes (solve_ivp, DOP853)."""
    slope = np.diff(v)
    kinks = np.flatnonzero(np.abs(np.diff(slope)) > 0) + 1
    edges = np.unique(np.concatenate([[0], kinks, [t.size - 1]]))
    out = np.empty(t.size)
    out[0] = theta0
    for a, b in zip(edges[:-1], edges[1:]):
        ta, tb, va, vb = t[a], t[b], v[a], v[b]

        def rate(tt, th, ta=ta, tb=tb, va=va, vb=vb):
            speed = va + (vb - va) * (tt - ta) / (tb - ta)
            return 1.0 - speed * th / d_c

        sol = solve_ivp(rate, (ta, tb), [out[a]], method="DOP853", t_eval=t[a:b + 1], rtol=1e-10,
                        atol=1e-12)
        out[a:b + 1] = sol.y[0]
    return out


def procedure(seed: int, d_c: float, first_id: int = 1, hold_noise: float = 0.0):
    """Rows (time, application, mu, temperature, normal_force, velocity) of one test, and the
    applications' hold durations. ``hold_noise``: white noise (m/s) of the speed sensor in the
    holds, where it reads exactly 0 by default (the reader takes the magnitude of a negative
    reading, so such a hold reads small positive speeds, at which the law is defined)."""
    rng = np.random.default_rng(seed)
    holds = rng.permutation(HOLDS)
    theta = d_c / 1.0 * rng.uniform(0.5, 2.0)          # where the test starts: near steady at v1
    clock, rows = 0.0, []
    for i, hold in enumerate(holds):
        t, v = velocity_schedule(float(hold))
        th = integrate_theta(t, v, theta, d_c)
        with np.errstate(divide="ignore"):
            mu = TRUTH["mu_0"] + TRUTH["a"] * np.log(v / V0) + TRUTH["b"] * np.log(V0 * th / d_c)
        in_hold = v == 0
        start = np.flatnonzero(in_hold)[0]
        last = mu[start - 1]
        mu[in_hold] = last - 0.03 * (1.0 - np.exp(-(t[in_hold] - t[start]) / 2.0))   # static, relaxing
        n = t.size
        columns = [mu + NOISE["mu"] * rng.standard_normal(n),
                   25.0 + NOISE["temperature"] * rng.standard_normal(n),
                   200.0 * (1.0 + NOISE["normal_force"] * rng.standard_normal(n)),
                   v * (1.0 + NOISE["velocity"] * rng.standard_normal(n))]
        if hold_noise > 0:
            columns[3] = columns[3] + np.where(in_hold, hold_noise * rng.standard_normal(n), 0.0)
        rows += zip(clock + t, np.full(n, first_id + i), *columns)
        theta = th[-1] + 3.0                              # the pause heals theta (v = 0)
        clock += t[-1] + 3.0
    return rows, holds


def write(path: Path, seeds, d_c: float, hold_noise: float = 0.0) -> dict:
    """One rig CSV of every seed's procedure; application id -> (seed, hold)."""
    table, info = [], {}
    for s in seeds:
        rows, holds = procedure(s, d_c, first_id=len(info) + 1, hold_noise=hold_noise)
        for h in holds:
            info[len(info) + 1] = (s, float(h))
        table += rows
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", "application", "mu", "temperature", "normal_force", "velocity"])
        w.writerows((f"{a:.4f}", int(b), f"{c:.7g}", f"{d:.5g}", f"{e:.6g}", f"{f:.7g}") for a, b, c, d, e, f in table)
    return info


def fit(path: Path, out: Path, oe_step: float | None = None) -> list[dict]:
    """``modelgen fit``'s parameters.csv rows; with ``oe_step`` the same fit through the Python
    API with that comparison step (s; the CLI's is 0.1)."""
    from modelgen.cli import main

    if oe_step is not None:
        from modelgen.data import open_procedure
        from modelgen.identify.fit import fit_procedure, parameter_rows
        from modelgen.uq.tasks import prepared_law
        from modelgen.workspace import Workspace

        law = prepared_law(Workspace(), "hoffmann_ratestate")
        return parameter_rows(fit_procedure(open_procedure(str(path)), law, options={"oe_step": oe_step}))
    try:
        main(["-q", "fit", "--data", str(path), "--model", "hoffmann_ratestate", "--out", str(out), "--jobs", "1"])
    except SystemExit as exc:       # every application failed: parameters.csv is still written
        if exc.code not in (0, None, 2):
            raise
    with open(out / "parameters.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def table(fits: list[dict], info: dict, d_c: float) -> dict:
    """Per parameter: median |relative error|, robust SD(z), 95 % coverage, over the ok fits."""
    truth = {**TRUTH, "D_c": d_c}
    ok = [f for f in fits if f["status"] == "ok"]
    out = {"n": len(fits), "ok": len(ok), "status": {}}
    for f in fits:
        out["status"][f["status"]] = out["status"].get(f["status"], 0) + 1
    for p in PARAMS:
        est = np.array([float(f[p]) for f in ok])
        se = np.array([float(f[f"se_{p}"]) for f in ok])
        z = (est - truth[p]) / se
        err = np.abs(est / truth[p] - 1.0)
        mad = np.median(np.abs(z - np.median(z)))
        out[p] = {"median_err": float(np.median(err)), "sd_z": float(1.4826 * mad),
                  "cover": float(np.mean(np.abs(z) <= 1.96)), "median_z": float(np.median(z))}
    masked = [int(float(f.get("n_undefined") or 0)) for f in fits]
    expected = [int(round(info[int(f["application"])][1] * RATE_HZ)) for f in fits]
    out["masked"] = (min(masked), max(masked), sum(m == e for m, e in zip(masked, expected)))
    per_hold = {}
    for f in ok:
        h = info[int(f["application"])][1]
        per_hold.setdefault(h, []).append((float(f["b"]) / truth["b"] - 1.0, float(f["D_c"]) / d_c - 1.0))
    out["per_hold"] = {h: np.median(np.abs(np.array(v)), axis=0) for h, v in sorted(per_hold.items())}
    return out


def _cost_records(d_c: float = 0.5):
    """Two applications for :func:`cost`: a smooth speed cycle (2 + sin(2 pi t / 4 s) m/s for
    24 s) and a slide-hold-slide application (hold 10 s), the same noise as the benchmark's."""
    from modelgen.data import Application

    rng = np.random.default_rng(7)
    out = {}
    t_s = np.arange(int(24 * RATE_HZ)) / RATE_HZ

    def speed(t):
        return 2.0 + np.sin(2 * np.pi * t / 4.0)

    smooth = solve_ivp(lambda t, th: 1.0 - speed(t) * th / d_c, (0.0, t_s[-1]), [d_c / 2.0], t_eval=t_s,
                       method="DOP853", rtol=1e-10, atol=1e-12).y[0]
    for name, (t, v) in {"smooth speed cycle": (t_s, speed(t_s)), "slide-hold-slide": velocity_schedule(10.0)}.items():
        th = smooth if name.startswith("smooth") else integrate_theta(t, v, d_c, d_c)
        with np.errstate(divide="ignore"):
            mu = TRUTH["mu_0"] + TRUTH["a"] * np.log(v / V0) + TRUTH["b"] * np.log(V0 * th / d_c)
        mu[v == 0] = 0.37
        n = t.size
        out[name] = Application(id=1, time=t, mu=mu + NOISE["mu"] * rng.standard_normal(n),
                                temperature=25.0 + NOISE["temperature"] * rng.standard_normal(n),
                                normal_force=np.full(n, 200.0),
                                velocity=v * (1.0 + NOISE["velocity"] * rng.standard_normal(n)), rate_hz=RATE_HZ)
    return out


def cost(repeats: int) -> None:
    """CPU time of one output-error fit, this grid against the previous one (the regular grid
    across the jumps, each window compared with the simulated value at its node, no
    refinement where an input changes fast: ``grid.FINE = 1``), interleaved
    in this process; "cold" rebuilds the law's casadi functions for every fit (a study meets a
    new record length per application), "warm" reuses them."""
    import os
    import time

    from modelgen import load_model
    from modelgen.identify import casadi_law, grid
    from modelgen.identify.least_squares import OutputError

    law = load_model("hoffmann_ratestate").law
    settings = {"previous": (0.0, False, 1), "split at jumps": (grid.MAX_JUMPS, grid.WINDOW_MEANS, grid.FINE)}
    print(f"output-error fit CPU time, median of {repeats} interleaved (load {os.getloadavg()[0]:.2f})")
    print("| record | grid | cold s | warm s | ratio cold / warm to previous |")
    print("|---|---|---|---|---|")
    for name, app in _cost_records().items():
        times = {k: ([], []) for k in settings}
        for _ in range(repeats):
            for key, (jumps, means, fine) in settings.items():
                grid.MAX_JUMPS, grid.WINDOW_MEANS, grid.FINE = jumps, means, fine
                for kind, store in zip(("cold", "warm"), times[key]):
                    if kind == "cold":
                        casadi_law._COMPILED.clear()
                    t0 = time.process_time()
                    OutputError(law).fit(app)
                    store.append(time.process_time() - t0)
        grid.MAX_JUMPS, grid.WINDOW_MEANS, grid.FINE = settings["split at jumps"]
        base = [np.median(v) for v in times["previous"]]
        for key, (cold, warm) in times.items():
            c, w = np.median(cold), np.median(warm)
            print(f"| {name} | {key} | {c:.3f} | {w:.3f} | {c / base[0]:.2f} / {w / base[1]:.2f} |")


def verdict(row: dict) -> str:
    return "ok" if row["median_err"] <= 0.10 and 0.8 <= row["sd_z"] <= 1.25 and 0.90 <= row["cover"] <= 0.98 \
        else "FAIL"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--dc", type=float, nargs="+", default=[0.5, 1.5])
    ap.add_argument("--oe-step", type=float, default=None,
                    help="output error's comparison step, s, through the Python API (default: modelgen fit's 0.1)")
    ap.add_argument("--hold-noise", type=float, default=0.0,
                    help="speed sensor noise in the holds, m/s (default 0: the hold reads 0)")
    ap.add_argument("--cost", type=int, default=0, metavar="REPEATS",
                    help="only time output-error fits, this grid against the previous one (interleaved)")
    args = ap.parse_args(argv)
    if args.cost:
        cost(args.cost)
        return 0
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"slide-hold-slide, rate-and-state (ageing law), seeds {seeds.start}-{seeds.stop - 1}, "
          f"{len(HOLDS)} holds {HOLDS} s per seed, truth mu_0 {TRUTH['mu_0']}, a {TRUTH['a']}, b {TRUTH['b']}; "
          f"oe_step {args.oe_step if args.oe_step is not None else 0.1} s, hold speed noise {args.hold_noise:g} m/s")
    print("| D_c (m) | parameter | median rel. error | median z | robust SD(z) | 95 % cover | verdict |")
    print("|---|---|---|---|---|---|---|")
    notes = []
    with tempfile.TemporaryDirectory() as tmp:
        for d_c in args.dc:
            path = Path(tmp) / f"shs_{d_c:g}.csv"
            info = write(path, seeds, d_c, args.hold_noise)
            res = table(fit(path, Path(tmp) / f"fit_{d_c:g}", args.oe_step), info, d_c)
            for p in PARAMS:
                r = res[p]
                print(f"| {d_c:g} | {p} | {100 * r['median_err']:.2f} % | {r['median_z']:+.2f} | {r['sd_z']:.2f} | "
                      f"{100 * r['cover']:.0f} % | {verdict(r)} |")
            lo, hi, exact = res["masked"]
            notes.append(f"D_c {d_c:g}: {res['ok']} of {res['n']} applications ok {res['status']}; samples left out "
                         f"per application {lo}-{hi} ({exact} of {res['n']} = the hold's samples exactly)")
            notes += [f"  hold {h:g} s: median |error| b {100 * e[0]:.1f} %, D_c {100 * e[1]:.1f} %"
                      for h, e in res["per_hold"].items()]
    print("\n".join(notes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
