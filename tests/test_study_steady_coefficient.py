"""The study judges each fitted law's steady coefficient of friction at the model's operating point.

A user law with a state, ``mu' = -alpha (mu - mu0 - c v_r)`` (a level linear in speed), in the
Hoffmann model run at ``v_belt = 40``: its steady coefficient there is ``mu0 + 40 c``. Fits
on a tribometer whose speeds stay below 8 give ``c`` up to 0.064, hence coefficients up to
2.85 at the operating point; the study used to evaluate them as brakes (max Re +1.2 1/s, a
"squeal"). Now such an application is ``inadmissible`` with the value, and not evaluated.
"""

from __future__ import annotations

import numpy as np

from tiny_models import speed_law
import modelgen

LAW = speed_law(0.2)


def _model(folder):
    (folder / "speedlaw.toml").write_text(LAW)
    (folder / "m.toml").write_text('[model]\nname = "hoffmann_speedlaw"\nmechanics = "hoffmann.toml"\n'
                                   'friction = "speedlaw.toml"\n[defaults]\nv_belt = 40.0\n')
    return modelgen.load_model(folder / "m.toml")


def test_an_application_whose_steady_coefficient_at_the_operating_point_leaves_0_2_is_not_a_brake(tmp_path):
    from modelgen.uq import study
    from modelgen.uq.tasks import AppRecord

    model = _model(tmp_path)
    names = ("alpha", "mu0", "c")
    sets = [[2.0, 0.2, 0.02], [2.0, 0.285, 0.064], [2.0, -0.9, 0.02]]      # mu_0 = 1.0, 2.845, -0.1
    raw = np.array([[row] for row in sets])                                # (n, P = 1, k), s = 1
    records = [AppRecord(model.name, i + 1, "ok", "", params=dict(zip(names, row))) for i, row in enumerate(sets)]
    step = study._EvaluatorStep(model.evaluator("reference"), "reference")
    params = {k: raw[:, 0, j] for j, k in enumerate(names)}
    nominal = step.max_real(params)
    assert np.all(np.isfinite(nominal)) and nominal[1] > 1.0    # the model would count it as squeal
    values = nominal[:, None].copy()
    out = study._mark_unphysical_coefficients(model, records, nominal, values, params, np.arange(3), 0, step)
    assert records[0].status == "ok" and out[0] == nominal[0]
    for i, shown in ((1, "2.845"), (2, "-0.1")):
        assert records[i].status == "inadmissible" and np.isnan(out[i]) and np.isnan(values[i, 0])
        assert records[i].reason.startswith(f"the fitted law's steady coefficient of friction at the model's "
                                            f"operating point is {shown}, outside [0, 2]"), records[i].reason
        assert "not evaluated as a brake" in records[i].reason


def test_the_shipped_law_with_states_passes_at_its_defaults():
    from modelgen.uq import study
    from modelgen.uq.tasks import AppRecord

    model = modelgen.load_model("hoffmann_ostermeyer")
    names = tuple(str(p) for p in model.law.params)
    raw = np.array([[[model.parameters[k] for k in names]]])
    records = [AppRecord(model.name, 1, "ok", "", params={k: model.parameters[k] for k in names})]
    step = study._EvaluatorStep(model.evaluator("reference"), "reference")
    params = {k: raw[:, 0, j] for j, k in enumerate(names)}
    nominal = step.max_real(params)
    out = study._mark_unphysical_coefficients(model, records, nominal, nominal[:, None].copy(), params, np.arange(1),
                                              0, step)
    assert records[0].status == "ok" and out[0] == nominal[0]


def test_the_nominal_grid_point_is_the_one_judged(tmp_path):
    """With P = 2 grid points per application (the peak second), the check reads each
    application's peak point of the flattened model-unit parameters, not its neighbour's."""
    from modelgen.uq import study
    from modelgen.uq.tasks import AppRecord

    model = _model(tmp_path)
    fine, wild = [2.0, 0.2, 0.02], [2.0, 0.285, 0.064]
    flat = np.array([wild, fine, fine, wild])              # app 1: (wild, fine*), app 2: (fine, wild*)
    params = {k: flat[:, j] for j, k in enumerate(("alpha", "mu0", "c"))}
    records = [AppRecord(model.name, i + 1, "ok", "") for i in range(2)]
    step = study._EvaluatorStep(model.evaluator("reference"), "reference")
    values = step.max_real(params).reshape(2, 2)
    nominal = values[:, 1].copy()
    out = study._mark_unphysical_coefficients(model, records, nominal, values, params, np.arange(2), 1, step)
    assert [r.status for r in records] == ["ok", "inadmissible"]
    assert out[0] == nominal[0] and np.isnan(out[1]) and "2.845" in records[1].reason
