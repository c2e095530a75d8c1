"""Fourth hostile round: inputs written from the docs alone (README.md, docs/*.md), answers
checked against what the docs promise and against values computed here the plain way.

* A friction law without an ``[admissible]`` table (docs/model-files.md: "optional") still
  gets what every friction law must meet: its fitted coefficient of friction finite and
  within the reader's range [0, 2] (docs/data.md) along the application and at its steady
  state at the inputs the application visited. A fit outside is never ``ok``.
"""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

import modelgen
from modelgen.data import open_procedure
from modelgen.identify import admissible
from modelgen.identify.fit import estimate, prepare

RELAX_LAW = """
[law]
name = "slip_relax"
inputs = ["v_r"]
coefficient = "mu"

[parameters]
kr = { default = 1.0, unit = "1/m", description = "relaxation per slip distance" }
mu_inf = { default = 0.4, unit = "-", description = "steady coefficient" }

[states.mu]
rate = "-kr*v_r*(mu - mu_inf)"

[measured]
mu = "mu"
v_r = "velocity"
"""


def _composed(folder, law_text: str, name: str = "slip_relax"):
    (folder / f"{name}.toml").write_text(law_text)
    (folder / "model.toml").write_text(f'[model]\nname = "hoffmann_{name}"\nmechanics = "hoffmann.toml"\n'
                                       f'friction = "{name}.toml"\n')
    return folder / "model.toml"


def _relaxing_records(path, cases, seed=0):
    """One application per (k, mu_inf): the coefficient relaxing from 0.3 towards mu_inf over
    20 s of slip at 1 m/s (100 Hz, noise 0.002); every measured value inside [0, 2]."""
    rng = np.random.default_rng(seed)
    rows = ["application,time,mu,temperature,normal_force,velocity"]
    for app, (k, level) in enumerate(cases, 1):
        t = np.arange(0, 20, 0.01)
        mu = level - (level - 0.3) * np.exp(-k * t) + rng.normal(0, 0.002, t.size)
        assert np.all((mu > 0) & (mu < 2))
        rows += [f"{app},{ti:.2f},{m:.5f},50,100,1" for ti, m in zip(t, mu)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_a_law_without_admissible_table_is_not_ok_with_a_steady_coefficient_outside_0_2(tmp_path):
    """The data never reach the law's steady level: a fit extrapolates it to 2.5, 4 and -1
    (the truths; k = 0.02 1/m, so 20 m of slip cover a third of the way). Before, each was
    ``ok`` (a law file without ``[admissible]`` had nothing checked); the physical one beside
    them (mu_inf = 0.45) stays ``ok``."""
    law = prepare(modelgen.load_model(_composed(tmp_path, RELAX_LAW)).law)
    data = _relaxing_records(tmp_path / "relax.csv", [(0.02, 2.5), (0.02, 4.0), (0.3, 0.45), (0.01, -1.0)])
    fits = [estimate(a, law) for a in open_procedure(data).applications()]
    levels = [f.params_["mu_inf"] for f in fits]
    assert [round(v, 1) for v in levels] == pytest.approx([2.5, 4.0, 0.45, -0.9], abs=0.11)
    assert [f.status_ for f in fits] == ["inadmissible", "inadmissible", "ok", "inadmissible"]
    for f, level in zip([fits[0], fits[1], fits[3]], [levels[0], levels[1], levels[3]]):
        assert "declares no [admissible] region" in f.reason_
        assert "steady coefficient of friction at the mean inputs (v_r = 1)" in f.reason_
        assert f"{level:.4g}" in f.reason_ and "outside [0, 2]" in f.reason_


def test_the_steady_coefficient_is_the_laws_own_closed_form():
    """``admissible.steady_coefficients`` against Ostermeyer's closed form
    gamma*(T0 + epsilon*|r|)/(beta + |r|) and rate-and-state's mu_0 + (a - b) ln(v/v_0), at
    input points spanning two decades."""
    ost = modelgen.load_model("hoffmann_ostermeyer").law
    p = dict(ost.defaults)
    F, v = np.full(9, 300.0), np.geomspace(1e-3, 0.2, 9)
    r = F * v
    want = p["gamma"] * (p["T0"] + p["epsilon"] * r) / (p["beta"] + r)
    got = admissible.steady_coefficients(ost, p, {"F_n": F, "v_r": v}, {"mu": 0.4, "T_p": 90.0})
    np.testing.assert_allclose(got, want, rtol=1e-10)
    rs = modelgen.load_model("hoffmann_ratestate").law
    q = dict(rs.defaults)
    v = np.geomspace(1e-4, 1e-1, 7)
    want = q["mu_0"] + (q["a"] - q["b"]) * np.log(v / q["v_0"])
    np.testing.assert_allclose(admissible.steady_coefficients(rs, q, {"v_r": v}), want, rtol=1e-9)


def test_the_coefficient_along_the_application_outside_the_range_is_named():
    rs = modelgen.load_model("hoffmann_ratestate").law
    along = np.array([0.3, 0.5, 2.4, np.nan])
    why = admissible.unphysical(rs, dict(rs.defaults), None, along=along)
    assert why == ["the fitted coefficient of friction leaves [0, 2] along the application "
                   "(from 0.3 to 2.4; 2 of 4 trace samples outside)"]


def test_a_steady_coefficient_outside_the_range_at_a_visited_input_is_named_and_undefined_ones_pass():
    """At the mean inputs (the first point) the steady coefficient must exist; at other
    visited points an undefined one (the ageing law at rest) passes, a finite one outside
    [0, 2] does not: rate-and-state with a - b = -0.5 is 0.4 at v_0 and 2.7 at v_0/100."""
    rs = modelgen.load_model("hoffmann_ratestate").law
    p = {**rs.defaults, "a": 0.01, "b": 0.51}
    v0 = p["v_0"]
    assert admissible.unphysical(rs, p, {"v_r": np.array([v0, 0.0, v0])}) == []
    why = admissible.unphysical(rs, p, {"v_r": np.array([v0, 0.0, v0 / 100])})
    assert len(why) == 1 and "inputs the application visited (v_r = 0.01) is 2.703, outside [0, 2]" in why[0]
    why = admissible.unphysical(rs, p, {"v_r": np.array([0.0, v0])})
    assert why and "at the mean inputs (v_r = 0) is not finite" in why[0]


def test_a_shared_fit_reports_the_standard_errors_of_its_own_values_and_judges_them(tmp_path):
    """``[fit] shared`` (docs/model-files.md): after the joint fit each application's values
    change; the standard errors beside them were the per-application pass's, bit for bit
    (computed at other values), and the joint values were never judged by ``max_rel_se``
    or the admissible checks. Now the covariance is the sandwich at the joint solution."""
    from modelgen.identify.fit import fit_procedure

    plain = RELAX_LAW.replace('name = "slip_relax"', 'name = "slip_relax_alone"') + \
        '\n[fit]\nstrategy = "output-error"\n'      # what auto picks for a law with a shared parameter
    shared = RELAX_LAW + '\n[fit]\nshared = ["kr"]\n'
    data = _relaxing_records(tmp_path / "relax.csv", [(0.3, 0.45), (0.3, 0.5), (0.3, 0.6)], seed=3)
    laws = {}
    for name, text in (("alone", plain), ("shared", shared)):
        folder = tmp_path / name
        folder.mkdir()
        laws[name] = prepare(modelgen.load_model(_composed(folder, text)).law)
    alone = fit_procedure(open_procedure(data), laws["alone"])
    joint = fit_procedure(open_procedure(data), laws["shared"])
    assert [f.status for f in alone] == [f.status for f in joint] == ["ok"] * 3
    kr = {f.params["kr"] for f in joint}
    assert len(kr) == 1 and 0.25 < kr.pop() < 0.35
    for a, j in zip(alone, joint):
        se_a, se_j = np.sqrt(np.diag(a.covariance)), np.sqrt(np.diag(j.covariance))
        assert a.params["mu_inf"] != j.params["mu_inf"]
        assert not np.allclose(se_a, se_j, rtol=1e-6, atol=0)      # before: identical
        assert np.all(np.isfinite(se_j)) and np.all(se_j > 0)
        assert 0.2 < se_j[1] / se_a[1] < 5


def test_a_shared_value_with_a_standard_error_above_max_rel_se_is_not_ok(tmp_path):
    """The joint rule as the per-application one: a shared standard error above
    ``max_rel_se`` x value flags every application that carries it."""
    from modelgen.identify import shared as shared_fit
    from modelgen.identify.fit import estimate

    law = prepare(modelgen.load_model(_composed(tmp_path, RELAX_LAW + '\n[fit]\nshared = ["kr"]\n')).law)
    data = _relaxing_records(tmp_path / "relax.csv", [(0.3, 0.45)], seed=4)
    est = estimate(next(open_procedure(data).applications()), law)
    assert est.status_ == "ok"
    theta = est.solution_.theta
    kr = est.params_["kr"]
    index = [est.transform_.names.index("kr")]
    # a joint variance of kr (in the fit's own coordinates) twice its value squared
    factor = est.transform_.jacobian_factor(theta[:len(est.transform_.names)])[index[0]]
    cov_shared = np.array([[(2 * kr / factor) ** 2]])
    shared_fit._joint_covariance(est, theta, (est.solution_.r, est.solution_.J), index, cov_shared)
    assert est.status_ == "non-identifiable"
    assert "joint fit of the shared parameters" in est.reason_ and "kr" in est.reason_
    assert np.isnan(est.params_["kr"])


@pytest.mark.parametrize("command", [["fit"], ["run"], ["data", "info"]])
def test_a_column_mapped_twice_is_refused_naming_both(tmp_path, capsys, command):
    """``--columns mu=COF,mu=mu``: the last mapping used to win silently (the fit ran on
    whichever came last); like ``--set`` and the other options it is one line, exit 2."""
    from modelgen.cli import main

    data = tmp_path / "d.csv"
    data.write_text("application,time,mu,temperature,normal_force,velocity\n1,0,0.4,20,100,1\n")
    args = [*command, "--columns", "mu=COF,mu=mu"]
    args += [str(data)] if command == ["data", "info"] else ["--data", str(data), "--out", str(tmp_path / "o")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == ["modelgen: --columns: 'mu' given twice ('COF' and 'mu'); map each name once"]
    assert not (tmp_path / "o").exists()


UNDECLARED_COULOMB = """
[law]
name = "plain_coulomb"
inputs = []
coefficient = "mu"

[parameters]
mu = { default = 0.4, unit = "-", description = "coefficient of friction" }
"""


def _fe_with_undeclared_coulomb(folder):
    """The test FE Hoffmann matrices composed with a Coulomb law written without
    ``[admissible]`` (docs/model-files.md: "A law without [states] is algebraic: Coulomb is
    coefficient = "mu" with a parameter mu")."""
    import shutil
    from pathlib import Path

    source = Path(__file__).parent / "data" / "fe_hoffmann"
    for f in source.iterdir():
        if f.suffix in (".toml", ".npy", ".npz", ".mtx", ".mat") and "matrix_" not in f.name:
            shutil.copy(f, folder / f.name)
    (folder / "plain_coulomb.toml").write_text(UNDECLARED_COULOMB)
    (folder / "model.toml").write_text('[model]\nname = "fe_plain_coulomb"\nmechanics = "hoffmann_matrices.toml"\n'
                                       'friction = "plain_coulomb.toml"\n')
    return folder / "model.toml"


def test_a_coefficient_parameter_outside_0_2_is_never_evaluated_as_a_brake_whatever_the_law_declares(tmp_path, capsys):
    """A Coulomb law without ``[admissible]``: mu = -0.3 reversed the friction force and was
    evaluated (a matrix model's max Re finite, ``cea --set mu=-0.3`` printed eigenvalues);
    the shipped Coulomb refused it only because its file declares mu >= 0. The coefficient
    of friction is held to [0, 2] for every law: on the command line one line, exit 2; in a
    parameter set invalid with the reason."""
    from modelgen.cli import main

    model_file = _fe_with_undeclared_coulomb(tmp_path)
    ev = modelgen.load_model(str(model_file)).evaluator("sparse")
    values = ev.max_real({"mu": np.array([0.3, -0.3, 2.5])})
    assert np.isfinite(values[0]) and np.isnan(values[1]) and np.isnan(values[2])
    valid, reason = ev.validity({"mu": np.array([0.3, -0.3])})
    assert valid.tolist() == [True, False] and "the coefficient of friction mu = -0.3 < 0" in reason[1]
    capsys.readouterr()
    assert main(["cea", str(model_file), "--set", "mu=-0.3"]) == 2
    captured = capsys.readouterr()
    assert not captured.out
    assert captured.err.strip().splitlines() == [
        "modelgen: --set mu=-0.3: the coefficient of friction mu = -0.3 < 0: a coefficient of friction lies in "
        "[0, 2] (the friction law 'plain_coulomb', whatever its [admissible] declares)"]


def test_a_model_file_and_a_reading_profile_saved_with_a_byte_order_mark_read_as_without(tmp_path):
    """A Windows editor saves UTF-8 with a byte-order mark (and CRLF line ends); the CSV reader
    accepts it (docs/data.md), the model-file and profile readers said "malformed TOML:
    Invalid statement (at line 1, column 1)". Odd but valid TOML (dotted keys, a
    multi-line coefficient with a line-ending backslash, a trailing comma in an array) reads
    as the plain file."""
    from modelgen.data.profile import PROFILE_DIR, read_profile

    odd = ('\ufeff# saved by a Windows editor\r\n[law]\r\nname = \'odd_stribeck\'\r\n'
           'inputs = [\r\n  "v_r", # speed\r\n]\r\n'
           'coefficient = """mu_k + (mu_s - mu_k)*\\\r\n  exp(-v_r/v_s)"""\r\n\r\n'
           '[parameters.mu_s]\r\ndefault = 0.5\r\n'
           'unit = "-"\r\ndescription = "static"\r\n[parameters]\r\nmu_k.default = 0.3\r\nmu_k.unit = "-"\r\n'
           'mu_k.description = "kinetic"\r\nv_s = { default = 1e0, unit = "m/s", description = "speed" }\r\n'
           '[measured]\r\nv_r = "velocity"\r\n')
    (tmp_path / "odd_stribeck.toml").write_bytes(odd.encode("utf-8"))
    (tmp_path / "model.toml").write_bytes('\ufeff[model]\r\nname = "hoffmann_odd"\r\nmechanics = "hoffmann.toml"\r\n'
                                          'friction = "odd_stribeck.toml"\r\n'.encode("utf-8"))
    law = modelgen.load_model(str(tmp_path / "model.toml")).law
    assert str(law.coefficient) == str(modelgen.load_model("hoffmann_stribeck").law.coefficient)
    assert law.defaults == {"mu_s": 0.5, "mu_k": 0.3, "v_s": 1.0}
    shipped = sorted(PROFILE_DIR.glob("*.toml"))[0]
    marked = tmp_path / shipped.name
    marked.write_bytes(b"\xef\xbb\xbf" + shipped.read_bytes())
    assert read_profile(marked) == read_profile(shipped) or repr(read_profile(marked)).replace(
        str(marked), str(shipped)) == repr(read_profile(shipped))


def test_an_indefinite_mass_matrix_with_a_positive_diagonal_is_not_a_divergence(tmp_path, capsys):
    """M = [[1, 2], [2, 1]] (a permuted or mis-scaled term: eigenvalues 3 and -1) passed the
    negative-diagonal check and ``cea`` printed a confident "divergence"; a 2 x 2 principal
    minor below zero (m_12² > m_11 m_22) is now an invalid set naming the DOFs. A singular
    but semi-definite M (a massless DOF) is still analysed."""
    import scipy.io
    import scipy.sparse

    from modelgen.cli import main

    model_file = _fe_with_undeclared_coulomb(tmp_path)
    scipy.io.mmwrite(tmp_path / "mass.mtx", scipy.sparse.csr_matrix(np.array([[1.0, 2.0], [2.0, 1.0]])))
    capsys.readouterr()
    assert main(["cea", str(model_file), "--set", "mu=0.3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the mass matrix is not positive semi-definite: its entry 2 at DOFs (1, 2)" in err[0]
    ev = modelgen.load_model(str(model_file)).evaluator("sparse")
    assert np.isnan(ev.max_real({"mu": np.array([0.3])})[0])
    scipy.io.mmwrite(tmp_path / "mass.mtx", scipy.sparse.csr_matrix(np.array([[1.0, 0.0], [0.0, 0.0]])))
    assert main(["cea", str(model_file), "--set", "mu=0.3", "--format", "json"]) == 0


@pytest.mark.parametrize("args, message", [
    (["fit", "--discover-degree", "4"], "--discover-degree takes effect only with --discover, which is not given"),
    (["fit", "--discover-pool", "all"], "--discover-pool takes effect only with --discover"),
    (["run", "--scheduler-timeout", "5"], "--scheduler-timeout takes effect only with --scheduler, which is not given"),
    (["run", "--bootstrap-method", "iid", "--block-length", "5"],
     "--block-length takes effect only with --bootstrap-method moving-block or stationary"),
])
def test_a_setting_without_the_option_it_belongs_to_is_one_line_not_ignored(tmp_path, capsys, args, message):
    """``fit --discover-degree 4`` ran no discovery and ``run --bootstrap-method iid
    --block-length 5`` resampled without blocks, neither saying that the setting was
    ignored; now one line, exit 2, before any work (no output folder)."""
    from modelgen.cli import main

    out = tmp_path / "out"
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists()


def test_the_same_settings_with_their_option_or_at_their_default_are_accepted():
    """Given with the option they belong to, the checks pass; not given, nothing is said."""
    from click.testing import CliRunner

    from modelgen.cli import cli

    result = CliRunner().invoke(cli, ["fit", "--help"])
    assert result.exit_code == 0 and "--discover-degree" in result.output
    from modelgen.commands import options as opt
    import click

    @click.command()
    @click.option("--discover", is_flag=True)
    @click.option("--discover-degree", type=int, default=3)
    def probe(discover, discover_degree):
        opt.require_companion("discover_degree", "--discover", discover)

    runner = CliRunner()
    assert runner.invoke(probe, ["--discover", "--discover-degree", "4"]).exit_code == 0
    assert runner.invoke(probe, []).exit_code == 0
    refused = runner.invoke(probe, ["--discover-degree", "4"])
    assert refused.exit_code != 0 and "takes effect only with --discover" in str(refused.exception)


def test_a_contact_vector_of_the_wrong_length_is_refused_also_when_the_law_does_not_use_it(tmp_path, capsys):
    """docs/model-files.md: "size mismatches ... are one-line errors". With a Coulomb law
    (nothing coupled) the contact rows were never read, and an ``e1`` of length 3 in the
    2-DOF model passed without a word; the same file with a dynamic law was refused."""
    from modelgen.cli import main

    model_file = _fe_with_undeclared_coulomb(tmp_path)
    np.save(tmp_path / "e1.npy", np.ones((1, 3)))
    capsys.readouterr()
    assert main(["cea", str(model_file), "--set", "mu=0.3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "key 'contact.v_r.velocity': 'e1' must be a vector of length 2" in err[0]


@settings(max_examples=200, deadline=None)
@given(x=st.lists(st.sampled_from([0.0, 1.0, 2.5, -3.0, 7.0]) | st.floats(-1e3, 1e3), min_size=1, max_size=80))
def test_visited_quantile_samples_are_those_of_a_stable_sort(x):
    """The samples the every-law check takes at the inputs' 1st/99th percentiles are found
    by partition, the same ones a stable argsort gives (ties included)."""
    from modelgen.identify.fit import VISITED_QUANTILES, _stable_order_statistics

    a = np.asarray(x, dtype=np.float64)
    ranks = [int(q * (a.size - 1)) for q in (*VISITED_QUANTILES, 0.0, 0.5, 1.0)]
    assert _stable_order_statistics(a, ranks) == [int(i) for i in np.argsort(a, kind="stable")[ranks]]
