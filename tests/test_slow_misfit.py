"""The procedure's slow misfit in the least-squares standard errors (modelgen.identify.slow_misfit).

Checked against an independent numpy computation written from docs/identification.md
(*Standard errors*, *The slow misfit, estimated from the procedure*): a linear procedure whose
applications share a slow error of known variance, its moment estimate and the widened
covariances; and on a generated Ostermeyer procedure with the model-error process, that the
fit driver reports the widened covariance (the estimator's own covariance before).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from modelgen.identify import covariance, slow_misfit
from modelgen.identify.base import ApplicationFit


@dataclass
class _Transform:
    names: tuple

    def jacobian_factor(self, theta):
        return np.ones(len(self.names))


@dataclass
class _Solution:
    J: np.ndarray
    r: np.ndarray
    theta: np.ndarray


@dataclass
class _Law:
    params: tuple
    outputs: dict = field(default_factory=dict)


@dataclass
class _Options:
    rcond: float = 1e-9


class _Fit:
    """An algebraic least-squares fit's layout (one output, every sample a row)."""

    def __init__(self, J, r, names):
        self.W_ = np.ones((1, J.shape[0]))
        self.grid_ = None
        self.solution_ = _Solution(J, r, np.zeros(J.shape[1]))
        self.law = _Law(tuple(names))
        self.transform_ = _Transform(tuple(names))
        self.options = _Options()
        self.covariance_ = np.linalg.inv(J.T @ J)


def _legendre(n, degree):
    x = np.linspace(-1.0, 1.0, n)
    return np.stack([np.polynomial.legendre.legval(x, np.eye(degree + 1)[q]) for q in range(1, degree + 1)], axis=1)


def _procedure(seed, n_apps=12, m=400, v=0.0, sigma=1.0, degree=slow_misfit.DEGREE):
    """Linear applications r = (I − Π)(B c + e): a level and a short transient as the
    unknowns, a slow error of variance ``v`` per Legendre degree, white noise ``sigma``."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, m)
    B = _legendre(m, degree)
    fits, truth = [], []
    for _ in range(n_apps):
        t0 = rng.uniform(0.2, 0.8)
        J = np.stack([np.ones(m), np.exp(-((t - t0) / 0.05) ** 2), t * np.exp(-t / rng.uniform(0.2, 0.6))], axis=1)
        y = B @ (np.sqrt(v) * rng.standard_normal(degree)) + sigma * rng.standard_normal(m)
        beta = np.linalg.lstsq(J, y, rcond=None)[0]
        fits.append(_Fit(J, y - J @ beta, ("level", "peak", "rise")))
        truth.append(beta)
    return fits, B


def _quadrature_shape(degree=slow_misfit.DEGREE):
    """The stationary model's coefficient covariance, independently: Gauss–Legendre quadrature
    of ``c_q = (2q + 1)/2 ∫ g P_q ds`` for ``g`` the cosine and sine of the 8 log-spaced
    frequencies of 0.25 … 8 cycles per application, each of variance 1/8."""
    x, w = np.polynomial.legendre.leggauss(200)
    P = np.stack([np.polynomial.legendre.legval(x, np.eye(degree + 1)[q]) for q in range(1, degree + 1)], axis=1)
    S = np.zeros((degree, degree))
    for f in np.geomspace(0.25, 8.0, 8):
        for g in (np.cos(np.pi * f * x), np.sin(np.pi * f * x)):
            c = (2 * np.arange(1, degree + 1) + 1) / 2 * (P.T @ (w * g))
            S += np.outer(c, c) / 8
    return S


def _independent(fits, B, significance=slow_misfit.SIGNIFICANCE, S=None):
    """The estimate by the documented formulas, in plain numpy: per application ``u = Bᵀr``,
    ``G = Bᵀ(I − Π)B`` (Π = J(JᵀJ)⁻¹Jᵀ), the noise's level from the MAD of the first
    differences with its AR(1) correction (their lag-1 correlation uncentred: mean about 0);
    ``v`` the least squares of Σ(uuᵀ − σ²G) on ΣGSG over the entries; ``S`` None (the white
    model, S = I): less ``significance`` null standard errors (Gaussian u, Σ 2 tr(xCxC)),
    floored at 0; else kept where above as many, 0 otherwise;
    each covariance plus ``v D S Dᵀ``, D = (JᵀJ)⁻¹JᵀB."""
    white = S is None
    S = np.eye(B.shape[1]) if white else S
    x, y, parts = 0.0, 0.0, []
    for f in fits:
        J, r = f.solution_.J, f.solution_.r
        Pi = J @ np.linalg.solve(J.T @ J, J.T)
        G = B.T @ (np.eye(J.shape[0]) - Pi) @ B
        u = B.T @ r
        d = np.diff(r)
        var_d = (1.4826 * np.median(np.abs(d - np.median(d)))) ** 2
        corr = d[:-1] @ d[1:] / np.sqrt((d[:-1] @ d[:-1]) * (d[1:] @ d[1:]))      # differences: mean 0
        rho = np.clip(1.0 + 2.0 * corr, -0.5, 0.9)
        s2 = var_d / (2 * (1 - rho)) * (1 + rho) / (1 - rho)
        x = x + G @ S @ G
        y = y + np.outer(u, u) - s2 * G
        parts.append((s2 * G, np.linalg.solve(J.T @ J, J.T @ B)))
    null = sum(2.0 * np.trace(x @ C @ x @ C) for C, _ in parts)
    v, se = np.sum(x * y) / np.sum(x * x), np.sqrt(null) / np.sum(x * x)
    v = max(v - significance * se, 0.0) if white else (v if v > significance * se else 0.0)
    return v, [f.covariance_ + v * D @ S @ D.T for f, (_, D) in zip(fits, parts)]


def _records(fits):
    out = []
    for i, f in enumerate(fits):
        names = f.law.params
        params = dict(zip(names, np.ones(len(names))))
        rec = ApplicationFit(i + 1, "linear", "ok", "", params, {slow_misfit.KEY: slow_misfit.statistics(f)},
                             covariance=f.covariance_.copy(), strategy="algebraic",
                             intervals={n: (0.0, 2.0) for n in names})
        out.append(rec)
    return out


def test_sensitivity_is_the_known_meat_sandwich():
    rng = np.random.default_rng(3)
    J = rng.standard_normal((200, 4)) * [1.0, 10.0, 0.1, 3.0]
    B = _legendre(200, 5)
    V = np.diag(rng.uniform(0.1, 2.0, 5))
    D, G = covariance.sensitivity(J, B)
    known = covariance.sandwich(J, np.zeros(200), meat=J.T @ B @ V @ B.T @ J)[0]
    np.testing.assert_allclose(D @ V @ D.T, known, rtol=1e-10, atol=1e-14)
    Pi = J @ np.linalg.solve(J.T @ J, J.T)
    np.testing.assert_allclose(G, B.T @ (np.eye(200) - Pi) @ B, rtol=1e-9, atol=1e-9)


def test_procedure_estimate_matches_independent_numpy():
    # the fits' model (apply): the stationary spectrum, against the formulas with the
    # quadrature's S (the code's S is a least squares on a grid: within 0.4 % of it)
    fits, B = _procedure(11, v=0.02)
    S = _quadrature_shape()
    v_ind, covs = _independent(fits, B, S=S)
    assert v_ind > 0.005                     # the slow error is there and seen
    records = _records(fits)
    variances = slow_misfit.apply(records)
    np.testing.assert_allclose(variances["coefficient"], v_ind * S, rtol=0, atol=0.01 * v_ind * S.max())
    for rec, cov in zip(records, covs):
        np.testing.assert_allclose(rec.covariance, cov, rtol=0.01)
        assert slow_misfit.KEY not in rec.diagnostics
        se = np.sqrt(rec.covariance[1, 1])
        assert rec.intervals["peak"] == pytest.approx((1.0 - 1.959964 * se, 1.0 + 1.959964 * se), rel=1e-9)
    # the level's standard error is the noise's (a constant is no slow error); the slope-like
    # unknown's grows by a factor the noise alone would not give
    grown = [np.sqrt(r.covariance[2, 2] / f.covariance_[2, 2]) for r, f in zip(records, fits)]
    assert np.median(grown) > 1.5
    # the white model (the fits' before): one variance for every degree, shrunk
    v_white, covs_white = _independent(fits, B)
    stats = [slow_misfit.statistics(f) for f in fits]
    white = slow_misfit.pool(stats, spectrum="white")["coefficient"]
    np.testing.assert_allclose(white, v_white, rtol=1e-8)
    for f, st, cov in zip(fits, stats, covs_white):
        added = slow_misfit.added_covariance(st, {"coefficient": white}, list(f.law.params))
        np.testing.assert_allclose(f.covariance_ + added, cov, rtol=1e-8)


def test_no_slow_error_leaves_standard_errors():
    """White noise alone: the estimate is within its null standard errors and taken as 0."""
    grown = []
    for seed in range(6):
        fits, B = _procedure(100 + seed, v=0.0)
        records = _records(fits)
        slow_misfit.apply(records)
        grown += [np.sqrt(np.diag(r.covariance) / np.diag(f.covariance_)) for r, f in zip(records, fits)]
    assert np.median(grown) == pytest.approx(1.0, abs=1e-12)
    assert np.max(grown) < 1.1


@pytest.mark.slow
def test_fit_driver_widens_output_error_under_model_error():
    """On a generated Ostermeyer procedure with the model-error process, output error's
    standard errors from the fit driver are its own covariance plus the procedure's estimate
    (and, with ``slow_misfit`` off, its own: the covariance before)."""
    from modelgen import load_model
    from modelgen.identify import calibration
    from modelgen.identify.fit import fit_procedure, prepare
    from modelgen.paths import models_dir

    params = {"alpha": (1.0e-4, 0.15), "beta": (3000.0, 0.06), "gamma": (10.7, 0.04), "delta": (0.08, 0.10),
              "epsilon": (0.04, 0.08), "T0": (110.0, 0.04)}
    g = calibration.Generator("default", str(models_dir() / "ostermeyer.toml"), "ak_master", params, {}, True, 8)
    apps = calibration.applications(g.generate(1000))
    law = prepare(load_model("hoffmann_ostermeyer").law)
    options = {"strategy": "output-error"}
    on = fit_procedure(apps, law, options=options)
    off = fit_procedure(apps, law, options={**options, "slow_misfit": False})
    ok = [(a, b) for a, b in zip(on, off) if a.status == "ok"]
    assert len(ok) >= 6
    ratio = np.array([np.sqrt(np.diag(a.covariance) / np.diag(b.covariance)) for a, b in ok])
    assert np.all(ratio >= 1.0 - 1e-12)
    assert np.median(ratio[:, law.params.index("alpha")]) > 1.5
    for a, b in ok:
        assert slow_misfit.KEY not in a.diagnostics and slow_misfit.KEY not in b.diagnostics
        j = law.params.index("beta")
        se = np.sqrt(a.covariance[j, j])
        assert a.intervals["beta"] == pytest.approx((a.params["beta"] - 1.959964 * se,
                                                     a.params["beta"] + 1.959964 * se), rel=1e-9)


# --------------------------------------------------------------------------- the ramp's own variance
# (the candidate of docs/identification.md, *The ramp's own variance*: slow_misfit.pool(..., ramp=True))


def _ramp_procedure(seed, n_apps, tau2, sigma=1.0, m=300):
    """Linear applications of one design whose unknowns absorb most of a ramp (a level, a
    saturating rise and a peak: the rise is nearly a ramp), each with a ramp ``c P_1`` of
    variance ``tau2`` and white noise ``sigma``: the fits, their estimates, the ramp's column
    and the design."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, m)
    J = np.stack([np.ones(m), 1.0 - np.exp(-t / 0.7), np.exp(-((t - 0.4) / 0.05) ** 2)], axis=1)
    B1 = _legendre(m, 1)[:, 0]
    fits, estimates = [], []
    for _ in range(n_apps):
        y = B1 * np.sqrt(tau2) * rng.standard_normal() + sigma * rng.standard_normal(m)
        beta = np.linalg.lstsq(J, y, rcond=None)[0]
        fits.append(_Fit(J, y - J @ beta, ("level", "rise", "peak")))
        fits[-1].covariance_ = sigma ** 2 * np.linalg.inv(J.T @ J)
        estimates.append(beta)
    return fits, np.array(estimates), B1, J


def _ramp_inputs(stats):
    """``u_1``, ``G_11``, the noise levels and ``‖B_1‖²`` of one output's statistics."""
    return (np.array([s["u"][0][0] for s in stats]), np.array([s["G"][0][0, 0] for s in stats]),
            np.array([s["noise"][0] for s in stats]), np.array([s["norm"][0][0] for s in stats]))


def test_ramp_variance_is_the_likelihood_root():
    """The ramp's variance is the root of the Gaussian likelihood's score of the per-application
    trend coefficients ``c = u_1/G_11`` (variance τ² + σ²/G_11; in the weights the procedure's
    median σ²), found here by brute force on the formulas of the docs (Π = J(JᵀJ)⁻¹Jᵀ, the
    noise level of the statistics); kept whole above its null standard errors, else 0."""
    from scipy.optimize import brentq

    fits, _, B1, J = _ramp_procedure(6, 40, tau2=0.3)
    stats = [slow_misfit.statistics(f) for f in fits]
    Pi = J @ np.linalg.solve(J.T @ J, J.T)
    g11 = B1 @ (np.eye(J.shape[0]) - Pi) @ B1
    assert 0.001 < g11 / (B1 @ B1) < 0.05            # the unknowns absorb most of the ramp
    c = np.array([B1 @ f.solution_.r for f in fits]) / g11
    noise = np.array([s["noise"][0] for s in stats])
    x = c ** 2 - noise / g11
    base = np.median(noise) / g11

    def score(tau2):
        return np.sum(x - tau2) / (tau2 + base) ** 2     # one G_11 for every application: one weight

    root = brentq(score, 0.0, 100.0, xtol=1e-14)
    assert root == pytest.approx(np.mean(x), rel=1e-9)
    u1, G11, levels, norm = _ramp_inputs(stats)
    np.testing.assert_allclose(G11, g11, rtol=1e-9)
    assert slow_misfit.ramp_variance(u1, G11, levels, 0.0, norm) == pytest.approx(root, rel=1e-8)
    null = np.sqrt(2.0 / (len(fits) * base ** -2.0))
    assert root > 2.0 * null
    assert slow_misfit.ramp_variance(u1, G11, levels, 2.0, norm) == pytest.approx(root, rel=1e-8)
    assert slow_misfit.ramp_variance(u1, G11, levels, root / null + 0.01, norm) == 0.0
    # applications of different designs: the weights differ, the root is still the score's
    w = np.array([1.0, 0.5] * 20)
    u1w, g11w = u1 * w, G11 * w * w                    # a ramp of another size in the residual rows
    xw = (u1w / g11w) ** 2 - levels / g11w
    basew = np.median(levels) / g11w
    rootw = brentq(lambda t: np.sum((xw - t) / (t + basew) ** 2), 0.0, 100.0, xtol=1e-14)
    assert slow_misfit.ramp_variance(u1w, g11w, levels, 0.0) == pytest.approx(rootw, rel=1e-6)


def test_ramp_variance_gives_the_true_covariance():
    """With many applications of a known ramp variance the candidate pool finds it, and the
    ramp's share of the widened covariance makes it the true one, ``σ²(JᵀJ)⁻¹ + τ² D₁D₁ᵀ``
    (D₁ = (JᵀJ)⁻¹JᵀB₁), which the estimates' own scatter over the applications confirms; the
    default pool, one variance over ten degrees, sees little of the ramp the unknowns absorbed."""
    tau2 = 0.3
    fits, estimates, B1, J = _ramp_procedure(7, 400, tau2)
    stats = [slow_misfit.statistics(f) for f in fits]
    variances = slow_misfit.pool(stats, ramp=True)["coefficient"]
    assert variances[0] == pytest.approx(tau2, rel=0.15)
    D1 = np.linalg.solve(J.T @ J, J.T @ B1)
    np.testing.assert_allclose(stats[0]["D"][0][:, 0], D1, rtol=1e-8)
    true = np.linalg.inv(J.T @ J) + tau2 * np.outer(D1, D1)
    ramp_only = {"coefficient": np.concatenate([variances[:1], np.zeros(slow_misfit.DEGREE - 1)])}
    widened = fits[0].covariance_ + slow_misfit.added_covariance(stats[0], ramp_only, list(fits[0].law.params))
    np.testing.assert_allclose(np.diag(widened), np.diag(true), rtol=0.15)
    scatter = np.cov(estimates.T)
    np.testing.assert_allclose(np.diag(scatter), np.diag(true), rtol=0.15)
    assert true[1, 1] / fits[0].covariance_[1, 1] > 3.0          # the ramp dominates the rise
    default = slow_misfit.pool(stats)["coefficient"]
    plain = fits[0].covariance_ + slow_misfit.added_covariance(stats[0], {"coefficient": default},
                                                               list(fits[0].law.params))
    assert plain[1, 1] < 0.5 * true[1, 1]


def test_ramp_variance_without_ramp_and_when_absorbed():
    """No ramp: the estimate is within its null standard errors in most procedures and 0 there;
    a ramp the unknowns contain exactly tells nothing (no application is used)."""
    zero = 0
    for seed in range(20):
        fits, _, _, _ = _ramp_procedure(200 + seed, 12, tau2=0.0)
        zero += slow_misfit.pool([slow_misfit.statistics(f) for f in fits], ramp=True)["coefficient"][0] == 0.0
    assert zero >= 17
    m = 200
    t = np.linspace(0.0, 1.0, m)
    J = np.stack([np.ones(m), t], axis=1)
    rng = np.random.default_rng(1)
    fits = []
    for _ in range(6):
        y = rng.standard_normal(m)
        fits.append(_Fit(J, y - J @ np.linalg.lstsq(J, y, rcond=None)[0], ("level", "slope")))
    u1, G11, levels, norm = _ramp_inputs([slow_misfit.statistics(f) for f in fits])
    assert slow_misfit.ramp_variance(u1, G11, levels, 2.0, norm) is None


def _stationary_procedure(seed, n_apps, v, m=400, sigma=1.0):
    """Linear applications whose slow error is generated in time: ``Σ_f a_f cos(π f s) +
    b_f sin(π f s)`` at the 8 log-spaced frequencies of 0.25 … 8 cycles per application,
    ``a_f, b_f`` of variance ``v / 8`` (flat per log frequency, total variance ``v``)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(-1.0, 1.0, m)
    fits = []
    for _ in range(n_apps):
        s0 = rng.uniform(-0.5, 0.5)
        rise = (s + 1) * np.exp(-(s + 1) / rng.uniform(0.4, 1.2))
        J = np.stack([np.ones(m), np.exp(-((s - s0) / 0.1) ** 2), rise], axis=1)
        err = sum(np.sqrt(v / 8) * (rng.standard_normal() * np.cos(np.pi * f * s)
                                    + rng.standard_normal() * np.sin(np.pi * f * s))
                  for f in np.geomspace(0.25, 8.0, 8))
        y = err + sigma * rng.standard_normal(m)
        beta = np.linalg.lstsq(J, y, rcond=None)[0]
        fits.append(_Fit(J, y - J @ beta, ("level", "peak", "rise")))
    return fits


def test_stationary_shape_is_the_waves_legendre_projection():
    S = _quadrature_shape(10)
    # (the code: least squares on a uniform grid of 4001 points; within its O(1/n) of the integral)
    np.testing.assert_allclose(slow_misfit.stationary_shape(10), S, rtol=0, atol=2e-3 * S.max())
    assert not np.allclose(S, np.diag(np.diag(S)), atol=0.05 * S.max())     # correlated degrees


def test_stationary_pool_matches_independent_numpy_and_the_truth():
    fits = _stationary_procedure(5, n_apps=300, v=0.5)
    stats = [slow_misfit.statistics(f) for f in fits]
    S = slow_misfit.stationary_shape(slow_misfit.DEGREE)
    B = _legendre(400, slow_misfit.DEGREE)
    # the documented moments with Σ G S G in place of Σ G G, by hand
    x, y, null_parts = 0.0, 0.0, []
    for f, st in zip(fits, stats):
        J, r = f.solution_.J, f.solution_.r
        G = B.T @ (np.eye(400) - J @ np.linalg.solve(J.T @ J, J.T)) @ B
        u = B.T @ r
        x = x + G @ S @ G
        y = y + np.outer(u, u) - st["noise"][0] * G
        null_parts.append(st["noise"][0] * G)
    v_ind = np.sum(x * y) / np.sum(x * x)
    null = np.sqrt(sum(2.0 * np.trace(x @ C @ x @ C) for C in null_parts)) / np.sum(x * x)
    assert v_ind > 2.0 * null
    pooled = slow_misfit.pool(stats, spectrum="stationary")["coefficient"]
    np.testing.assert_allclose(pooled, v_ind * S, rtol=1e-7)
    assert v_ind == pytest.approx(0.5, rel=0.25)               # the generator's variance
    D = stats[0]["D"][0]
    added = slow_misfit.added_covariance(stats[0], {"coefficient": pooled}, ["level", "peak", "rise"])
    np.testing.assert_allclose(added, D @ (v_ind * S) @ D.T, rtol=1e-7)
    # the white model (the fits') is a different estimate on the same data
    assert not np.allclose(slow_misfit.pool(stats)["coefficient"], np.diag(pooled))
    with pytest.raises(ValueError, match="spectrum"):
        slow_misfit.pool(stats, spectrum="pink")


def test_stationary_pool_without_slow_error_is_zero():
    stats = [slow_misfit.statistics(f) for f in _stationary_procedure(6, n_apps=12, v=0.0)]
    np.testing.assert_array_equal(slow_misfit.pool(stats, spectrum="stationary")["coefficient"], 0.0)


# --------------------------------------------------------------------------- outputs that share unknowns
# (docs/identification.md, *Outputs that share unknowns*: slow_misfit._joint_variances)


@dataclass
class _Grid:
    time: np.ndarray


class _TwoOutputFit(_Fit):
    """An output-error fit's layout with two outputs (rows sample-major, ``t·2 + o``)."""

    def __init__(self, J, r, names, T):
        super().__init__(J, r, names)
        self.W_ = np.ones((2, T))
        self.grid_ = _Grid(np.linspace(0.0, 1.0, T))
        self.law = _Law(tuple(names), {"first": None, "second": None})


def _shared_procedure(seed, n_apps=30, T=300, v=1.0, sigma=(1.0, 0.1)):
    """Two outputs sharing an unknown ``a`` of a slow shape (a sine of 1.3 cycles in both); the
    first has a peak, the second a level ``b`` and a rise. A stationary slow error of variance
    ``v`` (coefficients ``N(0, v S)``) in the first output only, white noise ``sigma`` per
    output: the first output's slow error moves ``a``, and the second output's residual shows
    it (its degree-1 component's square some 70× its noise's variance), though the second output
    has no slow error. The fits (their covariances the noise's, ``(JᵀΣ⁻¹J)⁻¹``), their
    estimates (truth 0) and the slow basis (2T, 2Q)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, T)
    Q = slow_misfit.DEGREE
    P = _legendre(T, Q)
    S = slow_misfit.stationary_shape(Q)
    L = np.linalg.cholesky(S + 1e-12 * np.eye(Q))
    B = np.zeros((2 * T, 2 * Q))
    B[0::2, :Q], B[1::2, Q:] = P, P
    weights = np.tile(1.0 / np.asarray(sigma) ** 2, T)
    fits, estimates = [], []
    for _ in range(n_apps):
        J = np.zeros((2 * T, 4))
        J[0::2, 0] = J[1::2, 0] = np.sin(2.0 * np.pi * 1.3 * t)
        J[0::2, 1] = np.exp(-((t - rng.uniform(0.3, 0.7)) / 0.05) ** 2)
        J[1::2, 2] = 1.0
        J[1::2, 3] = 1.0 - np.exp(-t / 0.3)
        y = np.zeros(2 * T)
        y[0::2] = P @ (np.sqrt(v) * L @ rng.standard_normal(Q)) + sigma[0] * rng.standard_normal(T)
        y[1::2] = sigma[1] * rng.standard_normal(T)
        beta = np.linalg.lstsq(J, y, rcond=None)[0]
        fits.append(_TwoOutputFit(J, y - J @ beta, ("a", "peak", "b", "rise"), T))
        fits[-1].covariance_ = np.linalg.inv(J.T @ (weights[:, None] * J))
        estimates.append(beta)
    return fits, np.array(estimates), B


def _noise_level(r):
    """The noise's low-frequency level from a residual series (docs: the MAD of the first
    differences with their AR(1) correction; the lag-1 correlation uncentred)."""
    d = np.diff(r)
    var_d = (1.4826 * np.median(np.abs(d - np.median(d)))) ** 2
    corr = d[:-1] @ d[1:] / np.sqrt((d[:-1] @ d[:-1]) * (d[1:] @ d[1:]))
    rho = np.clip(1.0 + 2.0 * corr, -0.5, 0.9)
    return var_d / (2 * (1 - rho)) * (1 + rho) / (1 - rho)


def _independent_joint(fits, B, significance=slow_misfit.SIGNIFICANCE):
    """The joint estimate by the documented formulas, in plain numpy: per application ``u =
    Bᵀr``, ``G = Bᵀ(I − Π)B``, ``K_o`` the rows of output o of ``(I − Π)B``, ``C = Σ σ_o² K_o``;
    ``E[u uᵀ] = Σ_o v_o G[:, o] S G[o, :] + C`` fitted over every entry, each block (o, o')
    weighted by the inverse mean of ``Σ_a C_ii C_jj + C_ij²`` over it; an output within
    ``significance`` null standard errors (``2 Σ_a tr(M C M C)``) dropped and the rest refitted."""
    Q = slow_misfit.DEGREE
    S = slow_misfit.stationary_shape(Q)
    n = 2 * Q
    Y, X, Cs = np.zeros((n, n)), np.zeros((2, n, n)), []
    for f in fits:
        J, r = f.solution_.J, f.solution_.r
        PB = B - J @ np.linalg.solve(J.T @ J, J.T @ B)
        G = B.T @ PB
        C = sum(_noise_level(r[o::2]) * PB[o::2].T @ PB[o::2] for o in range(2))
        u = B.T @ r
        Y += np.outer(u, u) - C
        for o in range(2):
            X[o] += G[:, o * Q:(o + 1) * Q] @ S @ G[o * Q:(o + 1) * Q, :]
        Cs.append(C)
    null = sum(np.outer(np.diag(C), np.diag(C)) + C ** 2 for C in Cs)
    W = np.block([[np.full((Q, Q), 1.0 / null[a * Q:(a + 1) * Q, b * Q:(b + 1) * Q].mean()) for b in range(2)]
                  for a in range(2)])
    active = [0, 1]
    while True:
        A = np.array([[np.sum(W * X[i] * X[j]) for j in active] for i in active])
        rhs = np.array([np.sum(W * X[i] * Y) for i in active])
        v = np.linalg.solve(A, rhs)
        Ainv = np.linalg.inv(A)
        se = []
        for i in range(len(active)):
            M = W * sum(Ainv[i, j] * X[o] for j, o in enumerate(active))
            se.append(np.sqrt(sum(2 * np.trace(M @ C @ M @ C) for C in Cs)))
        keep = [o for o, vi, si in zip(active, v, se) if vi > significance * si]
        if keep == active:
            out = np.zeros(2)
            out[active] = v
            return out, S
        active = keep
        if not active:
            return np.zeros(2), S


def test_shared_unknowns_pool_the_outputs_together():
    """The first output's slow error, seen in the second's residual through the unknown they
    share, is the first's: the joint estimate gives the second output 0 and matches the
    documented formulas, and the widened standard errors match the estimates' scatter; per
    output (the pooling before) the second output gets a variance of its own and its level's
    and rise's variances are 2.5× and 3.4× their scatter."""
    fits, estimates, B = _shared_procedure(5)
    stats = [slow_misfit.statistics(f) for f in fits]
    pooled = slow_misfit.pool(stats)
    v_ind, S = _independent_joint(fits, B)
    assert v_ind[0] > 0.3 and v_ind[1] == 0.0
    np.testing.assert_allclose(pooled["first"], v_ind[0] * S, rtol=1e-6)
    assert not np.any(pooled["second"])
    alone = {name: slow_misfit.pool([{**s, "outputs": [name], "u": s["u"][o:o + 1], "G": s["G"][o:o + 1],
                                      "noise": s["noise"][o:o + 1], "D": s["D"][o:o + 1],
                                      "norm": s["norm"][o:o + 1]} for s in stats])[name]
             for o, name in enumerate(("first", "second"))}
    assert alone["second"][0, 0] > 0.01 * alone["first"][0, 0]
    params = ["a", "peak", "b", "rise"]
    joint = np.array([np.diag(f.covariance_ + slow_misfit.added_covariance(s, pooled, params))
                      for f, s in zip(fits, stats)])
    before = np.array([np.diag(f.covariance_ + slow_misfit.added_covariance(s, alone, params))
                       for f, s in zip(fits, stats)])
    scatter = np.mean(estimates ** 2, axis=0)            # the truth is 0
    np.testing.assert_allclose(np.mean(joint, axis=0), scatter, rtol=0.3)
    for j in (2, 3):                                     # the second output's level and rise
        assert np.mean(before[:, j]) > 2.0 * scatter[j]
