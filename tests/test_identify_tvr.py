"""TV-regularised differentiation: accuracy on analytic signals, equivariance, rate change."""

import numpy as np
import pytest

import modelgen
from modelgen.errors import UserError
from modelgen.identify.tvr import _gradient, _system, differentiate, smooth, smooth_on_stamps, smooth_quadratic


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


def rounding_tolerance_of_derivative(g, dt, alpha, eps_rel=1e-2):
    """Relative rounding error to expect in the TVR derivative of the normalised signal
    ``g`` when the exact minimiser is ``g`` itself (a linear signal: D2 g = 0).

    The solve factors A = I + alpha/dt^4 D2^T Q D2 (Q = alpha/eps_rel at D2 u = 0) by banded
    Cholesky, backward stable with |dA| <= eps |L||L^T| per entry (Higham, Accuracy and
    Stability, thm 10.4); the rounding of g contributes eps |g|. Both propagate to the
    derivative through G = D A^-1 (D: the gradient of tvr). A worst-case sum of |G| is
    ~1e-6 here: A is ill-conditioned (cond ~1.6e9) only in directions G damps, and rounding
    errors do not all align. So they are summed as independent errors (root sum of squares;
    the probabilistic rounding analysis of Higham & Mary, SIAM J. Sci. Comput. 41, 2019),
    with a safety factor of 3.
    """
    n = g.size
    ab = _system(np.full(n - 2, alpha / eps_rel), n, alpha / dt**4)
    A = np.diag(ab[0]) + sum(np.diag(ab[k, :n - k], -k) + np.diag(ab[k, :n - k], k) for k in (1, 2))
    G = np.array([_gradient(e, dt) for e in np.eye(n)]).T @ np.linalg.inv(A)
    L = np.linalg.cholesky(A)
    per_entry = np.abs(L) @ (np.abs(L.T) @ np.abs(g)) + np.abs(g)
    rms = np.sqrt((G**2) @ per_entry**2) * np.finfo(float).eps
    return 3.0 * rms.max() / np.abs(_gradient(g, dt)).max()


def test_linear_signal_is_differentiated_exactly_up_to_the_ends():
    dt, alpha = 0.01, 0.1
    f = 3.0 - 2.5 * np.arange(300) * dt
    w = differentiate(f, dt, alpha)
    rtol = rounding_tolerance_of_derivative((f - f.mean()) / f.std(), dt, alpha)
    assert 1e-9 < rtol < 1e-6     # rounding level, far below any smoothing bias at the ends
    np.testing.assert_allclose(w, -2.5, rtol=rtol)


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


# --- fidelity weights: missing samples ------------------------------------------------

def _ramp_signal(n=2000, dt=0.01, seed=4):
    t = np.arange(n) * dt
    clean = 0.4 + 0.03 * np.exp(-t / 3.0) + 0.01 * np.sin(2 * np.pi * 0.1 * t)
    return t, clean, clean + 0.0025 * np.random.default_rng(seed).standard_normal(n)


def test_all_weights_one_is_the_unweighted_problem_exactly():
    _, _, f = _ramp_signal()
    u0, w0, i0 = smooth(f, 0.01, 3e-3, return_info=True)
    u1, w1, i1 = smooth(f, 0.01, 3e-3, return_info=True, weights=np.ones_like(f))
    assert np.array_equal(u0, u1) and np.array_equal(w0, w1) and i0 == i1
    assert np.array_equal(smooth_quadratic(f, 0.01, 0.1), smooth_quadratic(f, 0.01, 0.1, weights=np.ones_like(f)))


def test_zero_weight_samples_are_interpolated_not_fitted():
    """A 20-sample dropout (NaN) is bridged by the regulariser: the result matches the
    full-data fit to the noise level and ignores whatever value the hole holds."""
    t, clean, f = _ramp_signal()
    weights = np.ones_like(f)
    weights[800:820] = 0.0
    holes = f.copy()
    holes[800:820] = np.nan
    u_full, w_full = smooth(f, 0.01, 3e-3)
    u_gap, w_gap = smooth(holes, 0.01, 3e-3, weights=weights)
    garbage = f.copy()
    garbage[800:820] = 1e6       # any value where the weight is zero: same answer
    u_garbage, _ = smooth(garbage, 0.01, 3e-3, weights=weights)
    np.testing.assert_array_equal(u_gap, u_garbage)
    assert np.all(np.isfinite(u_gap)) and np.all(np.isfinite(w_gap))
    # inside the hole: as close to the truth as the full fit is (measured 9e-4 vs 9e-4)
    assert np.abs(u_gap - clean).max() < 1.2 * np.abs(u_full - clean).max() + 1e-4
    assert np.abs(u_gap - u_full)[780:840].max() < 5e-4
    rms = np.sqrt(np.mean(w_full ** 2))
    assert np.sqrt(np.mean((w_gap - w_full) ** 2)) < 0.05 * rms
    # weights do pull: fitting only the first half leaves the second half to the regulariser
    half = np.where(np.arange(f.size) < 1000, 1.0, 0.0)
    u_half, _ = smooth(f, 0.01, 3e-3, weights=half)
    assert np.abs(u_half[:900] - u_full[:900]).max() < 2e-3
    d2 = np.diff(u_half[1100:], 2)
    assert np.abs(d2).max() < 1e-6 * np.abs(u_half).max()   # a straight continuation: no invented structure


@pytest.mark.parametrize("factor, offset", [(1e-3, 0.0), (1e3, 0.0), (1.0, 7.0), (-2.0, -3.0)])
def test_weighted_smoothing_is_equivariant(factor, offset):
    _, _, f = _ramp_signal(seed=6)
    weights = np.ones_like(f)
    weights[[5, 6, 7, 500, 1200, 1201, 1999]] = 0.0
    weights[300:330] = 0.5
    u, w = smooth(f, 0.01, 3e-3, weights=weights)
    us, ws = smooth(factor * f + offset, 0.01, 3e-3, weights=weights)
    np.testing.assert_allclose(us, factor * u + offset, rtol=1e-6, atol=1e-9 * abs(factor) + 1e-9 * abs(offset))
    np.testing.assert_allclose(ws, factor * w, rtol=1e-6, atol=1e-9 * abs(factor) * np.abs(w).max())
    q = smooth_quadratic(f, 0.01, 0.1, weights=weights)
    qs = smooth_quadratic(factor * f + offset, 0.01, 0.1, weights=weights)
    np.testing.assert_allclose(qs, factor * q + offset, rtol=1e-9, atol=1e-9 * (abs(factor) + abs(offset)))


def test_weighted_functional_decreases_and_rate_independence_holds():
    _, _, f = _ramp_signal(n=4000, dt=0.005, seed=8)
    weights = np.ones_like(f)
    weights[1000:1040] = 0.0
    _, _, loose = smooth(f, 0.005, 1e-2, tol=1e-2, return_info=True, weights=weights)
    _, _, tight = smooth(f, 0.005, 1e-2, tol=1e-6, max_iter=500, return_info=True, weights=weights)
    assert tight.converged and tight.functional <= loose.functional * (1 + 1e-12)
    # the same record at half the rate with the same hole in seconds gives the same derivative
    w_fine = smooth(f, 0.005, 1e-2, weights=weights)[1]
    w_coarse = smooth(f[::2], 0.01, 1e-2, weights=weights[::2])[1]
    ref = np.sqrt(np.mean(w_fine ** 2))
    assert np.sqrt(np.mean((w_fine[::2] - w_coarse) ** 2)) / ref < 0.1


def test_weight_errors():
    f = np.linspace(0.0, 1.0, 50)
    with pytest.raises(UserError, match="shape"):
        smooth(f, 0.01, 1.0, weights=np.ones(49))
    with pytest.raises(UserError, match=">= 0"):
        smooth(f, 0.01, 1.0, weights=-np.ones(50))
    with pytest.raises(UserError, match="at least 3 samples with a positive weight"):
        smooth(f, 0.01, 1.0, weights=np.r_[1.0, 1.0, np.zeros(48)])
    holes = f.copy()
    holes[10] = np.nan
    with pytest.raises(UserError, match="where the weight is positive"):
        smooth(holes, 0.01, 1.0, weights=np.ones(50))


def test_on_stamps_equals_the_uniform_solver_on_a_uniform_grid():
    """On a uniform grid the non-uniform discretisation is the uniform one but for the
    trapezoid half weights at the two end nodes: equal away from the ends."""
    rng = np.random.default_rng(3)
    t = np.arange(2000) * 0.01
    f = np.sin(t) + 0.01 * rng.standard_normal(t.size)
    w_uniform = smooth(f, 0.01, 1e-3, tol=1e-8, max_iter=500)[1]
    w_stamps = smooth_on_stamps(f, t, 1e-3, tol=1e-8, max_iter=500)[1]
    assert np.max(np.abs(w_uniform - w_stamps)[100:-100]) < 1e-3 * np.max(np.abs(w_uniform))


def test_on_stamps_recovers_velocity_steps_across_jitter_and_a_rate_switch():
    """Displacement of a speed stepping 1 -> 10 -> 3 (units/s), sampled at 10 Hz then 100 Hz
    with jitter: the TVR derivative on the stamps gives each speed level to 1 %; a uniform
    solver fed the same samples (as if equally spaced) does not."""
    rng = np.random.default_rng(4)
    t = np.sort(np.concatenate([np.arange(0, 30, 0.1), np.arange(30, 60, 0.01)])
                + rng.uniform(-0.003, 0.003, 3300))
    speed = np.where(t < 20, 1.0, np.where(t < 45, 10.0, 3.0))
    x = np.concatenate([[0.0], np.cumsum(np.diff(t) * speed[1:])])
    x = x + 0.002 * rng.standard_normal(t.size)
    w = smooth_on_stamps(x, t, 1e-3)[1]
    for lo, hi, level in ((3, 17, 1.0), (23, 28, 10.0), (33, 43, 10.0), (48, 58, 3.0)):
        inside = (t > lo) & (t < hi)
        assert np.median(w[inside]) == pytest.approx(level, rel=0.01)
    naive = smooth(x, float(np.median(np.diff(t))), 1e-3)[1]
    assert abs(np.median(naive[(t > 3) & (t < 17)]) - 1.0) > 0.5


def test_on_stamps_refuses_time_that_does_not_increase():
    with pytest.raises(UserError, match="time stamps must increase strictly"):
        smooth_on_stamps(np.arange(5.0), np.array([0.0, 1.0, 1.0, 2.0, 3.0]), 1.0)


def test_compiled_pentadiagonal_solve_matches_lapack_and_refuses_what_lapack_refuses(monkeypatch):
    from numpy.linalg import LinAlgError
    from scipy.linalg import solveh_banded

    from modelgen.identify import tvr

    rng = np.random.default_rng(11)
    n = 2000
    ab = tvr._system(rng.uniform(0.1, 2.0, n - 2), n, 50.0, rng.uniform(0.0, 1.0, n))
    for b in (rng.normal(size=n), rng.normal(size=(n, 7))):
        x = tvr.solve_banded(ab, b)
        expected = solveh_banded(ab, b, lower=True)
        assert x.shape == expected.shape
        np.testing.assert_allclose(x, expected, rtol=1e-10, atol=1e-12 * np.abs(expected).max())
    assert tvr._pentadiagonal() is not None        # the test machine has a C compiler
    bad = ab.copy()
    bad[0, 17] = -1.0
    with pytest.raises(LinAlgError, match="18th leading minor"):
        tvr.solve_banded(bad, np.ones(n))
    monkeypatch.setattr(tvr, "_pentadiagonal", lambda: None)   # no compiler: LAPACK itself
    b = rng.normal(size=n)
    np.testing.assert_array_equal(tvr.solve_banded(ab, b), solveh_banded(ab, b, lower=True, check_finite=False))
