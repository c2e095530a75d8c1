"""Calibration of equation-error fits of the Ostermeyer law to stop brakings it generated itself.

Stop brakings (tests/lawdata.py, ``kind="stop"``, speeds 3-8, gamma / 4, 100 Hz) are fitted by
equation error; per parameter the table gives, over seeds x applications: the median relative
bias of the estimate, the relative spread (SD over fits of estimate/truth - 1), the mean reported
relative standard error, the robust SD of z = (estimate - truth)/se (1.4826 MAD) and max |z|.

Modes separate the causes:

* ``default``  — noisy data, the default fit: corrected for the smoothers' own bias on the
  signal (:mod:`modelgen.identify.smoothing_bias`) and for the regressors' noise (errors in
  variables, :func:`modelgen.identify.noise.regressor_noise_bias`); a parameter whose
  errors-in-variables bias exceeds one standard error (there the estimate is a lower bound)
  is rejected (NaN), as one whose smoothing correction does not settle
  (``MAX_SMOOTHING_RESIDUAL``);
* ``no-check`` — the same without those two checks (``MAX_EIV_BIAS``, ``MAX_SMOOTHING_RESIDUAL``
  infinite);
* ``clean``    — noise-free data, the default fit with every check off (the bias of the TV
  smoothing alone; SD(z) and coverage mean nothing there: the standard errors are of the
  smoothing residual taken as noise);
* ``exact-x``  — noisy data; the regressors (states, inputs) replaced by the noise-free
  trajectory, the derivative TV-smoothed from the noisy data (error in the target only);
* ``exact-dx`` — noisy data; the regressors TV-smoothed, the derivative replaced by the
  noise-free trajectory's (error in the regressors only: errors-in-variables);
* ``alpha/10`` — noisy data, TVR weights alpha_mu = alpha_T ten times smaller;
* ``alphaT/10`` — noisy data, alpha_T (the temperature's TVR weight) ten times smaller;
* ``trim``     — noisy data, the first and last 2 % of each stop (1.2 s) left out of the
  regression (the start transient, where the temperature's rate leaves 0).

``--uncorrected`` runs the modes with both corrections off (the estimator before them: the
smoothed data regressed as they are, no bias check); the measured causes are the modes'
differences there. Columns: ``smooth(se)`` and ``eiv(se)``, the median estimated biases.

    python benchmarks/bench_stop_calibration.py [--seeds 10] [--duration 60] [--modes default,clean] [--uncorrected]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import modelgen  # noqa: E402
from lawdata import law_procedure  # noqa: E402
from modelgen.identify import equation_error  # noqa: E402
from modelgen.identify.fit import FitOptions, fit_application, prepare  # noqa: E402

MODES = ("default", "no-check", "clean", "exact-x", "exact-dx", "alpha/10", "alphaT/10", "trim")
_CLEAN: dict = {}


def _replaced(original, mode):
    """``EquationError._smoothed`` with the regressors or the derivatives of the current
    application replaced by the noise-free trajectory's (``_CLEAN``)."""
    def smoothed(self, signals, mu_s, dmu):
        values, derivs = original(self, signals, mu_s, dmu)
        clean = _CLEAN["app"]
        if mode == "exact-x":
            values = {k: clean[k] for k in values}
        else:
            derivs = {k: np.gradient(clean[k], signals.dt) for k in derivs}
        return values, derivs
    return smoothed


def _clean_columns(app) -> dict:
    return {"mu": app.mu, "T_p": app.temperature, "F_n": app.normal_force, "v_r": app.velocity}


def _options(mode: str):
    if mode == "alpha/10":
        return FitOptions(alpha_mu=0.0003, alpha_T=0.0003)
    if mode == "alphaT/10":
        return FitOptions(alpha_T=0.0003)
    if mode == "trim":
        return FitOptions(trim=0.02)
    return None


def _uncorrected(patch: bool):
    """Switch both corrections off (``patch``) or back on; returns the originals."""
    originals = (equation_error.EquationError._without_smoothing_bias, equation_error.regressor_noise_bias)
    if patch:
        equation_error.EquationError._without_smoothing_bias = lambda self, signals, values, derivs, *a: (
            values, derivs)
        equation_error.regressor_noise_bias = lambda lib, values, coefs, *a, **k: [np.zeros_like(c) for c in coefs]
    return originals


def stop_kwargs(model, n_apps: int = 4, duration: float = 60.0) -> dict:
    """The stop brakings of this benchmark (``law_procedure(..., "stop", seed=..., **these)``):
    speeds 3-8, the Ostermeyer gamma at a quarter of its default."""
    return dict(n_apps=n_apps, duration=duration, speeds=(3.0, 8.0),
                nominal={"gamma": model.law.defaults["gamma"] / 4.0})


def _fits(mode: str, seeds: int, duration: float, n_apps: int, uncorrected: bool = False):
    model = modelgen.load_model("hoffmann_ostermeyer")
    law = prepare(model.law)
    options = _options(mode)
    kwargs = stop_kwargs(model, n_apps, duration)
    original = equation_error.EquationError._smoothed
    limit, lag1 = equation_error.MAX_EIV_BIAS, equation_error.MAX_SMOOTHING_LAG1
    curved = equation_error.MAX_SMOOTHING_RESIDUAL
    if mode != "default":
        equation_error.MAX_EIV_BIAS = equation_error.MAX_SMOOTHING_RESIDUAL = float("inf")
    originals = _uncorrected(uncorrected)
    if mode == "clean":       # raw - smoothed is then the smoothing's bias alone, not noise
        equation_error.MAX_SMOOTHING_LAG1 = 1.01
    if mode in ("exact-x", "exact-dx"):
        equation_error.EquationError._smoothed = _replaced(original, mode)
    rows = []
    try:
        for seed in range(seeds):
            apps, truth = law_procedure("hoffmann_ostermeyer", "stop", seed=seed,
                                        noise_scale=0.0 if mode == "clean" else 1.0, **kwargs)
            clean, _ = law_procedure("hoffmann_ostermeyer", "stop", seed=seed, noise_scale=0.0, **kwargs)
            for i, app in enumerate(apps):
                _CLEAN["app"] = _clean_columns(clean[i])
                fit = fit_application(app, law, options)
                rows.append((seed, fit, {k: truth[k][i] for k in truth}))
    finally:
        equation_error.EquationError._smoothed = original
        equation_error.MAX_EIV_BIAS, equation_error.MAX_SMOOTHING_LAG1 = limit, lag1
        equation_error.MAX_SMOOTHING_RESIDUAL = curved
        equation_error.EquationError._without_smoothing_bias, equation_error.regressor_noise_bias = originals
    return rows


def _median(rows, key):
    values = np.array([f.diagnostics.get(key, np.nan) for _, f, _ in rows], dtype=float)
    return float(np.median(values[np.isfinite(values)])) if np.isfinite(values).any() else float("nan")


def table(mode: str, seeds: int, duration: float, n_apps: int, uncorrected: bool = False) -> list[str]:
    """Per parameter over the fits that report it (finite estimate): n, median bias, spread,
    mean se (all relative to the truth), robust SD(z), max |z|, 95 % coverage and the median
    estimated smoothing and errors-in-variables biases (standard errors)."""
    rows = _fits(mode, seeds, duration, n_apps, uncorrected)
    n_ok = sum(f.status == "ok" for _, f, _ in rows)
    label = f"{mode}{' (uncorrected)' if uncorrected else ''}"
    lines = [f"{label}: {n_ok} of {len(rows)} fits ok ({seeds} seeds x {n_apps} stops of {duration:g} s)",
             f"  {'param':8s} {'n':>3s} {'bias':>9s} {'spread':>9s} {'mean se':>9s} {'SD(z)':>7s} {'max|z|':>7s} "
             f"{'cover':>6s} {'smooth(se)':>10s} {'eiv(se)':>8s}"]
    for k in rows[0][1].params:
        got = [(f, t) for _, f, t in rows if np.isfinite(f.params[k])]
        eiv = _median(rows, f"eiv_bias_{k}")
        curved = _median(rows, f"smoothing_bias_{k}")
        if not got:
            lines.append(f"  {k:8s} {0:3d} {'(rejected in every fit)':>45s} {curved:10.2f} {eiv:8.2f}")
            continue
        rel = np.array([f.params[k] / t[k] - 1.0 for f, t in got])
        se = np.array([f.diagnostics[f"rel_se_{k}"] for f, _ in got])
        z = np.array([(f.params[k] - t[k]) / (abs(f.params[k]) * f.diagnostics[f"rel_se_{k}"]) for f, t in got])
        robust = 1.4826 * np.median(np.abs(z - np.median(z)))
        lines.append(f"  {k:8s} {len(got):3d} {np.median(rel):+9.4f} {np.std(rel):9.4f} {np.mean(se):9.4f} "
                     f"{robust:7.2f} {np.max(np.abs(z)):7.1f} {np.mean(np.abs(z) < 1.96):6.0%} "
                     f"{curved:10.2f} {eiv:8.2f}")
    return lines


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--apps", type=int, default=4)
    ap.add_argument("--modes", default=",".join(MODES))
    ap.add_argument("--uncorrected", action="store_true",
                    help="both corrections off (the estimator before them; the causes' measurement)")
    args = ap.parse_args(argv)
    for mode in args.modes.split(","):
        print("\n".join(table(mode, args.seeds, args.duration, args.apps, args.uncorrected)), flush=True)


if __name__ == "__main__":
    main()
