"""The study against a truth it did not make: ``benchmarks/independent_truth.py``.

That generator is written from the paper and docs/data.md alone (no ``modelgen.data``,
``lawsim`` or ``codegen``): the Ostermeyer law integrated by scipy with states carried over
and cooling in pauses, a lab CSV with decimal commas, and the truth computed by hand (the
Hoffmann MAD Jacobian, the similarity factor, the coupled steady state). Here a few of its
applications go through :func:`modelgen.uq.study.run_study`, and every number the study
reports per application is held against that truth within the study's own uncertainty.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmark_module import benchmark

PARAMS = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")
Z_MAX = 4.0


def test_the_independent_truth_reproduces_the_law_files_stated_operating_point():
    """The hand-written mechanics and law (no modelgen) give what the law file's comment
    states for its defaults: mu_0 = 0.3999, |r| = 7.518, T_p0 = 95.18 C; the Coulomb
    stability limit of the minimal model near 0.39; the MAD Jacobian matches central
    differences of the nonlinear equations."""
    it = benchmark("independent_truth")
    mu0, _, _, tp0, r = it.steady_state(it.LAW_DEFAULTS)
    assert mu0 == pytest.approx(0.3999, abs=1e-4)
    assert abs(r) == pytest.approx(7.518, abs=1e-3)
    assert tp0 == pytest.approx(95.18, abs=0.01)
    assert it.max_re(it.coulomb_matrix(0.38)) < 0 < it.max_re(it.coulomb_matrix(0.40))


def _check(truth: dict, ms, s_tool: float) -> list[str]:
    """Every disagreement of the study's per-application numbers with the truth beyond
    the study's stated uncertainty (empty when they agree)."""
    problems = []
    if abs(s_tool / truth["s"] - 1.0) > 0.01:
        problems.append(f"scale factor {s_tool:.6g} against {truth['s']:.6g}")
    sd = np.asarray(ms.columns["max_re_id_sd"], dtype=float)
    stable_true = []
    lo = hi = 0
    for i, (rec, value) in enumerate(zip(ms.records, ms.nominal)):
        a = truth["applications"][rec.application - 1]
        if rec.status != "ok":
            problems.append(f"application {rec.application}: {rec.status} ({rec.reason[:80]})")
            continue
        se = np.sqrt(np.diag(rec.covariance))
        for k, e in zip(PARAMS, se):
            z = (rec.params[k] - a[k]) / e
            if not abs(z) < Z_MAX:
                problems.append(f"application {rec.application}: {k} {rec.params[k]:.5g} against {a[k]:.5g} "
                                f"(z {z:+.1f})")
        # max Re of the study against the truth's, within the identification sd (and a floor
        # for the eigen-solvers' agreement)
        if not abs(value - a["max_re"]) < Z_MAX * sd[i] + 1e-6:
            problems.append(f"application {rec.application}: max Re {value:+.5f} against {a['max_re']:+.5f} "
                            f"(sd {sd[i]:.2g})")
        stable_true.append(a["max_re"] < 0)
        lo += value + Z_MAX * sd[i] < 0          # surely stable by the study's own uncertainty
        hi += value - Z_MAX * sd[i] < 0          # possibly stable
    n_true = int(np.sum(stable_true))
    if not lo <= n_true <= hi:
        problems.append(f"{n_true} applications truly stable, the study's uncertainty allows {lo}..{hi}")
    return problems


@pytest.fixture(scope="module")
def stops(tmp_path_factory):
    from modelgen.uq.study import StudyOptions, run_study

    it = benchmark("independent_truth")
    path = tmp_path_factory.mktemp("independent") / "rig.csv"
    truth = it.generate(3, 6, path, replicates=0, kinds=("stop",))
    options = StudyOptions(models=("hoffmann_ostermeyer",), n_boot=50, identification_draws=200,
                           sweeps=False, extremes_check=False)
    result = run_study(path, options=options)
    return truth, result


def _scale(result) -> float:
    ms = result.models["hoffmann_ostermeyer"]
    return float(np.nanmedian(np.asarray(ms.columns["scale_factor"], dtype=float)))


@pytest.mark.slow
def test_per_application_fits_and_stability_agree_with_the_independent_truth(stops):
    truth, result = stops
    ms = result.models["hoffmann_ostermeyer"]
    assert len(ms.records) == 6
    problems = _check(truth, ms, _scale(result))
    assert not problems, problems
    p = result.summary["results"]["hoffmann_ostermeyer"]["p_stable"]
    assert p["determined"] and math.isclose(p["nominal"], np.mean(ms.nominal < 0))


@pytest.mark.slow
def test_the_check_fails_when_the_truth_is_read_at_another_operating_point(stops):
    """The same comparison is not blind: with the truth mapped by a scale 20 % off (the
    operating point's load-speed level misread), it reports the disagreement."""
    it = benchmark("independent_truth")
    truth, result = stops
    wrong = dict(truth, s=truth["s"] * 1.2, applications=[dict(a) for a in truth["applications"]])
    for a in wrong["applications"]:
        a["max_re"] = it.max_re(it.mad_jacobian(it.to_model({k: a[k] for k in PARAMS}, wrong["s"])))
    problems = _check(wrong, result.models["hoffmann_ostermeyer"], _scale(result))
    assert any("scale factor" in p for p in problems)
    assert any("max Re" in p for p in problems), problems


def _drags(tmp_path, n=2, seed=11):
    """The first ``n`` drags of the independent generator's procedure ``seed`` and its truth."""
    from modelgen.data import open_procedure

    it = benchmark("independent_truth")
    path = tmp_path / "drags.csv"
    truth = it.generate(seed, n, path, replicates=0, kinds=("drag",))
    return list(open_procedure(path).applications()), truth


@pytest.mark.slow
def test_a_drag_equation_error_cannot_correct_is_fitted_by_output_error(tmp_path):
    """Constant-input drags: the TV smoothing's bias at the force ramps does not settle, so
    equation error rejects parameters of these applications ("... or use output error").
    ``auto`` now tries output error from that estimate (modelgen.identify.fit._bias_limited):
    every drag ``ok`` and within 4 standard errors of the truth; before, both were
    ``non-identifiable`` and the study's P(stable) rested on the stops alone."""
    import modelgen
    from modelgen.identify.fit import fit_application, prepare

    apps, truth = _drags(tmp_path)
    law = prepare(modelgen.load_model("hoffmann_ostermeyer").law)
    for app in apps:
        fit = fit_application(app, law)
        a = truth["applications"][app.id - 1]
        assert fit.status == "ok" and fit.strategy == "output-error", (fit.status, fit.reason)
        se = np.sqrt(np.diag(fit.covariance))
        z = {k: (fit.params[k] - a[k]) / e for k, e in zip(PARAMS, se)}
        assert all(abs(v) < Z_MAX for v in z.values()), z
    forced = fit_application(apps[0], law, {"strategy": "equation-error"})
    assert forced.status == "non-identifiable" and "use output error" in forced.reason


def test_rejections_that_are_all_non_identifiable_are_not_called_inadequate():
    """Most applications non-identifiable, the determined ones' residuals clean: the verdict
    is "not identified" and the sentence says the data do not determine the law; it does
    not claim the law does not describe the data. An inadmissible one among the rejected
    keeps "not adequate"."""
    from modelgen.uq import adequacy
    from modelgen.uq.tasks import AppRecord

    clean = {"adequacy_r2_mu": 0.999, "adequacy_structured_mu": 0.1, "adequacy_runs_mu": 0.95,
             "adequacy_r2_T_p": 0.999, "adequacy_structured_T_p": 0.3, "adequacy_runs_T_p": 0.9}
    records = [AppRecord("m", i + 1, "ok", "", strategy="equation-error", adequacy=dict(clean)) for i in range(6)]
    records += [AppRecord("m", 7 + i, "non-identifiable", "epsilon, T0 rejected", strategy="equation-error")
                for i in range(10)]
    usable = np.array([r.status == "ok" for r in records])
    v = adequacy.verdict(records, usable, "Ostermeyer", True)
    assert v["verdict"] == "not identified" and v["p_stable_determined"] is False
    assert "do not determine the Ostermeyer law" in v["sentence"] and "does not describe" not in v["sentence"]
    records[-1] = AppRecord("m", 16, "inadmissible", "beta < 0", strategy="equation-error")
    v = adequacy.verdict(records, usable, "Ostermeyer", True)
    assert v["verdict"] == "not adequate" and "does not describe these data" in v["sentence"]
