"""Identification uncertainty propagated to max Re: linearised and sampled, and combined with the band."""

import numpy as np
import pytest
from scipy.stats import norm

from modelgen.uq import fuzzy, propagation


def _linear(a, b):
    return lambda P: P @ a + b


def test_linear_map_gives_exact_delta_method_and_matching_samples():
    rng = np.random.default_rng(0)
    n, p = 40, 3
    mean = rng.uniform(1.0, 2.0, (n, p))
    A = rng.normal(0.0, 0.05, (n, p, p))
    cov = A @ A.transpose(0, 2, 1) + 1e-4 * np.eye(p)
    a, b = np.array([0.3, -0.2, 0.5]), -0.6
    sd, grad, nominal = propagation.linearised(_linear(a, b), mean, cov)
    assert np.allclose(grad, a, rtol=1e-8)
    assert np.allclose(sd, np.sqrt(np.einsum("i,kij,j->k", a, cov, a)), rtol=1e-8)
    assert np.allclose(nominal, mean @ a + b)
    res = propagation.sampled(_linear(a, b), mean, cov, n_draws=2000, seed=4)
    assert np.allclose(res.sd, sd, rtol=0.08)
    assert np.allclose(res.hi - nominal, 1.96 * sd, rtol=0.12)
    assert np.allclose(res.p_stable, norm.cdf(-nominal / sd), atol=0.035)
    again = propagation.sampled(_linear(a, b), mean, cov, n_draws=2000, seed=4)
    assert np.array_equal(again.lo, res.lo)
    s = propagation.summarise(nominal, sd, res)
    assert s["linear_over_sampled_sd"]["share_within_30_percent"] == 1.0
    assert s["p_stable"]["expected"] == pytest.approx(np.mean(norm.cdf(-nominal / sd)), abs=0.01)


def test_nonlinear_map_is_flagged_where_the_linearisation_fails():
    mean = np.array([[0.0], [1.0]])                      # max Re = p^2 - 0.5: flat at 0, steep at 1
    cov = np.full((2, 1, 1), 0.04)
    sd, _, nominal = propagation.linearised(lambda P: P[:, 0] ** 2 - 0.5, mean, cov)
    assert sd[0] == pytest.approx(0.0, abs=1e-8) and sd[1] == pytest.approx(0.4, rel=1e-6)
    res = propagation.sampled(lambda P: P[:, 0] ** 2 - 0.5, mean, cov, n_draws=1000, seed=1)
    assert res.sd[0] == pytest.approx(0.04 * np.sqrt(2), rel=0.15)   # chi-square: sd = sqrt(2) sigma^2
    s = propagation.summarise(nominal, sd, res)
    assert s["linear_over_sampled_sd"]["share_within_30_percent"] == 0.5


def test_missing_covariance_and_invalid_draws_are_counted_not_hidden():
    mean = np.array([[1.0, 2.0], [0.05, 1.0], [np.nan, 1.0]])
    cov = np.array([np.eye(2) * 1e-4, np.eye(2) * 1e-2, np.eye(2)])
    cov[0, 0, 1] = np.nan                                  # not identifiable: no covariance

    def max_real(P):                                       # no equilibrium for a negative first parameter
        return np.where(P[:, 0] > 0, P[:, 0] - 0.5, np.nan)

    res = propagation.sampled(max_real, mean, cov, n_draws=400, seed=2)
    assert np.isnan(res.sd[0]) and np.isnan(res.sd[2]) and res.n_invalid[0] == 0
    assert 0.25 * 400 < res.n_invalid[1] < 0.4 * 400       # P(N(0.05, 0.1^2) < 0) = 0.31
    s = propagation.summarise(np.array([0.5, -0.45, np.nan]), np.array([np.nan, 0.1, np.nan]), res)
    assert s["n_applications"] == 1 and s["n_without_covariance"] == 1
    assert s["n_invalid_draws"] == res.n_invalid[1]
    # log-normal draws keep the parameter positive: no invalid draw at all
    logged = propagation.sampled(max_real, mean, cov, n_draws=400, seed=2, log_mask=[True, False])
    assert logged.n_invalid[1] == 0


def test_log_normal_draws_keep_the_covariance_to_first_order():
    mean = np.array([[3000.0, 1e-4]])
    cov = np.array([[[90.0 ** 2, 0.3 * 90 * 5e-6], [0.3 * 90 * 5e-6, (5e-6) ** 2]]])
    x = propagation.draw(mean, cov, n_draws=20000, seed=3, log_mask=[True, True])[0]
    assert np.all(x > 0)
    assert np.allclose(np.cov(x.T), cov[0], rtol=0.06)
    assert np.allclose(x.mean(axis=0), mean[0], rtol=0.003)
    # seeded per model: (seed, model index) words give their own, reproducible streams
    a, b = (propagation.draw(mean, cov, 5, seed=(3, k)) for k in (0, 1))
    assert not np.array_equal(a, b) and np.array_equal(a, propagation.draw(mean, cov, 5, seed=(3, 0)))


def test_combination_with_the_band_is_an_interval_sum():
    grid = fuzzy.Grid(1, (0.0, 1.0))
    nominal = np.array([-0.05, -0.02, 0.03])
    band_lo = np.array([[-0.08, -0.03, 0.01], nominal])    # (m, n): alpha = 0, alpha = 1
    band_hi = np.array([[-0.03, -0.01, 0.05], nominal])
    res = propagation.Sampled(sd=np.full(3, 0.01), lo=nominal - 0.015, hi=nominal + 0.025,
                              p_stable=np.zeros(3), n_invalid=np.zeros(3, int), n_draws=200, level=0.95)
    comb = propagation.combine_with_band(band_lo, band_hi, nominal, res)
    # alpha = 0: maxima -0.005, 0.015, 0.075 -> only the first stays stable; minima -0.095, -0.045, -0.005
    assert comb["lower"] == pytest.approx([1 / 3, 1 / 3]) and comb["upper"] == pytest.approx([1.0, 2 / 3])
    s = propagation.summarise(nominal, np.full(3, 0.01), res, grid, band_lo, band_hi)
    assert s["combined_with_band"]["alpha"] == [0.0, 1.0]
    # identification alone: upper quantiles -0.025, 0.005, 0.055; lower -0.065, -0.035, 0.015
    assert s["p_stable"]["lo"] == pytest.approx(1 / 3) and s["p_stable"]["hi"] == pytest.approx(2 / 3)


def test_draws_in_blocks_are_the_draws_of_one_call():
    """The study draws posteriors a block of applications at a time (memory): the numbers
    must not depend on the block size."""
    rng = np.random.default_rng(5)
    mean = rng.uniform(0.5, 2.0, (37, 4))
    A = rng.normal(size=(37, 4, 4)) * 0.1
    cov = A @ A.transpose(0, 2, 1)
    whole = propagation.draw(mean, cov, 13, seed=(3, 1), log_mask=[True, False, True, False])
    for rows in (1, 5, 36, 100):
        blocks = list(propagation.draw_blocks(mean, cov, 13, seed=(3, 1), log_mask=[True, False, True, False],
                                              rows=rows))
        assert [start for start, _ in blocks] == list(range(0, 37, rows))
        assert np.array_equal(np.concatenate([x for _, x in blocks]), whole)
