"""Equation error on a drag whose smoothing correction contracts slowly (issue 16).

On a drag at constant speed the temperature equation's ``epsilon`` and ``T0`` are told
apart only at the two force ramps, where the TV smoothing's bias is largest; its correction
(:mod:`modelgen.identify.smoothing_bias`) then contracts by about half per step, and the
remaining error must be the whole tail of the fixed-point iteration
(:func:`modelgen.identify.equation_error.remaining_smoothing_error`). With the first term
alone such a fit was ``ok`` several standard errors off. The drag is one of
``benchmarks/independent_truth.py`` (written from the paper alone); the negative control is
a stop of the same generator, where the iteration contracts fast and nothing changes.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmark_module import benchmark

PARAMS = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")


def _first_term(step, change):
    """The estimate before: only the first step not taken (``change² / |step|``)."""
    step, change = np.abs(step), np.abs(change)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(change < step, change * change / step, change)


@pytest.fixture(scope="module")
def law():
    import modelgen
    from modelgen.identify.fit import prepare

    return prepare(modelgen.load_model("hoffmann_ostermeyer").law)


def _application(tmp_path, seed, n, index, kind):
    from modelgen.data import open_procedure

    it = benchmark("independent_truth")
    path = tmp_path / f"{kind}{seed}.csv"
    truth = it.generate(seed, n, path, replicates=0, kinds=(kind,))
    app = [a for a in open_procedure(path).applications() if a.id == index][0]
    return app, truth["applications"][index - 1]


def _z(fit, truth) -> dict:
    se = np.sqrt(np.diag(fit.covariance))
    return {k: (fit.params[k] - truth[k]) / e for k, e in zip(PARAMS, se)}


def test_the_remaining_error_is_the_whole_tail_of_the_iteration():
    from modelgen.identify.equation_error import remaining_smoothing_error

    step = np.array([2.0, 2.0, 2.0, 2.0])
    change = np.array([0.1, 1.0, 2.0, 3.0])   # contraction 0.05, 0.5, 1 (none), 1.5 (diverges)
    out = remaining_smoothing_error(step, change)
    assert out == pytest.approx([0.1 * 0.05 / 0.95, 1.0, 2.0, 3.0])
    # a fast contraction (the stops') is what the first term said; a slow one twice that
    assert out[0] == pytest.approx(_first_term(step, change)[0], rel=0.06)
    assert out[1] == pytest.approx(2 * _first_term(step, change)[1])


def test_a_drag_equation_error_passed_several_se_off_is_refitted_or_flagged(tmp_path, law, monkeypatch):
    """Drag 2 of the independent generator's drags of seed 15 (1.2 m/s, 140 N): the smoothing
    correction contracts by ~0.5 per step. A requested equation error is non-identifiable
    with the reason; ``auto`` fits it by output error within 4 se of the truth. With the
    first-term estimate (the check switched off) equation error was ``ok`` with epsilon and
    T0 more than 3 standard errors off."""
    from modelgen.identify import equation_error
    from modelgen.identify.fit import fit_application

    app, truth = _application(tmp_path, 15, 3, 2, "drag")
    forced = fit_application(app, law, {"strategy": "equation-error"})
    assert forced.status == "non-identifiable", forced.reason
    assert "epsilon" in forced.reason and "does not settle" in forced.reason and "use output error" in forced.reason
    assert forced.diagnostics["smoothing_contraction_epsilon"] > 0.3
    assert forced.diagnostics["smoothing_residual_epsilon"] > 0.5
    auto = fit_application(app, law)
    assert auto.status == "ok" and auto.strategy == "output-error", (auto.status, auto.reason)
    assert all(abs(v) < 4 for v in _z(auto, truth).values()), _z(auto, truth)
    monkeypatch.setattr(equation_error, "remaining_smoothing_error", _first_term)
    off = fit_application(app, law, {"strategy": "equation-error"})
    assert off.status == "ok" and off.strategy == "equation-error"
    z = _z(off, truth)
    assert z["epsilon"] < -3 and z["T0"] > 3, z


def test_a_stop_whose_correction_contracts_fast_is_unchanged(tmp_path, law, monkeypatch):
    """Negative control: on a stop of the same generator equation error is unbiased and its
    correction contracts fast; the fit stays ``ok`` by equation error, identical to the
    first-term estimate's, within 3 se of the truth."""
    from modelgen.identify import equation_error
    from modelgen.identify.fit import fit_application

    app, truth = _application(tmp_path, 3, 2, 1, "stop")
    fit = fit_application(app, law)
    assert fit.status == "ok" and fit.strategy == "equation-error", fit.reason
    assert all(abs(v) < 3 for v in _z(fit, truth).values()), _z(fit, truth)
    contraction = [fit.diagnostics[f"smoothing_contraction_{k}"] for k in PARAMS]   # a second step was taken
    assert max(contraction) < 0.3, contraction
    monkeypatch.setattr(equation_error, "remaining_smoothing_error", _first_term)
    before = fit_application(app, law)
    assert before.strategy == "equation-error"
    assert [before.params[k] for k in PARAMS] == [fit.params[k] for k in PARAMS]
