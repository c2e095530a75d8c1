"""The equation-error bias corrections carry the noise of the fit they are evaluated at, and
the reported covariance carries it (modelgen/identify/smoothing_bias.py, noise.py).

The smoothers' own bias on the signal is estimated by re-smoothing the signal of a first,
noisy fit's law; the corrected coefficients therefore move by ``(I + J) δξ`` where the
regression alone moves by ``δξ``. At 1 kHz (white noise, the Ostermeyer law's own 15-s
applications) the correction is 2-6 standard errors, strongly anti-correlated with the
regression's own error, and without ``J`` the 95 % intervals were too narrow (48 applications,
no drift: robust SD(z) 1.12, coverage 92.7 %; now 1.01, 97.2 %).
"""

from __future__ import annotations

import numpy as np
import pytest

import modelgen
from modelgen.identify import equation_error as ee
from modelgen.identify import smoothing_bias as sb
from modelgen.identify.base import Signals
from modelgen.identify.fit import fit_application, prepare

@pytest.fixture(scope="module")
def law():
    return prepare(modelgen.load_model("hoffmann_ostermeyer").law)


def _kilohertz(seed: int, n: int = 2):
    """Applications of 15 s sampled at 1 kHz, with their true parameters."""
    import tempfile
    from pathlib import Path

    import pandas as pd

    from modelgen.cli import main
    from modelgen.data.read import open_procedure

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rig.parquet"
        main(["data", "synth", "--out", str(path), "--applications", str(n), "--seed", str(seed), "--duration", "15",
              "--rate", "1000", "--no-model-error", "--artefacts", "none"])
        apps = list(open_procedure(path).applications())
        truth = pd.read_parquet(Path(tmp) / "rig.truth.parquet")
    return apps, truth


def _corrected(est, signals, values, derivs, rows, at, split):
    """The whole correction at the coefficients ``at`` (flat): simulate, re-smooth, regress."""
    lib = est.law.library
    o = sb.corrected_data(est, signals, values, derivs, np.split(at, split))
    return np.concatenate([ee._solve(lib.evaluate(o[0], j)[rows], o[1][s][rows], 1e-9)[0]
                           for j, s in enumerate(lib.states)])


def test_correction_jacobian_is_the_derivative_of_the_corrected_regression(law):
    """J against central differences of the whole correction (simulate the law at the
    perturbed coefficients, re-smooth with the frozen smoothers, regress again): to 1e-3 of
    the scale of every entry, and not negligible at 1 kHz; the reported standard errors grow
    by it (before: no such term, the factor was 1)."""
    apps, _ = _kilohertz(4, n=1)
    lib = law.library
    app = apps[0]
    fit = fit_application(app, law)
    est = ee.EquationError(law)
    signals = Signals(app)
    est._start(app, signals)
    mu_s, dmu = est._coefficient_statistics(signals)
    values, derivs = est._smoothed(signals, mu_s, dmu)
    rows = est.observed(signals)
    first = [ee._normal_solve(lib.evaluate(values, j)[rows], derivs[s][rows], 1e-9) for j, s in enumerate(lib.states)]
    fv, fd = sb.corrected_data(est, signals, values, derivs, first)
    coefs = [ee._solve(lib.evaluate(fv, j)[rows], fd[s][rows], 1e-9)[0] for j, s in enumerate(lib.states)]
    J = sb.correction_jacobian(est, signals, values, first, fv, fd, coefs, rows)
    flat = np.concatenate(first)
    split = np.cumsum([c.size for c in first])[:-1]
    reference = np.zeros_like(J)
    for k in range(flat.size):
        step = np.zeros(flat.size)
        step[k] = 1e-4 * abs(flat[k])
        reference[:, k] = (_corrected(est, signals, values, derivs, rows, flat + step, split)
                           - _corrected(est, signals, values, derivs, rows, flat - step, split)) / (2 * step[k])
    scale = np.abs(np.concatenate(coefs))[:, None] / np.abs(flat)[None, :]
    assert np.max(np.abs(J - reference) / scale) < 1e-3
    assert np.max(np.abs(reference) / scale) > 0.1
    factors = [fit.diagnostics[f"correction_se_factor_{p}"] for p in lib.parameters]
    assert max(factors) > 1.05 and min(factors) >= 1.0, factors


def test_errors_in_variables_jacobian_is_the_derivative_of_the_corrected_coefficients():
    """The errors-in-variables bias is linear in the coefficients it is evaluated at: its
    reported Jacobian ``I + (ΘᵀΘ)⁻¹E[ΔΘᵀΔΘ]`` equals the finite difference of ``ξ − b(ξ)``."""
    from modelgen.identify import noise

    rng = np.random.default_rng(3)
    n = 400
    t = np.arange(n) * 0.01
    model = modelgen.load_model("hoffmann_ostermeyer")
    lib = prepare(model.law).library
    values = {"mu": 0.4 + 0.02 * np.sin(t), "T_p": 100 + 5 * np.cos(0.5 * t), "F_n": 200 + 10 * np.sin(0.3 * t),
              "v_r": 5 + np.cos(0.2 * t)}
    values = {k: v for k, v in values.items() if k in lib.variables}
    from modelgen.identify import tvr

    smoothers = {k: (tvr.response(v, 0.01, None, tau=0.1), None) for k, v in values.items()}
    sigma = {k: 0.01 * float(np.std(v) + 1.0) for k, v in values.items()}
    coefs = [rng.standard_normal(lib.evaluate(values, j).shape[1]) for j in range(len(lib.states))]
    rows = np.ones(n, dtype=bool)
    biases, jac = noise.regressor_noise_bias(lib, values, coefs, rows, smoothers, sigma, 0.01, 1e-9, jacobian=True)
    for j in range(len(coefs)):
        for k in range(coefs[j].size):
            h = 1e-6 * max(abs(coefs[j][k]), 1.0)
            plus = [c.copy() for c in coefs]
            plus[j][k] += h
            b2 = noise.regressor_noise_bias(lib, values, plus, rows, smoothers, sigma, 0.01, 1e-9)
            column = ((plus[j] - b2[j]) - (coefs[j] - biases[j])) / h
            np.testing.assert_allclose(column, jac[j][:, k], rtol=1e-5, atol=1e-8)


@pytest.mark.slow
def test_kilohertz_white_noise_intervals_are_calibrated_against_the_truth(law, tmp_path):
    """The Ostermeyer law's own 15-s applications at 1 kHz, white sensor noise, no model error
    and no sensor drift (``bench_smoothing_check.py --rates 1000 --noise white --no-drift
    --seeds 4,...,11``): over 48 applications and all six parameters the robust SD of z is at
    most 1.1 and the 95 % intervals cover at least 94 % of the truths (measured 1.01 and
    97.2 %; before the corrections' noise was propagated 1.12 and 92.7 %)."""
    import pandas as pd

    from modelgen.cli import main
    from modelgen.data.read import open_procedure
    from modelgen.identify.calibration import robust_sd
    from modelgen.paths import models_dir

    text = (models_dir() / "procedures" / "ostermeyer_ak_master.toml").read_text()
    text = text.replace('law = "../ostermeyer.toml"', f'law = "{(models_dir() / "ostermeyer.toml").as_posix()}"')
    procedure = tmp_path / "no_drift.toml"
    procedure.write_text(text + "\n[noise]\ntemperature_drift = 0.0\nmu_drift = 0.0\n")
    z = []
    for seed in range(4, 12):
        path = tmp_path / f"rig{seed}.parquet"
        main(["data", "synth", "--out", str(path), "--applications", "6", "--seed", str(seed), "--duration", "15",
              "--rate", "1000", "--no-model-error", "--artefacts", "none", "--procedure", str(procedure)])
        truth = pd.read_parquet(tmp_path / f"rig{seed}.truth.parquet").groupby("application").first()
        for app in open_procedure(path).applications():
            fit = fit_application(app, law)
            if fit.status != "ok":
                continue
            for p in law.library.parameters:
                se = abs(fit.params[p]) * fit.diagnostics[f"rel_se_{p}"]
                z.append((fit.params[p] - truth.loc[app.id, p]) / se)
    z = np.array(z)
    assert z.size >= 270, z.size
    assert robust_sd(z) <= 1.1, robust_sd(z)
    assert np.mean(np.abs(z) <= 1.959964) >= 0.94, np.mean(np.abs(z) <= 1.959964)
