"""The population's covariance by restricted maximum likelihood (REML) and posteriors under a
singular population covariance (modelgen.identify.population), each against the textbook
formulas written out here: the balanced random-effects model's closed form, the restricted
likelihood per application maximised by scipy, the conditional of a joint Gaussian."""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from modelgen.identify.population import Population, fit_population, posteriors


def _balanced(seed=3, n=12, p=2, noise=0.3):
    rng = np.random.default_rng(seed)
    S = np.array([[1.0, 0.4], [0.4, 0.5]])
    z = rng.multivariate_normal([1.0, -2.0], S, n)
    y = z + noise * rng.standard_normal((n, p))
    C = np.broadcast_to(noise ** 2 * np.eye(p), (n, p, p)).copy()
    return y, C, noise ** 2 * np.eye(p)


def test_reml_of_the_balanced_model_is_the_unbiased_sample_covariance_minus_the_noise():
    # balanced (every application the same covariance C, every component observed): the ML
    # covariance is the sample covariance with 1/n minus C, the REML one with 1/(n - 1)
    # (Searle, Casella & McCulloch 1992, ch. 6); before, the fit was ML, low by (n - 1)/n
    y, C, C0 = _balanced()
    n = y.shape[0]
    reml = fit_population(y, C, log=[False, False])
    ml = fit_population(y, C, log=[False, False], reml=False)
    np.testing.assert_allclose(reml.mean, y.mean(axis=0), atol=1e-8)
    np.testing.assert_allclose(ml.mean, y.mean(axis=0), atol=1e-8)
    np.testing.assert_allclose(reml.cov, np.cov(y.T, ddof=1) - C0, atol=1e-6)
    np.testing.assert_allclose(ml.cov, np.cov(y.T, ddof=0) - C0, atol=1e-6)
    assert np.all(np.diag(reml.cov) > np.diag(ml.cov) * (1 + 0.5 / n))


def _incomplete(seed=5, n=25, p=3):
    rng = np.random.default_rng(seed)
    S = np.array([[0.5, 0.2, 0.1], [0.2, 0.4, -0.1], [0.1, -0.1, 0.3]])
    z = rng.multivariate_normal([0.0, 1.0, 2.0], S, n)
    se = rng.uniform(0.1, 0.8, (n, p))
    y = z + se * rng.standard_normal((n, p))
    C = np.array([np.diag(s ** 2) for s in se])
    gone = rng.random((n, p)) < 0.25
    gone[:3] = False                                   # every component observed often enough
    y[gone] = np.nan
    for i, j in zip(*np.nonzero(gone)):
        C[i, j, :] = np.nan
        C[i, :, j] = np.nan
    return y, C


def _restricted_ll_by_hand(y, C, S):
    """The REML criterion of y_i ~ N(P_i m, P_i S P_iᵀ + C_i) (Harville 1977): the marginal
    log-likelihood at the generalised least-squares mean minus 1/2 log det sum P_iᵀ M_i⁻¹ P_i;
    returns (criterion, that mean)."""
    p = S.shape[0]
    H, g, parts = np.zeros((p, p)), np.zeros(p), []
    for yi, Ci in zip(y, C):
        o = np.isfinite(yi)
        M = S[np.ix_(o, o)] + Ci[np.ix_(o, o)]
        Mi = np.linalg.inv(M)
        H[np.ix_(o, o)] += Mi
        g[o] += Mi @ yi[o]
        parts.append((o, M, Mi))
    m = np.linalg.solve(H, g)
    total = 0.0
    for yi, (o, M, Mi) in zip(y, parts):
        r = yi[o] - m[o]
        total += -0.5 * (np.linalg.slogdet(M)[1] + r @ Mi @ r + o.sum() * np.log(2 * np.pi))
    return total - 0.5 * np.linalg.slogdet(H)[1], m


def test_reml_with_incomplete_heteroscedastic_estimates_maximises_the_restricted_likelihood():
    y, C = _incomplete()
    pop = fit_population(y, C, log=[False] * 3)
    tri = np.tril_indices(3)

    def unpack(t):
        L = np.zeros((3, 3))
        L[tri] = t
        return L @ L.T

    t0 = np.linalg.cholesky(np.diag(np.nanvar(y, axis=0)))[tri]
    best = minimize(lambda t: -_restricted_ll_by_hand(y, C, unpack(t))[0], t0, method="BFGS",
                    options={"gtol": 1e-8})
    S = unpack(best.x)
    ll, m = _restricted_ll_by_hand(y, C, S)
    np.testing.assert_allclose(pop.cov, S, atol=2e-4)
    np.testing.assert_allclose(pop.mean, m, atol=1e-4)
    assert _restricted_ll_by_hand(y, C, pop.cov)[0] >= ll - 1e-7
    # its reported log-likelihood is the restricted one
    np.testing.assert_allclose(pop.log_likelihood, _restricted_ll_by_hand(y, C, pop.cov)[0], atol=1e-6)
    ml = fit_population(y, C, log=[False] * 3, reml=False)
    assert np.trace(pop.cov) > np.trace(ml.cov)


def test_posterior_under_a_singular_population_is_the_conditional_of_the_joint_gaussian():
    # before: the posterior inverted the population covariance (LinAlgError where it is
    # exactly singular, a condition number up to 1e10 where the variance floor kept it
    # invertible); now (I + S A)⁻¹ S, which a singular S does not trouble
    b = np.array([1.0, 0.5, -0.3])
    S = 0.2 * np.outer(b, b)                                  # rank 1: one direction varies
    m = np.array([1.0, 2.0, 3.0])
    pop = Population(("a", "b", "c"), np.zeros(3, dtype=bool), m, S, 10, 10, 1, True, 0.0)
    rng = np.random.default_rng(7)
    y = m + rng.standard_normal((4, 3)) * 0.3
    C = np.array([np.diag(rng.uniform(0.01, 0.1, 3)) for _ in range(4)])
    y[1, 2] = np.nan
    C[1, 2, :] = C[1, :, 2] = np.nan
    y[2, :2] = np.nan
    C[2, :2, :] = C[2, :, :2] = np.nan
    post = posteriors(pop, y, C)
    for i in range(4):
        o = np.isfinite(y[i])
        P = np.eye(3)[o]
        K = S @ P.T @ np.linalg.inv(P @ S @ P.T + C[i][np.ix_(o, o)])
        np.testing.assert_allclose(post.mean[i], m + K @ (y[i, o] - m[o]), atol=1e-10)
        np.testing.assert_allclose(post.cov[i], S - K @ P @ S, atol=1e-10)
    # along the directions the population does not vary in the posterior stays at its mean
    null = np.linalg.svd(b[None])[2][1:]
    np.testing.assert_allclose((post.mean - m) @ null.T, 0.0, atol=1e-10)


def test_restricted_likelihood_value_without_its_gradient_is_the_textbook_criterion():
    # the EM's likelihood checks take the REML term's value alone (_restricted_logdet), not the
    # gradient part the direct maximisation needs: the value at (GLS mean, S) is the textbook
    # criterion, and the term is the same number _restricted returns beside its gradient
    from modelgen.identify.population import (_marginal_log_likelihood, _patterns, _restricted,
                                              _restricted_logdet, observed_components, transform)

    y, C = _incomplete()
    log = np.zeros(3, dtype=bool)
    yz, Cz = transform(y, C, log)
    groups = _patterns(yz, Cz, observed_components(yz, Cz))
    S = np.array([[0.45, 0.15, 0.05], [0.15, 0.35, -0.05], [0.05, -0.05, 0.25]])
    expected, m = _restricted_ll_by_hand(y, C, S)
    np.testing.assert_allclose(_marginal_log_likelihood(groups, m, S, reml=True), expected, rtol=1e-12)
    assert _restricted_logdet(groups, S) == _restricted(groups, S)[0]


def test_posteriors_under_replicates_share_the_estimates_information():
    # the replicates' posteriors reuse one estimate_information (it depends on the population
    # only through its log components): the same numbers as posteriors() of each replicate, and
    # the conditional of the joint Gaussian for a complete application
    from modelgen.identify.population import (estimate_information, posteriors_from, replicate_populations)

    y, C = _incomplete(seed=8, n=30)
    pop = fit_population(y, C, log=[False] * 3)
    reps = replicate_populations(y, C, pop, n_replicates=4, seed=3)
    info = estimate_information(y, C, pop.log)
    for r in [pop, *reps]:
        a, b = posteriors(r, y, C, borrow_all=True), posteriors_from(r, info, borrow_all=True)
        for u, v in ((a.mean, b.mean), (a.cov, b.cov), (a.observed, b.observed), (a.usable, b.usable)):
            np.testing.assert_array_equal(u, v)
    i = int(np.flatnonzero(np.isfinite(y).all(axis=1))[0])
    S, m = pop.cov, pop.mean
    gain = S @ np.linalg.inv(S + C[i])
    np.testing.assert_allclose(posteriors_from(pop, info).mean[i], m + gain @ (y[i] - m), rtol=1e-9)
    np.testing.assert_allclose(posteriors_from(pop, info).cov[i], S - gain @ S, rtol=1e-8, atol=1e-12)
