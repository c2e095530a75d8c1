"""Model files: unsafe or inconsistent input is refused with one line naming file, key and token."""

import shutil
from pathlib import Path

import pytest

import modelgen
from modelgen import paths
from modelgen.errors import ModelFileError, UserError
from modelgen.symbolic.expressions import parse
from tiny_models import model_file_error, patch


@pytest.fixture
def files(tmp_path):
    """A copy of the shipped Ostermeyer model in a tmp dir; edit(name, old, new) patches a file."""
    for name in ("hoffmann.toml", "ostermeyer.toml", "coulomb.toml", "hoffmann_ostermeyer.toml"):
        shutil.copy(paths.models_dir() / name, tmp_path / name)

    def edit(name, old, new):
        patch(tmp_path, name, old, new)
        return tmp_path / "hoffmann_ostermeyer.toml"

    edit.dir = tmp_path
    return edit


def test_import_in_an_expression_is_refused_and_nothing_runs(files, tmp_path):
    sentinel = tmp_path / "sentinel"
    code = f"__import__('os').system('touch {sentinel}')"
    model = files("hoffmann.toml", 'force = "-(c2*dot(x2) + K21*x1 + K22*x2) - m*g"', f'force = "{code}"')
    message = model_file_error(model)
    assert "hoffmann.toml" in message and "coordinates.x2.force" in message
    assert "__import__('os').system" in message
    assert not sentinel.exists()


@pytest.mark.parametrize(
    "expression,token",
    [
        ("k1.__class__", "attribute access"),
        ("__builtins__", "dunder name '__builtins__'"),
        ("k1[0]", "subscript"),
        ("(lambda: 1)()", "call of lambda"),
        ("eval('1')", "unknown function 'eval'"),
        ("open('x')", "unknown function 'open'"),
        ("'text'", "literal of type str"),
        ("k1 if k2 else k", "conditional expression"),
        ("k1 ^ 2", "use ** for powers"),
        ("[k1 for k1 in k2]", "comprehension"),
        ("k1 > k2", "comparison"),
        ("exp", "function 'exp' used without a call"),
        ("dot(k1)", "dot(k1) of something that is not a declared coordinate"),
        ("tanh(k1, k2)", "tanh() takes 1 argument"),
        ("k1 +", "not a valid expression"),
    ],
)
def test_refused_syntax_names_key_and_token(files, expression, token):
    model = files("hoffmann.toml", 'K11 = { expression = "k1 + k/2"', f'K11 = {{ expression = "{expression}"')
    message = model_file_error(model)
    assert "definitions.K11" in message and "hoffmann.toml" in message
    assert token in message


def test_allowed_functions_parse():
    tree = parse("abs(x)*sign(x) + exp(x) - log(x)/sqrt(x) + tanh(x)**2 + sin(x)*cos(x) + min(x, 1) - max(x, 1, 2)",
                 source="f", key="k", names={"x"})
    assert tree[0] == "add" and len(tree[1]) == 7  # one flat sum of seven terms


def test_malformed_toml_is_one_line(files):
    model = files("ostermeyer.toml", "[states.mu]", "[states.mu")
    message = model_file_error(model)
    assert "ostermeyer.toml" in message and "malformed TOML" in message


def test_unknown_name(files):
    model = files("ostermeyer.toml", '"-alpha*((beta + abs(r))*mu - gamma*T_p)"',
                  '"-alpha*((beta + abs(r))*mu - gama*T_p)"')
    message = model_file_error(model)
    assert "ostermeyer.toml" in message and "states.mu.rate" in message and "unknown name 'gama'" in message


def test_definition_used_before_its_declaration(files):
    model = files("hoffmann.toml", 'K11 = { expression = "k1 + k/2"', 'K11 = { expression = "k1 + K22 - k2"')
    message = model_file_error(model)
    assert "definitions.K11" in message and "'K22' is used before its declaration" in message


def test_state_of_the_law_in_mechanics_is_unknown(files):
    model = files("hoffmann.toml", 'force = "-(c1*dot(x1) + K11*x1 + K12*x2) - F_r"',
                  'force = "-(c1*dot(x1) + K11*x1 + K12*x2) - F_r*T_p"')
    assert "unknown name 'T_p'" in model_file_error(model)


def test_law_needs_a_contact_quantity_the_mechanics_does_not_provide(files):
    model = files("ostermeyer.toml", 'inputs = ["F_n", "v_r"]', 'inputs = ["F_n", "v_r", "p_contact"]')
    message = model_file_error(model)
    assert "ostermeyer.toml" in message and "law.inputs" in message and "'p_contact'" in message
    assert "provides: F_n, v_r" in message


def test_unknown_default_override(files):
    path = files("hoffmann_ostermeyer.toml", 'friction = "ostermeyer.toml"',
                 'friction = "ostermeyer.toml"\n\n[defaults]\nbeeta = 3.0')
    message = model_file_error(path)
    assert "defaults.beeta" in message and "unknown parameter 'beeta'" in message


def test_default_override_applies(files):
    path = files("hoffmann_ostermeyer.toml", 'friction = "ostermeyer.toml"',
                 'friction = "ostermeyer.toml"\n\n[defaults]\nbeta = 12.5')
    model = modelgen.load_model(path)
    assert model.parameters["beta"] == 12.5
    assert model.parameter_info["beta"].unit == "N m/s"


def test_missing_default_and_missing_file(files):
    model = files("hoffmann.toml", 'k1 = { default = 17.5, unit', 'k1 = { unit')
    assert "parameters.k1.default" in model_file_error(model)
    model = files("hoffmann_ostermeyer.toml", 'mechanics = "hoffmann.toml"', 'mechanics = "nowhere.toml"')
    assert "model.mechanics" in model_file_error(model) and "nowhere.toml" in model_file_error(model)


def test_name_clash_between_law_and_mechanics(files):
    model = files("ostermeyer.toml", "T0 = { default",
                  "k1 = { default = 1.0, unit = \"\", description = \"\" }\nT0 = { default")
    assert "clashes" in model_file_error(model)


def test_unknown_model_name_and_missing_path():
    with pytest.raises(UserError, match="shipped models: .*hoffmann_coulomb, hoffmann_ostermeyer"):
        modelgen.load_model("hoffman_coulomb")
    with pytest.raises(UserError, match="not found"):
        modelgen.load_model(Path("/nonexistent/model.toml"))


def test_mechanics_file_is_not_a_model(files):
    message = model_file_error(files.dir / "hoffmann.toml")
    assert "mechanics file" in message


def test_cli_reports_one_line_and_exit_2(files, tmp_path):
    from modelgen.cli import main

    sentinel = tmp_path / "sentinel2"
    model = files("ostermeyer.toml", 'coefficient = "mu"',
                  f'coefficient = "__import__(\'os\').system(\'touch {sentinel}\')"')
    code = main(["docs", str(model), "--out", str(tmp_path / "out")])
    assert code == 2
    assert not sentinel.exists()


def test_law_definition_used_before_its_declaration(files):
    model = files("ostermeyer.toml", 'r = { expression = "F_n*v_r"', 'q = "2*r"\nr = { expression = "F_n*v_r"')
    message = model_file_error(model)
    assert "ostermeyer.toml" in message and "definitions.q" in message
    assert "'r' is used before its declaration" in message


def test_coefficient_naming_an_undeclared_state(files):
    model = files("ostermeyer.toml", 'coefficient = "mu"', 'coefficient = "mu2"')
    message = model_file_error(model)
    assert "law.coefficient" in message and "unknown name 'mu2'" in message


def test_measured_mapping_of_an_unknown_symbol(files):
    model = files("ostermeyer.toml", 'T_p = "temperature"', 'T_q = "temperature"')
    assert "measured.T_q" in model_file_error(model)


def test_duplicate_declaration(files):
    model = files("hoffmann.toml", 'K21 = { expression', 'k1 = "2"\nK21 = { expression')
    message = model_file_error(model)
    assert "definitions.k1" in message and "already declared" in message


def test_huge_constant_powers_are_refused_before_sympy_sees_them():
    for text in ("9**9**9", "k1**1000", "2**-(10**9)", "1e200**2"):
        with pytest.raises(ModelFileError) as info:
            parse(text, source="f.toml", key="definitions.K", names={"k1"})
        assert "definitions.K" in str(info.value)
    assert parse("2**3*k1", source="f", key="k", names={"k1"}) == ("mul", (("num", "8"), ("name", "k1")))


def test_keyword_and_underscore_names_are_refused(files):
    model = files("ostermeyer.toml", "T0 = { default",
                  "_x = { default = 1.0, unit = \"\", description = \"\" }\nT0 = { default")
    assert "'_x' is not a usable name" in model_file_error(model)
    files("ostermeyer.toml", "_x = ", "x_ = ")
    model = files("hoffmann.toml", "k1 = { default = 17.5",
                  "lambda = { default = 1.0, unit = \"\", description = \"\" }\nk1 = { default = 17.5")
    assert "'lambda' is not a usable name" in model_file_error(model)
