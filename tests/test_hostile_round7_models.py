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


# ---------------------------------------------------------------- steady states with several roots or none

TWO_ROOT_LAW = """
[law]
name = "tworoot"
inputs = ["v_r"]
coefficient = "mu"

[parameters]
alpha = {{ default = 5.0, unit = "1/s", description = "rate", sign = "positive" }}
mu_a = {{ default = 0.3, unit = "-", description = "first root" }}
mu_b = {{ default = 0.5, unit = "-", description = "second root" }}

[states.mu]
rate = "{rate}"

[measured]
mu = "mu"
v_r = "velocity"
"""


def _two_root(folder: Path, rate: str) -> Path:
    (folder / "tworoot.toml").write_text(TWO_ROOT_LAW.format(rate=rate))
    path = folder / "m.toml"
    path.write_text(f'[model]\nname = "hoffmann_tworoot"\nmechanics = "{MODELS / "hoffmann.toml"}"\n'
                    'friction = "tworoot.toml"\n')
    return path


def _hoffmann_coulomb_eigenvalues(mu, law_eigenvalue, c1=0.7471, c2=0.5985, k1=17.5, k2=18.0, k=10.0, m=1.0):
    """Independent: the Hoffmann brake at a frozen coefficient mu (its MAD law row decouples
    because the rate does not depend on the motion) plus the law's own eigenvalue."""
    K = np.array([[k1 + k / 2, -k / 2 + mu * k2], [-k / 2, k2 + k / 2]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K / m, -np.diag([c1, c2]) / m]])
    return np.concatenate([sl.eigvals(A), [law_eigenvalue]])


@pytest.mark.parametrize("sign, root, law_eigenvalue", [("-", 0.5, -1.0), ("", 0.3, -1.0)])
def test_of_two_valid_roots_the_one_where_the_law_relaxes_is_the_steady_state(tmp_path, sign, root, law_eigenvalue):
    """mu' = +-alpha (mu - 0.3)(mu - 0.5): both roots are valid steady states of the brake. With
    the + sign the root 0.5 (closest to the unloaded position, chosen before) is one where the
    law grows on its own (d mu'/d mu = +0.2 alpha = +1 1/s), and the brake was 'unstable' with
    max Re = +1, the law's own growth. Now the root where the law relaxes is used in either
    sign (0.5 with the - sign, where the brake genuinely flutters at +0.1319 1/s; 0.3 with
    the +), and the eigenvalues are the frozen-coefficient Hoffmann roots plus -1 (numpy)."""
    model = modelgen.load_model(_two_root(tmp_path, f"{sign}alpha*(mu - mu_a)*(mu - mu_b)"))
    ev = model.evaluator("reference")
    assert ev.equilibrium({})["mu"][0] == pytest.approx(root, rel=1e-14)
    expected = _hoffmann_coulomb_eigenvalues(root, law_eigenvalue)
    assert np.allclose(np.sort_complex(ev.eigenvalues({})[0]), np.sort_complex(expected), atol=1e-12)
    assert ev.max_real({})[0] == pytest.approx(expected.real.max(), abs=1e-12)
    # at mu = 0.5 the brake flutters (+0.1319 1/s, above the damped boundary 0.39); at 0.3 it does not
    assert (expected.real.max() > 0.13) == (root == 0.5) and expected.real.max() < 0.2
    if sign == "":
        assert "own dynamics relax" in " ".join(model.symbolic.equilibrium_notes)


def test_a_law_without_a_real_root_is_refused_naming_the_rate_and_why(tmp_path, capsys):
    """mu' = -alpha ((mu - 0.3)^2 + 0.005) has no real root: refused at load (it was, naming
    only the composed file); now the rate's key and why each root fails."""
    path = _two_root(tmp_path, "-alpha*((mu - mu_a)**2 + mu_b*0.01)")
    assert main(["docs", str(path), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tworoot.toml" in err and "'states.mu.rate'" in err, err
    assert "root 1: complex" in err and "root 2: complex" in err


# ---------------------------------------------------------------- FE: a mass matrix that is not one

def _mtx_symmetric(path: Path, A: np.ndarray, field: str = "real") -> None:
    rows = [(i + 1, j + 1, A[i, j]) for j in range(A.shape[1]) for i in range(j, A.shape[0]) if A[i, j] != 0]
    path.write_text(f"%%MatrixMarket matrix coordinate {field} symmetric\n{A.shape[0]} {A.shape[1]} {len(rows)}\n"
                    + "".join(f"{i} {j} {float(v)!r}\n" for i, j, v in rows))


FE_MECH = """[mechanics]
name = "own3"
title = "three DOF in Matrix Market"
kind = "matrices"

[parameters]
Omega = { default = 2.0, unit = "rad/s", description = "disc speed" }
kc = { default = 18.0, unit = "N/m", description = "contact stiffness" }

[friction]
coefficient = "mu"

[matrices]
M1 = "M.mtx"
K1 = "K1.mtx"
KR = "KR.mtx"
G = "G.mtx"
D1 = "D1.mtx"

[symmetry]
symmetric = ["M1", "K1", "D1"]
skew = ["G"]

[assembly]
M = "M1"
D = "D1 + Omega*G"
K = "K1 + mu*kc*KR"

[analysis]
region = [-100.0, 100.0, -100.0, 100.0]
"""
OWN_M = np.array([[1.0, 0, 0.1], [0, 2.0, 0], [0.1, 0, 0.5]])
OWN_K1 = np.array([[30.0, -5, 0], [-5, 40, -8], [0, -8, 25]])
OWN_KR = np.array([[0, 1.0, 0], [0, 0, 0], [0, -0.3, 0]])
OWN_G = np.array([[0, -0.2, 0], [0.2, 0, 0.1], [0, -0.1, 0]])
OWN_D1 = np.diag([0.1, 0.2, 0.05])


def _own_fe(folder: Path, mass: np.ndarray = OWN_M) -> Path:
    """A 3-DOF brake written in every Matrix Market storage: M symmetric with its (3, 1) entry
    given twice (summed), K1 integer symmetric, KR general, G skew-symmetric, D1 a complex
    array with zero imaginary parts."""
    folder.mkdir(parents=True, exist_ok=True)
    if mass is OWN_M:
        (folder / "M.mtx").write_text("%%MatrixMarket matrix coordinate real symmetric\n3 3 5\n1 1 1.0\n2 2 2\n"
                                      "3 3 .5\n3 1 0.05\n3 1 5e-2\n")
    else:
        _mtx_symmetric(folder / "M.mtx", mass)
    (folder / "K1.mtx").write_text("%%MatrixMarket matrix coordinate integer symmetric\n3 3 5\n1 1 30\n2 1 -5\n"
                                   "2 2 40\n3 2 -8\n3 3 25\n")
    (folder / "KR.mtx").write_text("%%MatrixMarket matrix coordinate real general\n3 3 2\n1 2 1.0\n3 2 -0.3\n")
    (folder / "G.mtx").write_text("%%MatrixMarket matrix coordinate real skew-symmetric\n3 3 2\n2 1 0.2\n3 2 -0.1\n")
    (folder / "D1.mtx").write_text("%%MatrixMarket matrix array complex general\n3 3\n"
                                   + "".join(f"{float(OWN_D1[i, j])!r} 0\n" for j in range(3) for i in range(3)))
    (folder / "mech.toml").write_text(FE_MECH)
    path = folder / "model.toml"
    path.write_text('[model]\nname = "own3_coulomb"\nmechanics = "mech.toml"\nfriction = "coulomb.toml"\n')
    return path


def _own_eigenvalues(mu, M=OWN_M, Omega=2.0, kc=18.0):
    D, K = OWN_D1 + Omega * OWN_G, OWN_K1 + mu * kc * OWN_KR
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    return sl.eigvals(A)


def test_an_fe_brake_in_every_matrix_market_storage_flutters_at_the_independent_boundary(tmp_path):
    """Eigenvalues at three mu against scipy on the hand-built matrices (5e-14), and the flutter
    boundary mu* = 0.402182515513082 by brentq on the tool's raw max Re against brentq on the
    independent one (1e-12)."""
    from scipy.optimize import brentq

    ev = modelgen.load_model(_own_fe(tmp_path)).evaluator()
    for mu in (0.1, 0.5, 1.5):
        assert np.allclose(np.sort_complex(ev.eigenvalues({"mu": [mu]})[0]), np.sort_complex(_own_eigenvalues(mu)),
                           atol=5e-14)
    own = brentq(lambda mu: _own_eigenvalues(mu).real.max(), 0.2, 0.6, xtol=1e-15)
    tool = brentq(lambda mu: ev.max_real({"mu": [mu]}, neutral=False)[0], 0.2, 0.6, xtol=1e-15)
    assert own == pytest.approx(0.402182515513082, abs=1e-12) and tool == pytest.approx(own, abs=1e-12)
    assert ev.is_stable({"mu": [own * (1 - 1e-4), own * (1 + 1e-4)]}).tolist() == [True, False]


def test_an_fe_mass_matrix_with_a_negative_eigenvalue_behind_positive_minors_is_invalid(tmp_path, capsys):
    """M = [[1, .9, .9], [.9, 1, -.9], [.9, -.9, 1]]: every diagonal entry and 2 x 2 minor is
    positive, its eigenvalues (numpy) are -0.8, 1.9, 1.9. `cea` reported 'divergence' at
    +5.85 1/s; now the set is invalid, one line naming assembly.M, exit 2."""
    bad = np.array([[1.0, 0.9, 0.9], [0.9, 1.0, -0.9], [0.9, -0.9, 1.0]])
    assert np.linalg.eigvalsh(bad) == pytest.approx([-0.8, 1.9, 1.9])
    assert _own_eigenvalues(0.3, M=bad).real.max() > 5
    path = _own_fe(tmp_path, bad)
    assert main(["cea", str(path), "--set", "mu=0.3"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "assembly.M" in err and "1 negative eigenvalue" in err, err
    valid, reason = modelgen.load_model(path).evaluator().validity({"mu": [0.3]})
    assert not valid[0] and "not positive semi-definite" in reason[0]


def test_the_inertia_of_a_large_sparse_mass_matrix_counts_its_negative_eigenvalues():
    """Beyond the dense size, the LDL^T inertia (SuperLU, symmetric mode): 2 x 2 blocks
    [[1, b], [b, 1]] (eigenvalues 1 +- b) with b > 1 in 0, 1 and 3 of them, symmetrically
    permuted at random; a massless DOF is left out; the dense path agrees."""
    import scipy.sparse as sp

    from modelgen.fe.system import DENSE_INERTIA, negative_eigenvalues

    rng = np.random.default_rng(7)
    blocks = DENSE_INERTIA // 2 + 50
    for count in (0, 1, 3):
        b = rng.uniform(0.1, 0.9, blocks)
        b[rng.choice(blocks, count, replace=False)] = rng.uniform(1.2, 3.0, count)
        A = sp.block_diag([np.array([[1.0, x], [x, 1.0]]) for x in b]).tocsr()
        perm = rng.permutation(A.shape[0])
        A = A[perm][:, perm]
        assert negative_eigenvalues(A) == count
        assert negative_eigenvalues(A[:40, :40]) == int(np.sum(np.linalg.eigvalsh(A[:40, :40].toarray()) < 0))
    massless = sp.block_diag([sp.identity(2 * blocks), sp.csr_matrix((1, 1))]).tocsr()
    assert negative_eigenvalues(massless) == 0


# ---------------------------------------------------------------- extreme units: the marginal bound


def test_a_brake_in_extreme_units_keeps_its_flutter_verdict_in_every_evaluator(tmp_path):
    """The Hoffmann brake with stiffnesses x1e80 and mass 1e-80 (omega ~ 1e80 1/s, legal
    values): every eigenvalue is 1e80 times the unit brake's (numpy on the hand-built
    matrices). The round-off bound 1000 eps ||A||_F of the unbalanced state matrix (entries
    ~1e161) was 7e148 1/s: the flutter at mu = 0.6 (+2.26e79 1/s) was 'marginal' with max Re
    -inf, is_stable True in the reference and False for the stable mu = 0.1 in numpy/C (its
    characteristic polynomial overflows). Now max Re is the eigenvalue's and is_stable agrees."""
    path = tmp_path / "m.toml"
    path.write_text('[model]\nname = "hoffmann_extreme"\nmechanics = "hoffmann.toml"\nfriction = "coulomb.toml"\n\n'
                    "[defaults]\nk1 = 1.75e81\nk2 = 1.8e81\nk = 1.0e81\nm = 1.0e-80\n")
    s = 1e80
    expected = [_hoffmann_coulomb_eigenvalues(mu, 0.0)[:4].real.max() * s   # c/m scales like sqrt(k/m)
                for mu in (0.1, 0.6)]
    assert expected[0] < 0 < expected[1]
    model = modelgen.load_model(path)
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        p = {"mu": np.array([0.1, 0.6])}
        with np.errstate(over="ignore"):
            assert ev.max_real(p) == pytest.approx(expected, rel=1e-9), backend
            assert ev.is_stable(p).tolist() == [True, False], backend


def test_the_balanced_bound_keeps_the_undamped_brake_marginal():
    """The undamped Hoffmann brake below mu* stays marginal (raw max Re ~3e-16, the balanced
    bound 2.2e-12 1/s, was 7e-12 unbalanced); the bound of a matrix is that of any diagonal
    similarity of it (balancing is invariant)."""
    from modelgen.evaluator import frobenius

    ev = modelgen.load_model("hoffmann_coulomb").evaluator("numpy")
    p = {"c1": np.zeros(4), "c2": np.zeros(4), "mu": np.linspace(0.05, 0.27, 4)}
    raw, decided = ev.max_real(p, neutral=False), ev.max_real(p)
    assert np.all(np.abs(raw) < 1e-14) and np.all((decided < -1e-12) & (decided > -5e-12))
    A = ev.state_matrix({})
    T = np.diag([1e3, 1e-2, 7.0, 1e5])
    similar = np.linalg.solve(T, A[0]) @ T
    assert frobenius(similar[None])[0] == pytest.approx(frobenius(A)[0], rel=0.5)


def test_the_same_rigid_body_brake_as_equations_and_as_matrices_agrees_and_both_call_it_marginal(tmp_path):
    """The 1-DOF Stribeck oscillator with a free damped body, once as an equation model, once
    as FE matrices (Matrix Market, force column and contact rows): the same eigenvalues
    {0, -c3/m3, oscillator roots} (1e-12), and where the oscillator is stable both count the
    set marginal with a finite round-off bound. The FE accuracy of lambda = 0 was inf (the
    left vector's inverse iteration was nudged by 1e-12 x 1e-300 and P(0) = K stayed
    singular), so the rigid-body mode entered as -inf and the max Re shown was the next mode's."""
    law_ev = modelgen.load_model(_model(tmp_path / "law", FREE)).evaluator("reference")
    folder = tmp_path / "fe"
    folder.mkdir()
    for name, text in {"E11": "1 1 1", "E22": "2 2 1"}.items():
        (folder / f"{name}.mtx").write_text(f"%%MatrixMarket matrix coordinate real general\n2 2 1\n{text}\n")
    (folder / "e1.mtx").write_text("%%MatrixMarket matrix array real general\n2 1\n1\n0\n")
    (folder / "mech.toml").write_text("""[mechanics]
name = "onefree"
title = "a sliding mass and a free body as matrices"
kind = "matrices"

[parameters]
m = { default = 1.0, unit = "kg", description = "mass" }
m3 = { default = 2.0, unit = "kg", description = "free mass" }
kx = { default = 20.0, unit = "N/m", description = "spring" }
c = { default = 0.1, unit = "N s/m", description = "damper" }
c3 = { default = 0.3, unit = "N s/m", description = "free damper" }
N = { default = 10.0, unit = "N", description = "normal load" }
v_belt = { default = 0.1, unit = "m/s", description = "belt speed" }

[friction]
coefficient = "mu"
force = "N*e1"

[matrices]
E11 = "E11.mtx"
E22 = "E22.mtx"
e1 = "e1.mtx"

[assembly]
M = "m*E11 + m3*E22"
D = "c*E11 + c3*E22"
K = "kx*E11"

[contact.v_r]
value = "v_belt"
velocity = "-e1"

[contact.F_n]
value = "N"

[analysis]
region = [-100.0, 100.0, -100.0, 100.0]

[[validity]]
condition = "v_r > 0"
reason = "not sliding"
""")
    (folder / "model.toml").write_text('[model]\nname = "onefree_stribeck"\nmechanics = "mech.toml"\n'
                                       f'friction = "{MODELS / "stribeck.toml"}"\n')
    fe_ev = modelgen.load_model(folder / "model.toml").evaluator()
    v = np.array([0.05, 2.0])
    for i in range(2):
        a = np.sort_complex(fe_ev.eigenvalues({"v_belt": v[i:i + 1]})[0])
        b = np.sort_complex(law_ev.eigenvalues({"v_belt": v[i:i + 1]})[0])
        assert np.allclose(a, b, atol=1e-12)
    tau = fe_ev.solve({"v_belt": v[1:]})[0].tolerances
    assert np.all(np.isfinite(tau)) and tau.max() < 1e-10
    for ev in (fe_ev, law_ev):
        values = ev.max_real({"v_belt": v})
        assert values[0] == pytest.approx(1.0358049, abs=1e-7)
        assert -1e-10 < values[1] < 0
        assert ev.is_stable({"v_belt": v}).tolist() == [False, True]


@pytest.mark.parametrize("term, factor", [("+ 1000*mu*k2*E12", "1000 times"), ("+ 0.001*mu*k2*E12", "0.001 times"),
                                          ("+ 0*mu*k2*E12", "no friction stiffness")])
def test_an_fe_friction_stiffness_that_is_another_multiple_of_the_declared_force_is_refused(tmp_path, capsys, term,
                                                                                           factor):
    """The Hoffmann brake as matrices declares its friction force g = F_n t1 and F_n's
    displacement row -k2 e2, so dK/dmu must be -dg/dx = k2 E12. Written x1000 (the stiffness
    in N/mm, the force in N: a unit change applied to part of the matrices) or x0 (no friction
    stiffness: the brake cannot flutter by it) it was analysed as written (only -1 x was
    refused); now refused in one line naming assembly.K and the factor, exit 2. The right
    file (x1) still gives the independent flutter (numpy: +0.0120 1/s at mu = 0.4)."""
    data = Path(__file__).parent / "data" / "fe_hoffmann"
    for f in data.iterdir():
        if f.is_file():
            (tmp_path / f.name).write_bytes(f.read_bytes())
    target = tmp_path / "hoffmann_matrix_coulomb.toml"
    target.write_text(target.read_text().replace("../../../modelgen/models/", str(MODELS) + "/"))
    mech = tmp_path / "hoffmann_matrices.toml"
    right = mech.read_text()
    ok = modelgen.load_model(target).evaluator().max_real({"mu": [0.4]})[0]
    assert ok == pytest.approx(_hoffmann_coulomb_eigenvalues(0.4, -1.0)[:4].real.max(), abs=1e-10) and ok > 0.011
    mech.write_text(right.replace("+ mu*k2*E12", term))
    assert main(["cea", str(target)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "hoffmann_matrices.toml" in err and "'assembly.K'" in err, err
    assert factor in err


def test_newton_starts_at_the_root_where_the_law_relaxes_when_there_is_no_closed_form(tmp_path):
    """mu' = -alpha (mu - 0.2)(mu - 0.35)(1 + tanh(mu)/10): no closed form (Newton). From the
    residual linearised at zero Newton went to mu = 0.2, where the law grows on its own
    (d mu'/d mu = +0.15 alpha (1 + tanh(0.2)/10) = +0.7648 1/s): the brake was 'unstable' with
    max Re +0.7648, the law's own growth. Now the start is the root where the law relaxes,
    0.35 (-0.7667 1/s), and the brake is stable there (below the damped boundary 0.3916):
    max Re of the frozen-coefficient Hoffmann roots (numpy) in every evaluator."""
    path = _two_root(tmp_path, "-alpha*(mu - mu_a)*(mu - mu_b)*(1 + 0.1*tanh(mu))")
    text = (tmp_path / "tworoot.toml").read_text()
    (tmp_path / "tworoot.toml").write_text(text.replace("default = 0.3,", "default = 0.2,")
                                           .replace("default = 0.5,", "default = 0.35,"))
    model = modelgen.load_model(path)
    assert model.symbolic.equilibrium is None
    law = -5.0 * (0.35 - 0.2) * (1 + 0.1 * np.tanh(0.35))
    expected = _hoffmann_coulomb_eigenvalues(0.35, law)
    assert expected.real.max() < 0
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        assert ev.equilibrium({})["mu"][0] == pytest.approx(0.35, rel=1e-12), backend
        assert ev.max_real({})[0] == pytest.approx(expected.real.max(), abs=1e-10), backend
        assert ev.is_stable({}).tolist() == [True], backend


@pytest.mark.parametrize("sign", ["-", ""])
def test_an_fe_brake_with_a_two_root_law_uses_the_root_where_the_law_relaxes_as_the_equation_model(tmp_path, sign):
    """The Hoffmann brake as matrices with mu' = +-alpha (mu - 0.3)(mu - 0.5): sympy's two roots
    made the FE law fall back to Newton from the rates linearised at 0, which went to 0.3 —
    with the - sign a root where the law grows (+1 1/s): 'divergence' at lambda = +1, the law's
    own growth. Now per set the root where it relaxes, and the FE eigenvalues equal the
    equation model's (1e-12): flutter +0.1319 1/s at 0.5 (- sign), stable at 0.3 (+ sign)."""
    data = Path(__file__).parent / "data" / "fe_hoffmann"
    for f in data.iterdir():
        if f.is_file():
            (tmp_path / f.name).write_bytes(f.read_bytes())
    eq_path = _two_root(tmp_path, f"{sign}alpha*(mu - mu_a)*(mu - mu_b)")
    fe_path = tmp_path / "fe_tworoot.toml"
    fe_path.write_text('[model]\nname = "fe_tworoot"\nmechanics = "hoffmann_matrices.toml"\n'
                       'friction = "tworoot.toml"\n')
    eq_ev = modelgen.load_model(eq_path).evaluator("reference")
    fe_ev = modelgen.load_model(fe_path).evaluator()
    p = {"alpha": np.array([5.0, 2.0])}
    for i in range(2):
        one = {"alpha": p["alpha"][i:i + 1]}
        assert np.allclose(np.sort_complex(fe_ev.eigenvalues(one)[0]), np.sort_complex(eq_ev.eigenvalues(one)[0]),
                           atol=1e-12)
    expected = 0.13192754432573528 if sign == "-" else -0.18585533
    assert fe_ev.max_real(p) == pytest.approx([expected] * 2, abs=1e-8)


@pytest.mark.parametrize("sign, root", [("", 0.3), ("-", 0.5)])
def test_simulate_starts_a_two_root_law_where_it_relaxes(tmp_path, sign, root):
    """`modelgen simulate` starts every state at its steady state for the first input: with
    mu' = +alpha (mu - 0.3)(mu - 0.5) Newton found 0.5, an equilibrium the law leaves at the
    least disturbance (d mu'/d mu = +0.2 alpha), and the trace sat there. Now the root where
    the law relaxes, in either sign; the trace stays at it (an exact steady state)."""
    law = tmp_path / "tworoot.toml"
    law.write_text(TWO_ROOT_LAW.format(rate=f"{sign}alpha*(mu - mu_a)*(mu - mu_b)"))
    out = modelgen.simulate_law(str(law), {"time": [0.0, 1.0, 2.0], "v_r": [1.0, 1.0, 1.0]})
    assert np.allclose(out["mu"], root, rtol=1e-12, atol=0)


def test_a_growing_mode_outside_the_band_is_reported_on_the_dense_path(tmp_path, capsys):
    """K1 with k11 = -30: a real eigenvalue +5.4496 1/s (numpy; a static divergence at 0 Hz).
    With the band 1..100 rad/s `cea` said 'verdict: stable' and max Re -0.0467: the dense solve
    had every eigenvalue and dropped the divergence for its Im. Likewise a flutter at 4.35
    rad/s below a band from 6 rad/s. Now growing modes are reported wherever their Im lies."""
    path = _own_fe(tmp_path)
    (tmp_path / "K1.mtx").write_text((tmp_path / "K1.mtx").read_text().replace("1 1 30", "1 1 -30"))
    K1 = OWN_K1.copy()
    K1[0, 0] = -30
    D, K = OWN_D1 + 2.0 * OWN_G, K1 + 0.3 * 18.0 * OWN_KR
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.linalg.solve(OWN_M, K), -np.linalg.solve(OWN_M, D)]])
    expected = sl.eigvals(A).real.max()
    assert expected == pytest.approx(5.44958429, abs=1e-7)
    ev = modelgen.load_model(path).evaluator()
    assert ev.max_real({"mu": [0.3]}, region=(-100, 100, 1, 100))[0] == pytest.approx(expected, rel=1e-12)
    assert main(["cea", str(path), "--set", "mu=0.3", "--region", "-100", "100", "1", "100"]) == 0
    assert "verdict: divergence" in capsys.readouterr().out
    (tmp_path / "K1.mtx").write_text((tmp_path / "K1.mtx").read_text().replace("1 1 -30", "1 1 30"))
    flutter = _own_eigenvalues(0.9)
    top = flutter[np.argmax(flutter.real)]
    assert top.real > 0.1 and abs(top.imag) < 6
    ev = modelgen.load_model(path).evaluator()
    assert ev.max_real({"mu": [0.9]}, region=(-100, 100, 6, 100))[0] == pytest.approx(top.real, rel=1e-10)


@pytest.mark.parametrize("scale", [1e-20, 1e-12])
def test_a_heavily_damped_fe_brake_keeps_its_slow_flutter_pair(tmp_path, scale):
    """M = scale * M1 with D and K unchanged: ||D||^2 >> ||K|| ||M||, the eigenvalues split into
    fast ones near -||D||/||M|| and slow ones near the M -> 0 limit, the eigenvalues of
    -D^-1 K (numpy): -455.58 and a flutter pair +21.637 +- 68.589i at mu = 1.5, kc = 40. With
    one eigenvalue scale sqrt(||K||/||M||) the dense solve lost the pair (rejected by its
    residual) and said 'stable', max Re -455.6. Now both tropical scales ||K||/||D||, ||D||/||M||."""
    path = _own_fe(tmp_path)
    mech = tmp_path / "mech.toml"
    mech.write_text(mech.read_text().replace('M = "M1"', f'M = "{scale!r}*M1"')
                    .replace("region = [-100.0, 100.0, -100.0, 100.0]", "region = [-1000.0, 1000.0, -1000.0, 1000.0]"))
    slow = np.linalg.eigvals(-np.linalg.solve(OWN_D1 + 2.0 * OWN_G, OWN_K1 + 1.5 * 40.0 * OWN_KR))
    ev = modelgen.load_model(path).evaluator()
    p = {"mu": [1.5], "kc": [40.0]}
    lam = np.sort_complex(ev.eigenvalues(p)[0])
    assert lam.size == 3 and np.allclose(lam, np.sort_complex(slow), rtol=1e-8)
    assert ev.max_real(p)[0] == pytest.approx(21.63705691, rel=1e-8) and not ev.is_stable(p)[0]
