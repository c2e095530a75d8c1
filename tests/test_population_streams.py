"""The population replicates of the study's pooling draw their resamples of the applications
from the model's own random stream of the study's seed (issue 16): ``--seed`` changes
them, the same seed reproduces them, and they depend on the model's content, not on its
name or on the other models. They were drawn from a fixed seed 0 whatever ``--seed`` said."""

from __future__ import annotations

import types

import numpy as np
import pytest

from modelgen.identify import admissible
from modelgen.identify.population import fit_population
from modelgen.uq import study
from modelgen.uq.streams import seed_words
from modelgen.uq.tasks import AppRecord

NAMES = ("a", "b", "c")
MEAN = np.log([1e-4, 3000.0, 10.0])
COV = np.array([[0.04, 0.01, 0.0], [0.01, 0.02, 0.005], [0.0, 0.005, 0.01]])


def _records(n=40, seed=4):
    rng = np.random.default_rng(seed)
    z = rng.multivariate_normal(MEAN, COV, n)
    sd = np.array([0.1, 0.05, 0.1]) * rng.uniform(0.5, 2.0, (n, 1))
    est = np.exp(z + sd * rng.standard_normal((n, 3)))
    cov = np.array([np.diag((e * s) ** 2) for e, s in zip(est, sd)])
    return [AppRecord("m", i + 1, "ok", "", params=dict(zip(NAMES, est[i])), covariance=cov[i]) for i in range(n)]


LAW = types.SimpleNamespace(params=NAMES, law=None)


@pytest.fixture(autouse=True)
def _law_without_admissible_region(monkeypatch):
    """The stub law declares no ``[admissible]`` bounds (a real law's come from its file)."""
    declared = admissible.bounds
    monkeypatch.setattr(admissible, "bounds", lambda law: {} if law is None else declared(law))


def _replicates(seed: int, model) -> np.ndarray:
    """The first application's posterior mean under each population replicate (20, 3)."""
    records = _records()
    entry = study._pool({"m": records}, {"m": LAW}, {"m": model}, seed)["m"]
    assert entry["available"] and entry["n_population_replicates"] == 20
    return records[0].posterior["replicates"]["mean"]


def test_seed_changes_the_replicates_and_the_same_seed_reproduces_them():
    model = types.SimpleNamespace(content_hash="ab" * 32)
    zero, again, one = _replicates(0, model), _replicates(0, model), _replicates(1, model)
    assert np.array_equal(zero, again)
    assert not np.array_equal(zero, one)
    # the replicates differ by their resamples, by about the population's standard error, not more
    assert 0 < np.max(np.abs(np.log(zero).mean(axis=0) - np.log(one).mean(axis=0))) < 0.1


def test_replicates_follow_the_models_content_not_its_name():
    same = _replicates(3, types.SimpleNamespace(content_hash="cd" * 32))
    renamed = _replicates(3, types.SimpleNamespace(content_hash="cd" * 32, name="other"))
    other = _replicates(3, types.SimpleNamespace(content_hash="ce" * 32))
    assert np.array_equal(same, renamed)
    assert not np.array_equal(same, other)


def test_replicates_are_the_population_refitted_on_the_documented_resamples():
    """Replicate b is the population refitted on the b-th resample (with replacement, n of n)
    drawn from ``SeedSequence((seed, 0x90, *model_key, 0x5EED))``."""
    model = types.SimpleNamespace(content_hash="12" * 32)
    records = _records()
    study._pool({"m": records}, {"m": LAW}, {"m": model}, 7)
    got = records[0].posterior["replicates"]["mean"]
    est = np.array([[r.params[k] for k in NAMES] for r in records])
    cov = np.array([r.covariance for r in records])
    from modelgen.identify.population import with_accuracy_floor
    from modelgen.uq.pooled import ACCURACY_FLOOR

    cov = with_accuracy_floor(est, cov, ACCURACY_FLOOR)
    pop = fit_population(est, cov, list(NAMES))
    rng = np.random.default_rng(np.random.SeedSequence([*seed_words(7, study.POPULATION_STREAM, model), 0x5EED]))
    rows = rng.integers(0, len(records), len(records))
    first = fit_population(est[rows], cov[rows], list(NAMES), max_iter=500, tol=1e-4, start=(pop.mean, pop.cov))
    # the first application determines every parameter: its posterior under the replicate is
    # the precision-weighted combination of its log-estimate and the replicate population
    x = np.log(est[0])
    J = np.diag(1.0 / est[0])
    own = J @ cov[0] @ J
    P = np.linalg.inv(np.linalg.inv(own) + np.linalg.inv(first.cov))
    mean = P @ (np.linalg.solve(own, x) + np.linalg.solve(first.cov, first.mean))
    np.testing.assert_allclose(np.log(got[0]), mean, rtol=1e-6)      # medians: exp of the log-mean
