"""Admissible laws (law ``[admissible]``), per-application adequacy and the procedure verdict.

The negative control is a rig export written by ``benchmarks/nonlaw_rig.py`` (plain numpy,
not the project's synthesiser): stop brakings whose coefficient relaxes towards a
speed- and temperature-dependent level, heated by the friction power — not the
Ostermeyer law.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from benchmark_module import benchmark
import modelgen
from modelgen.errors import ModelFileError
from modelgen.identify import admissible

ROOT = Path(__file__).resolve().parents[1]


def _nonlaw_module():
    return benchmark('nonlaw_rig')


LAW = """
[law]
name = "cubic"
inputs = []
coefficient = "mu"

[parameters]
kr = { default = 2.0, unit = "1/s", description = "linear relaxation rate" }
cr = { default = 1.0, unit = "1/s", description = "cubic relaxation rate" }
m0 = { default = 0.4, unit = "-", description = "steady coefficient" }

[states.mu]
unit = "-"
description = "coefficient of friction"
rate = "-kr*(mu - m0) - cr*(mu - m0)**3"

[measured]
mu = "mu"
"""


def _law(tmp_path, admissible_table: str):
    """The sympy law of a law file alone (no mechanics to derive)."""
    from modelgen.symbolic.derive import friction_law
    from modelgen.symbolic.spec import read_law

    (tmp_path / "cubic.toml").write_text(LAW + textwrap.dedent(admissible_table))
    return friction_law(read_law(tmp_path / "cubic.toml"))[0]


def test_every_shipped_law_declares_where_it_is_physical():
    from modelgen.symbolic.spec import read_law

    laws = {path.stem: read_law(path) for path in (ROOT / "modelgen" / "models").glob("*.toml")
            if "\n[law]\n" in "\n" + path.read_text(encoding="utf-8")}
    assert {"coulomb", "ostermeyer", "stribeck", "ratestate"} <= set(laws)
    for name, law in laws.items():
        assert law.admissible.bounds, name
        assert law.admissible.relax == bool(law.states), name


def test_the_relax_condition_is_derived_from_the_law_also_when_its_jacobian_depends_on_the_state(tmp_path):
    law = _law(tmp_path, "[admissible]\nbounds = { cr = [0, inf] }\nrelax = true\n")
    # d(rate)/d(mu) = -kr - 3 cr (mu - m0)^2; at the steady state mu = m0 it is -kr
    assert admissible.law_eigenvalue(law, {"kr": 2.0, "cr": 1.0, "m0": 0.4}, {}, {"mu": 0.9}) == pytest.approx(-2.0)
    assert admissible.violations(law, {"kr": 2.0, "cr": 1.0, "m0": 0.4}, {}) == []
    broken = admissible.violations(law, {"kr": -0.5, "cr": -1.0, "m0": 0.4}, {})
    assert broken[0] == "cr = -1 < 0"
    assert "do not relax" in broken[1] and "+0.5 1/s" in broken[1]


@pytest.mark.parametrize("table, message", [
    ("[admissible]\nbounds = { kr = [3, inf] }\n", "key 'admissible.bounds.kr': the default 2 lies outside [3, inf]"),
    ("[admissible]\nbounds = { q = [0, 1] }\n", "key 'admissible.bounds.q': unknown parameter 'q'"),
    ("[admissible]\nrelax = 1\n", "key 'admissible.relax': expected true or false"),
    ("[admissible]\nsign = 1\n", "key 'admissible.sign': unknown key"),
    ("[[admissible.conditions]]\ncondition = \"kr > x\"\n", "unknown name 'x'"),
])
def test_a_malformed_admissible_table_is_one_line_naming_the_key(tmp_path, table, message):
    with pytest.raises(ModelFileError) as info:
        _law(tmp_path, table)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_a_condition_on_the_parameters_is_checked(tmp_path):
    law = _law(tmp_path, '[[admissible.conditions]]\ncondition = "kr > cr"\nreason = "kr must exceed cr"\n')
    assert admissible.violations(law, {"kr": 2.0, "cr": 1.0, "m0": 0.4}) == []
    assert admissible.violations(law, {"kr": 0.5, "cr": 1.0, "m0": 0.4}) == ["kr must exceed cr"]


@pytest.fixture(scope="module")
def nonlaw_study(tmp_path_factory):
    from modelgen.uq.study import StudyOptions, run_study

    module = _nonlaw_module()
    path = tmp_path_factory.mktemp("nonlaw") / "rig.csv"
    module.write(path, module.stop_brakings(8, seed=1))
    options = StudyOptions(models=("hoffmann_coulomb", "hoffmann_ostermeyer"), n_boot=50, identification_draws=0,
                           sweeps=False, extremes_check=False)
    return run_study(path, options=options)


@pytest.mark.slow
def test_a_law_that_does_not_describe_the_data_is_never_ok_outside_its_region_and_says_so(nonlaw_study):
    ms = nonlaw_study.models["hoffmann_ostermeyer"]
    bounds = modelgen.load_model("hoffmann_ostermeyer").law.admissible["bounds"]
    statuses = [r.status for r in ms.records]
    assert "inadmissible" in statuses
    for rec, value in zip(ms.records, ms.nominal):
        if rec.status == "ok":
            assert all(lo <= rec.params[p] <= hi for p, (lo, hi) in bounds.items())
            assert abs(value) < 1.0
        if rec.status == "inadmissible":
            assert "admissible region" in rec.reason or "unstable" in rec.reason
    r = nonlaw_study.summary["results"]["hoffmann_ostermeyer"]
    assert r["adequacy"]["verdict"] == "not adequate"
    assert r["p_stable"]["determined"] is False
    assert "does not describe these data" in nonlaw_study.summary["headline"]
    assert "not determined" in nonlaw_study.summary["headline"]
    # the structured residuals are measured, not assumed: most of the residual is systematic
    assert max(r["adequacy"]["median"]["structured"].values()) > 0.6


@pytest.mark.slow
def test_the_constant_law_beside_it_is_still_determined(nonlaw_study):
    r = nonlaw_study.summary["results"]["hoffmann_coulomb"]
    assert r["p_stable"]["determined"] is True and r["adequacy"]["verdict"] == "adequate"
    assert r["adequacy"]["residuals_tested"] is False
    assert np.isfinite(r["p_stable"]["nominal"])


def _own_data_records(duration: float):
    """Equation-error fits of the Ostermeyer law to 4 stop brakings it generated itself
    (``duration`` s each), their AppRecords and the generator's truth."""
    from lawdata import law_procedure
    from modelgen.identify.fit import fit_application, prepare
    from modelgen.uq.tasks import AppRecord

    model = modelgen.load_model("hoffmann_ostermeyer")
    law = prepare(model.law)
    # gamma / 4: the model-unit defaults at these speeds give a coefficient of 2-4, which the
    # measured-coefficient check ([0, 2]) rightly refuses; a quarter keeps it at 0.2-1.4
    apps, truth = law_procedure("hoffmann_ostermeyer", "stop", n_apps=4, seed=2, duration=duration,
                                speeds=(3.0, 8.0), nominal={"gamma": model.law.defaults["gamma"] / 4.0})
    fits = [fit_application(app, law) for app in apps]
    records = [AppRecord("m", f.application, f.status, f.reason, strategy=f.strategy,
                         adequacy={k: v for k, v in f.diagnostics.items() if k.startswith("adequacy_")}) for f in fits]
    return fits, records, truth


@pytest.mark.slow
def test_on_the_laws_own_data_the_verdict_is_adequate(monkeypatch):
    """The residual check's negative control: the law's own 30-s stops, fitted with the
    errors-in-variables check off (with it on, alpha, beta, gamma are rejected: the next test)."""
    from modelgen.identify import equation_error
    from modelgen.uq import adequacy as verdicts

    monkeypatch.setattr(equation_error, "MAX_EIV_BIAS", float("inf"))
    _, records, _ = _own_data_records(30.0)
    usable = np.array([r.status == "ok" for r in records])
    result = verdicts.verdict(records, usable, "Ostermeyer", True)
    assert result["verdict"] == "adequate", result["reasons"]
    assert all(v > 0.9 for v in result["median"]["r2"].values())


@pytest.mark.slow
def test_short_stops_whose_smoothing_is_biased_are_rejected_not_fitted_wrongly(monkeypatch):
    """10-s stops: the TV smoothing at its default weight leaves structure in raw - smoothed
    (lag-1 correlation 0.5-0.9), so every application is rejected with that reason. With the
    check switched off three of four equation-error fits come out ok; uncorrected they were 10-15
    standard errors from the truth, the correction for the smoothers' own bias (6-11 standard
    errors in every fit) leaves them within 1.6 (modelgen/identify/smoothing_bias.py). The
    fourth's correction does not settle, so it is fitted by output error, which starts on a grid
    fine enough for the law (it overflowed at its start on the 0.1-s grid before): within 2.9
    standard errors of the truth (epsilon; 1.3 or less for alpha, beta, gamma)."""
    from modelgen.identify import equation_error
    from modelgen.uq import adequacy as verdicts

    fits, records, _ = _own_data_records(10.0)
    assert all(f.status != "ok" and "the TV smoothing leaves structure in" in f.reason for f in fits)
    result = verdicts.verdict(records, np.zeros(len(records), dtype=bool), "Ostermeyer", True)
    assert result["verdict"] == "not identified" and "rejected" in result["reasons"][0]   # the law's own data

    monkeypatch.setattr(equation_error, "MAX_SMOOTHING_LAG1", 1.01)
    monkeypatch.setattr(equation_error, "MAX_EIV_BIAS", float("inf"))
    fits, _, truth = _own_data_records(10.0)
    # the correction's remaining error read as the whole tail of its iteration: one of the
    # four (alpha 0.63 standard errors left, 0.45 by the first term alone) does not settle
    assert all(f.status == "ok" for f in fits), [f.reason for f in fits]
    ok = [(i, f) for i, f in enumerate(fits) if f.strategy == "equation-error"]
    assert len(ok) == 3 and [f.strategy for f in fits].count("output-error") == 1
    worst = [max(abs(_z(f, truth, i, k)) for k in f.params) for i, f in ok]
    assert max(worst) < 2.5, worst
    assert all(max(abs(f.diagnostics[f"smoothing_bias_{k}"]) for k in f.params) > 5.0 for _, f in ok)
    (i, oe), = [(i, f) for i, f in enumerate(fits) if f.strategy == "output-error"]
    assert max(abs(_z(oe, truth, i, k)) for k in oe.params) < 3.5


def _z(fit, truth, i, k):
    return (fit.params[k] - truth[k][i]) / (abs(fit.params[k]) * fit.diagnostics[f"rel_se_{k}"])


@pytest.mark.slow
def test_coefficient_rate_parameters_biased_by_the_regressors_noise_are_rejected(monkeypatch):
    """The Ostermeyer law's own 60-s stops (speeds 3-8): the coefficient stays 20-50 ppm of
    its quasi-steady value, far inside its smoothing noise, so the regression of mu' on the
    smoothed mu, r*mu, T_p attenuates alpha, beta, gamma (errors in variables; exact
    derivatives change nothing, exact regressors remove it: benchmarks/bench_stop_calibration.py).
    Without the check the fits are ok and alpha 4.8-13 standard errors low after the first-order
    correction (the corrections' own noise in the standard errors): the estimate has the error's
    sign and exceeds one standard error, but is a lower
    bound (the corrected estimates are still low), and with the check on those parameters are
    rejected with the reason, never reported."""
    from modelgen.identify import equation_error

    monkeypatch.setattr(equation_error, "MAX_EIV_BIAS", float("inf"))
    fits, _, truth = _own_data_records(60.0)
    mu_rate = ("alpha", "beta", "gamma")
    for i, f in enumerate(fits):
        z = {k: _z(f, truth, i, k) for k in mu_rate}
        assert max(z.values()) < -2.5 and z["alpha"] < -4.5, z
        assert all(f.diagnostics[f"eiv_bias_{k}"] < -1.0 for k in mu_rate), f.diagnostics
        # a lower bound: the estimate corrected by it is still low
        assert all(z[k] < 0.0 for k in mu_rate), z
    monkeypatch.undo()
    fits, _, truth = _own_data_records(60.0)
    for f in fits:
        assert f.status == "non-identifiable" and "errors in variables" in f.reason, f.reason
        assert all(np.isnan(f.params[k]) for k in mu_rate)
        assert np.isfinite(f.params["epsilon"])


def test_an_application_whose_fitted_law_is_itself_unstable_is_never_counted_as_squeal():
    from modelgen.uq import study
    from modelgen.uq.tasks import AppRecord

    names = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")
    good = [0.1, 10.0, 0.0736, 0.5, 10.0, 20.0]
    growing = [-0.1, 10.0, 0.0736, 0.5, 10.0, 20.0]      # mu' grows on its own: -alpha (beta + |r|) > 0
    raw = np.array([[good], [growing]])                   # (n, P = 1, n_params), model units (s = 1)
    records = [AppRecord("hoffmann_ostermeyer", i + 1, "ok", "") for i in range(2)]
    model = modelgen.load_model("hoffmann_ostermeyer")
    evaluator = model.evaluator("auto")
    params = {k: raw[:, 0, j] for j, k in enumerate(names)}
    # the shipped law declares alpha >= 0, so its evaluator refuses the growing set itself ...
    assert "admissible region (alpha < 0)" in evaluator.validity(params)[1][1]
    assert np.isnan(evaluator.max_real(params)[1])
    # ... the check below is for a law whose own dynamics grow inside its declared signs:
    # the same set through an evaluator without the sign check
    evaluator.law_signs = ()
    step = study._EvaluatorStep(evaluator, "auto")
    nominal = step.max_real(params)
    # the evaluator refuses it itself now: the closed form's branch is one where the law grows
    # (before, its max Re was finite and positive: the model would have called it "squeal")
    assert np.isfinite(nominal[0]) and np.isnan(nominal[1])
    assert "friction law's own dynamics grow" in evaluator.validity(params)[1][1]
    values = nominal[:, None].copy()
    out = study._mark_unstable_laws(model.law, records, nominal, values, raw, np.ones(2), 0, names, step)
    assert records[0].status == "ok" and out[0] == nominal[0]
    assert records[1].status == "inadmissible" and np.isnan(out[1]) and np.isnan(values[1, 0])
    assert "the fitted law itself is unstable" in records[1].reason and "not brake squeal" in records[1].reason
    assert "closed form's branch" in records[1].reason, records[1].reason


FE_COULOMB = ROOT / "tests" / "data" / "fe_hoffmann" / "hoffmann_matrix_coulomb.toml"


def test_a_negative_coefficient_given_to_cea_is_refused_in_one_line_naming_the_option(tmp_path, capsys):
    # in this process (the exit status of the command line's process: test_warm_imports.py)
    from modelgen.cli import main

    assert main(["cea", str(FE_COULOMB), "--set", "mu=-0.3"]) == 2
    out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "--set mu=-0.3" in lines[0] and "mu = -0.3 < 0" in lines[0], err
    assert not out
    assert main(["cea", str(FE_COULOMB), "--set", "mu=0.3", "--format", "json"]) == 0
    capsys.readouterr()
    never = tmp_path / "never-written"
    assert main(["run", "--models", str(FE_COULOMB), "--set", "mu=-0.3", "--out", str(never)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--set mu=-0.3" in err and "mu = -0.3 < 0" in err, err
    assert not never.exists()


def test_a_matrix_model_never_evaluates_a_negative_coefficient_as_a_brake():
    model = modelgen.load_model(str(FE_COULOMB))
    ev = model.evaluator("sparse")
    valid, reason = ev.validity({"mu": np.array([0.3, -0.3])})
    assert valid.tolist() == [True, False]
    assert reason[0] == "" and "admissible region (mu = -0.3 < 0)" in reason[1]
    values = ev.max_real({"mu": np.array([0.3, -0.3])})
    assert np.isfinite(values[0]) and np.isnan(values[1])


def test_a_fitted_or_sampled_coefficient_outside_the_region_is_flagged_not_evaluated():
    from modelgen.uq import study
    from modelgen.uq.tasks import AppRecord

    law = modelgen.load_model("hoffmann_coulomb").law
    records = [AppRecord("hoffmann_coulomb", 1, "ok", "", params={"mu": 0.4}),
               AppRecord("hoffmann_coulomb", 2, "ok", "", params={"mu": -0.05}),
               AppRecord("hoffmann_coulomb", 3, "failed", "no data", params={"mu": -1.0})]
    study._mark_outside_region(law, records, ("mu",))
    assert [r.status for r in records] == ["ok", "inadmissible", "failed"]
    assert "mu = -0.05 < 0" in records[1].reason and "not evaluated as a brake" in records[1].reason
    assert records[2].reason == "no data"


def test_the_outside_phrases_follow_bounds_and_conditions_per_set(tmp_path):
    law = _law(tmp_path, """
        [admissible]
        bounds = { kr = [0.0, inf] }
        [[admissible.conditions]]
        condition = "cr < 10*kr"
        reason = "cubic rate far above the linear one"
        """)
    out = admissible.outside(law, {"kr": np.array([2.0, -1.0, 3.0]), "cr": np.array([5.0, 5.0, 40.0])})
    assert out == ["", "kr = -1 < 0", "cubic rate far above the linear one"]
    assert admissible.outside(law, {"kr": 2.0}) == [""]
    # in model units only the signs are checked (finite bounds and conditions are in the law's units)
    assert admissible.outside(law, {"kr": np.array([-1.0, 3.0]), "cr": np.array([5.0, 40.0])},
                              signs_only=True) == ["kr = -1 < 0", ""]


def test_the_shipped_laws_bounds_are_the_ones_the_docs_list():
    from modelgen.symbolic.spec import read_law

    bounds = {name: read_law(ROOT / "modelgen" / "models" / f"{name}.toml").admissible.bounds
              for name in ("coulomb", "stribeck", "ostermeyer", "ratestate")}
    assert bounds["coulomb"] == {"mu": (0.0, np.inf)} or bounds["coulomb"] == {"mu": [0.0, np.inf]}
    assert set(bounds["ratestate"]) == {"mu_0", "a", "D_c", "v_0"}      # b may be negative
    docs = (ROOT / "docs" / "model-files.md").read_text(encoding="utf-8")
    assert "rate-and-state `mu_0, a, D_c, v_0 ≥ 0`" in docs and "Coulomb `mu ≥ 0`" in docs


def test_a_symbolic_models_band_point_of_the_wrong_sign_is_not_evaluated_as_a_brake():
    from modelgen.uq import study

    model = modelgen.load_model("hoffmann_coulomb")
    ev = model.evaluator("auto")
    alone = ev.max_real({"mu": np.array([0.4, -0.3])})      # the evaluator alone refuses it too
    assert np.isfinite(alone[0]) and np.isnan(alone[1])
    assert ev.validity({"mu": -0.3})[1][0] == "outside the friction law's admissible region (mu < 0)"
    step = study._EvaluatorStep(ev, "auto", model.law)
    values = step.max_real({"mu": np.array([0.4, -0.3])})
    assert np.isfinite(values[0]) and np.isnan(values[1])
    reasons = step.reasons({"mu": np.array([0.4, -0.3])})
    assert reasons[0] == "" and "admissible region (mu = -0.3 < 0)" in reasons[1]


def test_the_ostermeyer_base_temperature_is_admissible_only_where_its_steady_coefficient_is_not_negative():
    """gamma*T0/beta is the steady coefficient at r -> 0: the region says T0 >= 0, as the
    declared sign does (it said T0 >= -273.15, which the sign contradicted)."""
    law = modelgen.load_model("hoffmann_ostermeyer").law
    assert admissible.outside(law, {"T0": np.array([20.0, -5.0])})[0] == ""
    assert "T0" in admissible.outside(law, {"T0": np.array([20.0, -5.0])})[1]
    valid, reason = modelgen.load_model("hoffmann_ostermeyer").evaluator().validity({"T0": [20.0, -5.0]})
    assert valid.tolist() == [True, False] and "T0 < 0" in reason[1]


def test_beyond_bounds_names_every_determined_parameter_outside_and_skips_the_undetermined():
    law = modelgen.load_model("hoffmann_ostermeyer").law
    lo = {k: b[0] for k, b in admissible.bounds(law).items()}
    assert lo["beta"] == 0.0 and lo["gamma"] == 0.0
    # a non-identifiable fit keeps its determined estimates: beta < 0 is named, the NaN
    # (undetermined) alpha is not judged, a parameter inside is not named
    got = admissible.beyond_bounds(law, {"alpha": float("nan"), "beta": -1009.4, "gamma": -2.0, "delta": 0.08})
    assert got == ["beta = -1009 < 0", "gamma = -2 < 0"]
    assert admissible.beyond_bounds(law, {"beta": 2000.0, "gamma": 9.0}) == []
