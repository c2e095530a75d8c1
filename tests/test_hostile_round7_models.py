"""Hostile inputs, round 7: the model side.

Rigid-body coordinates in equation models (consistent with the FE models' marginal
rigid-body modes), and model files and FE matrices written from the docs alone, each
checked against an independent computation (numpy/scipy on matrices built by hand) or
refused in one line naming the file and the field.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl

import modelgen
from modelgen.cli import main

BACKENDS = ("reference", "numpy", "c")
MODELS = Path(modelgen.__file__).parent / "models"

ONE_DOF = """
[mechanics]
name = "one_dof"
title = "one mass on a belt, with bodies of its own"

[parameters]
m = { default = 1.0, unit = "kg", description = "mass" }
kx = { default = 20.0, unit = "N/m", description = "spring" }
c = { default = 0.1, unit = "N s/m", description = "damper" }
N = { default = 10.0, unit = "N", description = "normal load" }
v_belt = { default = 0.1, unit = "m/s", description = "belt speed" }
m3 = { default = 2.0, unit = "kg", description = "second body" }
c3 = { default = 0.3, unit = "N s/m", description = "its damper" }
k34 = { default = 5.0, unit = "N/m", description = "spring between the bodies" }

[coordinates.x1]
unit = "m"
description = "tangential"
mass = "m"
force = "-(c*dot(x1) + kx*x1) - F_r"
EXTRA
[contact]
F_n = { expression = "NORMAL", unit = "N", description = "normal force" }
v_r = { expression = "v_belt - dot(x1)", unit = "m/s", description = "sliding speed" }

[operating_point]
description = "steady sliding"
quantities = ["F_n", "v_r"]

[friction]
coefficient = "mu"

[algebraic.F_r]
unit = "N"
description = "friction force"
residual = "F_r + mu*F_n"

[[validity]]
condition = "v_r > 0"
reason = "not sliding"
"""

FREE = '\n[coordinates.x3]\nunit = "m"\ndescription = "free body"\nmass = "m3"\nforce = "-c3*dot(x3)"\n'
PAIR = ('\n[coordinates.x3]\nunit = "m"\ndescription = "a"\nmass = "m3"\n'
        'force = "-k34*(x3 - x4) - 0.2*(dot(x3) - dot(x1))"\n'
        '\n[coordinates.x4]\nunit = "m"\ndescription = "b"\nmass = "m3"\nforce = "-k34*(x4 - x3) - c3*dot(x4)"\n')


def _model(folder: Path, extra: str = "", normal: str = "N") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "one_dof.toml").write_text(ONE_DOF.replace("EXTRA", extra).replace("NORMAL", normal))
    path = folder / "one.toml"
    path.write_text(f'[model]\nname = "one_dof_rigid"\nmechanics = "one_dof.toml"\n'
                    f'friction = "{MODELS / "stribeck.toml"}"\n')
    return path


def _stribeck_slope(v, mu_s=0.5, mu_k=0.38, v_s=0.5):
    return -(mu_s - mu_k) / v_s * np.exp(-v / v_s)


def _pair_eigenvalues(v, c3=0.3, k34=5.0, m=1.0, kx=20.0, c=0.1, N=10.0, m3=2.0):
    """Independent: M X'' + D X' + K X = 0 over (x1, x3, x4) built by hand."""
    M = np.diag([m, m3, m3])
    D = np.array([[c + N * _stribeck_slope(v), 0, 0], [-0.2, 0.2, 0], [0, 0, c3]])
    K = np.array([[kx, 0, 0], [0, k34, -k34], [0, -k34, k34]])
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    return sl.eigvals(A)


# ---------------------------------------------------------------- rigid-body coordinates


def test_a_free_body_the_model_does_not_depend_on_is_a_rigid_body_coordinate_marginal_not_refused(tmp_path):
    """A free body (mass m3, damper c3, nothing else) beside the 1-DOF Stribeck oscillator was
    refused at load ('not determined'), while an FE model's rigid-body mode is marginal. Its
    position is a gauge: x3_0 = 0, eigenvalues {0, -c3/m3} and the oscillator's roots of
    m s^2 + (c + N mu') s + kx (numpy). Where the oscillator flutters max Re is its root;
    where it is stable the decisive eigenvalue is the rigid body's 0: marginal, counted stable
    (max Re = minus its round-off bound), in every evaluator."""
    model = modelgen.load_model(_model(tmp_path, FREE))
    assert any("x3 is a rigid-body coordinate" in note for note in model.symbolic.equilibrium_notes)
    v = np.array([0.05, 0.5, 2.0])
    roots = [np.roots([1.0, 0.1 + 10.0 * _stribeck_slope(x), 20.0]) for x in v]
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        lam = ev.eigenvalues({"v_belt": v}) if backend == "reference" else None
        if lam is not None:
            for i, r in enumerate(roots):
                expected = np.concatenate([r, [0.0, -0.3 / 2.0]])
                assert np.allclose(np.sort_complex(lam[i]), np.sort_complex(expected), atol=1e-12)
        raw = ev.max_real({"v_belt": v}, neutral=False)
        decided = ev.max_real({"v_belt": v})
        assert decided[:2] == pytest.approx([r.real.max() for r in roots[:2]], rel=1e-10), backend
        assert abs(raw[2]) < 1e-13 and -1e-10 < decided[2] < 0, backend
        assert ev.is_stable({"v_belt": v}).tolist() == [False, False, True], backend
        assert ev.equilibrium({"v_belt": v})["x3"].tolist() == [0.0, 0.0, 0.0]


def test_two_bodies_joined_only_to_each_other_are_a_rigid_body_group_with_the_hand_built_eigenvalues(tmp_path):
    """x3, x4 joined by a spring (x3 also damped against x1): the steady family x3 = x4 is a
    translation nothing depends on. Eigenvalues against scipy's on the hand-built M, D, K at
    three speeds and a stiff coupling (k34 = 1e4): 1e-12 relative to the largest."""
    model = modelgen.load_model(_model(tmp_path, PAIR))
    ev = model.evaluator("reference")
    p = {"v_belt": np.array([0.05, 0.5, 2.0, 2.0]), "k34": np.array([5.0, 5.0, 5.0, 1e4])}
    lam = ev.eigenvalues(p)
    for i in range(4):
        expected = _pair_eigenvalues(p["v_belt"][i], k34=p["k34"][i])
        scale = np.abs(expected).max()
        assert np.allclose(np.sort_complex(lam[i]), np.sort_complex(expected), atol=1e-12 * scale)
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        assert ev.is_stable(p).tolist() == [False, False, True, True], backend
        eq = ev.equilibrium(p)
        assert np.array_equal(eq["x3"], eq["x4"]) and np.all(eq["x4"] == 0.0)


def test_a_rigid_body_beside_a_steady_state_found_by_newton_gets_the_gauge_row(tmp_path):
    """With F_n = N (1 + tanh(x1)/2) the steady state has no closed form (Newton): the free
    body's equation, identically zero, is replaced by x3_0 = 0 in the residual, so Newton's
    Jacobian is not singular. x1 against brentq on kx x1 = mu(v) N (1 + tanh(x1)/2)."""
    from scipy.optimize import brentq

    model = modelgen.load_model(_model(tmp_path, FREE, "N*(1 + 0.5*tanh(x1))"))
    assert model.symbolic.equilibrium is None
    v = np.array([0.05, 0.5, 2.0])
    mu = 0.38 + 0.12 * np.exp(-v / 0.5)
    own = [brentq(lambda x, m=m: 20 * x - m * 10 * (1 + 0.5 * np.tanh(x)), -5, 5, xtol=1e-15) for m in mu]
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        valid, _ = ev.validity({"v_belt": v})
        assert valid.all(), backend
        assert ev.equilibrium({"v_belt": v})["x1"] == pytest.approx(own, rel=1e-12)
        assert ev.is_stable({"v_belt": v}).tolist() == [False, False, True], backend


@pytest.mark.parametrize("extra, normal, shown", [
    (FREE, "N*(1 + x3)", ("coordinates.x3.force", "not determined")),          # F_n reads its position
    (FREE.replace("-c3*dot(x3)", "-c3*dot(x3) + 1"), "N", ("coordinates.x3.force", "no steady state")),
    (FREE, "N", None),
])
def test_a_free_body_the_model_depends_on_or_that_is_pushed_is_still_refused(tmp_path, capsys, extra, normal, shown):
    """Only a genuine rigid-body coordinate is admitted: a free body whose position sets the
    normal force has no determined steady state, one pushed by a constant force none; both one
    line naming the coordinate's force, exit 2."""
    path = _model(tmp_path, extra, normal)
    code = main(["docs", str(path), "--out", str(tmp_path / "d")])
    err = capsys.readouterr().err.strip()
    if shown is None:
        assert code == 0 and not err
        return
    assert code == 2 and len(err.splitlines()) == 1 and "one_dof.toml" in err, err
    assert all(s in err for s in shown), err
