"""Estimates on a ``[fit]`` bound: before (``ok``, the bound reported as the value) and after
(:func:`modelgen.identify.base.flag_bounds`: not determined, every parameter NaN).

Rate-and-state at its file's defaults (D_c = 0.5 m, theta carried over and healed) on the
generator's velocity steps, three applications per seed, fitted twice: on the right time
base, and with the time column in ms read as s (0.1 Hz; the slip distances read 1000x, so
D_c runs to its upper bound 100). A Stribeck law on its own stop brakings (tests/lawdata.py,
v_s inside its bounds) is the control: the rule must not flag a determined fit. Per row:
``ok`` fits, those on or within one standard error of a bound, and the median and largest
relative error of D_c (v_s) over the ``ok`` fits.

    python benchmarks/bench_fit_bounds.py [--seeds 10] [--first-seed 100]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def old_flag_bounds(est) -> None:
    """The rule of before: ``at_bound`` noted, the status and the values kept."""
    notes = []
    for p, (lo, hi) in est.law.bounds.items():
        v = est.params_.get(p, np.nan)
        if p in est.law.fixed or not np.isfinite(v):
            continue
        for end, label in ((lo, "lower"), (hi, "upper")):
            if abs(v - end) <= 1e-9 * max(1.0, abs(end)):
                notes.append(f"{p}={end:g} ({label} bound)")
    if notes:
        est.diagnostics_["at_bound"] = "; ".join(notes)


def fits(apps, law, before: bool) -> list:
    from modelgen.identify import fit as fit_module

    keep = fit_module.flag_bounds
    if before:
        fit_module.flag_bounds = old_flag_bounds
    try:
        return [fit_module.fit_application(a, law) for a in apps]
    finally:
        fit_module.flag_bounds = keep


def row(label, variant, results, truth, name) -> str:
    ok = [(f, t) for f, t in zip(results, truth) if f.status == "ok"]
    bound = sum(1 for f in results if f.diagnostics.get("at_bound"))
    err = np.array([abs(f.params[name] / t - 1.0) for f, t in ok]) if ok else np.full(1, np.nan)
    return (f"| {label} | {variant} | {len(ok)}/{len(results)} | {bound} | {100 * np.median(err):.2f} % | "
            f"{100 * np.max(err):.1f} % |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=100)
    args = ap.parse_args(argv)
    from lawdata import law_procedure

    from modelgen import load_model
    from modelgen.data import synth
    from modelgen.identify.calibration import applications
    from modelgen.paths import models_dir

    seeds = range(args.first_seed, args.first_seed + args.seeds)
    rs, rs_truth, ms = [], [], []
    for s in seeds:
        proc = synth.generate(3, seed=s, law=models_dir() / "ratestate.toml", schedule="velocity_steps",
                              model_error_on=False)
        apps = applications(proc)
        rs += apps
        rs_truth += [float(v) for v in proc.params["D_c"]]
        ms += [dataclasses.replace(a, time=a.time * 1000.0, rate_hz=a.rate_hz / 1000.0) for a in apps]
    st, st_truth = [], []
    for s in seeds:
        apps, truth = law_procedure("hoffmann_stribeck", "stop", n_apps=3, seed=s, speeds=(0.5, 4.0))
        st += apps
        st_truth += list(truth["v_s"])
    print(f"[fit] bounds, seeds {seeds.start}-{seeds.stop - 1}, 3 applications each; load {os.getloadavg()[0]:.2f}")
    print("| data | rule | ok | on / within 1 se of a bound | median rel. error (ok) | largest (ok) |")
    print("|---|---|---|---|---|---|")
    rate_state, stribeck = load_model("hoffmann_ratestate").law, load_model("hoffmann_stribeck").law
    for label, apps, truth, law, name in (("rate-and-state, time in s (D_c)", rs, rs_truth, rate_state, "D_c"),
                                          ("rate-and-state, time in ms read as s (D_c)", ms, rs_truth, rate_state,
                                           "D_c"),
                                          ("Stribeck, stop brakings (v_s)", st, st_truth, stribeck, "v_s")):
        for variant in ("before", "after"):
            print(row(label, variant, fits(apps, law, variant == "before"), truth, name))
    print(f"load {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
