"""A user model with no closed-form steady state (tanh terms): numeric Newton fallback; disk cache."""

import shutil

import numpy as np
import pytest

import modelgen
from modelgen import model as model_module
from modelgen import paths

LAW = """
[law]
name = "tanh_law"
inputs = ["F_n", "v_r"]
coefficient = "mu"

[parameters]
a = { default = 5.0, unit = "1/s", description = "relaxation rate" }
mu_s = { default = 0.3, unit = "-", description = "base coefficient" }
b = { default = 0.05, unit = "-", description = "velocity gain" }
v0 = { default = 2.0, unit = "m/s", description = "velocity scale" }
c = { default = 0.1, unit = "-", description = "normal-force gain" }
F0 = { default = 5.0, unit = "N", description = "force scale" }

[states.mu]
rate = "-a*(mu - mu_s - b*tanh(v_r/v0) - c*tanh(F_n/F0))"

[measured]
mu = "mu"
"""

MODEL = """
[model]
name = "hoffmann_tanh"
title = "Hoffmann mechanics with a tanh friction law"
mechanics = "hoffmann.toml"
friction = "tanh_law.toml"
"""


@pytest.fixture
def user_model(tmp_path, monkeypatch):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    shutil.copy(paths.models_dir() / "hoffmann.toml", tmp_path / "hoffmann.toml")
    (tmp_path / "tanh_law.toml").write_text(LAW)
    (tmp_path / "model.toml").write_text(MODEL)
    return tmp_path / "model.toml"


def test_no_closed_form_gives_newton_fallback(user_model):
    model = modelgen.load_model(user_model)
    sym = model.symbolic
    assert sym.equilibrium is None
    assert [str(s) for s in sym.equilibrium_symbols] == ["x1_0", "x2_0", "F_r_0", "mu_0"]
    assert sym.n_finite == 5
    rng = np.random.default_rng(3)
    p = {name: value * rng.uniform(0.7, 1.3, 1000) for name, value in model.parameters.items()}
    ev = model.evaluator("reference")
    eq = ev.equilibrium(p)
    valid, _ = ev.validity(p)
    assert valid.all()
    F_n = -p["k2"] * eq["x2"]
    mu = p["mu_s"] + p["b"] * np.tanh(p["v_belt"] / p["v0"]) + p["c"] * np.tanh(F_n / p["F0"])
    np.testing.assert_allclose(eq["mu"], mu, rtol=1e-11)
    K11, K22, K12 = p["k1"] + p["k"] / 2, p["k2"] + p["k"] / 2, -p["k"] / 2
    residual_x1 = K11 * eq["x1"] + K12 * eq["x2"] + eq["F_r"]
    residual_x2 = K12 * eq["x1"] + K22 * eq["x2"] + p["m"] * p["g"]
    assert np.abs(residual_x1).max() < 1e-10 and np.abs(residual_x2).max() < 1e-10
    np.testing.assert_allclose(eq["F_r"], -mu * F_n, rtol=1e-11)
    # velocity and normal-force dependence appear as the coupling terms of eq. (1)
    M, D, K = ev.matrices(p)
    np.testing.assert_allclose(-D[:, 3, 0], p["a"] * p["b"] * -(1 / p["v0"]) / np.cosh(p["v_belt"] / p["v0"]) ** 2,
                               rtol=1e-10)
    assert ev.eigenvalues(p).shape == (1000, 5)


def test_derivation_is_cached_on_disk(user_model, monkeypatch):
    model = modelgen.load_model(user_model)
    first = model.symbolic
    path = model_module.cache_path(model.spec)
    assert path.is_file() and path.parent.parent == paths.cache_dir()
    model_module._MEMORY.clear()

    def refuse(spec):
        raise AssertionError("derived again despite the cache")

    monkeypatch.setattr("modelgen.symbolic.derive.derive", refuse)
    again = modelgen.load_model(user_model).symbolic
    assert again.rhs == first.rhs and again.A == first.A


def test_editing_a_file_changes_the_hash(user_model):
    before = modelgen.load_model(user_model).spec.hash
    law = user_model.parent / "tanh_law.toml"
    law.write_text(law.read_text().replace("default = 0.05", "default = 0.06"))
    after = modelgen.load_model(user_model)
    assert after.spec.hash != before
    assert after.parameters["b"] == 0.06


def test_docs_page_of_a_fallback_model(user_model):
    from modelgen.modeldocs import paper_comparison, render_docs

    model = modelgen.load_model(user_model)
    text = render_docs(model)
    assert "No closed form" in text and "numeric (Newton)" in text
    assert "\\tanh" in text
    assert [row["eq"] for row in paper_comparison(model)] == ["4"]
