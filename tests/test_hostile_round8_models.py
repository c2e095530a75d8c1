"""Hostile inputs, round 8: model and law files written from docs/model-files.md alone.

Each file is of a kind a user writes (a piecewise falling characteristic, a law without a
declared similarity studied at ``--operating-point model``, ...), and each number is checked
against an independent computation (hand-linearised matrices and ``scipy.linalg.eigvals``)
or the file is refused in one line naming the file and the field.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl

import modelgen

BACKENDS = ("reference", "numpy", "c")

# the falling characteristic mu_k + (mu_s - mu_k)*max(0, 1 - v_r/v_s), written with sign()
SIGN_LAW = """
[law]
name = "falling_sign"
inputs = ["v_r"]
coefficient = "mu_k + 0.5*(mu_s - mu_k)*(1 - v_r/v_s)*(1 + sign(1 - v_r/v_s))"

[parameters]
mu_s = { default = 0.9, unit = "-", description = "static", sign = "positive" }
mu_k = { default = 0.3, unit = "-", description = "kinetic", sign = "positive" }
v_s = { default = 2.0, unit = "m/s", description = "speed where the fall ends", sign = "positive" }

[measured]
v_r = "velocity"
coefficient = "mu"

[similarity]
quantity = "v_r"

[similarity.exponents]
mu_s = {}
mu_k = {}
v_s = { quantity = 1 }
"""


def _hoffmann_max_real(mu: float, slope: float, m=1.0, k1=17.5, k2=18.0, k=10.0, c1=0.7471, c2=0.5985,
                       v=1.0, g=9.81) -> float:
    """max Re of the Hoffmann brake (docs/model-files.md) with a coefficient ``mu`` and its
    slope d(mu)/d(v_r) at the belt speed, linearised by hand: the friction force mu(v - x1')
    F_n(x2) adds ``slope*F_n`` to the tangential damping and ``mu*k2`` to K[0, 1]."""
    K = np.array([[k1 + k / 2, -k / 2 + mu * k2], [-k / 2, k2 + k / 2]])
    x2 = np.linalg.solve(K, [0.0, -m * g])[1]
    D = np.diag([c1 + slope * (-k2 * x2), c2])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K / m, -D / m]])
    return float(sl.eigvals(A).real.max())


@pytest.mark.slow
def test_a_law_with_sign_of_a_quotient_linearises_like_the_same_law_written_with_max(tmp_path):
    """sympy differentiates ``sign(u)`` only where it can prove ``u`` real; ``1 - v_r/v_s``
    it cannot (``v_s`` might be 0), so ``Derivative(sign(...), x1_dot)`` stayed in D and the
    model was refused: "D[2, 0] of the linearised system is not finite at the default
    parameters". The law is the falling characteristic of the docs' table of functions."""
    (tmp_path / "law.toml").write_text(SIGN_LAW)
    (tmp_path / "model.toml").write_text('[model]\nname = "hoffmann_falling_sign"\nmechanics = "hoffmann.toml"\n'
                                         'friction = "law.toml"\n')
    model = modelgen.load_model(tmp_path / "model.toml")
    v_s = np.array([0.5, 2.0, 4.0])
    params = {k: np.full(v_s.size, v) for k, v in model.parameters.items()} | {"v_s": v_s}
    # v_r = 1: flat beyond v_s = 0.5 (mu = mu_k), falling with slope -(mu_s - mu_k)/v_s below
    expected = [_hoffmann_max_real(0.3 + 0.6 * max(0.0, 1 - 1 / vs), -0.6 / vs if vs > 1 else 0.0) for vs in v_s]
    assert expected[0] < 0 < expected[1]
    for backend in BACKENDS:
        got = model.evaluator(backend).max_real(params)
        np.testing.assert_allclose(got, expected, rtol=1e-9, err_msg=backend)


@pytest.mark.parametrize("text, ignored", [
    ("mu_k + (mu_s - mu_k)*exp(-v_r/v_s)  # falling", "# falling"),
    ("mu_k #+ (mu_s - mu_k)*exp(-v_r/v_s)", "#+ (mu_s - mu_k)*exp(-v_r/v_s)"),
])
def test_a_hash_inside_an_expression_is_refused_not_read_as_a_comment(tmp_path, capsys, text, ignored):
    """Python's parser reads ``#`` as a comment: ``"mu_k #+ (mu_s - mu_k)*exp(-v_r/v_s)"`` was the
    constant ``mu_k``, the rest of the law silently dropped. Now one line naming the file, the
    key and the text that would be ignored, exit status 2."""
    from modelgen.cli import main

    law = (Path(modelgen.__file__).parent / "models" / "stribeck.toml").read_text()
    law = law.replace('coefficient = "mu_k + (mu_s - mu_k)*exp(-v_r/v_s)"', f'coefficient = "{text}"')
    (tmp_path / "law.toml").write_text(law)
    (tmp_path / "model.toml").write_text('[model]\nname = "hashed"\nmechanics = "hoffmann.toml"\n'
                                         'friction = "law.toml"\n')
    assert main(["generate", str(tmp_path / "model.toml"), "--out", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "law.toml" in err[0] and "'law.coefficient'" in err[0], err
    assert f"{ignored!r} would be ignored" in err[0], err
    assert not (tmp_path / "gen").exists()
