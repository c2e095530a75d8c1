"""The sequence model of the sampling uncertainty: its pieces against independent computations,
its calibration on sequences with known memory, and per-model intervals."""

import math

import numpy as np
import pytest
from scipy import signal, stats

from modelgen.uq import longrun, sampling


def test_arma11_autocorrelation_matches_statsmodels():
    from statsmodels.tsa.arima_process import arma_acf

    for phi, theta in [(0.9, -0.5), (0.3, 0.4), (0.99, -0.95), (0.0, 0.0)]:
        np.testing.assert_allclose(longrun.arma11_acf(phi, theta, 50), arma_acf([1, -phi], [1, theta], lags=50),
                                   rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("rho", [-0.7, 0.1, 0.5, 0.95])
@pytest.mark.parametrize("p", [0.05, 0.3, 0.5])
def test_indicator_covariance_matches_the_bivariate_normal(rho, p):
    c = stats.norm.ppf(p)
    joint = stats.multivariate_normal(mean=[0, 0], cov=[[1, rho], [rho, 1]]).cdf([c, c])
    assert longrun.indicator_autocovariance(np.array([rho]), p)[0] == pytest.approx(joint - p * p, abs=2e-7)


def test_whittle_fit_agrees_with_the_statsmodels_likelihood_fit():
    from statsmodels.tsa.arima.model import ARIMA

    rng = np.random.default_rng(3)
    z = signal.lfilter([1.0, -0.4], [1.0, -0.8], rng.standard_normal(3000))[500:]
    (phi,), (theta,) = longrun.whittle_arma11(z[None, :])
    ref = ARIMA(z, order=(1, 0, 1)).fit().params
    assert phi == pytest.approx(ref[1], abs=0.02) and theta == pytest.approx(ref[2], abs=0.06)
    assert phi == pytest.approx(0.8, abs=0.03) and theta == pytest.approx(-0.4, abs=0.08)


def _ar1_plus_noise(rng, n, tau, share):
    phi = math.exp(-1.0 / tau)
    e = signal.lfilter([1.0], [1.0, -phi], rng.standard_normal(n + 2000))[2000:] * math.sqrt(1 - phi * phi)
    return math.sqrt(share) * e + math.sqrt(1 - share) * rng.standard_normal(n)


@pytest.mark.slow
@pytest.mark.parametrize("tau, share", [(None, 0.0), (15.0, 0.6)])
def test_standard_error_is_calibrated_on_sequences_with_known_memory(monkeypatch, tau, share):
    """Spread of P over 60 independent sequences against the mean reported standard error:
    with 60 sequences the ratio is known to about +-9 %, so [0.75, 1.3] fails a wrong
    variance (the iid formula is off by a factor 2.5 for the correlated case)."""
    monkeypatch.setattr(longrun, "BIAS_DRAWS", 60)
    monkeypatch.setattr(longrun, "MC_DRAWS", 1500)
    rng = np.random.default_rng(11)
    n, cut = 300, 0.25                                   # P(stable) = Phi(0.25) = 0.60
    ps, ses, covered = [], [], []
    for k in range(60):
        x = rng.standard_normal(n) if tau is None else _ar1_plus_noise(rng, n, tau, share)
        r = longrun.long_run(x - cut, seed=k)
        ps.append(r.estimate)
        ses.append(r.std)
        covered.append(r.lo <= stats.norm.cdf(cut) <= r.hi)
    ratio = np.std(ps, ddof=1) / np.mean(ses)
    assert 0.75 <= ratio <= 1.3, ratio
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
    assert s["model"]["determined"]
    assert s["from"] == "sequence model" and "memory" in s["why"]
    assert (s["lo"], s["hi"]) == (s["model"]["lo"], s["model"]["hi"])
    assert s["hi"] - s["lo"] > boot["hi"] - boot["lo"]
    curve = s["se_by_block_length"]
    assert curve["block_length"][0] == 1.0 and curve["std"][-1] > curve["std"][0]


def test_a_sequence_that_cannot_tell_its_memory_keeps_the_bootstrap_and_says_so():
    """Memory of 40 applications in 461: on this draw the model's standard error varies by more
    than half between re-simulated sequences, so it is not the headline, and the words say why."""
    boot, s = _interval(_ar1_plus_noise(np.random.default_rng(2), 461, 40.0, 0.8) - 0.2)
    assert not s["model"]["determined"] and s["model"]["se_spread"] > longrun.MAX_SE_SPREAD
    assert s["from"] == "block bootstrap" and (s["lo"], s["hi"]) == (boot["lo"], boot["hi"])
    assert "does not determine its own memory" in s["why"] and "too narrow" in s["why"]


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
