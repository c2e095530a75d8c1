"""Hostile model files: one line naming the file and the key, exit status 2, never a traceback or a hang.

Every case goes through ``modelgen.cli.main(["generate", MODEL, "--out", DIR])`` in this
process (load, derive, generate code): the tiny one-mass models of ``tiny_models`` keep
each derivation well under a second. The silent wrong answers of issue 9 (a parameter
named like a derived symbol, full-width letters, complex values) have their own tests.
"""

import shutil
import string
from datetime import timedelta

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tiny_models
from modelgen import paths
from modelgen.cli import main
from modelgen.errors import ModelFileError
from modelgen.symbolic import expressions
from modelgen.symbolic.expressions import MAX_DEPTH, MAX_EXPONENT, MAX_LENGTH, MAX_OPERANDS, parse, to_sympy

F = tiny_models.FORCE
K = 'K = "k"'
RATE = 'rate = "-a*(mu - mu_s + b*v_r)"'
PARAM = "N = {"


def _param(name: str) -> str:
    return f'{name} = {{ default = 0.0, unit = "", description = "" }}\nN = {{'


def _force(text: str) -> tuple:
    return ("block.toml", F, f'force = "{text}"')


# (id, edits [(file, old, new)], model file, text the one-line message must contain)
REFUSED = [
    ("sum-over-operand-limit", [_force("x" + " + x" * MAX_OPERANDS)], "model.toml",
     ["block.toml", "coordinates.x.force", f"more than {MAX_OPERANDS} terms"]),
    ("nested-brackets", [_force("x*(1+" * (MAX_DEPTH + 5) + "x" + ")" * (MAX_DEPTH + 5))], "model.toml",
     ["coordinates.x.force", f"nested more than {MAX_DEPTH} levels"]),
    ("power-tower-depth", [_force("**".join(["x"] * (MAX_DEPTH + 5)))], "model.toml",
     ["coordinates.x.force", f"nested more than {MAX_DEPTH} levels"]),
    ("long-expression", [_force("x" + " + 0" * (MAX_LENGTH // 4 + 1))], "model.toml",
     [f"longer than {MAX_LENGTH} characters"]),
    ("unary-chain", [_force("-" * 3000 + "x")], "model.toml", ["coordinates.x.force", "nested more than"]),
    ("exponent-tower", [_force("9**(9*9**9)*x")], "model.toml", ["coordinates.x.force", "numeric exponent larger"]),
    ("product-in-exponent", [_force("x**(99999999*1)")], "model.toml", ["numeric exponent larger than 100"]),
    ("nine-nine-nine", [_force("9**9**9 + x")], "model.toml", ["numeric exponent larger"]),
    ("huge-number", [_force("x*1e200*1e200")], "model.toml", ["number out of range"]),
    ("huge-literal", [_force("0x" + "f" * 300 + "*x")], "model.toml", ["number out of range"]),
    ("many-digits", [_force("9" * 5000 + "*x")], "model.toml", ["coordinates.x.force", "not a valid expression"]),
    ("sqrt-of-minus-one", [("block.toml", K, 'K = "k*sqrt(-1)"')], "model.toml",
     ["definitions.K", "complex value: sqrt of a negative number"]),
    ("negative-fractional-power", [("block.toml", K, 'K = "k*(-2)**0.5"')], "model.toml",
     ["definitions.K", "complex value"]),
    ("log-of-zero", [("block.toml", K, 'K = "k + log(0)"')], "model.toml", ["definitions.K", "log of a number <= 0"]),
    ("division-by-folded-zero", [("block.toml", K, 'K = "k/(2-2)"')], "model.toml",
     ["definitions.K", "division by zero"]),
    ("one-over-k-minus-k", [("block.toml", K, 'K = "1/(k-k)"')], "model.toml", ["definitions.K", "not finite"]),
    ("log-of-k-minus-k", [("block.toml", K, 'K = "k + log(k-k)"')], "model.toml", ["definitions.K", "not finite"]),
    ("exp-overflow", [("block.toml", K, 'K = "k*exp(1000)"')], "model.toml", ["definitions.K", "out of range"]),
    ("complex-at-defaults", [("block.toml", K, 'K = "sqrt(k - 20)"')], "model.toml",
     ["definitions.K", "complex"]),
    ("complex-steady-state", [_force("-c*dot(x) - sqrt(k-20)*x + mu*N")], "model.toml",
     ["coordinates.x.force", "steady state x_0 is complex"]),
    ("zero-mass", [("block.toml", 'mass = "m"', 'mass = "0"')], "model.toml",
     ["coordinates.x.mass", "must be positive"]),
    ("negative-mass", [("block.toml", 'mass = "m"', 'mass = "-m"')], "model.toml",
     ["coordinates.x.mass", "the mass is -1"]),
    ("mass-m-minus-m", [("block.toml", 'mass = "m"', 'mass = "m - m"')], "model.toml",
     ["coordinates.x.mass", "must be positive"]),
    ("zero-default-mass", [("block.toml", "m = { default = 1.0", "m = { default = 0.0")], "model.toml",
     ["coordinates.x.mass", "the mass is 0"]),
    ("law-without-steady-state", [("lag.toml", RATE, 'rate = "a + 0*mu"')], "lagmodel.toml",
     ["lag.toml", "states.mu.rate", "no steady state"]),
    ("state-not-determined", [("lag.toml", RATE, 'rate = "a*(v_r - v_r)"')], "lagmodel.toml",
     ["lag.toml", "states.mu.rate", "not determined"]),
    ("condition-not-finite", [("block.toml", 'condition = "v_r > 0"', 'condition = "v_r > 1/(k-k)"')],
     "model.toml", ["validity[0].condition", "not finite"]),
    ("velocity-name", [("block.toml", PARAM, _param("x_dot"))], "model.toml",
     ["parameters.x_dot", "velocity of coordinate 'x'"]),
    ("steady-state-name", [("block.toml", PARAM, _param("x_0"))], "model.toml",
     ["parameters.x_0", "steady-state value of 'x'"]),
    ("state-steady-state-name", [("lag.toml", "b = {", 'mu_0 = { default = 0.0, unit = "", description = "" }\n'
                                  "b = {")], "lagmodel.toml", ["lag.toml", "parameters.mu_0", "reserved"]),
    ("full-width-clash", [("block.toml", PARAM, _param('"\uff4d"'))], "model.toml",
     ["block.toml", "'ｍ' and 'm' are the same name after Unicode normalisation"]),
    ("model-name-5000", [("model.toml", 'name = "block_coulomb"', 'name = "' + "a" * 5000 + '"')], "model.toml",
     ["model.name", "longer than 64 characters"]),
    ("model-name-kernel-file", [("model.toml", 'name = "block_coulomb"', 'name = "mg_eig"')], "model.toml",
     ["model.name", "reserved"]),
    ("model-name-not-ascii", [("model.toml", 'name = "block_coulomb"', 'name = "modèle"')], "model.toml",
     ["model.name", "ASCII"]),
    ("parameter-name-65", [("block.toml", PARAM, _param("p" * 65))], "model.toml", ["longer than 64"]),
    ("toml-nested-too-deeply", [("block.toml", None, "a = " + "[" * 5000 + "]" * 5000 + "\n")], "model.toml",
     ["block.toml", "nested too deeply"]),
    ("file-over-1MB", [("block.toml", None, "# " + "x" * 1_100_000 + "\n")], "model.toml",
     ["block.toml", "larger than 1000000 bytes"]),
    ("binary-file", [("block.toml", None, b"\x00\xff\xfe" * 100)], "model.toml", ["block.toml", "not UTF-8"]),
    ("utf16-file", [("block.toml", None, "[mechanics]\n".encode("utf-16"))], "model.toml", ["not UTF-8"]),
    ("number-for-expression", [("block.toml", F, "force = 3")], "model.toml",
     ["coordinates.x.force", "expected a string"]),
    ("nul-character", [_force("x\\u0000")], "model.toml", ["coordinates.x.force", "not a valid expression"]),
    ("nan-default", [("block.toml", "k = { default = 4.0", "k = { default = nan")], "model.toml",
     ["parameters.k.default", "finite number"]),
    ("mechanics-is-a-folder", [("model.toml", 'mechanics = "block.toml"', 'mechanics = "."')], "model.toml",
     ["model.mechanics", "not found"]),
]


@pytest.fixture
def tiny(tmp_path):
    tiny_models.write(tmp_path)
    return tmp_path


def run_cli(capsys, *args) -> tuple[int, list[str]]:
    code = main(list(args))
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("edits, model, expected", [case[1:] for case in REFUSED], ids=[c[0] for c in REFUSED])
def test_hostile_model_file_is_one_line_and_exit_2(tiny, capsys, edits, model, expected):
    for file, old, new in edits:
        tiny_models.patch(tiny, file, old, new)
    code, err = run_cli(capsys, "generate", str(tiny / model), "--out", str(tiny / "out"))
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("modelgen: ") and len(err[0]) < 600
    for text in expected:
        assert text in err[0], err[0]


def test_a_fifo_model_file_does_not_hang(tiny, capsys):
    import os

    fifo = tiny / "pipe.toml"
    os.mkfifo(fifo)
    code, err = run_cli(capsys, "generate", str(fifo), "--out", str(tiny / "out"))
    assert code == 2 and len(err) == 1 and "pipe.toml" in err[0]


def _eigenvalues(model_path):
    import modelgen

    return modelgen.load_model(model_path).evaluator("numpy").eigenvalues({})[0]


def test_flat_sum_of_500_terms_parses_and_derives(tiny, capsys):
    # 500 terms adding up to 0.5*x: the same system as K = k + 0.5
    tiny_models.patch(tiny, "block.toml", F, 'force = "-c*dot(x) - K*x + mu*N' + " - 0.001*x" * 500 + '"')
    code, err = run_cli(capsys, "generate", str(tiny / "model.toml"), "--out", str(tiny / "out"))
    assert code == 0, err
    lam = _eigenvalues(tiny / "model.toml")
    np.testing.assert_allclose(lam, [-0.05 + np.sqrt(4.5 - 0.05**2) * 1j, -0.05 - np.sqrt(4.5 - 0.05**2) * 1j],
                               rtol=1e-12)


def test_full_width_name_is_the_same_parameter_as_ascii(tiny):
    """A model written with a full-width ｍ is the model with m (Python reads it so), not a silent second name."""
    reference = _eigenvalues(tiny / "model.toml")
    tiny_models.patch(tiny, "block.toml", "m = { default", '"\uff4d" = { default')
    tiny_models.patch(tiny, "block.toml", 'mass = "m"', 'mass = "\uff4d"')
    import modelgen

    model = modelgen.load_model(tiny / "model.toml")
    assert "m" in model.parameters and "\uff4d" not in model.parameters
    np.testing.assert_allclose(_eigenvalues(tiny / "model.toml"), reference, rtol=1e-14)


@pytest.fixture
def hoffmann(tmp_path):
    for name in ("hoffmann.toml", "ostermeyer.toml", "hoffmann_ostermeyer.toml"):
        shutil.copy(paths.models_dir() / name, tmp_path / name)
    return tmp_path


@pytest.mark.parametrize("name, meaning", [("x1_dot", "velocity of coordinate 'x1'"),
                                           ("x2_0", "steady-state value of 'x2'"),
                                           ("F_r_0", "steady-state value of 'F_r'")])
def test_parameter_named_like_a_derived_symbol_is_refused(hoffmann, capsys, name, meaning):
    """Issue 9: a parameter x1_dot = 0 was merged with the velocity and turned max Re +0.00907 into -0.0269."""
    path = hoffmann / "hoffmann.toml"
    text = path.read_text().replace("[definitions]", f'{name} = {{ default = 0.0, unit = "", description = "" }}\n\n'
                                                      "[definitions]", 1)
    path.write_text(text)
    code, err = run_cli(capsys, "generate", str(hoffmann / "hoffmann_ostermeyer.toml"), "--out",
                        str(hoffmann / "out"))
    assert code == 2 and len(err) == 1
    assert "hoffmann.toml" in err[0] and f"parameters.{name}" in err[0] and meaning in err[0]


@pytest.mark.slow
def test_model_named_mg_compiles_beside_the_kernel(tmp_path):
    """Generated C symbols carry the prefix mgm_, the kernel's mg_: a model named mg used to clash."""
    import modelgen

    tiny_models.write(tmp_path, name="mg")
    model = modelgen.load_model(tmp_path / "model.toml")
    c = model.evaluator("c")
    assert c.compiled
    np.testing.assert_allclose(c.eigenvalues({}), model.evaluator("numpy").eigenvalues({}), rtol=1e-13)
    header = (c.folder / "mg.h").read_text()
    declared = [line.split("(")[0].split()[-1] for line in header.splitlines() if line.startswith("void ")]
    assert declared and all(name.startswith("mgm_mg_") for name in declared)


def test_limits_at_their_boundaries():
    names = {"x"}
    assert parse("x**" + str(MAX_EXPONENT), source="f", key="k", names=names)[0] == "pow"
    with pytest.raises(ModelFileError, match="numeric exponent"):
        parse(f"x**{MAX_EXPONENT + 1}", source="f", key="k", names=names)
    parse(" + ".join(["x"] * MAX_OPERANDS), source="f", key="k", names=names)
    with pytest.raises(ModelFileError, match="terms"):
        parse(" + ".join(["x"] * (MAX_OPERANDS + 1)), source="f", key="k", names=names)
    deep = "(" * (MAX_DEPTH - 1) + "x" + ")" * (MAX_DEPTH - 1)
    assert parse(deep, source="f", key="k", names=names) == ("name", "x")
    assert parse("2**0.5*x", source="f", key="k", names=names)[0] == "mul"  # checked, kept exact for sympy
    assert parse("(1/3)*3*x", source="f", key="k", names=names) == ("name", "x")  # exact folding


# --------------------------------------------------------------------------- random expressions

_TOKENS = ["x", "k", "dot(x)", "y", "__x", "1", "0", "2.5", "1e308", "1e-320", "9", "99999999", "-", "+", "*",
           "/", "**", "^", "%", "//", "(", ")", ",", "sqrt(", "log(", "exp(", "min(", "abs(", "eval(", "lambda",
           "[", "]", ".", "'s'", "x.y", "1j", "nan", "inf", " ", "==", "<", "ｍ", "\u00b5"]


@settings(max_examples=200, deadline=timedelta(seconds=2), suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.lists(st.sampled_from(_TOKENS), max_size=40).map("".join),
                 st.text(alphabet=string.printable + "ｍµ∞", max_size=60)))
def test_random_expression_strings_never_escape_the_parser(text):
    try:
        tree = parse(text, source="f.toml", key="k", names={"x", "k", "m"}, coordinates={"x"})
    except ModelFileError as exc:
        assert "\n" not in str(exc) and "f.toml" in str(exc)
        return
    import sympy as sp

    x, k, m = sp.symbols("x k m", real=True)
    expr = to_sympy(tree, {"x": x, "k": k, "m": m}, {"x": sp.Symbol("x_dot", real=True)})
    assert isinstance(expr, sp.Basic)
    assert expressions.names_in(tree) <= {"x", "k", "m"}


@settings(max_examples=40, deadline=timedelta(seconds=2))
@given(st.sampled_from(["x+", "(", "-", "x**", "sin(", "x*(1+", "x/"]), st.integers(1, 4000))
def test_repeated_patterns_never_reach_the_recursion_limit(pattern, count):
    text = pattern * count + "x" + ")" * (count if pattern.endswith("(") or pattern == "x*(1+" else 0)
    text = text.replace("sin(", "tanh(")
    try:
        parse(text, source="f.toml", key="k", names={"x"})
    except ModelFileError as exc:
        assert "\n" not in str(exc)


def test_two_models_of_one_name_are_never_confused(tiny):
    """A user file named like a model loaded before is refused by bare name, not silently swapped."""
    from modelgen.errors import UserError

    from modelgen.workspace import Workspace

    workspace = Workspace()
    shipped = workspace.model("hoffmann_coulomb")
    tiny_models.patch(tiny, "model.toml", 'name = "block_coulomb"', 'name = "hoffmann_coulomb"')
    user = workspace.model(tiny / "model.toml")
    assert user is not shipped and workspace.model(tiny / "model.toml") is user
    with pytest.raises(UserError, match="two different models named 'hoffmann_coulomb'"):
        workspace.model("hoffmann_coulomb")
    assert workspace.model(paths.models_dir() / "hoffmann_coulomb.toml") is not user   # by path: never ambiguous
    assert Workspace().model("hoffmann_coulomb").path == shipped.path    # another study's workspace is its own
