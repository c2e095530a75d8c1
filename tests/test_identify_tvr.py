"""TV-regularised differentiation: accuracy on analytic signals, equivariance, rate change."""

import numpy as np
import pytest

import modelgen
from modelgen.errors import UserError
from modelgen.identify.tvr import differentiate, smooth


def _rel_rmse(w, ref):
    return np.sqrt(np.mean((w - ref) ** 2)) / np.sqrt(np.mean(ref**2))


def test_abs_with_noise_as_in_chartrands_demo():
    rng = np.random.default_rng(1)
    x = np.linspace(-0.5, 0.5, 101)
    dt = x[1] - x[0]
    f = np.abs(x) + 0.05 * rng.standard_normal(x.size)
    w = differentiate(f, dt, 3e-3)
    err = w - np.sign(x)
    assert np.sqrt(np.mean(err**2)) < 0.2          # measured 0.147 (the kink costs most)
    assert np.sqrt(np.mean(err[np.abs(x) > 0.1] ** 2)) < 0.06   # measured 0.036
    # naive differences of the same data are an order of magnitude worse
    assert np.sqrt(np.mean((np.gradient(f, dt) - np.sign(x)) ** 2)) > 2.0


def test_sine_with_noise():
    rng = np.random.default_rng(1)
    t = np.arange(5000) * 0.01
    f = np.sin(2 * np.pi * 0.2 * t) + 0.05 * rng.standard_normal(t.size)
    w = differentiate(f, 0.01, 3e-3)
    assert _rel_rmse(w, 2 * np.pi * 0.2 * np.cos(2 * np.pi * 0.2 * t)) < 0.045   # measured 0.030


def test_exponential_ramp_with_noise():
    rng = np.random.default_rng(1)
    t = np.arange(1000) * 0.005
    e = np.exp(t / 1.5)
    w = differentiate(e + 0.01 * e.max() * rng.standard_normal(t.size), 0.005, 1e-3)
    assert _rel_rmse(w, e / 1.5) < 0.05     # measured 0.035


def test_linear_signal_is_differentiated_exactly_up_to_the_ends():
    t = np.arange(300) * 0.01
    w = differentiate(3.0 - 2.5 * t, 0.01, 0.1)
    np.testing.assert_allclose(w, -2.5, rtol=1e-9)


@pytest.mark.parametrize("factor", [1e-3, 1e3])
def test_amplitude_scaling_is_exact(factor):
    rng = np.random.default_rng(2)
    t = np.arange(2000) * 0.01
    f = np.sin(t) + 0.3 * t + 0.05 * rng.standard_normal(t.size)
    w = differentiate(f, 0.01, 1e-2)
    ws = differentiate(factor * f, 0.01, 1e-2)
    np.testing.assert_allclose(ws, factor * w, rtol=1e-6, atol=1e-9 * factor * np.abs(w).max())
    u, _ = smooth(factor * f + 7.0, 0.01, 1e-2)
    u0, _ = smooth(f, 0.01, 1e-2)
    np.testing.assert_allclose(u, factor * u0 + 7.0, rtol=1e-6, atol=1e-6 * factor)


def _two_tone(dt, noise, seed):
    t = np.arange(0.0, 20.0, dt)
    f = np.sin(2 * np.pi * 0.2 * t) + 0.3 * np.sin(2 * np.pi * 0.05 * t)
    return f + noise * np.random.default_rng(seed).standard_normal(t.size)


@pytest.mark.parametrize("noise, bound", [(0.0, 2e-3), (0.02, 0.05)])
def test_same_alpha_at_half_and_twice_the_rate(noise, bound):
    # measured: noise-free 8e-5 / 2e-4 (alpha 1e-3) and 4e-4 / 8e-4 (alpha 1e-2);
    # 2 % noise 0.028 / 0.039 (alpha 1e-3), 0.010 / 0.013 (alpha 1e-2)
    for alpha in (1e-3, 1e-2):
        w1 = differentiate(_two_tone(0.01, noise, 5), 0.01, alpha)
        w2 = differentiate(_two_tone(0.005, noise, 6), 0.005, alpha)
        w0 = differentiate(_two_tone(0.02, noise, 7), 0.02, alpha)
        ref = np.sqrt(np.mean(w1**2))
        assert np.sqrt(np.mean((w2[::2] - w1) ** 2)) / ref < bound
        assert np.sqrt(np.mean((w0 - w1[::2]) ** 2)) / ref < bound


def test_converges_by_tolerance_and_decreases_the_functional():
    f = _two_tone(0.01, 0.02, 3)
    _, _, loose = smooth(f, 0.01, 1e-2, tol=1e-2, return_info=True)
    _, _, tight = smooth(f, 0.01, 1e-2, tol=1e-6, max_iter=500, return_info=True)
    assert loose.converged and tight.converged
    assert loose.iterations < tight.iterations < 500
    assert tight.functional <= loose.functional * (1 + 1e-12)


def test_public_entry_point_and_errors():
    assert modelgen.differentiate is differentiate
    u, w = smooth(np.full(50, 0.4), 0.01, 1.0)
    np.testing.assert_allclose(u, 0.4, rtol=1e-15)
    assert np.all(w == 0.0)
    with pytest.raises(UserError):
        differentiate([1.0, np.nan, 2.0, 3.0], 0.01, 1.0)
    with pytest.raises(UserError):
        differentiate(np.ones(10), 0.0, 1.0)
    with pytest.raises(UserError):
        differentiate(np.ones(10), 0.01, -1.0)
