"""The uncertainty study on a matrix (FE) model: the shipped pad-on-strip example end to end."""

import csv
import json

import numpy as np
import pytest

import modelgen
from modelgen.cli import main
from modelgen.fe.example import write_example
from modelgen.fe.study import FEStability, FEStudyOptions, stratified, unstable_modes
from modelgen.runtime.executor import Executor

RANGE = (30.0, 90.0)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return write_example(tmp_path_factory.mktemp("fe_study"))


@pytest.fixture(scope="module")
def procedure(tmp_path_factory):
    from modelgen.data import synthesize

    path = tmp_path_factory.mktemp("fe_proc") / "small.parquet"
    synthesize(path, n_applications=6, seed=2, duration=4.0)
    return path


@pytest.fixture(scope="module")
def study(files, procedure, tmp_path_factory):
    """The Coulomb example over a speed range, with the circulatory term scaled so that
    part of the procedure is unstable; outputs written. (A whole FE study with its report:
    the tests on it, like the command-line studies below, are marked slow.)"""
    from modelgen.report.write import write_outputs
    from modelgen.uq.study import StudyOptions, run_study

    options = StudyOptions(models=(str(files["coulomb"]),), alphas=(0.0, 1.0), n_boot=50, seed=4,
                           fe=FEStudyOptions(values={"kappa_R": 1.5}, ranges={"Omega": RANGE}, map_points=5,
                                             checks=2, levels=2))
    result = run_study(procedure, options=options)
    out = tmp_path_factory.mktemp("fe_out")
    write_outputs(result, out)
    return result, out


@pytest.mark.slow
def test_every_application_at_its_own_speed_and_the_reduced_error_measured(files, study):
    result, _ = study
    ms = result.models["pad_on_strip_coulomb"]
    fe = ms.summary["fe"]
    assert fe["operating"]["Omega"]["kind"] == "range" and fe["operating"]["kappa_R"] == {"kind": "fixed",
                                                                                          "value": 1.5}
    assert fe["operating"]["R"] == {"kind": "default", "value": 0.15}      # every mechanics parameter is listed
    assert set(fe["operating"]) == set(ms.fe.model.spec.mechanics.parameters)
    assert fe["coefficient"]["enters"] == ["K: (kappa_R*mu)*KR"]
    speeds = np.array([ms.fe.row(r.application)["Omega"] for r in ms.records])
    # stratified: one speed in each sixth of the range
    assert np.array_equal(np.sort(np.floor((speeds - RANGE[0]) / (RANGE[1] - RANGE[0]) * 6)), np.arange(6))
    reduced = fe["reduced"]
    assert reduced["snapshot_vectors"] > reduced["dimension"] > 20 and len(reduced["snapshots"]) == 4
    check = reduced["check"]
    assert len(check["points"]) == 2 and check["verdicts_agree"] and check["error_max"] < 1e-6
    # the nominal max Re of every application equals a full solve at its coefficient and speed
    model = modelgen.load_model(files["coulomb"])
    mu = ms.params_model["mu"]
    full = model.evaluator().max_real({"mu": mu, "Omega": speeds, "kappa_R": 1.5})
    assert np.all(np.isfinite(ms.nominal))
    np.testing.assert_allclose(ms.nominal, full, rtol=0, atol=1e-4)
    assert np.sign(ms.nominal).tolist() == np.sign(full).tolist()
    p = ms.summary["p_stable"]
    assert p["nominal"] == np.mean(full < 0) and 0 < p["nominal"] < 1 and p["min"] <= p["nominal"] <= p["max"]


@pytest.mark.slow
def test_unstable_modes_map_and_outputs(study):
    result, out = study
    ms = result.models["pad_on_strip_coulomb"]
    fe = ms.summary["fe"]
    modes = fe["unstable_modes"]
    unstable = int(np.sum(ms.nominal > 0))
    assert modes and sum(m["applications"] for m in modes) >= unstable
    for m in modes:
        assert 0 < m["growth_rate"]["min"] <= m["growth_rate"]["max"] <= ms.nominal.max() + 1e-9
        assert 0 < m["frequency_hz"]["min"] <= m["frequency_hz"]["max"] < 5000.0 / (2 * np.pi)
    assert ms.fe.map.max_real.shape == (5, 5) and fe["stability_map"]["axes"] == ["Omega", "mu"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["results"]["pad_on_strip_coulomb"]["fe"]["reduced"]["check"]["verdicts_agree"]
    assert summary["provenance"]["evaluators"]["pad_on_strip_coulomb"] == "reduced"
    png = (out / "stability_map_pad_on_strip_coulomb.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader((out / "applications.csv").open()))
    assert [float(r["Omega"]) for r in rows] == pytest.approx([ms.fe.row(r.application)["Omega"]
                                                               for r in ms.records])
    html = (out / "report.html").read_text()
    assert "Finite-element brake" in html and "Unstable modes" in html and "aleatory range" in html
    assert "stability_map_pad_on_strip_coulomb.png" in html


def test_full_solver_over_an_executor_agrees_with_the_reduced_step(files):
    model = modelgen.load_model(files["coulomb"])
    sets = {"mu": np.array([0.45, 0.55, 0.6, 0.7])}
    apps = np.array([1, 1, 2, 2])
    nominal = np.array([True, False, True, False])
    options = dict(ranges={"Omega": RANGE}, map_points=0, checks=1, levels=2)
    full = FEStability(model, FEStudyOptions(solver="full", **options), seed=1, executor=Executor())
    reduced = FEStability(model, FEStudyOptions(**options), seed=1)
    a, b = full.max_real(sets, apps, nominal), reduced.max_real(sets, apps, nominal)
    assert full.row(1) == reduced.row(1) and full.row(1)["Omega"] != full.row(2)["Omega"]
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-4)
    assert np.sign(a).tolist() == np.sign(b).tolist()
    fs = full.summary()
    assert fs["full_solves"]["n"] == 4 and fs["full_solves"]["incomplete"] == 0 and "reduced" not in fs
    assert full.describe() == "sparse" and reduced.describe() == "reduced"


def test_the_sensitivity_checks_full_solve_skips_the_condition_numbers(files, monkeypatch):
    """The sensitivity check compares max Re only: its full solve runs without condition
    numbers (tolerances NaN), and its eigenvalues are those of a solve with them."""
    model = modelgen.load_model(files["coulomb"])
    options = FEStudyOptions(ranges={"Omega": RANGE}, map_points=0, checks=1, levels=2, sensitivity={"kappa_R": (1.2,)})
    stability = FEStability(model, options, seed=1)
    calls = []
    solve_sets = stability.full.solve_sets

    def spy(P, region, *args, **kwargs):
        results = solve_sets(P, region, *args, **kwargs)
        calls.append((kwargs.get("accuracy", True), P, results))
        return results

    monkeypatch.setattr(stability.full, "solve_sets", spy)
    stability.max_real({"mu": np.array([0.45, 0.55, 0.6, 0.7])}, np.array([1, 1, 2, 2]),
                       np.array([True, False, True, False]))
    accuracy, P, results = calls[-1]  # the last full solve: the sensitivity check
    assert accuracy is False and np.isnan(results[0].tolerances).all()
    assert all(a for a, _, _ in calls[:-1])  # the held-back checks keep theirs (the study's tolerance)
    again = model.evaluator().solve_sets(P, stability.region)
    assert np.isfinite(again[0].tolerances[0])          # the sign-deciding top eigenvalue's accuracy
    assert np.array_equal(results[0].eigenvalues, again[0].eigenvalues)
    check = stability.report["sensitivity"][1]["check"]
    assert check["max_real_full"] == float(again[0].eigenvalues.real.max())


def test_mode_grouping_and_stratified_draws():
    lam = [np.array([2.0 + 2 * np.pi * 1000j, -1 + 5j, 1.0 - 2 * np.pi * 1000j]),
           np.array([3.0 + 2 * np.pi * 1010j, 0.5 + 2 * np.pi * 3000j])]
    modes = unstable_modes(lam, [7, 8])
    assert [round(m["frequency_hz"]["median"]) for m in modes] == [1005, 3000]
    assert modes[0]["applications"] == 2 and modes[0]["growth_rate"]["max"] == 3.0
    values = stratified(10, 2.0, 4.0, np.random.default_rng(0))
    assert np.array_equal(np.sort(np.floor((values - 2.0) / 0.2)), np.arange(10))


@pytest.mark.parametrize("args, words", [
    (["--range", "Omega=90:30"], "LO must be below HI"),
    (["--range", "Omega"], "NAME=LO:HI"),
    (["--set", "kappa_R=abc"], "not a number"),
    (["--set", "nosuch=1"], "not a mechanics parameter"),
    (["--set", "Omega=50", "--range", "Omega=30:90"], "fix it or range it"),
    (["--mc", "10"], "Monte Carlo is not available"),
])
def test_bad_fe_options_are_one_line(files, tmp_path, capsys, args, words):
    out = tmp_path / "out"
    assert main(["run", "--models", str(files["coulomb"]), "--out", str(out), "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and not out.exists()


@pytest.mark.parametrize("args", [["--range", "v_belt=1:2"], ["--fe-solver", "full"]])
def test_fe_options_need_a_matrix_model(tmp_path, capsys, args):
    assert main(["run", "--models", "hoffmann_coulomb", *args, "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "matrix (FE) models" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("checks", [0, 2])
def test_the_console_p_stable_line_says_when_the_reduced_models_error_is_not_measured(procedure, tmp_path, checks,
                                                                                      capsys):
    from pathlib import Path

    model = Path(__file__).parent / "data" / "fe_hoffmann" / "hoffmann_matrix_coulomb.toml"
    out = tmp_path / "out"
    code = main(["run", "--data", str(procedure), "--models", str(model), "--fe-checks", str(checks), "--fe-map", "0",
                 "--bootstrap", "50", "--no-sweeps", "--identification-draws", "0", "--no-extremes-check",
                 "--out", str(out)])
    stdout, stderr = capsys.readouterr()
    assert code == 0, stderr
    line = next(x for x in stdout.splitlines() if x.startswith("hoffmann_matrix_coulomb: P(stable) = "))
    summary = json.loads((out / "summary.json").read_text())["results"]["hoffmann_matrix_coulomb"]["fe"]
    measured = bool(summary["reduced"]["check"]["points"])
    assert measured == bool(checks)
    assert ("error is not measured (--fe-checks 0" in line) == (not measured), line


@pytest.mark.slow
def test_a_study_with_a_sensitivity_table_writes_its_report(procedure, tmp_path):
    """The report's sensitivity table: the study's own row has no check (only the other values
    do); the template's strict undefined ended every such run (M0's files declare
    `sensitivity = { mu_ref = [0.3, 0.5] }`) in a traceback after all its work."""
    import shutil
    from pathlib import Path

    folder = tmp_path / "model"
    shutil.copytree(Path(__file__).parent / "data" / "fe_hoffmann", folder)
    mechanics = folder / "hoffmann_matrices.toml"
    text = mechanics.read_text()
    mechanics.write_text(text.replace("[analysis]\n", "[analysis]\nsensitivity = { k2 = [16.0, 20.0] }\n", 1))
    composed = folder / "hoffmann_matrix_coulomb.toml"
    composed.write_text(composed.read_text().replace("../../../modelgen/models/coulomb.toml", "coulomb.toml"))
    out = tmp_path / "out"
    code = main(["run", "--data", str(procedure), "--models", str(folder / "hoffmann_matrix_coulomb.toml"),
                 "--fe-checks", "1", "--fe-map", "0", "--bootstrap", "50", "--no-sweeps", "--identification-draws", "0",
                 "--no-extremes-check", "--out", str(out), "-q"])
    assert code == 0
    fe = json.loads((out / "summary.json").read_text())["results"]["hoffmann_matrix_coulomb"]["fe"]
    rows = fe["sensitivity"]
    assert [(r["parameter"], r["value"], r["study"]) for r in rows] == [("k2", 18.0, True), ("k2", 16.0, False),
                                                                        ("k2", 20.0, False)]
    assert "check" not in rows[0] and all("check" in r for r in rows[1:])
    assert all(r["extrapolated"] == r["applications"] + r["invalid"] for r in rows[1:])  # another k2: beyond
    html = (out / "report.html").read_text()
    assert "Sensitivity to assumed parameters" in html
    for r in rows[1:]:
        assert f"{r['check']['max_real_full']:.5g}" in html
