"""Block bootstraps and the Politis-White block length on series with known dependence."""

import numpy as np
import pytest
from scipy.signal import lfilter

from modelgen.uq import bootstrap


def _ar1(rng, phi, n, count, burn=300):
    """``count`` AR(1) series (count, n) with coefficient ``phi`` and unit innovations."""
    e = rng.standard_normal((count, n + burn))
    return lfilter([1.0], [1.0, -phi], e, axis=1)[:, burn:]


def _theory(phi, n, kind):
    """Politis-White optimum for AR(1): G / g(0) = 2 phi / (1 - phi^2)."""
    ratio = (2 * phi / (1 - phi * phi)) ** 2
    d = 4.0 / 3.0 if kind == "moving_block" else 2.0
    return (2 * ratio / d) ** (1 / 3) * n ** (1 / 3)


def test_uncorrelated_series_gets_block_length_about_one():
    x = np.random.default_rng(0).standard_normal((20, 1000))
    mb = np.array([bootstrap.optimal_block_length(r).moving_block for r in x])
    sb = np.array([bootstrap.optimal_block_length(r).stationary for r in x])
    assert np.median(mb) < 1.7 and np.median(sb) < 1.5
    assert np.all(mb >= 1.0) and np.mean(np.round(mb) <= 2) >= 0.8
    assert bootstrap.block_length_for("moving-block", list(x[:3])) <= 3


@pytest.mark.parametrize("phi", [0.5, 0.7])
def test_ar1_block_length_matches_the_theoretical_optimum(phi):
    n = 4000
    x = _ar1(np.random.default_rng(int(10 * phi)), phi, n, 15)
    lengths = [bootstrap.optimal_block_length(r) for r in x]
    for kind in ("moving_block", "stationary"):
        med = np.median([getattr(b, kind) for b in lengths])
        # the estimator is consistent with a known small downward bias at finite n (~10 %)
        assert med == pytest.approx(_theory(phi, n, kind), rel=0.2)
    # moving block / stationary = (3/2)^(1/3) exactly, for every series
    b = lengths[0]
    assert b.moving_block / b.stationary == pytest.approx(1.5 ** (1 / 3), rel=1e-12)


def test_constant_and_short_series_fall_back_to_one():
    assert bootstrap.optimal_block_length(np.ones(200)).moving_block == 1.0
    assert bootstrap.optimal_block_length([0.1, 0.3, 0.2]).stationary == 1.0
    # a random walk (no finite optimum): the bandwidth runs to its limit sqrt(n) + K_n and
    # the length is long but within the cap min(3 sqrt(n), n / 3)
    walk = np.cumsum(np.random.default_rng(8).standard_normal(400))
    b = bootstrap.optimal_block_length(walk)
    assert b.bandwidth == 25 and b.cap == 60.0 and 20.0 < b.moving_block <= 60.0


def test_lag1_autocorrelation_of_ar1():
    x = _ar1(np.random.default_rng(3), 0.6, 20000, 1)[0]
    assert bootstrap.lag1_autocorrelation(x) == pytest.approx(0.6, abs=0.02)
    assert np.isnan(bootstrap.lag1_autocorrelation([1.0, np.nan]))


def test_moving_block_indices_are_runs_of_consecutive_applications():
    rng = np.random.default_rng(5)
    idx = bootstrap.resample_indices(rng, 103, 50, "moving-block", 7)
    assert idx.shape == (50, 103)
    blocks = idx[:, : 14 * 7].reshape(50, 14, 7)
    assert np.all(np.diff(blocks, axis=2) == 1)
    assert idx.min() >= 0 and idx.max() <= 102


def test_stationary_blocks_have_geometric_lengths_and_wrap():
    rng = np.random.default_rng(6)
    n, b = 200, 8.0
    idx = bootstrap.resample_indices(rng, n, 400, "stationary", b)
    step = (np.diff(idx, axis=1) % n) == 1
    runs = idx.size / (idx.shape[0] + np.sum(~step))   # mean block length (breaks + 1 per row)
    assert runs == pytest.approx(b, rel=0.1)
    assert np.any(np.diff(idx, axis=1) == -(n - 1))       # wrapped from the last to the first


def test_iid_method_reproduces_the_former_resampling():
    rng = np.random.default_rng(np.random.SeedSequence([4, 0xB007]))
    expected = rng.integers(0, 77, size=(30, 77))
    got = bootstrap.resample_indices(np.random.default_rng(np.random.SeedSequence([4, 0xB007])), 77, 30, "iid")
    assert np.array_equal(got, expected)
    from modelgen.errors import UserError

    with pytest.raises(UserError, match="unknown bootstrap method 'jackknife'"):
        bootstrap.resample_indices(rng, 10, 2, "jackknife")
    with pytest.raises(UserError, match="unknown bootstrap method"):
        bootstrap.bootstrap_p_stable({"nominal": np.zeros(5)}, method="blocks")


def test_block_bootstrap_standard_error_is_calibrated_on_a_correlated_sequence():
    """Thresholded AR(1) (lag-1 0.6): the spread of P over independent sequences against
    the mean reported standard error. iid understates it by ~1.7x; the block bootstrap
    with the data-driven length is within 25 %."""
    phi, n, reps = 0.6, 400, 100
    x = _ar1(np.random.default_rng(11), phi, n, reps) - 0.3
    p = (x < 0).mean(axis=1)
    spread = p.std(ddof=1)
    se = {m: np.mean([bootstrap.bootstrap_p_stable({"nominal": r}, n_boot=300, seed=k, method=m)["nominal"]["std"]
                      for k, r in enumerate(x)]) for m in ("iid", "moving-block")}
    assert spread / se["iid"] > 1.4
    assert 0.8 < spread / se["moving-block"] < 1.25


def test_summary_meta_names_method_block_length_and_autocorrelation():
    x = _ar1(np.random.default_rng(2), 0.7, 460, 1)[0] + 0.5
    curves = {"nominal": x, "min": x - 0.5, "max": x + 0.5}
    out = bootstrap.bootstrap_p_stable(curves, n_boot=200, seed=1)
    meta = out["_meta"]
    assert meta["method"] == "moving-block" and meta["block_length"] >= 5
    assert meta["block_length"] == round(meta["block_length"])
    assert meta["lag1_autocorrelation"]["nominal"] == pytest.approx(0.7, abs=0.1)
    assert 0.2 < meta["lag1_autocorrelation_indicator"]["nominal"] < meta["lag1_autocorrelation"]["nominal"]
    # the same index sets serve every curve: a curve with smaller max Re everywhere has the
    # larger P(stable) in every resample, hence in every percentile
    assert out["min"]["lo"] >= out["nominal"]["lo"] >= out["max"]["lo"]
    assert out["min"]["hi"] >= out["nominal"]["hi"] >= out["max"]["hi"]
    again = bootstrap.bootstrap_p_stable(curves, n_boot=200, seed=1)
    assert again == out
    iid = bootstrap.bootstrap_p_stable(curves, n_boot=200, seed=1, method="iid")
    assert iid["_meta"]["block_length"] == 1.0 and iid["nominal"]["std"] < out["nominal"]["std"]
