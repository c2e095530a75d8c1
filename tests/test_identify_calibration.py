"""Calibrated standard errors (issue 16, items 3 and 4): the sandwich/HAC covariance
against Monte-Carlo truth, the generator's healing of carried-over states, and a small
simulation-based calibration of the rate-and-state output-error fit. Tolerances follow
from the sample sizes (``modelgen.identify.calibration``); the full table is
``benchmarks/bench_fit_calibration.py``."""

from __future__ import annotations

import numpy as np
import pytest

from modelgen import load_model
from modelgen.identify.calibration import (
    Generator,
    calibrate,
    coverage_tolerance,
    robust_sd,
    robust_sd_tolerance,
)
from modelgen.identify.covariance import sandwich
from modelgen.paths import models_dir


def _ar1(rng, n, rho, sigma):
    e = np.empty(n)
    e[0] = rng.standard_normal() * sigma
    shocks = rng.standard_normal(n) * sigma * np.sqrt(1 - rho * rho)
    for t in range(1, n):
        e[t] = rho * e[t - 1] + shocks[t]
    return e


@pytest.mark.parametrize("noise", [None, pytest.param({"outputs": 2}, marks=pytest.mark.slow)],
                         ids=["scores", "noise-autocovariance"])
def test_sandwich_matches_monte_carlo_for_correlated_heteroscedastic_outputs(noise):
    """Two outputs per sample with noise levels 1 and 5 (correlated between outputs) and
    AR(1) errors in time (rho 0.8): the sandwich's standard errors match the spread of
    the estimates over replicates, with the Newey-West meat of the scores (algebraic
    least squares) and with the meat from the noise's autocovariance (output error); the
    pooled sigma^2 (J^T J)^-1 is ~3x too small."""
    rng = np.random.default_rng(3)
    n, reps = 400, 300
    t = np.linspace(0.0, 1.0, n)
    X1 = np.column_stack([np.ones(n), t])            # output 1: intercept + slope
    X2 = np.column_stack([np.ones(n), np.zeros(n)])  # output 2: intercept only
    J = np.empty((2 * n, 2))
    J[0::2], J[1::2] = X1, X2                        # rows sample-major, outputs interleaved
    time_index = np.repeat(np.arange(n), 2)
    estimates, se_hac, se_naive = [], [], []
    for _ in range(reps):
        common = _ar1(rng, n, 0.8, 1.0)
        e1 = common
        e2 = 5.0 * (0.6 * common + 0.8 * _ar1(rng, n, 0.8, 1.0))
        y = np.empty(2 * n)
        y[0::2], y[1::2] = e1, e2                    # true parameters zero
        beta = np.linalg.lstsq(J, y, rcond=None)[0]
        r = y - J @ beta
        cov, _, _, _ = sandwich(J, r, time_index, noise=noise)
        naive = r @ r / (2 * n - 2) * np.linalg.inv(J.T @ J)
        estimates.append(beta)
        se_hac.append(np.sqrt(np.diag(cov)))
        se_naive.append(np.sqrt(np.diag(naive)))
    sd = np.std(np.array(estimates), axis=0)
    ratio = np.mean(se_hac, axis=0) / sd
    # the SD over `reps` replicates is itself uncertain: relative s.e. 1/sqrt(2 reps) = 4 %
    assert np.all(np.abs(ratio - 1.0) < 0.12), ratio
    assert np.all(np.mean(se_naive, axis=0) / sd < 0.6)
    z = np.array(estimates) / np.array(se_hac)
    assert np.all(np.abs(np.mean(np.abs(z) <= 1.96, axis=0) - 0.95) < coverage_tolerance(reps) + 0.03)


def test_noise_meat_ignores_a_repeatable_misfit_where_the_information_is():
    """The information on theta_1 sits in a short transient (8 samples of 500), and so does a
    misfit of the model that is the same in every replicate (the law's response to a
    blurred input step). The estimate scatters around its pseudo-true value by the white
    noise alone: the meat from the noise's autocovariance gives that (robust scale, the
    misfit clipped); the Newey-West meat of the scores counts the misfit as noise with the
    weight J^2 there and rests on those few samples (mean s.e. 1.4x the spread, varying by
    36 % between replicates; measured)."""
    rng = np.random.default_rng(7)
    n, reps = 500, 300
    t = np.arange(n)
    J = np.column_stack([np.ones(n), np.where(t >= 250, np.exp(-(t - 250) / 4.0), 0.0)])
    misfit = np.zeros(n)
    misfit[250:256] = [4.0, -3.0, 2.5, -2.0, 1.5, -1.0]     # in units of the noise SD
    star = np.linalg.lstsq(J, misfit, rcond=None)[0]        # the pseudo-true value
    errors, se_noise, se_scores = [], [], []
    for _ in range(reps):
        y = misfit + rng.standard_normal(n)
        beta = np.linalg.lstsq(J, y, rcond=None)[0]
        r = y - J @ beta
        errors.append(beta - star)
        se_noise.append(np.sqrt(np.diag(sandwich(J, r, noise={"outputs": 1})[0])))
        se_scores.append(np.sqrt(np.diag(sandwich(J, r)[0])))
    sd = np.std(np.array(errors), axis=0)
    se_noise, se_scores = np.array(se_noise), np.array(se_scores)
    # the SD over 300 replicates: relative s.e. 4 %
    assert np.all(np.abs(se_noise.mean(axis=0) / sd - 1.0) < 0.12), se_noise.mean(axis=0) / sd
    assert se_noise[:, 1].std() / se_noise[:, 1].mean() < 0.12
    assert se_scores[:, 1].mean() / sd[1] > 1.25          # the former meat: too large here
    z = np.array(errors) / se_noise
    assert np.all(np.abs(np.mean(np.abs(z) <= 1.96, axis=0) - 0.95) < coverage_tolerance(reps) + 0.01)


def test_generator_heals_theta_in_pauses():
    """The ageing law at rest (v_r = 0) gives theta' = 1: across a pause theta grows by the
    hold time exactly, and the next application starts there (not at its steady state)."""
    from modelgen.data import synth

    proc = synth.generate(3, seed=0, law=models_dir() / "ratestate.toml", schedule="velocity_steps",
                          model_error_on=False)
    theta = proc.truth["state_theta"]
    pause = proc.per_application["pause_s"]
    for i in range(2):
        assert theta[i + 1][0] - theta[i][-1] == pytest.approx(pause[i], rel=1e-9)
    steady = proc.params["D_c"][1] / proc.truth["velocity"][1][0]
    assert abs(theta[1][0] - steady) > 0.01 * steady


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["output-error", "output-error-trend1"])
def test_ratestate_output_error_is_calibrated_at_the_law_defaults(strategy):
    """Rate-and-state at its file's defaults (D_c = 0.5 m) on velocity steps, theta carried
    over and healed, theta_0 free (the default): small errors and z within the tolerance
    the sample size allows. With the level trend (``output-error-trend1``) and no model
    error the trend is a nuisance the data do not need: the estimate stays at the law and
    its standard error, marginal over the trend, is calibrated as well."""
    params = {"mu_0": (0.4, 0.03), "a": (0.012, 0.10), "b": (0.018, 0.10), "D_c": (0.5, 0.10), "v_0": (1.0, 0.0)}
    g = Generator("law", str(models_dir() / "ratestate.toml"), "velocity_steps", params,
                  {"mu_drift": 0.0, "temperature_drift": 0.0}, False, applications=3)
    cell = calibrate(load_model("hoffmann_ratestate").law, strategy, g, range(2), twin=False)
    assert cell.n == 6
    assert np.all(cell.median_error() < 0.10)
    z = cell.z("truth")
    # every parameter: at most 3 binomial s.e. below 95 % coverage
    assert np.all(cell.coverage("truth") >= 0.95 - coverage_tolerance(cell.n))
    pooled = robust_sd(z.ravel())
    assert abs(pooled - 1.0) < robust_sd_tolerance(z.size), pooled


def test_pause_mode_is_checked_in_the_law_file(tmp_path):
    """``[states.x] pause`` takes "frozen" or "law"; anything else is a one-line error
    naming the key and the value."""
    from modelgen.errors import UserError
    from modelgen.symbolic.spec import read_law

    text = (models_dir() / "ratestate.toml").read_text()
    assert read_law(models_dir() / "ratestate.toml").states[0].pause == "law"
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('pause = "law"', 'pause = "heal"'))
    with pytest.raises(UserError, match=r"states\.theta\.pause.*'heal'"):
        read_law(bad)


def test_unmeasured_states_start_free_by_default():
    """Without an ``[fit] initial_state`` entry an unmeasured state's initial value is an
    unknown of the fit (not its steady state). Measured: theta0 38.0 against the truth 50
    (mu_0 +1.1 %, b -0.3 %, D_c -2.9 %) on output error's grid split at the record's 29
    velocity steps; 46.0 on the regular grid, whose windows straddled the steps (mu_0 -3 %,
    b +21 %, D_c +22 %)."""
    import dataclasses

    from modelgen.data import synth
    from modelgen.identify.base import prepare
    from modelgen.identify.calibration import applications
    from modelgen.identify.least_squares import OutputError

    law = dataclasses.replace(prepare(load_model("hoffmann_ratestate").law), initial_state={})
    proc = synth.generate(1, seed=2, law=models_dir() / "ratestate.toml", schedule="velocity_steps",
                          duration=20.0, model_error_on=False)
    est = OutputError(law).fit(applications(proc)[0])
    assert est.casadi_.free_states == ("theta",)
    theta0 = est.solution_.theta[len(est.transform_.names):][0]
    assert theta0 == pytest.approx(proc.truth["state_theta"][0][0], rel=0.3)


def test_output_error_on_noise_free_velocity_steps_finds_the_truth():
    """Without noise an output-error fit of velocity steps must find the generator's own
    parameters: a misfit that is the same in every repetition (the inputs on the comparison
    grid blurred by the smoothing, or point samples beside window means of the output)
    moves the estimate, and no noise-based standard error covers it. Velocity-strengthening
    rate-and-state (b = -0.006), 12 s of steps 0.3-2.5 m/s. Measured: a 0.2-0.6 %, b
    0.2-1.5 %, D_c 0.6-1.8 % (the smoothed, point-sampled inputs: a 7 %, b 13 %, D_c 18 %,
    about one standard error of the noisy fit)."""
    from lawdata import law_procedure

    from modelgen.identify.fit import fit_application, prepare

    apps, truth = law_procedure("hoffmann_ratestate", "steps", n_apps=3, seed=21, duration=12.0,
                                nominal={"b": -0.006}, speeds=(0.3, 0.6, 1.0, 1.6, 2.5), fixed=("v_0",),
                                scatter=0.05, noise_scale=0.0)
    law = prepare(load_model("hoffmann_ratestate").law)
    fits = [fit_application(a, law) for a in apps]
    assert all(f.status == "ok" for f in fits)
    for name, tol in (("mu_0", 1e-3), ("a", 0.015), ("b", 0.03), ("D_c", 0.04)):
        est = np.array([f.params[name] for f in fits])
        rel = np.abs(est - truth[name]) / np.abs(truth[name])
        assert np.all(rel < tol), (name, rel)


@pytest.mark.parametrize("strategy", ["equation-error", "output-error"])
def test_noise_free_twin_gives_the_truth_as_target_without_model_error(strategy):
    """Without model error and drift the target (the same fit on the noise-free twin) is the
    generator's truth, for every ok application. The twin's equation-error fit was rejected
    by the smoothing check (without noise ``raw - smoothed`` is the smoothing's own bias,
    structured by construction) and the output-error twin started from it fell into other
    minima (alpha 0.04 for 1.2e-4): 6 of 8 targets missing and coverage 17-19 % in the table
    where the intervals covered the truth in 90-96 %."""
    params = {"alpha": (1.0e-4, 0.15), "beta": (3000.0, 0.06), "gamma": (10.7, 0.04), "delta": (0.08, 0.10),
              "epsilon": (0.04, 0.08), "T0": (110.0, 0.04)}
    g = Generator("law", str(models_dir() / "ostermeyer.toml"), "ak_master", params,
                  {"mu_drift": 0.0, "temperature_drift": 0.0}, False, applications=3)
    cell = calibrate(load_model("hoffmann_ostermeyer").law, strategy, g, range(1))
    assert cell.n == 3
    assert np.all(np.isfinite(cell.target))
    # the twin's noise (1e-3) and the smoothing's bias: measured at most 0.48 standard errors
    assert np.all(np.abs(cell.target - cell.truth) < 1.0 * cell.se)
    assert cell.n_finite() == cell.n


def test_a_missing_target_is_not_counted_as_a_miss():
    """Coverage over the finite z only; the count of finite ones is reported beside it."""
    from modelgen.identify.calibration import Cell

    est = np.array([[1.0], [2.0], [3.0], [4.0]])
    target = np.array([[1.5], [np.nan], [3.0], [np.nan]])
    c = Cell("l", "s", "g", ("p",), est, np.ones_like(est), est, target, 4, 1)
    assert c.coverage()[0] == 1.0
    assert c.n_finite() == 2


def _loud_ostermeyer(seed):
    """The calibration table's Ostermeyer ``noise`` generator (temperature noise 1.5 K)."""
    from modelgen.identify.calibration import applications

    params = {"alpha": (1.0e-4, 0.15), "beta": (3000.0, 0.06), "gamma": (10.7, 0.04), "delta": (0.08, 0.10),
              "epsilon": (0.04, 0.08), "T0": (110.0, 0.04)}
    noise = {"mu_drift": 0.0, "temperature_drift": 0.0, "mu": 0.0075, "temperature": 1.5, "velocity": 0.006}
    g = Generator("noise", str(models_dir() / "ostermeyer.toml"), "ak_master", params, noise, False, applications=8)
    proc = g.generate(seed)
    return proc, applications(proc)


def test_output_error_starts_from_the_regression_values_equation_error_did_not_report():
    """An equation-error fit that does not report epsilon (not determined) left output error to
    start it at the law file's default, 10, where the data say 0.04: T0 stepped to 0 and
    epsilon came out 11x its truth, z = +1072 (non-identifiable, but epsilon finite and kept).
    Started from the regression's own values it is ok and within 3 standard errors."""
    from modelgen.identify.base import prepare
    from modelgen.identify.equation_error import EquationError
    from modelgen.identify.fit import output_error_start
    from modelgen.identify.least_squares import OutputError

    law = prepare(load_model("hoffmann_ostermeyer").law)
    proc, apps = _loud_ostermeyer(1000)
    for i in (2, 3):
        ee = EquationError(law).fit(apps[i])
        assert ee.status_ != "ok" and not np.isfinite(ee.params_["epsilon"])
        start = output_error_start(ee)
        assert 0.0 < start["epsilon"] < 1.0      # the regression's value (0.002-0.06), not the default 10
        oe = OutputError(law, start=start).fit(apps[i])
        assert oe.status_ == "ok", oe.reason_
        cov = np.asarray(oe.covariance_)
        for j, n in enumerate(law.params):
            z = (oe.params_[n] - float(np.asarray(proc.params[n])[i])) / np.sqrt(cov[j, j])
            assert abs(z) < 4.0, (i, n, z)


def test_a_parameter_stepped_onto_its_bound_enters_the_others_standard_errors():
    """Output error started at epsilon's default steps T0 to exp(-4e5) = 0: its column
    dr/dlog(T0) vanishes and the pseudo-inverse gave epsilon the standard error conditional
    on T0 = 0, 0.08 % of a value 11x the truth. With T0's column in its own units the coupling
    enters: epsilon's standard error is above 1 % (measured 3.7 %, 46x; still no cover for a
    boundary solution, which the start above avoids), the fit says which parameter went
    onto its bound, and reports none of its parameters (epsilon was kept, z +1072)."""
    from modelgen.identify.base import prepare
    from modelgen.identify.equation_error import EquationError
    from modelgen.identify.least_squares import OutputError

    law = prepare(load_model("hoffmann_ostermeyer").law)
    _, apps = _loud_ostermeyer(1000)
    ee = EquationError(law).fit(apps[3])
    start = {k: v for k, v in ee.params_.items() if np.isfinite(v)}   # epsilon left out
    start["epsilon"] = law.defaults["epsilon"]                          # at its default: no scan
    oe = OutputError(law, start=start).fit(apps[3])
    assert oe.diagnostics_.get("stepped_out") == "T0"
    assert oe.diagnostics_["rel_se_epsilon"] > 0.01
    # a boundary solution: no parameter is reported (the linearisation does not hold there)
    assert oe.status_ == "non-identifiable" and "bound of T0" in oe.reason_
    assert all(np.isnan(oe.params_[n]) for n in law.params)


def _bench():
    """benchmarks/bench_fit_calibration.py (the effective-law rules name the laws' parameters,
    so they live with the benchmark, not in the package)."""
    from benchmark_module import benchmark

    return benchmark("bench_fit_calibration")


@pytest.mark.parametrize("law_file, x0", [("ratestate.toml", {"theta": 0.3}), ("stribeck.toml", {}),
                                          ("ostermeyer.toml", {"mu": 0.38, "T_p": 140.0})],
                         ids=["ratestate", "stribeck", "ostermeyer"])
def test_the_effective_law_is_the_law_with_a_constant_factor_and_offsets(law_file, x0):
    """The benchmark's ``as_measured``: a constant factor 1 + m on the coefficient (the generator's patch
    level) and a COF offset d are the same law with the rule's parameters — exactly for
    rate-and-state and Stribeck; for Ostermeyer gamma (1 + m) exactly, a temperature offset
    c exactly in the T_p equation (T0 + c) and the rest to first order (d / mu, c / T_p)."""
    from modelgen.data.truthlaw import compiled, simulate

    as_measured = _bench().as_measured

    t = np.arange(0.0, 60.0, 0.01)
    speed = 1.0 + 0.6 * (t > 20.0) - 0.5 * (t > 40.0)
    inputs = {"v_r": speed[None, :], "F_n": (3000.0 + 500.0 * (t > 30.0))[None, :]}
    path = str(models_dir() / law_file)
    law = compiled(path)
    truth = {"ratestate.toml": {"mu_0": 0.41, "a": 0.011, "b": 0.019, "D_c": 0.4, "v_0": 1.0},
             "stribeck.toml": {"mu_s": 0.5, "mu_k": 0.38, "v_s": 0.5},
             "ostermeyer.toml": {"alpha": 1e-4, "beta": 3000.0, "gamma": 10.7, "delta": 0.08, "epsilon": 0.04,
                                 "T0": 110.0}}[law_file]
    used = {k: v for k, v in inputs.items() if k in law.inputs}
    base = simulate(path, truth, used, 0.01, x0)
    m, d, c = 0.043, 0.0015, 0.9
    if law_file == "ostermeyer.toml":
        means = {"mu_mean": float(base["mu"].mean()), "T_mean": float(base["T_p"].mean())}
        eff = as_measured(law.name, truth, m, 0.0, c, means)
        assert eff["gamma"] == pytest.approx(truth["gamma"] * (1 + m) * means["T_mean"] / (means["T_mean"] + c))
        exact = simulate(path, {**eff, "gamma": truth["gamma"] * (1 + m)}, used, 0.01,
                         {"mu": x0["mu"] * (1 + m), "T_p": x0["T_p"] + c})
        np.testing.assert_allclose(exact["T_p"], base["T_p"] + c, rtol=1e-9)
        # gamma (1 + m) alone: the offset of T_p enters the coefficient, by up to c / T_p;
        # folded at the mean T_p (the rule) the error is measured 2.9x smaller on this record
        # (T_p 140-301 C; within one application of the generator's procedures it varies less)
        unfolded = np.max(np.abs(exact["mu"] / (base["mu"] * (1 + m)) - 1))
        folded = simulate(path, eff, used, 0.01, {"mu": x0["mu"] * (1 + m), "T_p": x0["T_p"] + c})
        error = np.max(np.abs(folded["mu"] / (base["mu"] * (1 + m)) - 1))
        assert unfolded > 0.5 * c / base["T_p"].max()
        assert error < 0.5 * unfolded, (error, unfolded)
        return
    eff = as_measured(law.name, truth, m, d, c, {})
    folded = simulate(path, eff, used, 0.01, x0)
    np.testing.assert_allclose(folded["coefficient"], base["coefficient"] * (1 + m) + d, rtol=1e-12, atol=1e-14)


def test_the_truth_as_measured_is_what_a_constant_model_error_gives():
    """Rate-and-state under the generator's model-error process and drifts: the twin with the
    patch and the sensor offsets at their constant levels is fitted to the truth as measured
    (within 0.1 standard errors; measured 0.01-0.02), which lies several standard errors from
    the generator's parameters; the part of the process that varies within the application
    is what moves the target (the table's ``--decompose``)."""
    params = {"mu_0": (0.4, 0.03), "a": (0.012, 0.10), "b": (0.018, 0.10), "D_c": (0.5, 0.10), "v_0": (1.0, 0.0)}
    g = Generator("default", str(models_dir() / "ratestate.toml"), "velocity_steps", params, {}, True,
                  applications=3)
    cell = calibrate(load_model("hoffmann_ratestate").law, "output-error", g, [1000], decompose=True,
                     effective=_bench().as_measured)
    assert cell.n == 3
    assert np.all(np.abs(cell.levels[:, 0]) > 0.01)          # a patch level of several per cent
    # mu_0 moved by it: 2.9-3.9 standard errors (3.2-4.1 on the regular grid of output error)
    assert np.all(np.abs(cell.measured - cell.truth)[:, 0] > 2.5 * cell.se[:, 0])
    assert np.all(cell.gaps["constant"] < 0.1), cell.gaps["constant"]
    assert np.all(cell.gaps["temperature drift"] < 0.1)     # rate-and-state has no temperature input


def test_a_level_trend_within_the_application_is_not_put_into_the_law():
    """Rate-and-state velocity steps with the COF level moving linearly by 0.004 (1 % of mu)
    over the application, the way the generator's pad memory and COF drift move it: the
    noise-free fit of plain output error puts the ramp into the law (b 1.6, D_c 1.0 standard
    errors off the law at the application's mean level, measured), and the noise-based
    standard error does not contain it; with the level trend fitted beside the law
    (``output-error-trend1``) the estimate is the law at its mean level (0.02 standard
    errors), its standard error wider by the ambiguity."""
    import dataclasses

    from modelgen.identify.base import prepare
    from modelgen.identify.calibration import TWIN_NOISE, _fit, _se, _twin_fit, applications

    params = {"mu_0": (0.4, 0.03), "a": (0.012, 0.10), "b": (0.018, 0.10), "D_c": (0.5, 0.10), "v_0": (1.0, 0.0)}
    g = Generator("law", str(models_dir() / "ratestate.toml"), "velocity_steps", params,
                  {"mu_drift": 0.0, "temperature_drift": 0.0}, False, applications=1)
    law = prepare(load_model("hoffmann_ratestate").law)
    names = ("mu_0", "a", "b", "D_c")
    proc = g.generate(7)
    app, still = applications(proc)[0], applications(g.generate(7, TWIN_NOISE))[0]
    truth = np.array([proc.params[n][0] for n in names])
    ramp = 0.002 * (app.time - app.time.mean()) / (0.5 * np.ptp(app.time))
    bias = {}
    for strategy in ("output-error", "output-error-trend1"):
        est = _fit(dataclasses.replace(app, mu=app.mu + ramp), law, strategy)
        assert est.status_ == "ok"
        ref = _twin_fit(dataclasses.replace(still, mu=still.mu + ramp), law, strategy, est)
        bias[strategy] = (np.array([ref.params_[n] for n in names]) - truth) / _se(est, names)
    assert abs(bias["output-error"][2]) > 1.0, bias         # b: the ramp taken for the law
    assert np.all(np.abs(bias["output-error-trend1"]) < 0.1), bias


def test_trend_degrees_are_per_output_and_checked():
    from modelgen.identify.base import prepare
    from modelgen.identify.calibration import _trend_degrees
    from modelgen.identify.trend import TrendOutputError, trend_basis

    law = prepare(load_model("hoffmann_ostermeyer").law)
    assert _trend_degrees("2") == 2 and _trend_degrees("mu=5,T_p=1") == {"mu": 5, "T_p": 1}
    assert TrendOutputError(law, degree={"mu": 5}).degree == {"mu": 5}
    assert TrendOutputError(law, degree=2).degree == {name: 2 for name in law.outputs}
    for bad in ({"x": 1}, {"mu": 0}, 0):
        with pytest.raises(ValueError, match="trend degrees"):
            TrendOutputError(law, degree=bad)
    B = trend_basis(101, 3)
    assert B.shape == (101, 3) and np.allclose(B[:, 0], np.linspace(-1, 1, 101))
    assert abs(B[:, 0].mean()) < 1e-12          # no constant: the mean level stays in the law


def test_the_trend_fit_is_a_strategy_of_fit_and_run():
    """``--strategy output-error-trend`` (or ``[fit] strategy``) is the level-trend fit of
    degree 1 per output, reported under its own name; the same estimate as the class."""
    import dataclasses

    from modelgen.identify.base import prepare
    from modelgen.identify.calibration import _fit, applications
    from modelgen.identify.fit import estimate

    params = {"mu_0": (0.4, 0.03), "a": (0.012, 0.10), "b": (0.018, 0.10), "D_c": (0.5, 0.10), "v_0": (1.0, 0.0)}
    g = Generator("law", str(models_dir() / "ratestate.toml"), "velocity_steps", params,
                  {"mu_drift": 0.0, "temperature_drift": 0.0}, False, applications=1)
    law = prepare(load_model("hoffmann_ratestate").law)
    app = applications(g.generate(7))[0]
    app = dataclasses.replace(app, mu=app.mu + 0.002 * (app.time - app.time.mean()) / (0.5 * np.ptp(app.time)))
    est = estimate(app, law, {"strategy": "output-error-trend"})
    ref = _fit(app, law, "output-error-trend1")
    assert est.status_ == "ok" and est.strategy_ == "output-error-trend"
    for name in ("mu_0", "a", "b", "D_c"):
        assert est.params_[name] == pytest.approx(ref.params_[name], rel=1e-9)
    plain = estimate(app, law, {"strategy": "output-error"})
    assert plain.strategy_ == "output-error"
    assert est.covariance_[2, 2] > plain.covariance_[2, 2]     # b: wider by the trend's ambiguity
