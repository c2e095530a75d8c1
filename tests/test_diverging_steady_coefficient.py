"""A law whose coefficient diverges at the model's steady state at its defaults is refused at load.

The coefficient ``mu_k + (mu_s - mu_k) exp(-v_r/v_s) + 0.01 log(v_r/v_s - 2)`` (a Stribeck
file with one term added, invariant under its similarity map) is -inf at the Hoffmann
model's steady speed v_r = v_belt = 1 with v_s = 0.5 (numpy: ``log(1/0.5 - 2) = log(0)``).
The closed-form steady force was the limit ``x2 = A/(B + C log 0) = 0``: the model loaded,
every evaluation at the defaults said "contact open (F_n <= 0)", and ``modelgen run`` ran the
study on the mapped law (exit 0). Now it is refused in one line naming the law file and its
coefficient, exit status 2. A default that violates a condition on the parameters alone
(the belt at rest, v_belt = 0, where rate-and-state's log(v_r) is not finite) stays an
invalid parameter set with its reason, as before.
"""

from __future__ import annotations

import numpy as np
import pytest
from cli_checks import one_line_refusal

import modelgen
from modelgen import paths
from modelgen.errors import ModelFileError

TERMS = {"log": "0.01*log(v_r/v_s - 2)", "pole": "0.01/(v_r/v_s - 2)", "power": "1e-300*exp(800*v_r/v_s)"}


def _model(tmp_path, term: str):
    base = (paths.models_dir() / "stribeck.toml").read_text()
    old = 'coefficient = "mu_k + (mu_s - mu_k)*exp(-v_r/v_s)"'
    assert old in base
    (tmp_path / "law.toml").write_text(base.replace(old, old[:-1] + f' + {term}"').replace(
        'name = "stribeck"', 'name = "diverging"', 1))
    (tmp_path / "hoffmann.toml").write_text((paths.models_dir() / "hoffmann.toml").read_text())
    path = tmp_path / "model.toml"
    path.write_text('[model]\nname = "diverging_brake"\nmechanics = "hoffmann.toml"\nfriction = "law.toml"\n')
    return path


@pytest.mark.parametrize("kind", sorted(TERMS))
def test_a_coefficient_diverging_at_the_default_steady_state_is_refused_at_load(tmp_path, kind, monkeypatch):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    # the independent check: at v_r = v_belt = 1, v_s = 0.5 the added term is not finite
    with np.errstate(all="ignore"):
        term = {"log": 0.01 * np.log(1 / 0.5 - 2), "pole": 0.01 / np.float64(1 / 0.5 - 2),
                "power": 1e-300 * np.exp(800 * 1 / 0.5)}[kind]
    assert not np.isfinite(term)
    path = _model(tmp_path, TERMS[kind])
    with pytest.raises(ModelFileError, match=r"law\.toml.*law\.coefficient.*steady coefficient of friction is not "
                                             r"finite .*v_r = 1.*where the coefficient diverges"):
        modelgen.load_model(path).evaluator("numpy")     # the derivation: at load (lazy)


def test_the_study_refuses_it_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    err = one_line_refusal(capsys, ["docs", _model(tmp_path, TERMS["log"])])
    assert "law.toml" in err and "not finite" in err


def test_a_default_invalid_on_the_parameters_alone_keeps_its_own_reason(tmp_path, monkeypatch):
    """The belt at rest at the defaults (v_belt = 0): rate-and-state's log(v_r) is not finite
    there, and the condition that fails is on the parameters alone; it is refused as before,
    naming the steady state and "not sliding", not as a diverging coefficient."""
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    for name in ("hoffmann.toml", "ratestate.toml"):
        (tmp_path / name).write_text((paths.models_dir() / name).read_text())
    (tmp_path / "m.toml").write_text('[model]\nname = "resting"\nmechanics = "hoffmann.toml"\n'
                                     'friction = "ratestate.toml"\n\n[defaults]\nv_belt = 0.0\n')
    with pytest.raises(ModelFileError, match=r"steady state x1_0 is not finite at the default parameters "
                                             r"\(not sliding"):
        modelgen.load_model(tmp_path / "m.toml").evaluator("numpy")


@pytest.mark.parametrize("term, match", [
    ("exp(1000*v_r/v_s)", r"law\.toml.*law\.coefficient.*steady coefficient of friction is not finite"),
    ("exp(1000*v_r)", r"law\.toml.*similarity\.exponents.*do not leave the law invariant.*the coefficient changes")])
def test_a_term_beyond_double_precision_is_judged_not_an_overflow_error(tmp_path, monkeypatch, term, match):
    """exp(1000 v_r/v_s) is e^2000 at the defaults and 10^868 at the similarity check's random
    points: the derivation ended in "the derivation failed: OverflowError: absolute value too
    large" (naming the composed file, not the law). Now the check compares in sympy's floats
    and the value at the defaults counts as not finite: one line naming the law file and key
    (numpy agrees: exp(2000) overflows to inf)."""
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    with np.errstate(over="ignore"):
        assert np.isinf(np.exp(2000.0))
    with pytest.raises(ModelFileError, match=match) as info:
        modelgen.load_model(_model(tmp_path, term)).evaluator("numpy")
    assert "OverflowError" not in str(info.value)
