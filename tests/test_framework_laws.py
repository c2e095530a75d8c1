"""Laws beyond the paper, identified and studied like the shipped ones.

A Stribeck-type algebraic law on stop brakings (nonlinear least squares), a rate-and-state
law with an unmeasured state on velocity steps (output error with casadi, v_0 fixed), a
shared parameter fitted jointly, and the whole study (`modelgen run --models ...`) on a
procedure that excites each new model, the 3-DOF mechanics included.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from lawdata import law_procedure, relative_errors, write_procedure
from modelgen import load_model
from modelgen.cli import main
from modelgen.data import synthesize
from modelgen.errors import UserError
from modelgen.identify.fit import fit_application, fit_procedure, prepare

RATE_STATE_SPEEDS = (0.3, 0.6, 1.0, 1.6, 2.5)


@pytest.fixture(scope="module")
def stribeck():
    apps, truth = law_procedure("hoffmann_stribeck", "stop", n_apps=10, seed=11, duration=12.0)
    law = prepare(load_model("hoffmann_stribeck").law)
    return apps, truth, law, [fit_application(a, law) for a in apps]


@pytest.fixture(scope="module")
def ratestate():
    apps, truth = law_procedure("hoffmann_ratestate", "steps", n_apps=10, seed=12, duration=12.0,
                                speeds=RATE_STATE_SPEEDS, fixed=("v_0",))
    law = prepare(load_model("hoffmann_ratestate").law)
    return apps, truth, law, [fit_application(a, law) for a in apps]


def test_stribeck_law_is_fitted_by_nonlinear_least_squares(stribeck):
    apps, truth, law, fits = stribeck
    assert {f.strategy for f in fits} == {"algebraic"}
    assert all(f.status == "ok" for f in fits)
    err = np.abs(relative_errors(fits, truth, law.params))
    # measured: 0.02-0.4 % median; the acceptance bar is 10 %
    assert np.all(np.median(err, axis=0) < 0.02), np.median(err, axis=0)
    for f in fits:
        cov = np.asarray(f.covariance)
        assert cov.shape == (3, 3) and np.all(np.diag(cov) > 0) and np.allclose(cov, cov.T)
        lo, hi = f.bands["mu"]
        assert lo < 0 < hi and hi - lo < 0.02


def test_stribeck_on_a_constant_speed_is_not_invented(stribeck):
    apps, _, law, _ = stribeck
    app = apps[0]
    flat = type(app)(id=99, time=app.time, mu=0.4 + 0.0025 * np.random.default_rng(0).standard_normal(app.time.size),
                     temperature=app.temperature, normal_force=app.normal_force,
                     velocity=np.full(app.time.size, 3.0), rate_hz=app.rate_hz)
    fit = fit_application(flat, law)
    assert fit.status == "non-identifiable" and "not" in fit.reason
    assert any(np.isnan(v) for v in fit.params.values())


def test_rate_and_state_law_with_unmeasured_state_by_output_error(ratestate):
    apps, truth, law, fits = ratestate
    assert {f.strategy for f in fits} == {"output-error"}
    assert np.mean([f.status == "ok" for f in fits]) >= 0.9
    free = [p for p in law.params if p != "v_0"]
    err = np.abs(relative_errors(fits, truth, free))
    # measured: 1-3 % median; the acceptance bar is 15 %
    assert np.all(np.nanmedian(err, axis=0) < 0.08), dict(zip(free, np.nanmedian(err, axis=0)))
    assert all(f.params["v_0"] == 1.0 for f in fits)          # fixed: held at its default
    ok = [f for f in fits if f.status == "ok"]
    for f in ok:      # v_0 is fixed: no variance; the others have their Gauss-Newton variance
        var = dict(zip(law.params, np.diag(f.covariance)))
        assert var["v_0"] == 0 and all(var[p] > 0 for p in free)
    assert all(f.diagnostics["rmse_sim_mu"] < 0.003 for f in ok)


def test_shared_parameter_is_fitted_jointly(tmp_path):
    law = prepare(load_model("hoffmann_ratestate").law)
    law = type(law)(**{**law.__dict__, "shared": ("D_c",)})
    apps, truth = law_procedure("hoffmann_ratestate", "steps", n_apps=4, seed=13, duration=10.0,
                                speeds=RATE_STATE_SPEEDS, fixed=("v_0", "D_c"))
    fits = fit_procedure(apps, law)
    values = {f.params["D_c"] for f in fits if f.status == "ok"}
    assert len(values) == 1
    assert abs(values.pop() / truth["D_c"][0] - 1) < 0.05
    assert all("se_shared_D_c" in f.diagnostics for f in fits if f.status == "ok")


def test_a_strategy_the_law_cannot_meet_is_one_line(ratestate):
    apps, _, law, _ = ratestate
    with pytest.raises(UserError, match="equation error needs every state measured; theta") as info:
        fit_application(apps[0], law, {"strategy": "equation-error"})
    assert "\n" not in str(info.value)
    with pytest.raises(UserError, match="'algebraic' fits laws without states"):
        fit_application(apps[0], law, {"strategy": "algebraic"})


def _run(tmp_path, data, models):
    out = tmp_path / "study"
    code = main(["run", "--data", str(data), "--models", models, "--out", str(out), "--bootstrap", "40",
                 "--quiet", "--backend", "numpy"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "applications.csv") as fh:
        rows = list(csv.DictReader(fh))
    return summary, rows


@pytest.mark.parametrize("model, kind, speeds", [
    ("hoffmann_stribeck", "stop", (2.0, 4.0)),
    ("hoffmann_ratestate", "steps", RATE_STATE_SPEEDS),
])
@pytest.mark.slow
def test_run_on_a_procedure_that_excites_the_law(tmp_path, model, kind, speeds):
    apps, _ = law_procedure(model, kind, n_apps=5, seed=14, duration=10.0, speeds=speeds, fixed=("v_0",))
    data = tmp_path / "procedure.parquet"
    write_procedure(apps, data)
    summary, rows = _run(tmp_path, data, model)
    result = summary["results"][model]
    assert result["n_applications"] >= 4 and result["bands"] == ["mu"]
    assert 0.0 <= result["p_stable"]["min"] <= result["p_stable"]["nominal"] <= result["p_stable"]["max"] <= 1.0
    similarity = result["similarity"]
    assert similarity["quantity"] == "v_r" and similarity["s"] == pytest.approx(
        similarity["r_ref_model"] / similarity["p_ref_tribometer_w"])
    law = load_model(model).law
    for row in rows:
        if row["status"] == "ok":
            assert row["strategy"] in ("algebraic", "output-error")
            assert all(row[p] not in ("", "nan") for p in (s.name for s in law.params))
            assert float(row["band_mu_lo"]) <= 0 <= float(row["band_mu_hi"])


@pytest.mark.slow
def test_run_with_the_three_dof_mechanics(tmp_path):
    data = tmp_path / "procedure.parquet"
    synthesize(data, n_applications=4, seed=2, duration=20.0)
    summary, rows = _run(tmp_path, data, "hoffmann_coulomb,hoffmann3_coulomb")
    three = summary["results"]["hoffmann3_coulomb"]
    assert three["n_applications"] == 4
    ev = load_model("hoffmann3_coulomb").evaluator("numpy")
    assert ev.n_finite == 6
    for row in rows:
        if row["model"] == "hoffmann3_coulomb" and row["status"] == "ok":
            assert float(row["max_re_nominal"]) == pytest.approx(
                float(ev.max_real({"mu": float(row["mu"])})[0]), rel=1e-9, abs=1e-12)


def test_steady_state_without_closed_form_uses_the_rootfinder(tmp_path):
    """An unmeasured state whose steady state sympy cannot solve starts at casadi's root."""
    import modelgen
    from modelgen import paths
    from modelgen.identify.casadi_law import CasadiLaw

    text = (paths.models_dir() / "ratestate.toml").read_text()
    text = text.replace('rate = "1 - v_r*theta/D_c"', 'rate = "1 - v_r*theta/D_c - 0.3*tanh(theta)"')
    text = text[:text.index("[similarity]")]
    (tmp_path / "law.toml").write_text(text)
    (tmp_path / "hoffmann.toml").write_text((paths.models_dir() / "hoffmann.toml").read_text())
    (tmp_path / "m.toml").write_text('[model]\nname = "m"\nmechanics = "hoffmann.toml"\nfriction = "law.toml"\n')
    law = modelgen.load_model(tmp_path / "m.toml").law
    casadi_law = CasadiLaw(law)
    p = np.array([law.defaults[p.name] for p in law.params])
    theta = casadi_law.initial_state(p, [], [], [1.5])[0]
    assert 1 - 1.5 * theta / law.defaults["D_c"] - 0.3 * np.tanh(theta) == pytest.approx(0.0, abs=1e-12)
    assert 0 < theta < law.defaults["D_c"] / 1.5
