"""Identification of any declared law: accuracy against per-application truth and the cost
of output error against equation error, measured in the same run.

1. Stribeck-type law on stop brakings and rate-and-state law (v_0 fixed) on velocity
   steps: median |relative error| per parameter and the share of ``ok`` applications
   (bars: 10 % Stribeck, 15 % rate-and-state, >= 90 % ok).
2. Ostermeyer law on the built-in synthetic procedure without the model-error process
   ("clean") and with 3x the COF sensor noise: equation error against output error
   (casadi, ``strategy="output-error"``: started from the equation-error estimate, whose
   time is included) —
   median error per parameter, and the per-application time of each with their ratio
   (bars: output error no worse on clean, better with 3x noise; <= 0.2 s per application).
3. Discovery on stop brakings of the Ostermeyer law: share of applications whose
   full-library (20 terms) sparse regression returns exactly the law's terms (bar: 90 %).

Usage (from the repository root)::

    python benchmarks/bench_identify.py [--applications 40] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from lawdata import law_procedure, relative_errors  # noqa: E402

from modelgen import registry  # noqa: E402
from modelgen.data import Application, synth  # noqa: E402
from modelgen.identify.discovery import discover  # noqa: E402
from modelgen.identify.fit import estimate, fit_application, prepare  # noqa: E402

TRIBOMETER = dict(synth.NOMINAL)


def _report(name, fits, truth, names, bar):
    err = np.abs(relative_errors(fits, truth, names))
    median = np.nanmedian(err, axis=0)
    ok = np.mean([f.status == "ok" for f in fits])
    cells = ", ".join(f"{k} {100 * m:.2f} %" for k, m in zip(names, median))
    verdict = "PASS" if np.all(median <= bar) and ok >= 0.9 else "FAIL"
    print(f"{name}: median |rel. error| {cells}; ok {100 * ok:.0f} % (bar {100 * bar:.0f} %, 90 % ok) {verdict}")


def laws(n: int, seed: int) -> None:
    apps, truth = law_procedure("hoffmann_stribeck", "stop", n_apps=n, seed=seed, duration=20.0)
    law = prepare(registry.model("hoffmann_stribeck").law)
    fits = [fit_application(a, law) for a in apps]
    _report("Stribeck on stop brakings (algebraic)", fits, truth, list(law.params), 0.10)
    apps, truth = law_procedure("hoffmann_ratestate", "steps", n_apps=n, seed=seed, duration=20.0,
                                speeds=(0.3, 0.6, 1.0, 1.6, 2.5), fixed=("v_0",))
    law = prepare(registry.model("hoffmann_ratestate").law)
    t0 = time.perf_counter()
    fits = [fit_application(a, law) for a in apps]
    per_app = (time.perf_counter() - t0) / n
    _report(f"rate-and-state on velocity steps (output error, {per_app:.3f} s/application)", fits, truth,
            [p for p in law.params if p != "v_0"], 0.15)


def _applications(proc, noise_factor: float, seed: int):
    rng = np.random.default_rng(seed)
    m = proc.measured
    extra = np.sqrt(noise_factor ** 2 - 1.0) * synth.NOISE["mu"]
    return [Application(id=i + 1, time=proc.time[i], mu=m["mu"][i] + extra * rng.standard_normal(proc.time.shape[1]),
                        temperature=m["temperature"][i], normal_force=m["normal_force"][i],
                        velocity=m["velocity"][i], rate_hz=100.0) for i in range(proc.time.shape[0])]


def output_error(n: int, seed: int) -> None:
    law = prepare(registry.model("hoffmann_ostermeyer").law)
    names = list(synth.PARAMETER_NAMES)
    proc = synth.generate(n, seed=seed + 1, model_error_on=False)
    for label, factor in (("clean default procedure", 1.0), ("3x COF noise", 3.0)):
        apps = _applications(proc, factor, seed)
        rows = {}
        for strategy, options in (("equation error", {}), ("output error", {"strategy": "output-error"})):
            t0 = time.perf_counter()
            fits = [estimate(app, law, options).result() for app in apps]
            rows[strategy] = ((time.perf_counter() - t0) / n, fits)
        print(f"Ostermeyer, {label} ({n} applications):")
        medians = {}
        for strategy, (per_app, fits) in rows.items():
            err = np.abs(relative_errors(fits, proc.params, names))
            medians[strategy] = np.nanmedian(err, axis=0)
            ok = np.mean([f.status == "ok" for f in fits])
            cells = ", ".join(f"{k} {100 * m:.2f}" for k, m in zip(names, medians[strategy]))
            print(f"  {strategy:15s} {per_app:.3f} s/application, ok {100 * ok:.0f} %, median |rel. error| % {cells}")
        ratio = rows["output error"][0] / rows["equation error"][0]
        better = medians["output error"] <= medians["equation error"] * (1.0 + 1e-9)
        print(f"  time ratio output/equation error {ratio:.1f}x; output error no worse for "
              f"{int(better.sum())} of {len(names)} parameters; "
              f"mean of medians {100 * medians['equation error'].mean():.2f} % -> "
              f"{100 * medians['output error'].mean():.2f} %")


def discovery(n: int, seed: int) -> None:
    apps, _ = law_procedure("hoffmann_ostermeyer", "stop", n_apps=n, seed=seed + 2, duration=40.0,
                            speeds=(5.0, 15.0), nominal=TRIBOMETER, start_scale=0.2)
    law = registry.model("hoffmann_ostermeyer").law
    t0 = time.perf_counter()
    found = [discover(a, law) for a in apps]
    per_app = (time.perf_counter() - t0) / n
    share = np.mean([d.matches_law for d in found])
    print(f"discovery on Ostermeyer stop brakings: {found[0].n_candidates} candidate terms per rate, "
          f"law's terms recovered in {100 * share:.0f} % of {n} applications ({per_app:.2f} s/application; "
          f"bar 90 %) {'PASS' if share >= 0.9 else 'FAIL'}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--applications", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", choices=["laws", "output-error", "discovery"], default=None)
    args = ap.parse_args()
    for name, fn in (("laws", laws), ("output-error", output_error), ("discovery", discovery)):
        if args.only in (None, name):
            fn(args.applications, args.seed)


if __name__ == "__main__":
    main()
