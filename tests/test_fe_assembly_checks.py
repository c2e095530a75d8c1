"""Before any solve: NaN/inf assembly coefficients, overflow at the operating parameters and
unconnected DOFs are one line naming the coefficient (or DOF) and the values, exit 2."""

import numpy as np
import pytest
import scipy.sparse as sp

import modelgen
from modelgen.cli import main
from modelgen.errors import ModelFileError, UserError
from modelgen.fe.example import write_example
from modelgen.fe.study import FEStudyOptions, check_operating


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """The example at 16 DOF; ``edit(old, new)`` returns the Coulomb model with the mechanics patched."""
    folder = tmp_path_factory.mktemp("example")
    files = write_example(folder, n_disc=6, n_pad=2)
    original = files["mechanics"].read_text()

    def edit(old="", new=""):
        assert old in original
        files["mechanics"].write_text(original.replace(old, new, 1))
        return files["coulomb"]

    return edit


def cea_error(capsys, model, *options) -> str:
    assert main(["cea", str(model), *options]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err
    return err


@pytest.mark.parametrize("coefficient, words", [
    ("sqrt(Omega - 100)", "the coefficient of 'M' (alpha_R + sqrt(Omega - 100)) is NaN at Omega=60, alpha_R=2"),
    ("1/(Omega - 60)", "(alpha_R + 1/(Omega - 60)) is +inf at Omega=60"),
    ("log(Omega - 60)", "(alpha_R + log(Omega - 60)) is -inf at Omega=60"),
])
def test_a_coefficient_that_is_not_finite_at_the_defaults_is_named(example, capsys, coefficient, words):
    err = cea_error(capsys, example('D = "alpha_R*M', f'D = "{coefficient}*M + alpha_R*M'))
    assert "assembly.D: " in err and words in err
    # at other operating parameters the same file solves
    assert main(["cea", str(example('D = "alpha_R*M', f'D = "{coefficient}*M + alpha_R*M')),
                 "--set", "Omega=150"]) == 0


@pytest.mark.parametrize("option, words", [
    ("Omega=1e200", "assembly.K: the coefficient of 'KG' (Omega**2) is +inf at Omega=1e+200"),
    ("Omega=1e100", "assembly.K: overflow: the term Omega**2*KG reaches 2.5e+198 (coefficient 1e+200 x max|KG| "
                    "0.025) at Omega=1e+100"),
    ("kappa_R=1e300", "overflow: the term kappa_R*mu*KR reaches 1.5e+305"),
])
def test_overflow_at_the_operating_parameters_is_refused_before_any_solve(example, capsys, option, words):
    err = cea_error(capsys, example(), "--set", option)
    assert words in err


def test_the_study_refuses_an_overflowing_fixed_value_or_range_before_any_work(example):
    model = modelgen.load_model(example())
    with pytest.raises(UserError, match=r"at Omega=1e\+200, for every coefficient .*'KG' \(Omega\*\*2\) is \+inf"):
        check_operating(model, FEStudyOptions(values={"Omega": 1e200}))
    with pytest.raises(UserError, match=r"range point Omega=1\.25e\+199\).*is \+inf at Omega=1\.25e\+199"):
        check_operating(model, FEStudyOptions(ranges={"Omega": (50.0, 1e200)}))
    with pytest.raises(UserError, match=r"kappa_R=1e\+300.*overflow: the term kappa_R\*mu\*KR"):
        check_operating(model, FEStudyOptions(values={"kappa_R": 1e300}))
    check_operating(model, FEStudyOptions(ranges={"Omega": (50.0, 100.0)}))   # a sound range passes


def test_sets_with_a_problem_are_invalid_with_their_reason_others_solve(example):
    model = modelgen.load_model(example())
    valid, reason = model.evaluator().validity({"Omega": [60.0, 1e200], "mu": [0.3, 0.3]})
    assert valid.tolist() == [True, False] and reason[0] == "" and "is +inf at Omega=1e+200" in reason[1]
    top = model.evaluator().max_real({"Omega": [60.0, 1e200], "mu": [0.3, 0.3]})
    assert np.isfinite(top[0]) and np.isnan(top[1])


def tiny(folder, *, m3="m3*E33", extra=""):
    """A 3-DOF matrix model: DOF 3 carries mass m3, damping c3 and stiffness k3 only."""
    E = lambda i: sp.csr_matrix(([1.0], ([i], [i])), shape=(3, 3))  # noqa: E731
    sp.save_npz(folder / "E33.npz", E(2))
    sp.save_npz(folder / "K12.npz", sp.csr_matrix(np.array([[2.0, -1, 0], [-1, 2, 0], [0, 0, 0]])))
    sp.save_npz(folder / "M12.npz", E(0) + E(1))
    (folder / "tiny.toml").write_text(f'''[mechanics]
name = "tiny"
kind = "matrices"
[parameters]
m3 = {{ default = 1.0, unit = "kg", description = "mass of DOF 3" }}
c3 = {{ default = 0.1, unit = "N s/m", description = "damping of DOF 3" }}
k3 = {{ default = 4.0, unit = "N/m", description = "stiffness of DOF 3" }}
[friction]
coefficient = "mu"
[matrices]
E33 = "E33.npz"
K12 = "K12.npz"
M12 = "M12.npz"
[assembly]
M = "M12 + {m3}"
D = "c3*E33 + mu*0*M12"
K = "K12 + k3*E33 {extra}"
[analysis]
region = [-10.0, 10.0, 0.0, 10.0]
''')
    (folder / "model.toml").write_text('[model]\nname = "tiny_coulomb"\nmechanics = "tiny.toml"\n'
                                       'friction = "coulomb.toml"\n')
    return folder / "model.toml"


def test_a_dof_no_matrix_touches_is_refused_at_load(tmp_path):
    path = tiny(tmp_path, m3="0*M12")
    tmp = tmp_path / "tiny.toml"
    tmp.write_text(tmp.read_text().replace('D = "c3*E33 + mu*0*M12"', 'D = "mu*0*M12"')
                   .replace('K = "K12 + k3*E33 "', 'K = "K12"'))
    with pytest.raises(ModelFileError) as info:
        modelgen.load_model(path)
    message = str(info.value)
    assert "tiny.toml: key 'assembly': DOF 3 (1-based index) is unconnected: its row and column is zero" in message
    assert "\n" not in message


def test_a_dof_unconnected_at_the_parameters_is_named_before_any_solve(tmp_path, capsys):
    path = tiny(tmp_path)
    assert main(["cea", str(path)]) == 0
    capsys.readouterr()
    err = cea_error(capsys, path, "--set", "m3=0", "--set", "c3=0", "--set", "k3=0")
    assert "DOF 3 (1-based index) is unconnected: its row and column is zero in M, D and K at m3=0, c3=0, k3=0" in err
    assert "singular" in err


@pytest.mark.slow
def test_sensitivity_to_an_assumed_parameter_gives_p_stable_per_value(tmp_path):
    """kappa_R scales the circulatory term of the 220-DOF example: P(stable) of the nominal
    sets at each value equals full solves at that value, set by set."""
    from modelgen.fe.study import FEStability

    files = write_example(tmp_path)
    model = modelgen.load_model(files["coulomb"])
    mu = np.array([0.35, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75])
    apps = np.arange(mu.size)
    step = FEStability(model, FEStudyOptions(map_points=0, checks=1, levels=2, compress=0,
                                             sensitivity={"kappa_R": [0.75, 1.25]}))
    values = step.max_real({"mu": mu}, apps, np.ones(mu.size, dtype=bool))
    table = step.summary()["sensitivity"]
    assert [(t["parameter"], t["value"], t["study"]) for t in table] == [
        ("kappa_R", 1.0, True), ("kappa_R", 0.75, False), ("kappa_R", 1.25, False)]
    assert table[0]["p_stable"] == np.mean(values < 0)
    full = model.evaluator()
    for entry in table[1:]:
        exact = full.max_real({"mu": mu, "kappa_R": entry["value"]})
        assert entry["p_stable"] == np.mean(exact < 0) and entry["unstable"] == int(np.sum(exact > 0))
        assert entry["check"]["verdicts_agree"]
        assert abs(entry["check"]["max_real_full"] - entry["check"]["max_real_reduced"]) < 1e-3
    # more friction stiffness, less stable: the three P(stable) are ordered
    assert table[1]["p_stable"] >= table[0]["p_stable"] >= table[2]["p_stable"]
    assert table[1]["p_stable"] > table[2]["p_stable"]
    with pytest.raises(UserError, match="sensitivity 'nope': not a mechanics parameter"):
        FEStability(model, FEStudyOptions(sensitivity={"nope": [1.0]})).sensitivity_values()


def test_a_negative_mass_is_named_and_never_read_as_a_divergence(tmp_path, capsys):
    """m3 < 0 makes the assembled M indefinite: its eigenvalues would show a real, positive
    root (a 'divergence') that is the sign of the mass, not of the brake."""
    path = tiny(tmp_path)
    err = cea_error(capsys, path, "--set", "m3=-1")
    assert ("assembly.M: the mass matrix has a negative diagonal entry (-1 at DOF 3, 1-based) at m3=-1, c3=0.1, "
            "k3=4, mu=") in err
    model = modelgen.load_model(path)
    valid, reason = model.evaluator().validity({"m3": [1.0, -1.0, 0.5]})
    assert valid.tolist() == [True, False, True] and "negative diagonal entry" in reason[1]
    top = model.evaluator().max_real({"m3": [1.0, -1.0]})
    assert np.isfinite(top[0]) and np.isnan(top[1])
