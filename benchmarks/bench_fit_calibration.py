"""Simulation-based calibration of the identification's standard errors (issue 16, item 3).

For every shipped law and strategy (algebraic least squares, output error, equation
error, the joint fit of shared parameters) and generators that break the law's convenient
assumptions, fit every application of ``--seeds`` independently generated procedures and
print, per parameter: the median |relative error| against the generator's truth, the
robust SD of ``z = (estimate − target)/se`` and the share of the fits' reported 95 % intervals
(``lo_<p>``, ``hi_<p>``: :mod:`modelgen.identify.intervals`, equation error's profile /
Fieller interval) covering the target (``target``: the same fit on the procedure's
noise-free twin, see :mod:`modelgen.identify.calibration`), and the same two against the
generator's own parameters (``truth``). Bars: robust SD(z) in [0.8, 1.25], coverage in
[0.90, 0.98]. A last table gives the coverage of the symmetric ``estimate ± 1.96 se`` beside
it.

For the ``default`` generator a second table compares with the *truth as measured*: each
application's effective law, the generator's parameters with the application's mean patch
level and mean COF / temperature sensor offsets folded in
(:func:`as_measured`, :data:`EFFECTIVE_LAWS`), and says how far the target lies from
it. ``--decompose`` splits that distance into the parts of the within-application variation
(the patch's ramp and cycles, the sensor drifts' slopes); ``--slow-basis Q`` measures a
candidate standard error that counts the residual's slow structure as an error. A table
sets the product's standard errors (the fit driver's: each covariance with the slow misfit
estimated from its procedure's own fits, :mod:`modelgen.identify.slow_misfit`) beside the
noise-only ones and, with ``--process``, the generator's known process's; ``--ramp`` beside
them the candidate with the ramp's own variance (not used by the fits: docs/identification.md,
*The ramp's own variance*), ``--applications N`` procedures of N applications, ``--spectrum
white`` the product with the slow misfit's white model (the fits' before; *A stationary slow
misfit*).

Generators (every one carries the law's states over between applications; the
rate-and-state law heals theta in the pauses, ``pause = "law"`` in its file):

* ``law``: no model-error process, no sensor drift — truth and target agree;
* ``noise``: the same with per-output noise levels far from the defaults (COF noise x3,
  temperature noise x5, speed noise x3);
* ``quiet-inputs``: ``law`` without speed and normal-force noise (on request: whether the
  inputs' noise, which no output-noise covariance contains, matters — it does not);
* ``drift``: the generator's sensor drifts (the COF channel's random-walk offset, sd 0.001,
  interpolated over the procedure; the temperature sensor's 0 → 1.5 °C over it), no
  model-error process: within one application an offset, which is the same law with other
  parameters (the truth as measured), and a slope, which is not;
* ``default``: the generator's defaults — the model-error process on, COF and temperature
  drifts — where the target differs from the truth.

The trend cells fit output error with a slope per output beside the law
(``output-error-trend1``, :mod:`modelgen.identify.trend`); ``ostermeyer-oe-sensor`` and
``ostermeyer-oe-cof-offset`` add each output's offset, or the COF channel's alone
(``+offset``, ``+offset=mu``), to measure whether a sensor's offset can be told from the
law's parameters (it cannot: docs/identification.md, *Drifting sensors*). ``--measured fit``
replaces the effective-law rules by the law's output-error fit to the noise-free twin with
every part at its constant level.

Usage (from the repository root)::

    python benchmarks/bench_fit_calibration.py [--seeds 20] [--first-seed 1000] [--only ratestate,...]
        [--generators law,noise,drift,default] [--decompose] [--slow-basis 24] [--measured rule|fit]
        [--ramp] [--applications 24] [--spectrum white]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from modelgen import load_model
from modelgen.identify import slow_misfit
from modelgen.identify.calibration import (
    WITHIN_VARIANTS,
    Generator,
    calibrate,
    calibrate_shared,
    robust_sd,
    with_shared,
)
from modelgen.paths import models_dir

NO_DRIFT = {"mu_drift": 0.0, "temperature_drift": 0.0}
LOUD = {**NO_DRIFT, "mu": 3 * 0.0025, "temperature": 5 * 0.3, "velocity": 3 * 0.002}

RATESTATE = {"mu_0": (0.4, 0.03), "a": (0.012, 0.10), "b": (0.018, 0.10), "D_c": (0.5, 0.10), "v_0": (1.0, 0.0)}
OSTERMEYER = {"alpha": (1.0e-4, 0.15), "beta": (3000.0, 0.06), "gamma": (10.7, 0.04), "delta": (0.08, 0.10),
              "epsilon": (0.04, 0.08), "T0": (110.0, 0.04)}
STRIBECK = {"mu_s": (0.5, 0.05), "mu_k": (0.38, 0.05), "v_s": (0.5, 0.10)}

#: cell name -> (model, strategy, law file, schedule, parameters, applications per procedure)
CELLS = {
    "stribeck": ("hoffmann_stribeck", "algebraic", "stribeck.toml", "stops", STRIBECK, 6),
    "ratestate": ("hoffmann_ratestate", "output-error", "ratestate.toml", "velocity_steps", RATESTATE, 6),
    "ostermeyer-ee": ("hoffmann_ostermeyer", "equation-error", "ostermeyer.toml", "ak_master", OSTERMEYER, 8),
    "ostermeyer-oe": ("hoffmann_ostermeyer", "output-error", "ostermeyer.toml", "ak_master", OSTERMEYER, 8),
    # output error with a level trend per output fitted beside the law (modelgen.identify.trend):
    # the application's effective law under a friction level that moves within it
    "ratestate-trend": ("hoffmann_ratestate", "output-error-trend1", "ratestate.toml", "velocity_steps", RATESTATE, 6),
    "ostermeyer-oe-trend": ("hoffmann_ostermeyer", "output-error-trend1", "ostermeyer.toml", "ak_master",
                            OSTERMEYER, 8),
    # output error with each output's offset and slope fitted beside the law: a drifting sensor
    "ostermeyer-oe-sensor": ("hoffmann_ostermeyer", "output-error-trend1+offset", "ostermeyer.toml", "ak_master",
                             OSTERMEYER, 8),
    "ostermeyer-oe-cof-offset": ("hoffmann_ostermeyer", "output-error-trend1+offset=mu", "ostermeyer.toml", "ak_master",
                                 OSTERMEYER, 8),
}
#: the cells run without --only (the trend cells on request)
DEFAULT_CELLS = ("stribeck", "ratestate", "ostermeyer-ee", "ostermeyer-oe", "shared")
QUIET_INPUTS = {**NO_DRIFT, "normal_force": 0.0, "velocity": 0.0}
GENERATORS = {"law": (NO_DRIFT, False), "quiet-inputs": (QUIET_INPUTS, False), "noise": (LOUD, False),
              "drift": ({}, False), "default": ({}, True)}
#: the generators whose truth as measured differs from the truth (sensor drifts, model error)
AS_MEASURED = ("drift", "default")


# --------------------------------------------------------------------------- the truth as measured
# The generator's model error multiplies the law's coefficient by 1 + patch and the sensors add
# slow drifts; a constant factor 1 + m and COF offset d on the coefficient and a temperature
# offset c are, for the shipped laws, the same law with other parameters. These rules name the
# laws' parameters, so they live here, not in the package (model facts live in the model files).


def _rate_and_state(p, m, d, c, means):
    # mu_0 + a ln(v/v_0) + b ln(v_0 theta/D_c), times 1 + m, plus d: every term scales, the
    # state (and D_c, v_0) do not; the offset is mu_0's. No temperature input.
    return {**p, "mu_0": p["mu_0"] * (1.0 + m) + d, "a": p["a"] * (1.0 + m), "b": p["b"] * (1.0 + m)}


def _stribeck(p, m, d, c, means):
    # mu_k + (mu_s - mu_k) exp(-v/v_s): both levels scale and shift, v_s does not
    return {**p, "mu_s": p["mu_s"] * (1.0 + m) + d, "mu_k": p["mu_k"] * (1.0 + m) + d}


def _ostermeyer(p, m, d, c, means):
    # d(mu)/dt = -alpha((beta + |r|) mu - gamma T_p) is linear in mu: (1 + m) mu follows the
    # same law with gamma (1 + m), exactly. A temperature offset c is T0 + c in the T_p
    # equation, exactly; in the mu equation the simulated T_p is then the measured one, so
    # gamma T_p = gamma (T_p + c) T_p / (T_p + c): folded to first order at the
    # application's mean T_p, like the COF offset d, which the law's steady coefficient
    # gamma T_p / (beta + |r|) takes as a factor 1 + d / mu at the mean true mu (the patch in it).
    t, mu = means["T_mean"], means["mu_mean"]
    return {**p, "gamma": p["gamma"] * (1.0 + m) * (1.0 + d / mu) * t / (t + c), "T0": p["T0"] + c}


#: law name -> (effective parameters, what is exact)
EFFECTIVE_LAWS = {
    "ratestate": (_rate_and_state, "exact for constant m and d (no temperature input)"),
    "stribeck": (_stribeck, "exact for constant m and d (no temperature input)"),
    "ostermeyer": (_ostermeyer, "exact for m (gamma (1 + m)) and for c in the T_p equation (T0 + c); c in the "
                                "mu equation and d folded into gamma to first order at the mean mu and T_p"),
}


def as_measured(law_name: str, truth: dict, m: float, d: float, c: float, means: dict) -> dict | None:
    """The effective parameters of one application (``calibrate(..., effective=as_measured)``):
    the generator's ``truth`` (name -> value) with its constant factor ``1 + m``, COF offset
    ``d`` and temperature offset ``c`` folded in by the law's rule in :data:`EFFECTIVE_LAWS`;
    ``means``: its mean true coefficient and temperature (``application_means``). None for a
    law without a rule."""
    rule = EFFECTIVE_LAWS.get(law_name)
    return None if rule is None else rule[0](dict(truth), m, d, c, means)


def generator(cell: str, name: str, applications: int = 0) -> Generator:
    """The cell's generator ``name``; ``applications`` > 0: that many per procedure instead of
    the cell's."""
    _, _, law_file, schedule, parameters, n = CELLS[cell]
    noise, model_error = GENERATORS[name]
    return Generator(name, str(models_dir() / law_file), schedule, parameters, noise, model_error,
                     applications or n)


def verdict(sd, cover) -> str:
    ok = np.all((sd >= 0.8) & (sd <= 1.25)) and np.all((cover >= 0.90) & (cover <= 0.98))
    return "PASS" if ok else "FAIL"


def print_cell(c, seconds: float) -> None:
    err, sd_t, cov_t, sd_g, cov_g = (c.median_error(), c.sd_z(), c.coverage(), c.sd_z("truth"),
                                     c.coverage("truth"))
    print(f"| {c.law} | {c.strategy} | {c.generator} | {c.n}/{c.n_fits} of {c.n_procedures} "
          f"({c.n_finite()} targets) | "
          + " ".join(f"{n} {100 * e:.2f} %" for n, e in zip(c.names, err)) + " | "
          + " ".join(f"{n} {s:.2f}/{100 * v:.0f}" for n, s, v in zip(c.names, sd_t, cov_t)) + " | "
          + " ".join(f"{n} {s:.2f}/{100 * v:.0f}" for n, s, v in zip(c.names, sd_g, cov_g))
          + f" | {verdict(sd_t, cov_t)} / {verdict(sd_g, cov_g)} | {seconds:.0f} s |", flush=True)


def print_measured(cells) -> None:
    """The rows with model error or drift against the truth as measured (each application's
    effective law: :func:`as_measured`)."""
    rows = [c for c in cells if c.generator in AS_MEASURED]
    if not rows:
        return
    print("\nAgainst the truth as measured (the generator's parameters with each application's mean patch "
          "level m and mean COF / temperature sensor offsets d / c folded into its law):\n")
    print("| law | strategy | generator | median abs m, d, c (patch sd within) | median abs rel. error (as measured) | "
          "robust SD(z) / coverage % (as measured) | median abs(target - as measured) / se | bars |")
    print("|---|---|---|---|---|---|---|---|")
    for c in rows:
        err, sd, cov, gap = c.median_error("measured"), c.sd_z("measured"), c.coverage("measured"), c.gap()
        lv = np.nanmedian(np.abs(c.levels), axis=0)
        print(f"| {c.law} | {c.strategy} | {c.generator} | {100 * lv[0]:.2f} %, {lv[1]:.5f}, {lv[2]:.2f} °C "
              f"({100 * lv[3]:.2f} %) | "
              + " ".join(f"{n} {100 * e:.2f} %" for n, e in zip(c.names, err)) + " | "
              + " ".join(f"{n} {s:.2f}/{100 * v:.0f}" for n, s, v in zip(c.names, sd, cov)) + " | "
              + " ".join(f"{n} {g:.2f}" for n, g in zip(c.names, gap))
              + f" | {verdict(sd, cov)} |", flush=True)


def print_within(cells) -> None:
    """``--decompose``: what each part of the within-application variation does (median
    |fit of the twin's variant − truth as measured| / se)."""
    rows = [c for c in cells if c.gaps]
    if not rows:
        return
    print("\nWhat moves the pseudo-true value away from the truth as measured: the twin with one part as "
          "generated and the others at their constant levels, median abs(fit - as measured) / se:\n")
    print("| law | strategy | generator | " + " | ".join(WITHIN_VARIANTS) + " | all (the target) |")
    print("|---|---|---|" + "---|" * (len(WITHIN_VARIANTS) + 1))
    for c in rows:
        cols = [" ".join(f"{n} {np.nanmedian(g[:, j]):.2f}" for j, n in enumerate(c.names)) for g in c.gaps.values()]
        cols.append(" ".join(f"{n} {g:.2f}" for n, g in zip(c.names, c.gap())))
        print(f"| {c.law} | {c.strategy} | {c.generator} | " + " | ".join(cols) + " |", flush=True)


def _against_columns(c, **which) -> list[str]:
    """The table cells "name sd/coverage" of cell ``c`` against the target and the truth as
    measured (``which``: ``slow=True`` or ``process=True``, the standard errors used)."""
    cols = []
    for against in ("target", "measured"):
        sd, cov = c.sd_z(against, **which), c.coverage(against, **which)
        cols.append(" ".join(f"{n} {a:.2f}/{100 * v:.0f}" for n, a, v in zip(c.names, sd, cov)))
    return cols


def print_slow(cells, basis: int) -> None:
    """``--slow-basis``: the candidate standard errors with the residual's slow structure."""
    rows = [c for c in cells if c.se_slow is not None]
    if not rows:
        return
    print(f"\nCandidate standard errors with the residual's slow structure as an error ({basis} Legendre "
          "polynomials, `slow_misfit_covariance`; not used by the fits), robust SD(z) / coverage %:\n")
    print("| law | strategy | generator | against the target | against the truth as measured | bars (as measured) |")
    print("|---|---|---|---|---|---|")
    for c in rows:
        cols = _against_columns(c, slow=True)
        sd, cov = c.sd_z("measured", slow=True), c.coverage("measured", slow=True)
        print(f"| {c.law} | {c.strategy} | {c.generator} | {cols[0]} | {cols[1]} | {verdict(sd, cov)} |", flush=True)


def print_process(cells) -> None:
    """``--process``: the standard errors with the generator's within-application error
    (:func:`modelgen.identify.calibration.model_error_covariance`) against the truth as measured."""
    rows = [c for c in cells if c.se_process is not None]
    if not rows:
        return
    print("\nStandard errors with the generator's within-application error (the patch ramp and cycle, the "
          "sensors' drifts within the application; `model_error_covariance`), robust SD(z) / coverage % "
          "(estimate ± 1.96 se):\n")
    print("| law | strategy | generator | against the target | against the truth as measured | median se ratio | "
          "bars (as measured) |")
    print("|---|---|---|---|---|---|---|")
    for c in rows:
        cols = _against_columns(c, process=True)
        sd, cov = c.sd_z("measured", process=True), c.coverage("measured", process=True)
        print(f"| {c.law} | {c.strategy} | {c.generator} | {cols[0]} | {cols[1]} | "
              f"{_se_ratios(c, c.se_process)} | {verdict(sd, cov)} |", flush=True)


def _se_ratios(c, se) -> str:
    """Per parameter the median ratio of the standard errors ``se`` to the noise-only ones."""
    return " ".join(f"{n} {r:.2f}" for n, r in zip(c.names, np.nanmedian(se / c.se, axis=0)))


def _sd_cov(c, against: str, **which) -> str:
    sd, cov = c.sd_z(against, **which), c.coverage(against, symmetric=True, **which)
    return " ".join(f"{n} {a:.2f}/{100 * v:.0f}" for n, a, v in zip(c.names, sd, cov))


def print_estimated(cells) -> None:
    """The product's standard errors (the fit driver's: each fit's covariance with its
    procedure's slow misfit estimated from the procedure's own fits, `slow_misfit`) beside
    the noise-only ones and, with ``--process``, the generator's known process; against the
    truth as measured where the generator has model error or drift, else the truth;
    estimate ± 1.96 se."""
    rows = [c for c in cells if c.se_estimated is not None]
    if not rows:
        return
    print("\nThe product's standard errors (slow misfit estimated per procedure, `slow_misfit`) beside the "
          "noise-only ones and the known process's, robust SD(z) / coverage % (estimate ± 1.96 se), against the "
          "truth as measured (`drift`, `default`) or the truth:\n")
    print("| law | strategy | generator | against | noise only (before) | product (estimated) | known process | "
          "median se ratio (product / before) | bars (product) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for c in rows:
        against = "measured" if c.generator in AS_MEASURED else "truth"
        known = _sd_cov(c, against, process=True) if c.se_process is not None else "-"
        sd, cov = c.sd_z(against, estimated=True), c.coverage(against, estimated=True)
        print(f"| {c.law} | {c.strategy} | {c.generator} | {against} | {_sd_cov(c, against)} | "
              f"{_sd_cov(c, against, estimated=True)} | {known} | {_se_ratios(c, c.se_estimated)} | "
              f"{verdict(sd, cov)} |", flush=True)


def print_ramp(cells) -> None:
    """``--ramp``: the product's standard errors beside the candidate with the ramp's own
    variance (``slow_misfit.pool(..., ramp=True)``), against the truth as measured (``drift``,
    ``default``) or the truth, estimate ± 1.96 se, with the median / mean standard-error ratio
    to the noise-only ones and the share of fits whose standard errors grew by more than 5 %."""
    rows = [c for c in cells if c.se_ramp is not None]
    if not rows:
        return
    print("\nCandidate: the ramp's own variance (degree 1 per output, `slow_misfit.pool(..., ramp=True)`; not used by "
          "the fits), robust SD(z) / coverage % (estimate ± 1.96 se):\n")
    print("| law | strategy | generator | applications | against | product | candidate | se ratio candidate / noise "
          "only (median/mean/share > 1.05) | bars (candidate) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for c in rows:
        against = "measured" if c.generator in AS_MEASURED else "truth"
        ratio = c.se_ramp / c.se
        grown = " ".join(f"{n} {np.nanmedian(r):.2f}/{np.nanmean(r):.2f}/{100 * np.nanmean(r > 1.05):.0f} %"
                         for n, r in zip(c.names, ratio.T))
        sd, cov = c.sd_z(against, ramp=True), c.coverage(against, ramp=True)
        print(f"| {c.law} | {c.strategy} | {c.generator} | {c.n_fits // max(c.n_procedures, 1)} | {against} | "
              f"{_sd_cov(c, against, estimated=True)} | {_sd_cov(c, against, ramp=True)} | {grown} | "
              f"{verdict(sd, cov)} |", flush=True)


def print_symmetric(cells) -> None:
    """The coverage of the reported intervals beside that of ``estimate ± 1.96 se``."""
    print("\nCoverage % of the reported 95 % intervals (`lo_<p>`, `hi_<p>`) against that of estimate ± 1.96 se, "
          "target / truth:\n")
    print("| law | strategy | generator | reported intervals | estimate ± 1.96 se |")
    print("|---|---|---|---|---|")
    for c in cells:
        cols = []
        for symmetric in (False, True):
            t, g = c.coverage(symmetric=symmetric), c.coverage("truth", symmetric=symmetric)
            cols.append(" ".join(f"{n} {100 * a:.0f}/{100 * b:.0f}" for n, a, b in zip(c.names, t, g)))
        print(f"| {c.law} | {c.strategy} | {c.generator} | {cols[0]} | {cols[1]} |", flush=True)


def print_flagged(cells) -> None:
    """The parameters that applications not ok still report (partial pooling keeps them)."""
    print("\nParameters still reported by applications that are not `ok` (z against the truth, pooled "
          "over parameters):\n")
    print("| law | strategy | generator | applications not ok | values | robust SD(z) | coverage % | max abs z |")
    print("|---|---|---|---|---|---|---|---|")
    for c in cells:
        z = c.flagged_z
        if c.n_fits == c.n or not z.size:
            print(f"| {c.law} | {c.strategy} | {c.generator} | {c.n_fits - c.n} | 0 | - | - | - |")
            continue
        print(f"| {c.law} | {c.strategy} | {c.generator} | {c.n_fits - c.n} | {z.size} | {robust_sd(z):.2f} | "
              f"{100 * np.mean(np.abs(z) <= 1.959964):.0f} | {np.max(np.abs(z)):.1f} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="procedures per cell (>= 20 for the table)")
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--only", default="", help="comma-separated cells: " + ", ".join([*CELLS, "shared"]))
    ap.add_argument("--generators", default="law,noise,drift,default", help="comma-separated: " + ", ".join(GENERATORS))
    ap.add_argument("--decompose", action="store_true",
                    help="for the default generator: fit the twin's variants of WITHIN_VARIANTS too")
    ap.add_argument("--slow-basis", type=int, default=0,
                    help="for output error under the default generator: also the candidate standard errors "
                         "with the residual's slow structure on this many Legendre polynomials")
    ap.add_argument("--process", action="store_true",
                    help="under the drift and default generators: also the standard "
                         "errors with the generator's within-application error (model_error_covariance)")
    ap.add_argument("--ramp", action="store_true",
                    help="least-squares cells: also the candidate standard errors with the ramp's own variance "
                         "(slow_misfit.pool(..., ramp=True))")
    ap.add_argument("--spectrum", choices=slow_misfit.SPECTRA, default=slow_misfit.SPECTRUM,
                    help="the product's slow-misfit model (slow_misfit.pool(..., spectrum=...)); white: the fits' "
                         "before")
    ap.add_argument("--applications", type=int, default=0,
                    help="applications per procedure (0: the cell's, 6 or 8)")
    ap.add_argument("--measured", choices=("rule", "fit"), default="rule",
                    help="the truth as measured: the effective-law rules (EFFECTIVE_LAWS), or the law's output-error "
                         "fit to the noise-free twin with every part at its constant level (exact where a rule is "
                         "first order)")
    args = ap.parse_args()
    only = [c for c in args.only.split(",") if c] or list(DEFAULT_CELLS)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print("| law | strategy | generator | ok/fitted of procedures (targets) | median abs rel. error (truth) | "
          "robust SD(z) / coverage % (target) | robust SD(z) / coverage % (truth) | bars | time |")
    print("|---|---|---|---|---|---|---|---|---|")
    cells, shared = [], []
    for cell in only:
        if cell == "shared":
            continue
        model, strategy = CELLS[cell][:2]
        law = load_model(model).law
        for name in args.generators.split(","):
            t0 = time.perf_counter()
            extra = name in AS_MEASURED
            c = calibrate(law, strategy, generator(cell, name, args.applications), seeds,
                          decompose=extra and args.decompose,
                          slow_basis=args.slow_basis if extra and strategy == "output-error" else 0,
                          effective=as_measured, measured_fit=args.measured == "fit",
                          process=args.process and extra, ramp=args.ramp and strategy != "equation-error",
                          spectrum=args.spectrum)
            print_cell(c, time.perf_counter() - t0)
            cells.append(c)
    if "shared" in only:
        # D_c one material constant: no scatter; the joint fit per procedure gives one z
        params = {**RATESTATE, "D_c": (0.5, 0.0)}
        law = with_shared(load_model("hoffmann_ratestate").law, ["D_c"])
        for name in args.generators.split(","):
            noise, model_error = GENERATORS[name]
            g = Generator(name, str(models_dir() / "ratestate.toml"), "velocity_steps", params, noise, model_error, 6)
            t0 = time.perf_counter()
            c = calibrate_shared(law, g, seeds)
            print_cell(c, time.perf_counter() - t0)
            shared.append(c)
    print_measured(cells)
    print_within(cells)
    print_slow(cells, args.slow_basis)
    print_process(cells)
    print_estimated(cells)
    print_ramp(cells)
    print_flagged(cells)
    print_symmetric(cells + shared)


if __name__ == "__main__":
    main()
