"""The product's slow-misfit standard errors on an independent Stribeck generator.

Written apart from the package's generators (plain numpy): per procedure the law's
parameters ``mu_s = 0.5 e^{0.1 z}``, ``mu_k = 0.38 e^{0.1 z}``, ``v_s = 0.5 e^{0.2 z}``
(z standard normal, per procedure), eight stops from 3 to 0.2 m/s over 10 s at 100 Hz
(speed linear in time), each with the shipped law ``mu_k + (mu_s − mu_k) exp(−v/v_s)``
(``modelgen/models/stribeck.toml``) plus a sinusoidal misfit of ``--period`` s, random phase
and amplitude N(0, 0.004) per application, plus white noise of 0.002. Each procedure is
fitted once by the driver's per-application pass (``fit_applications``, algebraic least
squares), and z = (estimate − the generator's parameter) / se over the procedures'
applications with three standard errors of the same fits: the noise's alone, the product's
(the procedure's slow misfit added by ``slow_misfit.apply``) and the white model of the slow
error (``apply(..., spectrum="white")``, the fits' before).

    python benchmarks/bench_slow_spectrum.py [--period 7] [--seeds 30] [--first-seed 5000] [--split 15]

Prints robust SD(z) / coverage % of ``estimate ± 1.96 se`` per parameter for the first
``--split`` procedures (the design set) and the rest (held out).
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from modelgen import load_model
from modelgen.data.read import Application
from modelgen.identify import slow_misfit
from modelgen.identify.base import FitOptions, prepare
from modelgen.identify.calibration import robust_sd
from modelgen.identify.fit import fit_applications

NAMES = ("mu_s", "mu_k", "v_s")


def procedure(seed: int, period: float, n_apps: int = 8):
    """(truth name -> value, the applications) of one procedure."""
    rng = np.random.default_rng(seed)
    truth = {"mu_s": 0.5 * np.exp(0.1 * rng.standard_normal()), "mu_k": 0.38 * np.exp(0.1 * rng.standard_normal()),
             "v_s": 0.5 * np.exp(0.2 * rng.standard_normal())}
    t = np.arange(0.0, 10.0, 0.01)
    v = 3.0 - 2.8 * t / t[-1]
    apps = []
    for a in range(n_apps):
        mu = truth["mu_k"] + (truth["mu_s"] - truth["mu_k"]) * np.exp(-v / truth["v_s"])
        mu = mu + rng.normal(0.0, 0.004) * np.sin(2 * np.pi * t / period + rng.uniform(0.0, 2 * np.pi))
        mu = mu + rng.normal(0.0, 0.002, t.size)
        apps.append(Application(a + 1, t.copy(), mu, np.full(t.size, 50.0), np.full(t.size, 1000.0), v.copy(), 100.0))
    return truth, apps


def _se(fits) -> np.ndarray:
    return np.array([[np.sqrt(abs(f.covariance[list(f.params).index(n), list(f.params).index(n)])) for n in NAMES]
                     for f in fits])


def _pooled(raw, spectrum: str) -> list:
    """Copies of the fits ``raw`` with their procedure's slow misfit added by the driver's own
    step (:func:`slow_misfit.apply`) under the model ``spectrum``; ``raw`` is left as it is."""
    fits = [replace(f, diagnostics=dict(f.diagnostics)) for f in raw]
    slow_misfit.apply(fits, spectrum=spectrum)
    return fits


def run(seeds, period: float) -> dict:
    """z per column (noise, product, white) over the procedures of ``seeds``: one fit of each
    application (the driver's per-application pass, its slow-misfit statistics kept), its
    noise-only covariance, and the covariances of the two models of the slow error."""
    law = load_model("hoffmann_stribeck").law
    z = {"noise": [], "product": [], "white": []}
    for seed in seeds:
        truth, apps = procedure(seed, period)
        raw = [row["law"] for row in fit_applications(apps, {"law": prepare(law)}, FitOptions(strategy="algebraic"))]
        fits = {"noise": raw, "product": _pooled(raw, slow_misfit.SPECTRUM), "white": _pooled(raw, "white")}
        ok = [i for i, f in enumerate(raw) if f.status == "ok"]
        err = np.array([[raw[i].params[n] - truth[n] for n in NAMES] for i in ok])
        for name, each in fits.items():
            z[name].append(err / _se([each[i] for i in ok]))
    return {k: np.vstack(v) for k, v in z.items()}


def summary(z: np.ndarray) -> str:
    return " ".join(f"{n} {robust_sd(z[:, j]):.2f}/{100 * np.mean(np.abs(z[:, j]) < 1.959964):.0f}"
                    for j, n in enumerate(NAMES))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--period", type=float, default=7.0, help="the misfit's period, s")
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=5000)
    ap.add_argument("--split", type=int, default=15, help="the first this many procedures: the design set")
    args = ap.parse_args()
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    for label, part in (("design", seeds[:args.split]), ("held out", seeds[args.split:])):
        if not part:
            continue
        z = run(part, args.period)
        print(f"period {args.period:g} s, {label} ({part[0]}–{part[-1]}): noise only {summary(z['noise'])} | "
              f"product {summary(z['product'])} | white {summary(z['white'])}", flush=True)


if __name__ == "__main__":
    main()
