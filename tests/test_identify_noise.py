"""The smoothed sensor noise's exact second moments and the errors-in-variables bias built on
them (modelgen.identify.noise, modelgen.identify.tvr.noise_band), against dense linear
algebra and against the Monte Carlo reference with many draws."""

from __future__ import annotations

import numpy as np
import pytest

from modelgen.identify import equation_error, noise, tvr


def _dense(ab: np.ndarray) -> np.ndarray:
    n = ab.shape[1]
    A = np.diag(ab[0])
    for k in (1, 2):
        A += np.diag(ab[k][: n - k], -k) + np.diag(ab[k][: n - k], k)
    return A


def _smoother(n: int, seed: int, weights=None):
    """A TV smoother's linear response at a signal with corners and ramps (tvr.response)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    f = np.where(t < t[-1] / 2, t, t[-1] - t) + 0.05 * np.sin(9 * t) + 0.01 * rng.standard_normal(n)
    u, _, info = tvr.smooth(f, 0.01, 0.003, return_info=True, weights=weights)
    return tvr.response(u, 0.01, 0.003, info.scale, weights)


def _band_of(M: np.ndarray) -> np.ndarray:
    n = M.shape[0]
    out = np.zeros((3, n))
    out[0] = np.diag(M)
    out[1, :-1] = np.diag(M, 1)
    out[2, :-2] = np.diag(M, 2)
    return out


@pytest.mark.parametrize("python", [False, True])
def test_noise_band_is_the_band_of_the_dense_inverse_times_weights_times_inverse(monkeypatch, python):
    if python:   # no C compiler: the same recursion in Python
        monkeypatch.setattr(tvr, "_noise_band_routine", lambda: None)
    else:
        assert tvr._noise_band_routine() is not None        # the test machine has a C compiler
    rng = np.random.default_rng(3)
    for n, weights in [(3, None), (4, None), (5, rng.uniform(0.2, 2.0, 5)), (300, None),
                       (300, (rng.random(300) > 0.3).astype(float)), (301, rng.uniform(0.0, 3.0, 301))]:
        ab = _smoother(n, n, None if weights is None or n < 10 else (weights > 0).astype(float)) if n >= 10 else \
            tvr._system(rng.uniform(0.1, 2.0, n - 2), n, 5.0, weights)
        inv = np.linalg.inv(_dense(ab))
        W = np.eye(n) if weights is None else np.diag(weights)
        expected = _band_of(inv @ W @ inv)
        got = tvr.noise_band(ab, weights)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10 * np.abs(expected).max())
        assert np.all(got[1, -1:] == 0) and np.all(got[2, -2:] == 0)


def test_noise_band_refuses_a_matrix_that_is_not_positive_definite(monkeypatch):
    ab = tvr._system(np.ones(48), 50, 3.0)
    ab[0, 20] = -1.0
    with pytest.raises(np.linalg.LinAlgError):
        tvr.noise_band(ab)
    monkeypatch.setattr(tvr, "_noise_band_routine", lambda: None)
    with pytest.raises(np.linalg.LinAlgError):
        tvr.noise_band(ab)


def test_smoothed_noise_moments_match_many_noise_draws_within_their_standard_errors():
    """Variance and covariance with the own derivative, per sample, against 40 000 draws of
    non-uniformly weighted white noise (W² and not W enters; the one-sided ends of the
    derivative enter the first and last samples): every sample within 4.5 Monte Carlo
    standard errors, and the z-scores of unit spread."""
    n, sigma, dt, draws = 200, 0.3, 0.01, 40_000
    rng = np.random.default_rng(5)
    weights = rng.uniform(0.3, 1.7, n)
    ab = tvr._system(1.0 / np.sqrt(rng.uniform(0.05, 4.0, n - 2)), n, 40.0, weights)
    var, cov = noise.smoothed_noise_moments(ab, weights, sigma, dt)
    d = tvr.solve_banded(ab, weights[:, None] * (sigma * rng.standard_normal((n, draws))))
    G = tvr.gradient_matrix(n, dt)
    for exact, samples in ((var, d * d), (cov, d * (G @ d))):
        z = (samples.mean(axis=1) - exact) / (samples.std(axis=1) / np.sqrt(draws))
        assert np.max(np.abs(z)) < 4.5
        assert 0.75 < np.std(z) < 1.3
        assert abs(np.mean(z)) < 0.3
    # the ends use the one-sided derivative: a central difference there would be far off
    assert abs(cov[0]) > 0.1 * np.max(np.abs(cov))


@pytest.fixture(scope="module", params=["complete", "dropouts"])
def stop_fit_arguments(request):
    """The arguments of one equation-error fit's bias call (Ostermeyer law, a 20-s stop
    braking of its own data at 100 Hz; ``dropouts``: 120 samples of the coefficient and 40
    of the temperature missing, so the smoothers carry zero weights and the regression
    leaves rows out)."""
    from dataclasses import replace

    from lawdata import law_procedure

    from modelgen import load_model
    from modelgen.identify.fit import fit_application, prepare

    model = load_model("hoffmann_ostermeyer")
    apps, _ = law_procedure("hoffmann_ostermeyer", "stop", n_apps=1, seed=2, duration=20.0, speeds=(3.0, 8.0),
                            nominal={"gamma": model.law.defaults["gamma"] / 4.0})
    app = apps[0]
    if request.param == "dropouts":
        mu, temperature = app.mu.copy(), app.temperature.copy()
        mu[500:620] = np.nan
        temperature[1300:1340] = np.nan
        app = replace(app, mu=mu, temperature=temperature)
    captured = {}
    original = equation_error.regressor_noise_bias

    def spy(*args, **kwargs):
        captured["args"], captured["kwargs"] = args, kwargs
        return original(*args, **kwargs)

    equation_error.regressor_noise_bias = spy
    try:
        fit = fit_application(app, prepare(model.law))
    finally:
        equation_error.regressor_noise_bias = original
    assert fit.diagnostics["n_samples"] == 2000
    args = captured["args"]
    smoothers, rows = args[4], args[3]
    if request.param == "dropouts":
        assert not rows.all() and smoothers["mu"][1] is not None and smoothers["T_p"][1] is not None
    kwargs = {k: v for k, v in captured["kwargs"].items() if k != "jacobian"}   # the bias alone
    return args, kwargs


def test_exact_errors_in_variables_bias_is_the_limit_of_the_monte_carlo_reference(stop_fit_arguments):
    """The exact bias against 12 independent 200-draw Monte Carlo estimates: within 4
    standard errors of their mean in every coefficient, and the 4-draw estimate (the
    previous default) scatters around it by more than the exact one deviates from the mean."""
    args, kwargs = stop_fit_arguments
    exact = np.concatenate(noise.regressor_noise_bias(*args, **kwargs))
    runs = np.array([np.concatenate(noise.regressor_noise_bias_sampled(*args, draws=200, seed=s, **kwargs))
                     for s in range(12)])
    mean, se = runs.mean(axis=0), runs.std(axis=0, ddof=1) / np.sqrt(len(runs))
    assert np.all(np.abs(exact - mean) < 4 * se)
    assert np.all(np.abs(exact) > 3 * se)                       # the test resolves every coefficient
    four = np.array([np.concatenate(noise.regressor_noise_bias_sampled(*args, draws=4, seed=s, **kwargs))
                     for s in range(12)])
    assert np.median(np.abs(four - exact) / np.abs(exact)) > 3 * np.median(np.abs(mean - exact) / np.abs(exact))


def test_exact_bias_is_reproducible_and_does_not_depend_on_a_seed(stop_fit_arguments):
    args, kwargs = stop_fit_arguments
    a = noise.regressor_noise_bias(*args, **kwargs)
    b = noise.regressor_noise_bias(*args, **{**kwargs, "slopes": None})
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=0)


@pytest.mark.parametrize("n", [4, 5, 7, 1000])
def test_gradient_transpose_is_the_sparse_product_to_the_last_bit(n):
    rng = np.random.default_rng(n)
    for dt in (0.01, 1.0 / 300.0, 0.7):
        X = rng.standard_normal((n, 3)) * 10.0 ** rng.uniform(-4, 4, (n, 1))
        np.testing.assert_array_equal(noise.gradient_transpose(X, dt), tvr.gradient_matrix(n, dt).T @ X)


def test_the_fits_library_matrices_passed_in_give_the_same_bias(stop_fit_arguments):
    """The fit hands the errors-in-variables bias the library matrices it evaluated for its
    regressions (once per fit instead of once per step): the same numbers as evaluated here."""
    args, kwargs = stop_fit_arguments
    assert kwargs.get("thetas") is not None
    lib, values = args[0], args[1]
    assert all(t.tobytes() == lib.evaluate(values, j).tobytes() for j, t in enumerate(kwargs["thetas"]))
    given = noise.regressor_noise_bias(*args, **kwargs)
    fresh = noise.regressor_noise_bias(*args, **{k: v for k, v in kwargs.items() if k != "thetas"})
    assert all(a.tobytes() == b.tobytes() for a, b in zip(given, fresh))


def test_compiled_score_block_is_the_numpy_expressions_bytes():
    """``noise.add_score_block`` (one compiled pass, ``mg_score_block``) adds to the block what
    the NumPy expressions it replaced add, byte for byte: with and without the rows' mask, on
    a block already holding the derivative part, at any offset, with NaN and signed zeros."""
    rng = np.random.default_rng(21)
    assert noise._score_kernel() is not None            # the test machine has a C compiler
    for n, k, K, off in ((3089, 3, 6, 0), (3089, 3, 6, 3), (17, 1, 4, 2), (500, 4, 4, 0)):
        dTheta = rng.normal(size=(n, k)) * 10.0 ** rng.uniform(-8, 8, size=k)
        dTheta[:, 0] = 0.0 if k > 1 else dTheta[:, 0]   # a column without the variable
        theta = rng.normal(size=(n, k)) * 10.0 ** rng.uniform(-3, 3, size=k)
        resid, xi = rng.normal(size=n), rng.normal(size=k)
        resid[5] = -0.0
        theta[7, -1] = np.nan
        rows = rng.uniform(size=n) > 0.1
        for R in (None, rows.astype(np.float64)):
            B0 = np.zeros((n, K))
            B0[:, off:off + k] = rng.normal(size=(n, k))   # the derivative part of the own state
            got, expected = B0.copy(), B0.copy()
            noise.add_score_block(got, off, dTheta, resid, dTheta @ xi, theta, R)
            noise.add_score_block_reference(expected, off, dTheta, resid, dTheta @ xi, theta, R)
            assert got.tobytes() == expected.tobytes(), (n, k, off, R is None)


def test_meat_with_the_compiled_score_blocks_is_the_numpy_meat(stop_fit_arguments, monkeypatch):
    """The scores' covariance of a stop's fit (with and without dropouts, so with the rows'
    mask) is the same to the bit with the compiled score blocks as with the NumPy ones."""
    from modelgen.identify import equation_error

    args, kwargs = stop_fit_arguments
    lib, values, coefs, rows, smoothers, noise_levels, dt = args[:7]
    derivs = {s: np.gradient(values[s], dt) for s in lib.states}     # any derivative: the meat's arithmetic is compared
    meat = equation_error.equation_error_meat(lib, values, coefs, derivs, rows, smoothers, noise_levels, dt,
                                              thetas=kwargs.get("thetas"))
    monkeypatch.setattr(noise, "_score_kernel", lambda: None)
    reference = equation_error.equation_error_meat(lib, values, coefs, derivs, rows, smoothers, noise_levels, dt)
    assert np.all(np.isfinite(meat)) and np.any(meat != 0)
    assert meat.tobytes() == reference.tobytes()
