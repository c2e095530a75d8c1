"""Standard errors that contain the generator's within-application model error (issue 16,
item 3): the covariance a known error process adds to a least-squares estimate, checked
against a direct numpy computation and Monte Carlo; the process's columns against the
errors the generator made; and a small calibration of rate-and-state output error against
the truth as measured."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from modelgen import load_model
from modelgen.identify.calibration import (
    Generator,
    application_levels,
    applications,
    calibrate,
    coverage_tolerance,
    extra_covariance,
    model_error_columns,
    robust_sd,
    robust_sd_tolerance,
)
from modelgen.paths import models_dir

RATESTATE = {"mu_0": (0.4, 0.03), "a": (0.012, 0.10), "b": (0.018, 0.10), "D_c": (0.5, 0.10), "v_0": (1.0, 0.0)}


def test_extra_covariance_is_the_covariance_a_known_error_process_adds():
    """y = X beta + B c + e, c ~ N(0, diag(v)) (a ramp and a slow sine, the kind of error a
    law does not contain), e white: the least-squares estimate's covariance is
    (XᵀX)⁻¹ Xᵀ (B V Bᵀ + σ² I) X (XᵀX)⁻¹. ``extra_covariance`` gives the B V Bᵀ part — equal
    to that formula computed here, and with the white part the spread of 4000 replicates."""
    rng = np.random.default_rng(3)
    n = 300
    t = np.linspace(0.0, 1.0, n)
    X = np.column_stack([np.ones(n), np.exp(-t / 0.2), t ** 2])
    B = np.column_stack([t - t.mean(), np.sin(2 * np.pi * t / 0.7), np.cos(2 * np.pi * t / 0.7)])
    v = np.array([0.04, 0.01, 0.01])
    sigma = 0.05
    est = SimpleNamespace(solution_=SimpleNamespace(J=X, r=rng.standard_normal(n) * sigma),
                          options=SimpleNamespace(rcond=1e-9))
    got = extra_covariance(est, B, v)
    Hi = np.linalg.inv(X.T @ X)
    mine = Hi @ X.T @ (B * v) @ B.T @ X @ Hi
    np.testing.assert_allclose(got, mine, rtol=1e-8, atol=1e-14 * np.abs(mine).max())

    reps = 4000
    c = rng.standard_normal((reps, 3)) * np.sqrt(v)
    Y = c @ B.T + sigma * rng.standard_normal((reps, n))        # beta = 0
    estimates = Y @ X @ Hi
    spread = np.cov(estimates.T)
    total = got + sigma ** 2 * Hi
    # each variance within 3 of its Monte-Carlo standard errors (sqrt(2/reps) relative)
    np.testing.assert_allclose(np.diag(spread), np.diag(total), rtol=3 * np.sqrt(2 / reps))
    # and the extra part is most of it: without it the standard errors are far too small
    assert np.all(np.diag(spread) > 2.0 * sigma ** 2 * np.diag(Hi))


def test_model_error_columns_span_the_error_the_generator_made():
    """Rate-and-state velocity steps with the model-error process and the COF drift on: the
    columns of ``model_error_columns`` (patch ramp, patch cycle, COF drift slope) reproduce,
    by least squares, the error the generator put into each application's COF beyond the
    level the truth as measured folds in (the truth's COF minus mu_law (1 + m), plus the
    sensor drift minus its mean offset) — to 1 % of its size; the level folded in is
    orthogonal to them."""
    from modelgen.identify.base import prepare
    from modelgen.identify.calibration import TWIN_NOISE, _fit

    g = Generator("default", str(models_dir() / "ratestate.toml"), "velocity_steps", RATESTATE, {}, True,
                  applications=2)
    proc, twin = g.generate(1003), g.generate(1003, TWIN_NOISE)
    levels = application_levels(proc, twin)
    law = prepare(load_model("hoffmann_ratestate").law)
    for i, app in enumerate(applications(proc)):
        est = _fit(app, law, "output-error")
        assert est.status_ == "ok"
        B, variances = model_error_columns(est, proc, i)
        assert B.shape[1] == 2 + 2 * 16 and variances.shape == (B.shape[1],)
        law_mu = np.asarray(proc.truth["mu_law"][i])
        drift = np.asarray(twin.measured["mu"][i]) - np.asarray(twin.truth["mu"][i])
        within = np.asarray(proc.truth["mu"][i]) - law_mu * (1 + levels["m"][i]) + drift - levels["d"][i]
        e = est.grid_.means(within)[0]
        rows = est.W_[0] * e                          # one output: the COF
        seen = est.present_
        c, *_ = np.linalg.lstsq(B[seen], rows[seen], rcond=None)
        left = rows[seen] - B[seen] @ c
        # measured 0.17 % and 0.31 %
        assert np.linalg.norm(left) < 0.01 * np.linalg.norm(rows[seen]), (np.linalg.norm(left),
                                                                            np.linalg.norm(rows[seen]))
        # the coefficients' variances, against a Monte Carlo of the generator's description
        # (docs/data.md: an AR(1) memory of sd 0.025, lag-1 correlation 0.97, one value per
        # application boundary; a cycle of amplitude 0.008 U(0.5, 1.5) (power / 700 W), random phase)
        mc = np.random.default_rng(i)
        memory = np.empty(200_000)
        memory[0] = 0.025 * mc.standard_normal()
        shocks = mc.standard_normal(memory.size) * 0.025 * np.sqrt(1 - 0.97 ** 2)
        for k in range(1, memory.size):
            memory[k] = 0.97 * memory[k - 1] + shocks[k]
        assert variances[0] == pytest.approx(np.var(np.diff(memory)), rel=0.02)
        power = float(proc.per_application["mean_power"][i])
        amplitude = 0.008 * mc.uniform(0.5, 1.5, 200_000) * power / 700.0
        phase = mc.uniform(0, 2 * np.pi, amplitude.size)
        # sine and cosine coefficients a sin(phase), a cos(phase): their variances sum to E a^2
        assert np.sum(variances[1:-1]) == pytest.approx(np.var(amplitude * np.sin(phase))
                                                        + np.var(amplitude * np.cos(phase)), rel=0.02)


@pytest.mark.slow
def test_ratestate_output_error_with_the_model_error_covariance_covers_the_truth_as_measured():
    """The generator's defaults (model-error process and drifts on), rate-and-state at its
    law file's defaults, 4 procedures of 6 applications: against the truth as measured the
    fit's own (noise) standard errors are too small for b (robust SD(z) above 1.5, measured
    2.1 over 120 applications), with the model-error covariance z is within the tolerance
    the sample size allows and the intervals cover."""
    from benchmark_module import benchmark

    g = Generator("default", str(models_dir() / "ratestate.toml"), "velocity_steps", RATESTATE, {}, True,
                  applications=6)
    cell = calibrate(load_model("hoffmann_ratestate").law, "output-error", g, range(1000, 1004),
                     effective=benchmark("bench_fit_calibration").as_measured, process=True)
    assert cell.n == 24
    z = cell.z("measured", process=True)
    pooled = robust_sd(z.ravel())
    assert abs(pooled - 1.0) < robust_sd_tolerance(z.size), pooled
    assert np.all(cell.coverage("measured", process=True) >= 0.95 - coverage_tolerance(cell.n))
    plain = cell.z("measured")
    assert robust_sd(plain[:, 2]) > 1.5


def test_without_model_error_the_covariance_is_the_fits_own():
    """Without the model-error process and drifts every column of the process has variance
    0: the covariance is the fit's own noise sandwich (the residual cleaned of one column
    only, the COF drift's, which moves it by far less than 1 %)."""
    from modelgen.identify.base import prepare
    from modelgen.identify.calibration import _fit, _process_se, _se

    g = Generator("law", str(models_dir() / "ratestate.toml"), "velocity_steps", RATESTATE,
                  {"mu_drift": 0.0, "temperature_drift": 0.0}, False, applications=1)
    proc = g.generate(5)
    law = prepare(load_model("hoffmann_ratestate").law)
    est = _fit(applications(proc)[0], law, "output-error")
    names = ("mu_0", "a", "b", "D_c")
    B, variances = model_error_columns(est, proc, 0)
    assert B.shape[1] == 1 and variances[0] == 0.0
    np.testing.assert_allclose(_process_se(est, names, proc, 0), _se(est, names), rtol=0.01)


def test_equation_error_process_meat_of_identity_columns_is_the_white_noise_meat(monkeypatch):
    """In the equation-error meat a known error ``E c`` of a column adds ``(PᵀE) V (PᵀE)ᵀ``:
    with E the identity and V = σ² that is white noise of level σ, so the meat equals the
    white-noise meat of that column (the propagation checked against finite differences in
    tests/test_correction_noise.py) with the column's noise moved into the process."""
    from modelgen.identify import equation_error as ee
    from modelgen.identify import noise as noise_module
    from modelgen.identify.base import prepare

    captured = {}

    def spy(*args, **kwargs):
        captured["args"] = args
        return noise_module.equation_error_meat(*args, **kwargs)

    monkeypatch.setattr(ee, "equation_error_meat", spy)
    params = {"alpha": (1.0e-4, 0.15), "beta": (3000.0, 0.06), "gamma": (10.7, 0.04), "delta": (0.08, 0.10),
              "epsilon": (0.04, 0.08), "T0": (110.0, 0.04)}
    g = Generator("law", str(models_dir() / "ostermeyer.toml"), "ak_master", params,
                  {"mu_drift": 0.0, "temperature_drift": 0.0}, False, applications=1, duration=8.0)
    app = applications(g.generate(11))[0]
    ee.EquationError(prepare(load_model("hoffmann_ostermeyer").law)).fit(app)
    lib, values, coefs, derivs, rows, smoothers, noise, dt, colour, slopes, _ = captured["args"]
    white = {k: 0.0 for k in colour}                                # the white-noise propagation
    for name in ("mu", "T_p"):
        sigma = noise[name]
        assert sigma > 0
        reference = noise_module.equation_error_meat(lib, values, coefs, derivs, rows, {name: smoothers[name]},
                                                     noise, dt, white, slopes)
        n = values[name].size
        moved = noise_module.equation_error_meat(lib, values, coefs, derivs, rows, {name: smoothers[name]},
                                                 {**noise, name: 0.0}, dt, white, slopes,
                                                 {name: (np.eye(n), np.full(n, sigma ** 2))})
        np.testing.assert_allclose(moved, reference, rtol=1e-9, atol=1e-12 * np.abs(reference).max())
        assert np.abs(reference).max() > 0


def test_model_error_columns_of_algebraic_least_squares_span_the_generated_error():
    """Stribeck stops (algebraic least squares, one residual row per sample): the same
    columns at every sample reproduce the generated within-application error of the COF."""
    from modelgen.identify.base import prepare
    from modelgen.identify.calibration import TWIN_NOISE, _fit

    params = {"mu_s": (0.5, 0.05), "mu_k": (0.38, 0.05), "v_s": (0.5, 0.10)}
    g = Generator("default", str(models_dir() / "stribeck.toml"), "stops", params, {}, True, applications=2)
    proc, twin = g.generate(1001), g.generate(1001, TWIN_NOISE)
    levels = application_levels(proc, twin)
    est = _fit(applications(proc)[1], prepare(load_model("hoffmann_stribeck").law), "algebraic")
    assert est.status_ == "ok"
    B, variances = model_error_columns(est, proc, 1)
    assert B.shape == (est.solution_.r.size, 2 + 2 * 16)
    law_mu = np.asarray(proc.truth["mu_law"][1])
    drift = np.asarray(twin.measured["mu"][1]) - np.asarray(twin.truth["mu"][1])
    rows = est.W_[0] * (np.asarray(proc.truth["mu"][1]) - law_mu * (1 + levels["m"][1]) + drift - levels["d"][1])
    c, *_ = np.linalg.lstsq(B, rows, rcond=None)
    assert np.linalg.norm(rows - B @ c) < 0.01 * np.linalg.norm(rows)


@pytest.mark.slow
def test_the_cof_walk_increment_variance_is_the_generators():
    """The generator scales its COF random walk to ``mu_drift`` over the procedure's N = n + 1
    nodes, so an increment's variance is ``mu_drift² E[ξ²/S²]`` (``walk_increment_variance``),
    not ``mu_drift² / E[S²] = 6N/(N² − 1)``: over the walks of 100 procedures of 6
    applications the mean squared increment agrees with the former (measured 1.24 over 400
    procedures, against 1.245 and 0.875)."""
    from modelgen.data import synth
    from modelgen.identify.calibration import walk_increment_variance

    law = models_dir() / "ratestate.toml"
    steps = []
    for seed in range(100):
        gen = synth._generator(6, seed, None, 100.0, False, "none", None, "velocity_steps", law, None)
        steps.append(np.diff(gen.mu_walk) / gen.spec.noise.mu_drift)
    squares = np.array(steps) ** 2
    pooled, se = squares.mean(), squares.mean(axis=1).std() / np.sqrt(squares.shape[0])
    expected = float(np.mean(walk_increment_variance(7)))
    assert abs(pooled - expected) < 3 * se, (pooled, expected, se)
    assert abs(pooled - 6 * 7 / 48) > 3 * se
