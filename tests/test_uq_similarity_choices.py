"""Operating point, similarity and the constant/dynamic decomposition: choices and their consequences."""

import csv
import json
from types import SimpleNamespace

import numpy as np
import pytest

import modelgen
from modelgen import paths
from modelgen.cli import main
from modelgen.data import scaling
from modelgen.errors import UserError
from modelgen.uq import decomposition, operating

NAMES = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")


def _fake(name, label, nominal):
    return SimpleNamespace(name=name, label=label, nominal=np.asarray(nominal, dtype=float))


def test_decomposition_parts_add_up_to_the_total_per_application():
    rng = np.random.default_rng(4)
    n = 57
    own, frozen, rich = (rng.normal(0.0, 0.02, n) for _ in range(3))
    own[3], frozen[10], rich[20] = np.nan, np.nan, np.nan          # left out of the common set
    d = decomposition.decompose(_fake("c", "Coulomb", own), _fake("o", "Ostermeyer", rich), frozen)
    common = np.isfinite(own) & np.isfinite(frozen) & np.isfinite(rich)
    a, b, c = own[common] < 0, frozen[common] < 0, rich[common] < 0
    assert d["n_common"] == n - 3
    assert d["mu_definition"] == pytest.approx(100 * (b.mean() - a.mean()), abs=1e-12)
    assert d["friction_dynamics"] == pytest.approx(100 * (c.mean() - b.mean()), abs=1e-12)
    assert d["mu_definition"] + d["friction_dynamics"] == pytest.approx(d["total"], abs=1e-12)
    assert d["flips"]["mu_definition"] == {"to_stable": int(np.sum(b & ~a)), "to_unstable": int(np.sum(~b & a))}
    words = decomposition.sentence(d, "Coulomb", "Ostermeyer")
    assert f"{d['mu_definition']:+.1f} come from the definition of μ" in words
    missing = decomposition.decompose(_fake("c", "C", own), _fake("o", "O", rich), None, "not the same mechanics")
    assert missing == {"available": False, "reason": "not the same mechanics"}


def test_steady_coefficient_is_the_laws_steady_state_at_the_operating_point():
    model = modelgen.load_model("hoffmann_ostermeyer")
    ev = model.evaluator("numpy")
    params = {"alpha": np.array([0.1, 0.2]), "beta": np.array([10.0, 14.0]), "gamma": np.array([0.0736, 0.09]),
              "delta": np.array([0.5, 0.4]), "epsilon": np.array([10.0, 7.0]), "T0": np.array([20.0, 30.0])}
    mu0 = operating.steady_coefficient(model, params, ev)
    eq = ev.equilibrium(params)
    np.testing.assert_allclose(mu0, eq["mu"], rtol=1e-12)
    r = model.parameters["k2"] * -eq["x2"] * model.parameters["v_belt"]              # |F_n v_r| at rest
    closed = params["gamma"] * (params["T0"] + params["epsilon"] * r) / (params["beta"] + r)
    np.testing.assert_allclose(mu0, closed, rtol=1e-10)
    assert mu0[0] == pytest.approx(0.3999, abs=1e-4)                                  # the law file's comment
    # a constant law: the coefficient is its parameter
    np.testing.assert_allclose(operating.steady_coefficient(modelgen.load_model("hoffmann_coulomb"),
                                                            {"mu": np.array([0.3, 0.45])}),
                               [0.3, 0.45])


def test_slow_friction_dynamics_tend_to_the_constant_law_at_mu0():
    """Rates 1e-4 times slower (the law file's time exponents): the dynamic model's unstable
    mode is the constant-coefficient model's at mu_0; its stable sets keep only the slow
    friction eigenvalues just below zero."""
    model = modelgen.load_model("hoffmann_ostermeyer")
    law = model.symbolic.friction_law
    ev, coulomb = model.evaluator("numpy"), modelgen.load_model("hoffmann_coulomb").evaluator("numpy")
    gamma = np.linspace(0.06, 0.09, 9)
    params = {"alpha": np.full(9, 0.1), "beta": np.full(9, 10.0), "gamma": gamma, "delta": np.full(9, 0.5),
              "epsilon": np.full(9, 10.0), "T0": np.full(9, 20.0)}
    mu0 = operating.steady_coefficient(model, params, ev)
    frozen = coulomb.max_real({"mu": mu0})
    slow = ev.max_real(scaling.to_model_units(params, 1.0, law, time_factor=1e-4))
    assert np.any(frozen > 0) and np.any(frozen < 0)
    unstable = frozen > 0
    np.testing.assert_allclose(slow[unstable], frozen[unstable], rtol=2e-3)
    assert np.all((slow[~unstable] < 0) & (slow[~unstable] > -1e-3))
    # at f = 1 the dynamics differ from the frozen limit
    assert not np.allclose(ev.max_real(params), frozen, rtol=1e-2)


def _tiny(tmp_path_factory):
    from modelgen.data import synthesize

    path = tmp_path_factory.mktemp("tiny") / "tiny.parquet"
    synthesize(path, n_applications=10, seed=5, duration=10.0)
    return path


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return _tiny(tmp_path_factory)


def _run(data, out, *extra):
    code = main(["run", "--data", str(data), "--out", str(out), "--quiet", "--bootstrap", "50",
                 "--no-extremes-check", "--identification-draws", "20", *extra])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "applications.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r["model"] == "hoffmann_ostermeyer" and r["max_re_nominal"] != ""]
    return summary, rows


@pytest.mark.slow
@pytest.mark.parametrize("choice", ["per-application", "model"])
def test_operating_point_choices_run_end_to_end(tiny, tmp_path, choice):
    # only the Ostermeyer law is asserted on: the study of that one model is enough
    summary, rows = _run(tiny, tmp_path / choice, "--operating-point", choice, "--models", "hoffmann_ostermeyer")
    res = summary["results"]["hoffmann_ostermeyer"]
    assert summary["operating_point"]["choice"] == choice == res["similarity"]["choice"]
    assert summary["provenance"]["options"]["operating_point"] == choice
    assert rows and res["n_applications"] == len(rows)
    s = np.array([float(r["scale_factor"]) for r in rows])
    exps = modelgen.load_model("hoffmann_ostermeyer").symbolic.friction_law.similarity["exponents"]
    for k in NAMES:
        expected = np.array([float(r[k]) for r in rows]) * s ** exps[k]["quantity"]
        np.testing.assert_allclose([float(r[f"{k}_model"]) for r in rows], expected, rtol=1e-12)
    if choice == "model":
        assert np.all(s == 1.0) and res["similarity"]["s"] == 1.0
    else:
        # each application's own factor: the fixed point s_i = q_model(s_i) / q_i over its own mean
        # load-speed product q_i, where the model's coefficient is the law's steady value at q_i
        # (Hoffmann statics by hand: K11 x1 + (K12 + mu k2) x2 = 0, K21 x1 + K22 x2 = -m g)
        from modelgen.data import open_procedure

        law = modelgen.load_model("hoffmann_ostermeyer").symbolic.friction_law
        q = {a.id: scaling.application_quantity(a, law) for a in open_procedure(tiny).applications()}

        # the operating point's law: the median of the applications fitted ok
        law_used = res["similarity"]["law"]
        fitted = [r for r in rows if r["status"] == "ok"]
        assert law_used["source"] == "fitted median" and law_used["n_applications"] == len(fitted)
        p = {k: float(np.median([float(r[k]) for r in fitted])) for k in NAMES}
        assert law_used["parameters"] == pytest.approx(p, rel=1e-12)

        def fixed_point(q_i):
            mu = p["gamma"] * (p["T0"] + p["epsilon"] * q_i) / (p["beta"] + q_i)
            x2 = np.linalg.solve([[17.5 + 5.0, -5.0 + mu * 18.0], [-5.0, 18.0 + 5.0]], [0.0, -9.81])[1]
            return -18.0 * x2 / q_i

        np.testing.assert_allclose(s, [fixed_point(q[int(r["application"])]) for r in rows], rtol=1e-10)
        assert np.ptp(s) > 0 and res["similarity"]["s_per_application"]["min"] <= s.min()
    choices = res["reference_sensitivity"]["choices"]
    assert choices[choice]["p_stable"] == res["p_stable"]["nominal"]
    assert res["time_scale_sweep"]["available"]


def test_choices_that_need_a_similarity_are_refused_before_any_work(tmp_path, capsys):
    text = (paths.models_dir() / "stribeck.toml").read_text()
    (tmp_path / "law.toml").write_text(text[:text.index("[similarity]")])
    (tmp_path / "hoffmann.toml").write_text((paths.models_dir() / "hoffmann.toml").read_text())
    (tmp_path / "m.toml").write_text('[model]\nname = "m"\nmechanics = "hoffmann.toml"\nfriction = "law.toml"\n')
    for choice in ("median", "per-application"):
        code = main(["run", "--models", str(tmp_path / "m.toml"), "--out", str(tmp_path / "out"), "--quiet",
                     "--operating-point", choice])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "law.toml" in err
        assert f"--operating-point {choice}: friction law 'stribeck' has inputs (v_r)" in err
        assert "--operating-point model" in err
        assert not (tmp_path / "out").exists()
    operating.check_declarations([modelgen.load_model(tmp_path / "m.toml")], "model")   # needs none
    with pytest.raises(UserError, match="unknown choice 'typical'"):
        operating.check_choice("typical")


@pytest.fixture(scope="module")
def per_application(tiny):
    """One study of the tiny procedure for the two tests below: each application at its own
    operating point, the extremes check run, the sweeps with a brake frequency of 2500 Hz.
    (A whole study, 9 s warm: both tests are marked slow.)"""
    from modelgen.uq.study import StudyOptions, run_study

    return run_study(tiny, options=StudyOptions(n_boot=20, operating_point="per-application",
                                                identification_draws=0, brake_frequency=2500.0))


@pytest.mark.slow
def test_extremes_objective_reproduces_the_grid_refits(per_application):
    """The check's objective (the records' refit data, batched in the driver, each
    application's own scale factor) gives the max Re the workers' grid refits gave."""
    from modelgen.uq import checks

    for ms in per_application.models.values():
        objective, reason = checks.refit_objective(ms, ms.scale)
        assert objective is not None, reason
        # applications borrowing from the population have no band and no refit data; an
        # output-error fit (equation error's retry on a short record) has none either: its
        # objective is NaN there and the check keeps the grid's value
        usable = [i for i in np.flatnonzero(np.isfinite(ms.nominal)) if not ms.records[i].borrowed]
        apps = np.array([i for i in usable if getattr(ms.records[i], "refitter", None) is not None])
        without = [i for i in usable if i not in apps]
        assert apps.size >= 3 and all(ms.records[i].strategy == "output-error" for i in without)
        assert np.all(np.isnan(objective(np.array(without, dtype=int), np.zeros((len(without), ms.grid.dim)))))
        lo = np.array([[ms.records[i].bands[b][0] for b in ms.band_names()] for i in apps])
        hi = np.array([[ms.records[i].bands[b][1] for b in ms.band_names()] for i in apps])
        shifts = np.stack([ms.grid.shifts(np.minimum(a, 0), np.maximum(b, 0)) for a, b in zip(lo, hi)])
        got = objective(np.repeat(apps, len(ms.grid)), shifts.reshape(-1, ms.grid.dim))
        np.testing.assert_allclose(got.reshape(apps.size, -1), ms.values[apps], rtol=1e-7, atol=1e-10)
        assert ms.summary["fuzzy"]["extremes_check"]["run"]


def test_decomposition_in_three_parts_with_intervals_and_smoothed_estimates():
    rng = np.random.default_rng(8)
    n = 120
    own, steady, mapped, rich = (rng.normal(0.0, 0.02, n) + shift for shift in (0.0, 0.004, 0.006, 0.007))
    d = decomposition.decompose(_fake("c", "Coulomb", own), _fake("o", "Ostermeyer", rich), mapped,
                                own_level=steady, block_length=4.0, seed=1)
    a, b1, b2, c = (x < 0 for x in (own, steady, mapped, rich))
    assert d["steady_state_mu"] == pytest.approx(100 * (b1.mean() - a.mean()), abs=1e-12)
    assert d["similarity_extrapolation"] == pytest.approx(100 * (b2.mean() - b1.mean()), abs=1e-12)
    assert d["friction_dynamics"] == pytest.approx(100 * (c.mean() - b2.mean()), abs=1e-12)
    parts = ("steady_state_mu", "similarity_extrapolation", "friction_dynamics")
    assert sum(d[k] for k in parts) == pytest.approx(d["total"], abs=1e-12)
    assert d["mu_definition"] == pytest.approx(d["steady_state_mu"] + d["similarity_extrapolation"], abs=1e-12)
    for k in parts:
        ci = d["intervals"][k]
        assert ci["lo"] <= d[k] <= ci["hi"] and ci["std"] > 0
    # the smoothed estimate: the indicator replaced by Phi(-m / h), computed here independently
    from scipy.stats import norm

    h = d["smoothed"]["bandwidth"]
    expected = 100 * np.mean(norm.cdf(-rich / h) - norm.cdf(-mapped / h))
    assert d["smoothed"]["friction_dynamics"] == pytest.approx(expected, rel=1e-9)
    words = decomposition.sentence(d, "Coulomb", "Ostermeyer")
    assert "similarity extrapolation" in words and "block-bootstrap intervals" in words


@pytest.mark.slow
def test_physical_time_scale_is_the_mode_frequency_over_the_brake_frequency(per_application):
    ms = per_application.models["hoffmann_ostermeyer"]
    sweep = ms.summary["time_scale_sweep"]
    phys = sweep["physical_time_scale"]
    mode = sweep["frozen_limit"]["mode_frequency_hz"]
    assert phys["factor"] == pytest.approx(mode / 2500.0, rel=1e-12)
    assert phys["factor_band"] == pytest.approx([mode / 16000.0, mode / 1000.0], rel=1e-12)
    again = operating.time_scale_sweep(ms, ms.scale, factors=(phys["factor"], 1.0))
    assert phys["p_stable"] == pytest.approx(again["p_stable"][0], abs=1e-12)
    # a brake squealing at kHz sees the friction state frozen
    assert phys["p_stable"] == pytest.approx(sweep["frozen_limit"]["p_stable"], abs=0.05)
