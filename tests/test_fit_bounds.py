"""A fit the data cannot support is never ``ok``: an estimate on (or within its standard
error of) a ``[fit]`` bound — one rule for every strategy,
:func:`modelgen.identify.base.flag_bounds` — checked against a known truth."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from modelgen import load_model
from modelgen.identify.base import flag_bounds, prepare
from modelgen.identify.fit import fit_application

RATE_STATE = "hoffmann_ratestate"


@pytest.fixture(scope="module")
def steps():
    """One application of velocity steps by the project's generator (rate-and-state at its
    file's defaults, D_c = 0.5 m, theta carried over) and its truth."""
    from modelgen.data import synth
    from modelgen.identify.calibration import applications
    from modelgen.paths import models_dir

    proc = synth.generate(2, seed=0, law=models_dir() / "ratestate.toml", schedule="velocity_steps",
                          model_error_on=False)
    return applications(proc)[0], {k: float(v[0]) for k, v in proc.params.items()}


def test_an_estimate_on_its_fit_bound_is_not_ok(steps):
    """The time column in ms read as s (0.1 Hz): D_c goes to its upper [fit] bound 100 m
    (truth 0.5; the slip distances read 1000x). Before: ``ok`` with D_c = 100 and a 95 %
    interval symmetric about the bound; now not determined, every parameter NaN (the others
    are conditional on the bound), the reason and the bound in the record. The same data on
    their right time base: ``ok`` and at the truth."""
    app, truth = steps
    law = load_model(RATE_STATE).law
    right = fit_application(app, law)
    assert right.status == "ok"
    for p in ("mu_0", "a", "b", "D_c"):
        assert right.params[p] == pytest.approx(truth[p], rel=0.06), p
    ms = dataclasses.replace(app, time=app.time * 1000.0, rate_hz=app.rate_hz / 1000.0)
    wrong = fit_application(ms, law)
    assert wrong.status == "non-identifiable"
    assert wrong.diagnostics["at_bound"] == "D_c=100 (upper bound)"
    assert "D_c = 100 on its upper [fit] bound 100: a boundary solution" in wrong.reason
    assert all(np.isnan(wrong.params[p]) for p in ("mu_0", "a", "b", "D_c"))
    assert all(np.isnan(wrong.intervals[p]).all() for p in ("mu_0", "a", "b", "D_c"))
    assert wrong.params["v_0"] == 1.0                            # fixed: stays


def _estimate(value: float, se: float, status: str = "ok"):
    law = prepare(load_model(RATE_STATE).law)
    params = {**law.defaults, "D_c": value}
    cov = np.zeros((len(law.params), len(law.params)))
    cov[law.params.index("D_c"), law.params.index("D_c")] = se * se
    return SimpleNamespace(law=law, params_=params, covariance_=cov, diagnostics_={}, status_=status, reason_="")


@pytest.mark.parametrize(("value", "se", "hit"), [(99.0, 2.0, True), (90.0, 2.0, False), (2e-7, 2e-7, True),
                                                  (100.0, 0.0, True), (50.0, float("nan"), False)])
def test_within_one_standard_error_of_a_bound_is_a_boundary_solution(value, se, hit):
    """D_c's [fit] bounds are [1e-7, 100]: an estimate within its own standard error of an end
    is not determined there (no symmetric interval about it can hold) — the same rule as on
    the end itself; one further away is kept."""
    est = _estimate(value, se)
    flag_bounds(est)
    assert (est.status_ == "non-identifiable") is hit
    assert bool(np.isnan(est.params_["D_c"])) is hit and bool(np.isnan(est.params_["a"])) is hit
    if hit and value not in (100.0,):
        assert "within one standard error of its" in est.reason_ and "within 1 se" in est.diagnostics_["at_bound"]
    if hit:
        assert np.isnan(est.covariance_[est.law.params.index("D_c")]).all()


def test_an_inadmissible_fit_on_a_bound_keeps_its_status():
    est = _estimate(100.0, 1.0, "inadmissible")
    flag_bounds(est)
    assert est.status_ == "inadmissible" and est.params_["D_c"] == 100.0
    assert est.diagnostics_["at_bound"] == "D_c=100 (upper bound)"
