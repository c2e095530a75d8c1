"""Partial pooling (modelgen.identify.population, modelgen.uq.pooled): the population is
recovered from noisy, incomplete estimates; a posterior is the closed-form Gaussian
conditioning; an application that does not determine a parameter borrows it, stays
flagged and is used."""

from __future__ import annotations

import numpy as np
import pytest

from modelgen.identify.population import (
    fit_population,
    pool,
    posteriors,
    replicate_populations,
    share_given_data,
    with_accuracy_floor,
)
from modelgen.uq.pooled import pool_records
from modelgen.uq.tasks import AppRecord

MEAN = np.log([1e-4, 3000.0, 10.0])
COV = np.array([[0.04, 0.01, 0.0], [0.01, 0.02, 0.005], [0.0, 0.005, 0.01]])


def _procedure(n=300, seed=1, missing=0.3):
    rng = np.random.default_rng(seed)
    z = rng.multivariate_normal(MEAN, COV, n)
    sd = np.array([0.1, 0.05, 0.1]) * rng.uniform(0.5, 2.0, (n, 1))
    est = np.exp(z + sd * rng.standard_normal((n, 3)))
    cov = np.array([np.diag((e * s) ** 2) for e, s in zip(est, sd)])       # delta method: sd of ln
    gone = rng.random(n) < missing
    est[gone, 1] = np.nan
    cov[gone, 1, :] = np.nan
    cov[gone, :, 1] = np.nan
    return z, est, cov, gone


def test_population_and_posteriors_are_calibrated():
    z, est, cov, gone = _procedure()
    pop, post = pool(est, cov, ["a", "b", "c"])
    assert pop.converged and pop.log.all()
    np.testing.assert_allclose(pop.mean, MEAN, atol=0.03)
    np.testing.assert_allclose(np.sqrt(np.diag(pop.cov)), np.sqrt(np.diag(COV)), rtol=0.15)
    # the estimation noise is removed: the raw spread of the estimates of a is much wider
    assert np.var(np.log(est[:, 0])) > 1.2 * pop.cov[0, 0]
    zs = (post.mean - z) / np.sqrt(np.einsum("kii->ki", post.cov))
    assert np.all(np.abs(zs.std(axis=0) - 1.0) < 0.12)
    assert abs(zs[gone, 1].std() - 1.0) < 0.2                  # the borrowed component too
    assert not post.observed[gone, 1].any() and post.usable.all()


def test_missing_component_is_the_population_conditioned_on_the_rest():
    z, est, cov, _ = _procedure(n=200)
    pop = fit_population(est, cov, ["a", "b", "c"])
    one = np.array([[2e-4, np.nan, 12.0]])
    c = np.full((1, 3, 3), np.nan)
    c[0, [0, 2], [0, 2]] = 1e-12 * one[0, [0, 2]] ** 2        # (a, c) known exactly
    c[0, 0, 2] = c[0, 2, 0] = 0.0
    post = posteriors(pop, one, c)
    S, m = pop.cov, pop.mean
    known = np.log(one[0, [0, 2]])
    Sk = S[np.ix_([0, 2], [0, 2])]
    expect = m[1] + S[1, [0, 2]] @ np.linalg.solve(Sk, known - m[[0, 2]])
    var = S[1, 1] - S[1, [0, 2]] @ np.linalg.solve(Sk, S[[0, 2], 1])
    np.testing.assert_allclose(post.mean[0, 1], expect, rtol=1e-6)
    np.testing.assert_allclose(post.cov[0, 1, 1], var, rtol=1e-4)
    np.testing.assert_allclose(post.mean[0, [0, 2]], known, atol=1e-5)


def test_non_identifiable_application_borrows_and_stays_flagged():
    _, est, cov, gone = _procedure(n=60, seed=4)
    names = ("a", "b", "c")
    records = []
    for i in range(est.shape[0]):
        status = "non-identifiable" if gone[i] else "ok"
        rec = AppRecord("m", i + 1, status, "b not determined by the data" if gone[i] else "",
                        params=dict(zip(names, est[i])), covariance=cov[i])
        records.append(rec)
    records.append(AppRecord("m", 99, "failed", "only 3 samples (need >= 20)", params=dict.fromkeys(names, np.nan)))
    entry = pool_records(records, names)
    assert entry["available"] and entry["space"] == "parameters"
    assert entry["n_borrowing"] == int(gone.sum()) > 5 and entry["n_left_out"] == 0
    for i, (rec, g) in enumerate(zip(records, gone)):
        assert rec.usable
        if g:
            assert rec.status == "non-identifiable" and rec.borrowed == ("b",)
            assert "partial pooling" in rec.reason and np.isfinite(rec.params["b"])
            assert 0.5 < rec.params["b"] / np.exp(MEAN[1]) < 2.0
        else:
            assert rec.params["b"] == est[i, 1] and not rec.borrowed   # own estimate kept
    assert not records[-1].usable and records[-1].posterior is None


def test_no_borrowing_when_most_applications_do_not_determine_the_law():
    _, est, cov, _ = _procedure(n=40, seed=5, missing=0.0)
    names = ("a", "b", "c")
    records = []
    for i in range(40):
        gone = i >= 10                                   # 30 of 40 without b
        x, c = est[i].copy(), cov[i].copy()
        if gone:
            x[1], c[1, :], c[:, 1] = np.nan, np.nan, np.nan
        records.append(AppRecord("m", i + 1, "non-identifiable" if gone else "ok", "", params=dict(zip(names, x)),
                                 covariance=c))
    entry = pool_records(records, names)
    assert not entry["available"] and "only 10 of 40" in entry["reason"]
    assert sum(r.usable for r in records) == 10 and not any(r.borrowed for r in records)


class _Rate:
    size = 1


class _Library:
    """Two rates, one coefficient each: a = c0, b = c1 / c0 (a parameter map like a law's)."""

    rates = (_Rate(), _Rate())

    def to_parameters(self, coefficients):
        c0, c1 = coefficients[0][..., 0], coefficients[1][..., 0]
        return np.stack([c0, c1 / c0], axis=-1)


def test_coefficient_space_pooling_borrows_the_undetermined_direction():
    rng = np.random.default_rng(7)
    n = 80
    a = 2.0 * np.exp(0.1 * rng.standard_normal(n))
    b = 3.0 * np.exp(0.1 * rng.standard_normal(n))
    c = np.column_stack([a, a * b])
    sd = np.column_stack([0.02 * a, 0.02 * a * b])
    vague = np.arange(n) < 12                          # c1 not determined: sd 100 x its value
    sd[vague, 1] = 100.0 * c[vague, 1]
    est = c + sd * rng.standard_normal((n, 2))
    records = []
    for i in range(n):
        cov = np.diag(sd[i] ** 2)
        params = {"a": est[i, 0], "b": np.nan if vague[i] else est[i, 1] / est[i, 0]}
        records.append(AppRecord("m", i + 1, "non-identifiable" if vague[i] else "ok", "", params=params,
                                 covariance=np.diag([sd[i, 0] ** 2, np.nan if vague[i] else 1e-4]),
                                 likelihood={"space": "coefficients", "estimate": est[i], "covariance": cov}))
    entry = pool_records(records, ("a", "b"), _Library())
    assert entry["available"] and entry["space"] == "coefficients" and entry["n_borrowing"] == 12
    borrowed_b = np.array([r.params["b"] for r in records[:12]])
    # b comes from the population (b ~ 3 +- 10 %), a stays the application's own (2 % error)
    assert np.all(np.abs(borrowed_b / 3.0 - 1.0) < 0.35)
    np.testing.assert_allclose([r.params["a"] for r in records[:12]], a[:12], rtol=0.08)
    post = records[0].posterior
    assert post["space"] == "coefficients" and post["params_cov"].shape == (2, 2)
    assert np.sqrt(post["params_cov"][1, 1]) / borrowed_b[0] > 0.05     # the population's spread, not 2 %


def _share_case(seed, n, n_replicates):
    """One small procedure whose applications determine a only roughly (noise 0.25 of ln a
    against a population spread of 0.2): the share with a below the population median, its
    estimate and sd given the data, and the truth."""
    from scipy.stats import norm

    rng = np.random.default_rng(seed)
    mean, cov = np.log([1.0, 2.0]), np.array([[0.04, 0.02], [0.02, 0.05]])
    z = rng.multivariate_normal(mean, cov, n)
    sd = np.array([0.25, 0.1]) * rng.uniform(0.5, 1.5, (n, 1))
    est = np.exp(z + sd * rng.standard_normal((n, 2)))
    c = np.array([np.diag((e * s) ** 2) for e, s in zip(est, sd)])
    pop = fit_population(est, c)
    pops = replicate_populations(est, c, pop, n_replicates, seed=seed) if n_replicates else [pop]
    p = np.column_stack([norm.cdf((mean[0] - q.mean[:, 0]) / np.sqrt(q.cov[:, 0, 0]))
                         for q in (posteriors(r, est, c) for r in pops)])
    return share_given_data(p), float(np.mean(z[:, 0] < mean[0]))


@pytest.mark.slow
def test_share_sd_includes_the_population_uncertainty_and_is_calibrated():
    with_pop, known = [], []
    for seed in range(30):
        share, truth = _share_case(seed, 25, 20)
        with_pop.append((share["expected"] - truth) / share["sd"])
        assert share["sd_population"] > 0 and share["n_replicates"] == 20
        share0, _ = _share_case(seed, 25, 0)
        known.append((share0["expected"] - truth) / share0["sd"])
        assert share0["sd_population"] == 0.0
    rms, rms_known = np.sqrt(np.mean(np.square(with_pop))), np.sqrt(np.mean(np.square(known)))
    # 25 applications: the population is uncertain and moves every application together;
    # taken as known, the sd is too small (RMS z 1.46 with the REML covariance; the ML one,
    # biased low by about 1/n of the spread, gave more than 1.6)
    assert 0.7 < rms < 1.35, rms
    assert rms_known > 1.35, rms_known


def test_share_given_data_removes_the_draws_noise():
    p = np.array([[0.5, 0.5], [0.2, 0.2], [1.0, 1.0]])
    exact = share_given_data(p)
    assert exact["expected"] == np.mean(p[:, 0]) and exact["sd_population"] == 0.0
    np.testing.assert_allclose(exact["sd"], np.sqrt(0.25 + 0.16) / 3)
    drawn = share_given_data(p, draws=10)                 # p from 10 draws each: p(1-p) biased low
    np.testing.assert_allclose(drawn["sd_within"] ** 2, (0.25 + 0.16) * 10 / 9 / 9)
    one = share_given_data(np.array([[np.nan, 0.3], [0.0, 0.0]]))
    assert one["p"][0] == 0.3 and np.isfinite(one["sd"])


def test_accuracy_floor_adds_variance_only_and_keeps_undetermined_components():
    _, est, cov, gone = _procedure(n=50, seed=3)
    floored = with_accuracy_floor(est, cov, 0.01)
    scale = np.nanmedian(np.abs(est), axis=0)
    for i in range(est.shape[0]):
        obs = np.flatnonzero(np.isfinite(est[i]))
        diff = floored[i][np.ix_(obs, obs)] - cov[i][np.ix_(obs, obs)]
        np.testing.assert_allclose(np.diag(diff), (0.01 * scale[obs]) ** 2)
        assert np.all(np.linalg.eigvalsh(diff) >= -1e-30)
    assert np.all(np.isnan(floored[gone, 1, :])) and np.all(np.isnan(floored[gone][:, :, 1]))
    # a covariance pinning one direction far below the floor: that direction now has the floor's size
    pinned = np.array([[[1.0, 1.0 - 1e-9], [1.0 - 1e-9, 1.0]]])
    w = np.linalg.eigvalsh(with_accuracy_floor(np.array([[10.0, 10.0]]), pinned, 0.01)[0])
    assert w[0] > 0.9 * 0.01 ** 2 * 100


def test_replicates_are_seeded_and_scatter_like_the_population_estimate():
    _, est, cov, _ = _procedure(n=120, seed=2)
    pop = fit_population(est, cov)
    a = replicate_populations(est, cov, pop, 30, seed=5)
    b = replicate_populations(est, cov, pop, 30, seed=5)
    c = replicate_populations(est, cov, pop, 30, seed=6)
    assert len(a) == 30 and all(np.array_equal(x.mean, y.mean) for x, y in zip(a, b))
    assert not np.array_equal(a[0].mean, c[0].mean)
    spread = np.std([r.mean for r in a], axis=0)
    # the standard error of a population mean: ~ sqrt((S + typical C) / n)
    expect = np.sqrt((np.diag(pop.cov) + np.array([0.1, 0.05, 0.1]) ** 2 * 1.4) / 120)
    assert np.all((0.5 * expect < spread) & (spread < 1.8 * expect)), (spread, expect)


def test_replicates_refitted_in_worker_processes_are_the_replicates_refitted_here():
    """The study refits the replicates over its executor: the resamples are drawn before, so
    two worker processes give the same populations, bit for bit, as this process."""
    from modelgen.runtime.executor import ProcessExecutor

    _, est, cov, _ = _procedure(n=60, seed=3)
    pop = fit_population(est, cov)
    here = replicate_populations(est, cov, pop, 6, seed=7)
    with ProcessExecutor(2) as executor:
        there = replicate_populations(est, cov, pop, 6, seed=7, executor=executor)
    assert len(here) == len(there) == 6
    assert all(np.array_equal(a.mean, b.mean) and np.array_equal(a.cov, b.cov) for a, b in zip(here, there))


def test_pool_records_attaches_population_replicates():
    _, est, cov, gone = _procedure(n=60, seed=4)
    names = ("a", "b", "c")
    records = [AppRecord("m", i + 1, "non-identifiable" if g else "ok", "", params=dict(zip(names, est[i])),
                         covariance=cov[i]) for i, g in enumerate(gone)]
    entry = pool_records(records, names)
    assert entry["n_population_replicates"] == 20 and entry["accuracy_floor"] > 0
    rep = records[0].posterior["replicates"]
    assert rep["mean"].shape == (20, 3) and rep["cov"].shape == (20, 3, 3)
    # the replicates scatter around the posterior, less than the posterior's own width
    sd = np.sqrt(np.diag(records[0].posterior["cov"]))
    assert np.all(np.std(rep["mean"], axis=0) < sd)


def test_pool_records_with_a_known_population_uses_it_as_the_prior():
    from modelgen.identify.population import Population
    from modelgen.uq.pooled import ACCURACY_FLOOR

    _, est, cov, gone = _procedure(n=60, seed=5)
    names = ("a", "b", "c")

    def records():
        return [AppRecord("m", i + 1, "non-identifiable" if g else "ok", "", params=dict(zip(names, est[i])),
                          covariance=cov[i]) for i, g in enumerate(gone)]

    known = Population(names, np.ones(3, dtype=bool), MEAN, COV, 60, int((~gone).sum()), 0, True, 0.0)
    recs = records()
    entry = pool_records(recs, names, population=known)
    assert entry["available"] and entry["n_population_replicates"] == 0 and entry["population_known"]
    assert all("replicates" not in r.posterior for r in recs)
    # the closed-form posterior under exactly that population (the floor on the estimates)
    expect = posteriors(known, est, with_accuracy_floor(est, cov, ACCURACY_FLOOR))
    got = np.log([r.posterior["mean"] for r in recs])
    assert np.allclose(got, expect.mean, rtol=0, atol=1e-12)
    # borrowing applications take the known population's conditional, not a fitted one's
    fitted = records()
    pool_records(fitted, names)
    b = np.flatnonzero(gone)[0]
    assert abs(np.log(recs[b].params["b"]) - np.log(fitted[b].params["b"])) > 1e-4
    # a population of other components is refused with the reason
    other = Population(("x", "y", "z"), np.ones(3, dtype=bool), MEAN, COV, 60, 60, 0, True, 0.0)
    refused = pool_records(records(), names, population=other)
    assert not refused["available"] and "pooled components are a, b, c" in refused["reason"]


def test_misfit_note_names_the_output_whose_residual_is_not_noise():
    from modelgen.uq.pooled import MISFIT_NOTE, misfit_note

    # the law fitted to data it generated: the residual is the noise (0.02-0.04 after smoothing)
    assert misfit_note({"median": {"structured": {"mu": 0.026, "T_p": 0.028}}}) == ""
    assert misfit_note(None) == "" and misfit_note({"median": {"structured": {"mu": float("nan")}}}) == ""
    note = misfit_note({"median": {"structured": {"mu": 0.51, "T_p": 0.028, "x": MISFIT_NOTE + 0.01}}})
    assert note.startswith("the fitted law leaves a systematic misfit in mu (median 51 %")
    # what the parameters mean under model error, and what the interval leaves out
    assert "effective law" in note and "not material constants" in note and "varies within an application" in note
    assert "does not cover" in note


def test_an_application_off_the_procedures_scale_is_flagged_and_does_not_break_the_population():
    # one regression that broke down numerically (coefficients ~1e196 with a small stated
    # variance, as a drag whose inputs do not vary gave): before, the EM diverged, no
    # application got a posterior and nothing said so
    rng = np.random.default_rng(3)
    n = 40
    a = 2.0 * np.exp(0.1 * rng.standard_normal(n))
    b = 3.0 * np.exp(0.1 * rng.standard_normal(n))
    est = np.column_stack([a, a * b]) * (1.0 + 0.02 * rng.standard_normal((n, 2)))
    est[5] = [3e196, -4e193]
    records = []
    for i in range(n):
        cov = np.diag((0.02 * np.abs(est[i]) if i != 5 else np.array([2.5, 1e-6])) ** 2)
        records.append(AppRecord("m", i + 1, "non-identifiable" if i == 5 else "ok", "", params={"a": a[i], "b": b[i]},
                                 covariance=np.diag([1e-4, 1e-4]),
                                 likelihood={"space": "coefficients", "estimate": est[i], "covariance": cov}))
    entry = pool_records(records, ("a", "b"), _Library())
    assert entry["available"] and entry["converged"] and np.isfinite(entry["log_likelihood"])
    # its estimate does not enter the population; the application is used with the population
    # itself as its posterior (every parameter borrowed), never left out
    assert entry["n_applications"] == n - 1 and entry["n_left_out"] == 0 and entry["n_borrowing"] == 1
    assert "not pooled" in records[5].reason and "every parameter from the procedure's population" in records[5].reason
    assert records[5].borrowed == ("a", "b") and 1.5 < records[5].params["a"] < 2.7
    assert all(r.posterior is not None for r in records)
    np.testing.assert_allclose(entry["population"]["median"]["b"], 3.0, rtol=0.1)


def _toy_records(rng, n=12, none=(3, 7)):
    """A small procedure of one positive parameter ``a``: every application's estimate of
    ln a with its own standard error, except ``none``, whose estimator determined nothing
    (every estimate rejected: NaN values and covariance)."""
    z = np.log(2.0) + 0.3 * rng.standard_normal(n)
    se = rng.uniform(0.05, 0.2, n)
    y = z + se * rng.standard_normal(n)
    records = []
    for i in range(n):
        if i in none:
            records.append(AppRecord("m", i + 1, "non-identifiable", "a rejected", params={"a": np.nan},
                                     covariance=np.full((1, 1), np.nan)))
        else:
            a = float(np.exp(y[i]))
            records.append(AppRecord("m", i + 1, "ok", "", params={"a": a}, covariance=np.array([[(a * se[i]) ** 2]])))
    return records, y, se


def test_an_application_that_determines_nothing_borrows_the_population_instead_of_being_left_out():
    # before: such an application had no posterior, borrowed nothing, was left out of
    # P(stable) (n_left_out 2) and its reason never said so
    from modelgen.uq.pooled import ACCURACY_FLOOR

    records, y, se = _toy_records(np.random.default_rng(11))
    entry = pool_records(records, ("a",))
    assert entry["available"] and entry["n_left_out"] == 0 and entry["n_borrowing"] == 2
    # independent: the normal-normal empirical Bayes restricted likelihood (REML of the
    # random-effects meta-analysis: the marginal one plus -1/2 log sum w) maximised by brute force
    keep = np.isfinite(y) & np.array([r.status == "ok" for r in records])
    yk = y[keep]
    sk2 = se[keep] ** 2 + (ACCURACY_FLOOR * np.median(np.exp(yk))) ** 2 / np.exp(2 * yk)   # floor, delta method
    grid_t = np.linspace(0.01, 1.0, 2000) ** 2
    def profile(t2):
        w = 1.0 / (t2 + sk2)
        m = np.sum(w * yk) / np.sum(w)
        return m, -0.5 * np.sum(np.log(t2 + sk2) + w * (yk - m) ** 2) - 0.5 * np.log(np.sum(w))
    ll = np.array([profile(t)[1] for t in grid_t])
    t2 = grid_t[np.argmax(ll)]
    m = profile(t2)[0]
    for i in (3, 7):
        rec = records[i]
        assert rec.usable and rec.borrowed == ("a",) and "every parameter from the procedure's population" in rec.reason
        # its posterior is the population itself: median exp(m), variance of ln a = tau^2
        np.testing.assert_allclose(rec.params["a"], np.exp(m), rtol=2e-3)
        np.testing.assert_allclose(rec.posterior["mean"][0], np.exp(m), rtol=2e-3)
        np.testing.assert_allclose(rec.posterior["cov"][0, 0] / np.exp(2 * m), t2, rtol=0.02)
    # an application with data: the precision-weighted combination of its own estimate and the population
    k = 0
    v = 1.0 / (1.0 / t2 + 1.0 / sk2[k])
    np.testing.assert_allclose(np.log(records[k].posterior["mean"][0]), v * (m / t2 + yk[k] / sk2[k]), atol=2e-3)


def _crawling_procedure(seed=0, n=20, p=4, rank=2, miss=0.2):
    """Estimates (n, p) of a population of rank 2 in 4 parameters with 20 % of the components
    not determined: the maximum likelihood covariance is singular, where the EM crawls."""
    rng = np.random.default_rng(seed)
    B = rng.standard_normal((p, rank)) * 0.5
    z = 1.0 + rng.standard_normal((n, rank)) @ B.T
    se = 0.2 * rng.uniform(0.5, 1.5, (n, p))
    y = z + se * rng.standard_normal((n, p))
    C = np.array([np.diag(s ** 2) for s in se])
    gone = rng.random((n, p)) < miss
    y[gone] = np.nan
    for i, j in zip(*np.nonzero(gone)):
        C[i, j, :] = np.nan
        C[i, :, j] = np.nan
    return y, C


def _marginal_ll_by_hand(y, C, mean, S):
    total = 0.0
    for yi, Ci in zip(y, C):
        o = np.isfinite(yi)
        M = S[np.ix_(o, o)] + Ci[np.ix_(o, o)]
        r = yi[o] - mean[o]
        total += -0.5 * (np.linalg.slogdet(M)[1] + r @ np.linalg.solve(M, r) + o.sum() * np.log(2 * np.pi))
    return total


def test_a_population_at_a_singular_covariance_converges_to_the_maximum_likelihood():
    # before: the EM crawled towards the singular covariance and stopped at its 2000
    # iterations unconverged (converged False, used silently by the study)
    from scipy.optimize import minimize

    y, C = _crawling_procedure()
    pop = fit_population(y, C, log=[False] * 4, reml=False)
    assert pop.converged and "maximised directly" in pop.method and "rank 2 of 4" in pop.method
    np.testing.assert_allclose(pop.log_likelihood, _marginal_ll_by_hand(y, C, pop.mean, pop.cov), atol=1e-9)
    # independent: the marginal likelihood written out per application, maximised by BFGS with
    # finite differences from the moments
    tri = np.tril_indices(4)

    def unpack(t):
        L = np.zeros((4, 4))
        L[tri] = t[4:]
        return t[:4], L @ L.T

    t0 = np.concatenate([np.nanmean(y, axis=0), np.linalg.cholesky(np.diag(np.nanvar(y, axis=0)))[tri]])
    best = minimize(lambda t: -_marginal_ll_by_hand(y, C, *unpack(t)), t0, method="BFGS", options={"gtol": 1e-7})
    assert abs(pop.log_likelihood - (-best.fun)) < 1e-4 and pop.log_likelihood >= -best.fun - 1e-6
    m, S = unpack(best.x)
    np.testing.assert_allclose(pop.mean, m, atol=2e-3)
    np.testing.assert_allclose(np.sqrt(np.diag(pop.cov)), np.sqrt(np.diag(S)), atol=5e-3)


def test_the_console_warns_when_the_population_did_not_converge_or_applications_are_left_out():
    from modelgen.commands.run import _pooling_warnings

    assert _pooling_warnings({"available": True, "converged": True, "n_left_out": 0}) == []
    lines = _pooling_warnings({"available": True, "converged": False, "iterations": 2002, "n_left_out": 2,
                               "convergence": "its direct maximisation failed"})
    assert lines[0].startswith("warning: 2 non-identifiable applications left out of P(stable)")
    assert lines[1].startswith("warning: the population's fit did not converge (2002 EM iterations; its direct")


def _inadmissible_procedure(seed=21, n=40):
    """Applications of two positive parameters (a, b): ``ok`` ones with their estimate of
    (ln a, ln b) and its own standard errors, and one (index 0) whose fit is outside the
    law's admissible region (b < 0, its a inside), ``inadmissible`` as the identification
    leaves it."""
    rng = np.random.default_rng(seed)
    z = np.column_stack([np.log(2.0) + 0.2 * rng.standard_normal(n), np.log(3.0) + 0.3 * rng.standard_normal(n)])
    z[:, 1] += 0.5 * (z[:, 0] - np.log(2.0))                       # correlated: a tells about b
    se = rng.uniform(0.05, 0.15, (n, 2))
    y = z + se * rng.standard_normal((n, 2))
    records = []
    for i in range(n):
        x = np.exp(y[i])
        cov = np.diag((x * se[i]) ** 2)
        if i == 0:
            records.append(AppRecord("m", 1, "inadmissible", "outside the law's admissible region: b = -41 < 0",
                                     params={"a": float(x[0]), "b": -41.0}, covariance=cov))
        else:
            records.append(AppRecord("m", i + 1, "ok", "", params={"a": float(x[0]), "b": float(x[1])},
                                     covariance=cov))
    return records, y, se


def _eb_by_hand(y, var, obs):
    """Normal-normal empirical Bayes written out: the restricted (REML) likelihood of the
    estimates ``y`` (n, 2) with variances ``var`` (n, 2) on the observed components ``obs``
    (n, 2), y_i ~ N(P_i m, P_i S P_iᵀ + diag(var_i)), maximised over m and the Cholesky
    factor of S (the maximum over m is the generalised least-squares mean)."""
    from scipy.optimize import minimize

    def unpack(t):
        L = np.array([[t[2], 0.0], [t[3], t[4]]])
        return t[:2], L @ L.T

    def nll(t):      # restricted (REML): the marginal one plus 1/2 log det sum_i P_i' M_i^-1 P_i
        m, S = unpack(t)
        total = 0.0
        H = np.zeros((2, 2))
        for yi, vi, oi in zip(y, var, obs):
            M = S[np.ix_(oi, oi)] + np.diag(vi[oi])
            r = yi[oi] - m[oi]
            total += 0.5 * (np.linalg.slogdet(M)[1] + r @ np.linalg.solve(M, r))
            H[np.ix_(oi, oi)] += np.linalg.inv(M)
        return total + 0.5 * np.linalg.slogdet(H)[1]

    t0 = np.array([*np.nanmean(np.where(obs, y, np.nan), axis=0), 0.2, 0.0, 0.3])
    best = minimize(nll, t0, method="BFGS", options={"gtol": 1e-9})
    return unpack(best.x)


def _first_without_b_by_hand(y, se):
    """The population (m, S) by hand of estimates ``y`` (n, 2) of (ln a, ln b) whose first
    application's b does not enter, each variance with the accuracy floor (delta method to
    ln); that application's posterior (mean, cov) given its own ln a; returns (m, S, var,
    mean, cov)."""
    from modelgen.uq.pooled import ACCURACY_FLOOR

    obs = np.ones(y.shape, dtype=bool)
    obs[0, 1] = False
    x = np.exp(y)
    med = np.array([np.median(x[obs[:, j], j]) for j in range(2)])
    var = se ** 2 + (ACCURACY_FLOOR * med[None, :]) ** 2 / x ** 2
    m, S = _eb_by_hand(y, var, obs)
    V = np.linalg.inv(np.linalg.inv(S) + np.diag([1.0 / var[0, 0], 0.0]))
    mu = V @ (np.linalg.solve(S, m) + np.array([y[0, 0] / var[0, 0], 0.0]))
    return m, S, var, mu, V


def test_an_inadmissible_application_enters_with_what_it_determines_and_stays_flagged():
    # before: an application whose fit lies outside the law's admissible region (b < 0, its
    # refit inside the bounds leaving b undetermined) never entered the pooling: no
    # posterior, not usable, left out of P(stable) (147 of 160 applications contributing in
    # benchmarks/bench_pooling.py --seeds 0-3 --applications 40)
    records, y, se = _inadmissible_procedure()
    bounds = {"a": (0.0, np.inf), "b": (0.0, np.inf)}
    entry = pool_records(records, ("a", "b"), bounds=bounds)
    rec = records[0]
    assert entry["available"] and entry["n_inadmissible"] == 1 and entry["n_inadmissible_borrowing"] == 1
    assert entry["n_inadmissible_left_out"] == 0 and entry["n_applications"] == len(records)
    assert rec.usable and rec.status == "inadmissible" and rec.borrowed == ("b",)
    assert rec.reason.startswith("outside the law's admissible region: b = -41 < 0; enters P(stable) at its posterior")
    assert "its own estimates of b not used" in rec.reason
    # independent: the population from the estimates by hand (its a enters, its b does not),
    # and its posterior: the population conditioned on its own estimate of ln a
    m, S, var, mu, V = _first_without_b_by_hand(y, se)
    np.testing.assert_allclose(np.log([rec.params["a"], rec.params["b"]]), mu, atol=2e-3)
    np.testing.assert_allclose(rec.posterior["cov"][1, 1] / rec.params["b"] ** 2, V[1, 1], rtol=0.03)
    # b borrowed through the population's correlation, not its median: the a of this
    # application moves it by S_ba / S_aa (ln a - m_a)
    assert abs(mu[1] - m[1]) > 0.02
    # an ok application is the same precision-weighted combination
    k = 5
    Vk = np.linalg.inv(np.linalg.inv(S) + np.diag(1.0 / var[k]))
    muk = Vk @ (np.linalg.solve(S, m) + y[k] / var[k])
    np.testing.assert_allclose(np.log(records[k].posterior["params"]), muk, atol=2e-3)


def _stability_with_b_below(records, monkeypatch, limit=3.2):
    """The pooled P(stable | data) of ``records`` for a toy evaluator stable where b < limit
    (max Re = b - limit), 4000 draws: (entry, columns) of ``stability_probabilities``."""
    from types import SimpleNamespace

    from modelgen.uq import checks
    from modelgen.uq.pooled import stability_probabilities

    class Evaluator:
        @staticmethod
        def max_real(params):
            return np.asarray(params["b"], dtype=np.float64) - limit

    n = len(records)
    ms = SimpleNamespace(records=records, nominal=np.array([r.params["b"] - limit for r in records]), prepared=None,
                         parameter_names=("a", "b"), summary={}, evaluator=Evaluator(), model="m")
    monkeypatch.setattr(checks, "_unit_factors", lambda ms, s: np.ones((n, 2)))
    return stability_probabilities(ms, np.ones(n), (3,), 4000)


def test_an_inadmissible_application_contributes_to_p_stable_given_data(monkeypatch):
    # P(stable | data) over every application: the inadmissible one by its posterior (under
    # the 20 population replicates); stable where b < 3.2
    records, y, se = _inadmissible_procedure()
    pool_records(records, ("a", "b"), bounds={"a": (0.0, np.inf), "b": (0.0, np.inf)})
    n = len(records)
    entry, columns = _stability_with_b_below(records, monkeypatch)
    ps = entry["p_stable"]
    assert ps["n_applications"] == n and ps["n_with_posterior"] == n
    p0 = columns["p_stable_given_data"][0]
    assert columns["borrowed"][0] == "b"
    # by hand: P(ln b < ln 3.2) under its posterior N(mu_b, V_bb) (the fitted population;
    # the replicates spread it a little)
    from scipy.stats import norm

    post = records[0].posterior
    mu_b, sd_b = np.log(post["params"][1]), np.sqrt(post["params_cov"][1, 1]) / post["params"][1]
    assert 0.05 < p0 < 0.95
    assert abs(p0 - norm.cdf((np.log(3.2) - mu_b) / sd_b)) < 0.06
    np.testing.assert_allclose(ps["expected"], np.mean(columns["p_stable_given_data"]), atol=1e-12)


def test_a_non_identifiable_applications_estimates_outside_the_bounds_do_not_enter_the_population():
    # before: a non-identifiable fit entered the population with every estimate it gave,
    # those outside the law's admissible bounds too (the non-law rig file's Ostermeyer
    # applications: beta = -1009 ... -276 < 0 with alpha, beta, gamma accepted); here its
    # b = 40 against the bounds (0, 5) pulled the population's mean of ln b
    records, y, se = _inadmissible_procedure()
    x0 = np.exp(y[0])
    records[0] = AppRecord("m", 1, "non-identifiable", "c not determined by the data",
                           params={"a": float(x0[0]), "b": 40.0}, covariance=np.diag((np.array([x0[0], 40.0])
                                                                                      * se[0]) ** 2))
    entry = pool_records(records, ("a", "b"), bounds={"a": (0.0, np.inf), "b": (0.0, 5.0)})
    rec = records[0]
    assert entry["available"] and entry["n_borrowing"] == 1 and rec.borrowed == ("b",)
    assert rec.status == "non-identifiable" and "b from the procedure's population" in rec.reason
    # independent: the population of the others' estimates and this one's a only (by hand)
    _, _, _, mu, _ = _first_without_b_by_hand(y, se)
    np.testing.assert_allclose(np.log([rec.params["a"], rec.params["b"]]), mu, atol=2e-3)
    assert rec.params["b"] < 5.0


def test_the_borrowing_applications_selection_widens_the_share_sd(monkeypatch):
    # before: the sd of P(stable) counted every application's outcome as independent given
    # the population, the borrowing ones too, which their own data selected alike (with the
    # model-error process on both groups' P(stable | data) sat 2.4-2.5 of that sd above the
    # truth as measured); now their outcomes are fully correlated within each group
    from modelgen.identify.population import share_given_data
    from modelgen.uq.pooled import selection_variance

    records, y, se = _inadmissible_procedure()
    for i in (1, 2, 3):
        records[i].status, records[i].params = "inadmissible", {"a": records[i].params["a"], "b": -41.0}
    pool_records(records, ("a", "b"), bounds={"a": (0.0, np.inf), "b": (0.0, np.inf)})
    n = len(records)
    entry, columns = _stability_with_b_below(records, monkeypatch)
    ps = entry["p_stable"]
    p = columns["p_stable_given_data"]
    s4 = np.sqrt(p[:4] * (1 - p[:4]))
    assert np.all((p[:4] > 0.02) & (p[:4] < 0.98))
    # by hand: the four inadmissible ones' sigmas summed before squaring, the others not
    np.testing.assert_allclose(ps["sd_selection"] * n, np.sqrt(s4.sum() ** 2 - np.sum(s4 ** 2)), rtol=1e-12)
    np.testing.assert_allclose(ps["sd"] ** 2, ps["sd_within"] ** 2 + ps["sd_population"] ** 2 + ps["sd_selection"] ** 2,
                               rtol=1e-9)
    np.testing.assert_allclose(ps["hi"] - ps["lo"], 2 * 1.96 * ps["sd"], rtol=1e-12)
    assert ps["sd"] > share_given_data(np.array([p]).T)["sd"]
    # no borrowing application, nothing added; one alone, nothing either
    assert selection_variance(p, np.array([""] * n, dtype=object)) == 0.0
    assert selection_variance(p, np.array(["inadmissible"] + [""] * (n - 1), dtype=object)) == 0.0
