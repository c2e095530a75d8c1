"""The sequence model of the sampling uncertainty: its pieces against independent computations,
its calibration on sequences with known memory, and per-model intervals."""

import math

import numpy as np
import pytest
from scipy import signal, stats

from modelgen.uq import longrun, sampling


def test_two_scale_autocorrelation_matches_statsmodels():
    """AR(1) of share s plus white noise is an ARMA(1,1): its autocorrelation from statsmodels."""
    from scipy import optimize
    from statsmodels.tsa.arima_process import arma_acf

    for tau, share in [(5.0, 0.6), (40.0, 0.3)]:
        phi = math.exp(-1.0 / tau)
        # MA coefficient with the same lag-1 autocorrelation share * phi (invertible root)
        def lag1(t, phi=phi, share=share):
            return (1 + phi * t) * (phi + t) / (1 + 2 * phi * t + t * t) - share * phi

        theta = optimize.brentq(lag1, -phi, 0.0)
        np.testing.assert_allclose(longrun.two_scale_acf(tau, share, 100.0, 0.0, 60),
                                   arma_acf([1, -phi], [1, theta], lags=60), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("rho", [-0.7, 0.1, 0.5, 0.95])
@pytest.mark.parametrize("p", [0.05, 0.3, 0.5])
def test_indicator_covariance_matches_the_bivariate_normal(rho, p):
    c = stats.norm.ppf(p)
    joint = stats.multivariate_normal(mean=[0, 0], cov=[[1, rho], [rho, 1]]).cdf([c, c])
    assert longrun.indicator_autocovariance(np.array([rho]), p)[0] == pytest.approx(joint - p * p, abs=2e-7)


def test_restricted_likelihood_matches_the_dense_computation():
    """The Kalman filter REML against the textbook formula with the full covariance matrix R:
    -1/2 [log|R| + log|X'R^-1 X| + (n-k) log(r'R^-1 r / (n-k))], r the GLS residual."""
    rng = np.random.default_rng(4)
    n = 120
    X = np.column_stack([np.ones(n), rng.standard_normal((n, 3))])
    u = signal.lfilter([1.0], [1.0, -0.9], rng.standard_normal(n)) + rng.standard_normal(n)
    models = np.array([[2.0, 0.3, 40.0, 0.5], [0.5, 0.0, 24.0, 0.0], [8.0, 0.6, 300.0, 0.4 - 1e-6]])
    got, s2 = longrun.reml_loglik(u, X, *models.T)
    lag = np.abs(np.arange(n)[:, None] - np.arange(n)[None, :])
    for (ts, ss, tl, sl), ll, v in zip(models, got, s2):
        R = ss * np.exp(-lag / ts) + sl * np.exp(-lag / tl) + (1 - ss - sl) * np.eye(n)
        Ri = np.linalg.inv(R)
        A = X.T @ Ri @ X
        r = u - X @ np.linalg.solve(A, X.T @ Ri @ u)
        rss = r @ Ri @ r / (n - X.shape[1])
        ref = -0.5 * (np.linalg.slogdet(R)[1] + np.linalg.slogdet(A)[1] + (n - X.shape[1]) * math.log(rss))
        assert ll == pytest.approx(ref, abs=1e-8) and v == pytest.approx(rss, rel=1e-10)


def test_prior_gives_no_long_memory_its_stated_mass():
    grid = longrun.model_grid(461)
    w = longrun.model_prior(grid)
    assert w.sum() == pytest.approx(1.0)
    assert w[grid[:, 3] == 0].sum() == pytest.approx(longrun.NO_LONG_MEMORY)
    assert grid[:, 2].max() == pytest.approx(longrun.MAX_MEMORY * 461)


def test_degrees_of_freedom_of_a_chi_square_variance():
    """Variances spread as ``s^2 chi2_nu / nu`` (equal weights): ``2 / Var(log V)`` is
    ``2 / psi'(nu / 2)`` (trigamma; the variance of log chi2_nu), which tends to nu; a weighted
    two-point posterior gives ``2 / (w (1 - w) log(V2 / V1)^2)``; one variance: the normal limit."""
    from scipy import special

    rng = np.random.default_rng(4)
    for nu in (3.0, 20.0):
        v = 0.003 * rng.chisquare(nu, 400_000) / nu
        got = longrun.variance_dof(v, np.full(v.size, 1.0 / v.size))
        assert got == pytest.approx(2.0 / special.polygamma(1, nu / 2.0), rel=0.01)
    two = longrun.variance_dof(np.array([1e-4, 4e-4]), np.array([0.3, 0.7]))
    assert two == pytest.approx(2.0 / (0.3 * 0.7 * math.log(4.0) ** 2))
    assert longrun.variance_dof(np.array([1e-4, 1e-4]), np.array([0.5, 0.5])) == math.inf
    assert longrun.variance_dof(np.array([1e-4, 1e-2]), np.array([0.5, 0.5])) >= longrun.MIN_DOF


def test_interval_is_a_t_interval_with_the_posteriors_degrees_of_freedom():
    """The interval is P +- t_dof s.e.: wider than the normal one by the t quantile of the
    degrees of freedom the posterior of the variance leaves (finite where the memory is long)."""
    x = _ar1_plus_noise(np.random.default_rng(2), 461, 20.0, 0.8) - 0.2
    r = longrun.long_run(x)
    assert 1.0 <= r.dof < 100.0 and 0.0 < r.lo < r.hi < 1.0
    half = stats.t.ppf(0.975, r.dof) * r.std
    assert (r.hi - r.lo) / 2.0 == pytest.approx(half, rel=1e-12)
    assert r.hi - r.lo > 2.0 * 1.96 * r.std
    assert r.as_dict()["dof"] == r.dof


def test_thermal_history_follows_the_pauses():
    """Two identical applications, the second after a short pause and the third after a long one:
    the carried heat of the second is larger, and the columns are the design's last four."""
    force = [np.full(100, 200.0)] * 3
    speed = [np.full(100, 5.0)] * 3
    starts = [0.0, 110.0, 5110.0]
    time = [t0 + 0.01 * np.arange(100) for t0 in starts]
    raw = longrun._thermal_history(np.array([1000.0] * 3), np.array(starts), np.array([s + 0.99 for s in starts]))
    assert raw[0, 1:].tolist() == [0.0, 0.0, 0.0]
    assert np.all(raw[1, 1:] > raw[2, 1:]) and np.all(raw[2, 1:] >= 0)
    D = longrun.design_features(force, speed, time)
    # loads, speeds and work are constant: dropped; the three heat columns and their squares stay
    assert D.shape == (3, 6)
    assert np.all(D[1, :3] > D[2, :3]) and np.all(D[2, :3] > D[0, :3])
    np.testing.assert_allclose(D[:, 3:], stats.zscore(D[:, :3] ** 2, axis=0), atol=1e-12)


def _ar1_plus_noise(rng, n, tau, share):
    phi = math.exp(-1.0 / tau)
    e = signal.lfilter([1.0], [1.0, -phi], rng.standard_normal(n + 2000))[2000:] * math.sqrt(1 - phi * phi)
    return math.sqrt(share) * e + math.sqrt(1 - share) * rng.standard_normal(n)


@pytest.mark.slow
@pytest.mark.parametrize("tau, share, n", [(None, 0.0, 300), (15.0, 0.6, 300), (100.0, 0.3, 461)])
def test_standard_error_is_calibrated_on_sequences_with_known_memory(monkeypatch, tau, share, n):
    """Spread of P over 40 independent sequences against the mean reported standard error: with
    40 sequences the ratio is known to about +-11 %. The reported value is the posterior 75 %
    quantile, conservative where the memory is visible (about 0.7 for tau = 15), so the band is
    [0.55, 1.4]: it fails a wrong variance (the iid formula is off by a factor 2.5 for tau = 15
    and by more than 3 for a memory of 100 applications in 461, the drift of ``bench_sampling``)."""
    monkeypatch.setattr(longrun, "MC_DRAWS", 1000)
    monkeypatch.setattr(longrun, "SHARE_STEP", 0.2)
    rng = np.random.default_rng(11)
    cut = 0.25                                           # P(stable) = Phi(0.25) = 0.60
    ps, ses, covered = [], [], []
    for k in range(40):
        x = rng.standard_normal(n) if tau is None else _ar1_plus_noise(rng, n, tau, share)
        r = longrun.long_run(x - cut, seed=k)
        ps.append(r.estimate)
        ses.append(r.std)
        covered.append(r.lo <= stats.norm.cdf(cut) <= r.hi)
    ratio = np.std(ps, ddof=1) / np.mean(ses)
    assert 0.55 <= ratio <= 1.4, ratio
    # a memory of 100 in 461: the t interval holds 37 of these 40 (the normal quantile on the same
    # standard errors 32), 91 % of the drift generator's seeds 1000-1099 (docs/study.md)
    assert np.mean(covered) >= 0.85
    iid = math.sqrt(0.6 * 0.4 / n)
    if tau is not None:
        assert np.mean(ses) > 1.8 * iid                  # the memory is seen


def test_design_effects_are_not_sampling_uncertainty():
    """Margins that follow a fixed design (half the applications at a stable setting, half at
    an unstable one) plus independent scatter: the design-conditioned variance is the sum of
    the per-application Bernoulli variances, far below the pooled p(1-p)/n."""
    rng = np.random.default_rng(5)
    n = 400
    level = np.where(np.arange(n) % 100 < 50, -1.5, 1.5)           # blocks of 50: strong apparent memory
    design = (level > 0).astype(float)[:, None]
    x = level + rng.standard_normal(n)
    p_i = stats.norm.cdf(-level)
    expected = math.sqrt(np.sum(p_i * (1 - p_i))) / n
    got = longrun.long_run(x, design=design)
    assert got.std == pytest.approx(expected, rel=0.25)
    assert longrun.long_run(x).std > 2.0 * expected                # without the design: blocks look like memory


def test_too_few_applications_say_so():
    r = longrun.long_run(np.array([-1.0, 1.0, -0.5] * 5))
    assert not r.available and "fewer than" in r.reason and math.isnan(r.std)


def _interval(x):
    from modelgen.uq import bootstrap

    boot = bootstrap.bootstrap_p_stable({"nominal": x}, n_boot=300, method="iid")
    meta = boot.pop("_meta")
    return boot["nominal"], sampling.interval(x, boot["nominal"], meta, 0.95)


def test_headline_is_the_wider_interval_and_says_why():
    boot, s = _interval(_ar1_plus_noise(np.random.default_rng(2), 461, 20.0, 0.8) - 0.2)
    assert s["model"]["determined"] and s["determined"]
    assert s["from"] == "sequence model" and "memory" in s["why"] and "NOT DETERMINED" not in s["why"]
    assert f"t quantile with {s['model']['dof']:.2g} degrees of freedom" in s["why"]
    assert (s["lo"], s["hi"]) == (s["model"]["lo"], s["model"]["hi"])
    assert s["hi"] - s["lo"] > boot["hi"] - boot["lo"]
    curve = s["se_by_block_length"]
    assert curve["block_length"][0] == 1.0 and curve["std"][-1] > curve["std"][0]


def test_a_sequence_that_cannot_tell_its_memory_says_so_and_is_not_narrow(monkeypatch):
    """A weak slow component (memory 200 applications, 10 % of the variance, in 461): on this
    draw the posterior standard error spans a factor of about 3.8 between its 10 % and 90 %
    quantiles. With the rule at 3 the model is not determined, reports the upper (90 %) value
    instead of the 75 % one, and the words say so; at the shipped rule (4) it is determined."""
    x = _ar1_plus_noise(np.random.default_rng(3), 461, 200.0, 0.1) - 0.2
    shipped = longrun.long_run(x)
    assert shipped.determined and 3.0 < shipped.se_spread <= longrun.MAX_SE_BAND
    monkeypatch.setattr(longrun, "MAX_SE_BAND", 3.0)
    boot, s = _interval(x)
    model = s["model"]
    assert not model["determined"] and not s["determined"]
    assert model["std"] == pytest.approx(model["se_band"][1]) and model["std"] > 1.2 * shipped.std
    assert "NOT DETERMINED" in s["why"] and "upper value" in s["why"]
    assert s["hi"] - s["lo"] >= max(boot["hi"] - boot["lo"], model["hi"] - model["lo"]) - 1e-12


@pytest.mark.slow
def test_a_models_interval_does_not_depend_on_the_other_models(tmp_path_factory):
    from modelgen.data import synthesize
    from modelgen.uq.study import StudyOptions, run_study

    path = tmp_path_factory.mktemp("alone") / "p.parquet"
    synthesize(path, n_applications=24, seed=3, duration=8.0)
    base = dict(n_boot=200, extremes_check=False, identification_draws=0, sweeps=False)
    alone = run_study(path, options=StudyOptions(models=("hoffmann_coulomb",), **base))
    both = run_study(path, options=StudyOptions(models=("hoffmann_coulomb", "hoffmann3_coulomb"), **base))
    a, b = (r.summary["results"]["hoffmann_coulomb"] for r in (alone, both))
    assert a["bootstrap"] == b["bootstrap"]
    assert a["sampling"] == b["sampling"]


def test_blocked_kalman_filter_equals_the_reference_filter():
    """The in-place, block-accumulated filter against the previous one-outer-product-per-step
    filter on the full default grid with a wide design (only the order of the sums differs)."""
    rng = np.random.default_rng(11)
    n = 157                                   # not a multiple of the filter block
    X = np.column_stack([np.ones(n), rng.standard_normal((n, 6))])
    u = signal.lfilter([1.0], [1.0, -0.95], rng.standard_normal(n)) + X[:, 1] + rng.standard_normal(n)
    grid = longrun.model_grid(n)
    got, s2 = longrun.reml_loglik(u, X, *grid.T)
    ref, s2_ref = longrun.reml_loglik_reference(u, X, *grid.T)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0)
    np.testing.assert_allclose(s2, s2_ref, rtol=1e-12, atol=0)
    assert np.ptp(ref) > 1.0                  # the grid's models are told apart


def test_compiled_filter_steps_give_the_numpy_filters_numbers_to_the_last_bit():
    """The compiled steps of the REML filter (csrc/mg_reml.c) against its NumPy steps on the
    full default grid, a record that is not a multiple of the filter block: the same
    operations in the same order, so the same bits (a compiler is required here)."""
    rng = np.random.default_rng(17)
    n = 83
    X = np.column_stack([np.ones(n), rng.standard_normal((n, 4))])
    u = signal.lfilter([1.0], [1.0, -0.9], rng.standard_normal(n)) + X[:, 2]
    grid = longrun.model_grid(n)
    unique, _ = longrun.distinct_models(*grid.T)
    assert longrun._filter_kernel() is not None
    got = longrun._reml_filter(u, X, *unique.T)
    numpy = longrun._reml_filter(u, X, *unique.T, compiled=False)
    np.testing.assert_array_equal(got[0], numpy[0])
    np.testing.assert_array_equal(got[1], numpy[1])
    assert np.ptp(got[0]) > 1.0


def test_models_differing_only_in_an_absent_components_memory_are_one_model():
    """The deduplicated grid gives every model exactly what filtering it alone gives, and the
    batched finite-n variance equals the direct one."""
    rng = np.random.default_rng(5)
    n = 90
    X = np.column_stack([np.ones(n), rng.standard_normal((n, 2))])
    u = signal.lfilter([1.0], [1.0, -0.8], rng.standard_normal(n))
    grid = longrun.model_grid(n)
    unique, inverse = longrun.distinct_models(*grid.T)
    assert unique.shape[0] < 0.75 * grid.shape[0]
    np.testing.assert_array_equal(unique[inverse][:, [1, 3]], grid[:, [1, 3]])
    got, _ = longrun.reml_loglik(u, X, *grid.T)
    pick = np.r_[np.flatnonzero(grid[:, 3] == 0.0)[:7], np.flatnonzero(grid[:, 1] == 0.0)[:7], 5, 700]
    alone = [longrun.reml_loglik(u, X, *grid[i:i + 1].T)[0][0] for i in pick]
    np.testing.assert_array_equal(got[pick], alone)
    direct = longrun.mean_indicator_variance(longrun.two_scale_acf(*grid.T, n), 0.3)
    np.testing.assert_array_equal(longrun._grid_variance(*grid.T, n, 0.3), direct)


def test_a_short_record_with_a_wide_design_keeps_degrees_of_freedom():
    """20 applications (the fewest the sequence model takes) and a design of 21 columns (as
    the thermal history gives): the design is cut to its leading n / 4 columns instead of
    fitting the record exactly (a rig export of 20 stops crashed here before)."""
    rng = np.random.default_rng(4)
    n = longrun.MIN_APPLICATIONS
    design = rng.normal(size=(n, 21))
    margins = 0.05 * rng.normal(size=n) - 0.01
    fitted, resid, X = longrun._residual_model(margins, design)
    assert X.shape == (n, 1 + n // longrun.APPLICATIONS_PER_DESIGN_COLUMN)
    assert np.std(resid) > 0.5 * np.std(margins - margins.mean())      # not an exact fit
    out = longrun.long_run(margins, design=design)
    assert np.isfinite(out.std) and 0 < out.lo < out.hi < 1


def test_pooled_restricted_likelihoods_find_the_memory_one_record_cannot(monkeypatch):
    """``posterior()["loglik"]`` is each grid model's restricted log-likelihood of the record's own
    scores (the Kalman filter's, no prior), so records of one procedure pool by adding them
    (``bench_sampling.py --diagnose``): 24 records of 300 applications with a long memory of 60
    (share 0.4) and a design column pool to the true long memory within one grid step and the true
    share within one share step, while single records scatter over the grid."""
    monkeypatch.setattr(longrun, "MC_DRAWS", 200)
    monkeypatch.setattr(longrun, "SHARE_STEP", 0.2)
    rng = np.random.default_rng(3)
    n, tau, share = 300, 60.0, 0.4
    design = np.linspace(-1.0, 1.0, n)[:, None]
    total, single = 0.0, []
    for k in range(24):
        x = 0.5 * design[:, 0] + _ar1_plus_noise(rng, n, tau, share) - 0.2
        post = longrun.posterior(x, design, seed=k)
        total = total + post["loglik"]
        single.append(post["grid"][int(np.argmax(post["loglik"]))])
        if k == 0:                       # the same numbers as the likelihood of the record's own scores
            y = np.arcsinh(x / np.median(np.abs(x)))
            _, resid, X = longrun._residual_model(y, design)
            ll, _ = longrun.reml_loglik(longrun.normal_scores(resid), longrun._full_rank(X), *post["grid"].T)
            np.testing.assert_allclose(post["loglik"], ll, rtol=1e-12, atol=1e-9)
            # the weights are likelihood x prior
            lw = ll + np.log(longrun.model_prior(post["grid"]))
            np.testing.assert_allclose(post["weight"], np.exp(lw - lw.max()) / np.exp(lw - lw.max()).sum(),
                                       rtol=1e-9, atol=1e-15)
    grid = post["grid"]
    best = grid[int(np.argmax(total))]
    longs = np.unique(grid[:, 2])
    step = longs[1] / longs[0]
    assert tau / step <= best[2] <= tau * step, best
    assert abs(best[3] - share) <= 0.2 + 1e-9, best
    single = np.array(single)
    assert np.mean((single[:, 3] < 1e-9) | (np.abs(np.log(single[:, 2] / tau)) > np.log(step))) > 0.2


def test_diagnosis_pools_each_generator_and_tells_them_apart(tmp_path, monkeypatch):
    """``bench_sampling.diagnose`` on a store of two known generators (independent scores, and a
    long memory of 60 applications with share 0.6; 300 applications, 16 seeds each): each pooled
    model is its own generator's (no long component / a long memory within two grid steps of 60), the
    pooled model's standard error of the memory generator is several times the independent one's
    and equals the spread of P over the seeds, and one record's likelihood ratio rarely sides with the
    wrong generator."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_sampling

    monkeypatch.setattr(longrun, "MC_DRAWS", 200)
    monkeypatch.setattr(longrun, "SHARE_STEP", 0.2)
    rng = np.random.default_rng(8)
    n, design = 300, np.linspace(-1.0, 1.0, 300)[:, None]
    for seed in range(16):
        for gen, x in (("iid", rng.standard_normal(n)), ("memory", _ar1_plus_noise(rng, n, 60.0, 0.6))):
            np.savez(tmp_path / f"{gen}-{seed}.npz", hoffmann_coulomb__nominal=x + 0.3 * design[:, 0] - 0.1,
                     design=design, design_version=np.array(bench_sampling.DESIGN_VERSION))
    seeds = list(range(16))
    d = bench_sampling.diagnose(tmp_path, ["iid", "memory"], seeds, seeds, "hoffmann_coulomb")
    iid, mem = d["generators"]["iid"], d["generators"]["memory"]
    assert iid["pooled_model"]["share_long"] < 1e-9
    longs = np.unique(longrun.model_grid(n)[:, 2])
    step = longs[1] / longs[0]
    assert 60.0 / step ** 2 <= mem["pooled_model"]["tau_long"] <= 60.0 * step ** 2      # 88.9 on this grid
    # where the model class is right the pooled model's standard error is the spread over the seeds (the
    # spread of 16 seeds is known to about +-18 %): 18.5 against 17.2 pp here
    assert 0.75 <= mem["pooled_model_se"] / mem["true_spread"] <= 1.33
    assert mem["pooled_model"]["share_long"] >= 0.4 - 1e-9
    assert mem["pooled_model_se"] > 2.0 * iid["pooled_model_se"]
    assert d["discrimination"]["iid / memory"]["misclassified"] <= 0.1
    assert set(iid["ratio"]) == set(bench_sampling.SUMMARIES)
