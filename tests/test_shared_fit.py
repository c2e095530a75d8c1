"""The joint fit of shared parameters: it starts from the per-application pass (no refit),
runs where the estimators are, and its covariance is the per-application one's."""

from __future__ import annotations

import numpy as np
import pytest

from lawdata import law_procedure
from modelgen import load_model
from modelgen.identify import gauss_newton
from modelgen.identify.fit import fit_procedure, prepare
from modelgen.identify.least_squares import OutputError
from modelgen.runtime.executor import ProcessExecutor

RATE_STATE_SPEEDS = (0.3, 0.6, 1.0, 1.6, 2.5)


@pytest.fixture(scope="module")
def procedure():
    law = prepare(load_model("hoffmann_ratestate").law)
    shared = type(law)(**{**law.__dict__, "shared": ("D_c",)})
    apps, truth = law_procedure("hoffmann_ratestate", "steps", n_apps=4, seed=13, duration=10.0,
                                speeds=RATE_STATE_SPEEDS, fixed=("v_0", "D_c"))
    return law, shared, apps, truth


def test_the_joint_pass_starts_from_the_first_pass_without_refitting(procedure, monkeypatch):
    _, law, apps, truth = procedure
    calls = []
    fit = OutputError.fit

    def counted(self, application, signals=None):
        calls.append(int(application.id))
        return fit(self, application, signals)

    monkeypatch.setattr(OutputError, "fit", counted)
    fits = fit_procedure(apps, law)
    assert sorted(calls) == sorted(int(a.id) for a in apps)      # one output-error fit per application
    ok = [f for f in fits if f.status == "ok"]
    assert len(ok) == len(apps) and len({f.params["D_c"] for f in ok}) == 1
    assert abs(ok[0].params["D_c"] / truth["D_c"][0] - 1) < 0.05
    assert all(f.diagnostics["se_shared_D_c"] > 0 for f in ok)


@pytest.mark.slow
def test_over_an_executor_the_joint_fit_is_the_same(procedure):
    _, law, apps, _ = procedure
    here = fit_procedure(apps, law)
    advanced = []
    with ProcessExecutor(2) as executor:
        there = fit_procedure(apps, law, executor=executor, chunk_size=1, progress=advanced.append)
    assert sum(advanced) == len(apps)          # one task, counted as the chunks it stands for
    for a, b in zip(here, there):
        assert a.status == b.status and a.params == b.params
        assert a.diagnostics["se_shared_D_c"] == b.diagnostics["se_shared_D_c"]


def test_a_law_without_shared_parameters_beside_one_with_them_is_fitted_as_alone(procedure):
    free, law, apps, _ = procedure
    alone = fit_procedure(apps, free)
    both = fit_procedure(apps, {"free": free, "shared": law})
    assert [list(row) for row in both] == [["free", "shared"]] * len(apps)
    for a, row in zip(alone, both):
        assert a.params == row["free"].params and a.diagnostics == row["free"].diagnostics
        assert np.array_equal(a.covariance, row["free"].covariance)
    assert len({row["shared"].params["D_c"] for row in both if row["shared"].status == "ok"}) == 1


def test_one_application_shared_covariance_is_the_marginal_of_its_own(procedure):
    """With one application, profiling the local unknowns out of the sandwich is taking the
    shared parameter's entry of that application's covariance: one covariance function (the
    noise meat of output error, per output), not a second basis."""
    from modelgen.identify.base import Signals
    from modelgen.identify.covariance import sandwich
    from modelgen.identify.shared import shared_covariance

    free, _, apps, _ = procedure
    est = OutputError(free, None).fit(apps[0], Signals(apps[0]))
    assert est.status_ == "ok"
    r, J = est.solution_.r, est.solution_.J
    noise = est._noise_layout(r)
    own = gauss_newton.covariance(J, r, est.options.rcond, time_index=est._time_index(r), noise=noise)[0]
    for name in ("D_c", "a"):
        idx = est.transform_.names.index(name)
        profiled = shared_covariance({0: est}, {0: (r, J)}, [idx], est.options.rcond)
        assert profiled.shape == (1, 1)
        assert abs(profiled[0, 0] / own[idx, idx] - 1) < 1e-8, name
    # the block meat over one block is the single-block meat; over two halves it is their sum
    whole = sandwich(J, r, noise=noise)[0]
    one = sandwich(J, r, blocks=[{"rows": slice(0, r.size), "noise": noise}])[0]
    assert np.allclose(one, whole, rtol=1e-12, atol=0)
    p = len(free.outputs)
    half = (r.size // p // 2) * p
    valid = noise["valid"]
    halves = [{"rows": slice(0, half), "noise": {"outputs": p, "valid": valid[:half // p]}},
              {"rows": slice(half, r.size), "noise": {"outputs": p, "valid": valid[half // p:]}}]
    split = sandwich(J, r, blocks=halves)[0]
    assert not np.allclose(split, whole, rtol=1e-6)          # two noise estimates, not one
    assert np.all(np.abs(np.log(np.diag(split) / np.diag(whole))) < 0.5)
