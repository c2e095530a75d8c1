"""Hostile inputs, round 6: the model side.

Names that are not names as written, the marginal rule of every evaluator's ``is_stable``,
the identification's one-point steady state under the evaluators' root rule, and the
published Hoffmann numbers, Stribeck and rate-and-state linearisations and edge-case model
files, each checked against an independent computation (numpy/scipy on matrices built by
hand) or refused in one line naming the file and the field.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import modelgen
from modelgen.cli import main

BACKENDS = ("reference", "numpy", "c")
MODELS = Path(modelgen.__file__).parent / "models"
K1, K2, K = 17.5, 18.0, 10.0
MU_STAR = ((K1 - K2) ** 2 + K ** 2) / (2 * K * K2)        # undamped flutter boundary, 0.278472


def _composed(folder, law_text, law="userlaw", model="hoffmann_userlaw", mechanics=None):
    (folder / f"{law}.toml").write_text(law_text)
    path = folder / "m.toml"
    path.write_text(f'[model]\nname = "{model}"\nmechanics = "{mechanics or MODELS / "hoffmann.toml"}"\n'
                    f'friction = "{law}.toml"\n')
    return path


# ---------------------------------------------------------------- 1. names as written

CONSTANT_LAW = """
[law]
name = "userlaw"
inputs = []
coefficient = "mu"

[parameters]
{key} = {{ default = 0.4, unit = "-", description = "level" }}

[definitions]
mu = {{ expression = "{use}", unit = "-", description = "coefficient" }}

[measured]
mu = "mu"
"""


@pytest.mark.parametrize("key, use, shown", [
    ('"μ₀"', "μ0", "'parameters.μ₀'"),     # the key NFKC used to read as mu0, silently
    ('"μ₀"', "μ₀", "'parameters.μ₀'"),     # ... while the expression spelling it was refused
    ('"k²"', "k2", "'parameters.k²'"),      # NFKC: k2, another name
])
def test_a_key_that_is_not_a_name_as_written_is_refused_in_one_line(tmp_path, capsys, key, use, shown):
    """Python reads ``μ₀`` in an expression as no name (the tokenizer refuses U+2080 before it
    normalises), while the key ``"μ₀"`` was read as ``μ0`` (NFKC): a parameter whose own
    spelling no expression could use. Now the key is refused, naming it and the character."""
    path = _composed(tmp_path, CONSTANT_LAW.format(key=key, use=use))
    assert main(["docs", str(path), "--out", str(tmp_path / "docs")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "userlaw.toml" in err and shown in err and "not a name as written" in err


def test_a_name_value_that_is_not_a_name_as_written_is_refused_and_nfkc_names_still_load(tmp_path, capsys):
    """The same rule for names given as strings (``coefficient = "μ₀"``); a full-width ``ｍ``
    or a micro sign (names as written, NFKC-equal to ``m`` and ``μ``) still load as before."""
    text = CONSTANT_LAW.format(key='"μ₀"', use="1").replace('coefficient = "mu"', 'coefficient = "μ₀"')
    assert main(["docs", str(_composed(tmp_path, text)), "--out", str(tmp_path / "d")]) == 2
    assert "not a name as written" in capsys.readouterr().err
    ok = CONSTANT_LAW.format(key='"µ0"', use="μ0")                       # micro sign key, Greek use
    model = modelgen.load_model(_composed(tmp_path, ok))
    assert "μ0" in model.parameters
    assert model.evaluator("reference").equilibrium({})["F_r"][0] == pytest.approx(
        _coulomb_friction_force(0.4), rel=1e-12)


def _coulomb_friction_force(mu, m=1.0, g=9.81):
    """Independent: K x = (-F_r, -m g) with F_r = mu k2 x2 (F_n = -k2 x2)."""
    Kmat = np.array([[K1 + K / 2, -K / 2 + mu * K2], [-K / 2, K2 + K / 2]])
    x = np.linalg.solve(Kmat, [0.0, -m * g])
    return mu * K2 * x[1]


# ---------------------------------------------------------------- 2. is_stable's marginal rule

def test_every_evaluators_is_stable_agrees_with_max_real_on_marginal_sets():
    """Undamped Hoffmann below mu* = ((k1-k2)^2 + k^2)/(2 k k2) = 0.27847: every eigenvalue is
    on the imaginary axis, max Re is round-off, and max_real counts the set stable (marginal).
    The generated evaluators' ``is_stable`` (Routh-Hurwitz, sign only) said 'not stable' for all
    40 such sets (the coefficient of s^3 is round-off); now every backend agrees with
    ``max_real < 0`` on every set: the marginal ones, the undamped ones above mu*, and 2000
    damped sets on both sides of mu_c."""
    mus = np.concatenate([np.linspace(0.0, 0.999 * MU_STAR, 40), [1.01 * MU_STAR, 0.4]])
    undamped = {"c1": np.zeros(mus.size), "c2": np.zeros(mus.size), "mu": mus}
    damped = {"mu": np.random.default_rng(6).uniform(0.0, 1.0, 2000)}
    model = modelgen.load_model("hoffmann_coulomb")
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        stable = ev.is_stable(undamped)
        assert stable.tolist() == [True] * 40 + [False, False], backend
        assert (stable == (ev.max_real(undamped) < 0)).all()
        assert (ev.is_stable(damped) == (ev.max_real(damped) < 0)).all(), backend
        assert ev.is_stable(damped).sum() == (damped["mu"] < 0.391628).sum()


def test_is_stable_keeps_invalid_sets_not_stable():
    """A set with a non-finite parameter stays 'not stable' (the marginal screen never turns
    an invalid set stable)."""
    p = {"c1": np.array([0.0, np.nan]), "c2": np.zeros(2), "mu": np.array([0.1, 0.1])}
    for backend in ("numpy", "c"):
        assert modelgen.load_model("hoffmann_coulomb").evaluator(backend).is_stable(p).tolist() == [True, False]


# ---------------------------------------------------------------- 3. lawsim.steady: the root rule

def test_the_one_point_steady_state_refuses_a_singular_jacobian_like_the_evaluators():
    """Two rates that are one equation as c -> 0 (round 5's two-state law at fixed F_n): the
    steady state is not determined (z free). At c = 1e-13 Newton converges and the
    identification's ``steady_state`` accepted (mu, z) = (0.25, 0.05) although the evaluators
    call the same set 'not a root' (equilibrated condition 8e13 > 1e12); now it raises
    NoSteadyState with the evaluators' reason. c = 1e-9 (condition ~1e9) stays a root:
    independent mu + z = 0.3, z = 0.05."""
    from modelgen.lawsim.steady import NOT_A_ROOT, NoSteadyState, steady_state

    def problem(c, a=2.0):
        return (lambda x: np.array([-a * (x[0] + x[1] - 0.3), -a * (x[0] + x[1] - 0.3) - c * (x[1] - 0.05)]),
                lambda x: np.array([[-a, -a], [-a, -a - c]]))

    for c in (1.0, 1e-9):
        x, how = steady_state(*problem(c), np.array([1.0, 1.0]))
        assert x == pytest.approx([0.25, 0.05], abs=1e-12) and how == "newton"
    with pytest.raises(NoSteadyState, match="condition number is 8.*" + re.escape(NOT_A_ROOT)):
        steady_state(*problem(1e-13), np.array([1.0, 1.0]))
