"""Hostile inputs, round 5: the model side.

Model files, laws and FE matrices written from docs/model-files.md and docs/fe.md alone,
each checked against an independent computation (numpy/scipy on matrices built by hand) or
refused in one line naming the file and the field.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import modelgen
import modelgen.errors
from modelgen.cli import main

BACKENDS = ("reference", "numpy", "c")
NOT_A_ROOT = "steady state is not a root"


def _composed(folder, law_text, law="userlaw", model="hoffmann_userlaw"):
    (folder / f"{law}.toml").write_text(law_text)
    path = folder / "m.toml"
    path.write_text(f'[model]\nname = "{model}"\nmechanics = "hoffmann.toml"\nfriction = "{law}.toml"\n')
    return path


# ---------------------------------------------------------------- per-set Newton: roots only

GAUSS_LAW = """
[law]
name = "userlaw"
inputs = ["F_n"]
coefficient = "mu"

[parameters]
alpha = { default = 2.0, unit = "1/s", description = "rate scale" }
mu0 = { default = 0.3, unit = "-", description = "level" }
kk = { default = 0.1, unit = "-", description = "width of the relaxation's range" }
F_ref = { default = 5.0, unit = "N", description = "reference load" }

[states.mu]
unit = "-"
description = "coefficient of friction"
rate = "-alpha*(mu - mu0 - 0.02*log(F_n/F_ref))*exp(-kk*(mu - mu0)**2)"

[measured]
mu = "mu"
"""


@pytest.mark.slow
def test_a_set_whose_newton_stops_on_a_flat_rate_is_invalid_not_a_verdict(tmp_path):
    """The rate decays like exp(-kk (mu - mu0)^2) away from its root: at mu0 = 1.5, kk = 30
    Newton (started at the defaults' steady state, mu = 0.308) sees a residual of 1e-19 at a
    point 1.19 from the root. The reference evaluator used to accept that point as the steady
    state (max Re 5e-17: a verdict at a point that is not an equilibrium); then every evaluator
    said the set is invalid (not a root). Such a set is now continued from the defaults (Newton
    along the path to it) and reaches the root itself: mu = mu0 + 0.02 ln(F_n/F_ref), and max Re
    +0.74299 1/s (an own linearisation: scipy root of the residual, sympy Jacobian of the
    physics). The root at the defaults is unchanged."""
    model = modelgen.load_model(_composed(tmp_path, GAUSS_LAW))
    p = {"mu0": np.array([0.3, 1.5]), "kk": np.array([0.1, 30.0])}
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        valid, reason = ev.validity(p)
        assert valid.tolist() == [True, True], (backend, reason)
        eq = ev.equilibrium(p)
        F_n = -18.0 * eq["x2"]                       # F_n = -k2 x2, k2 = 18 N/m
        assert eq["mu"] == pytest.approx(p["mu0"] + 0.02 * np.log(F_n / 5.0), abs=1e-10), backend
        assert ev.max_real(p) == pytest.approx([-0.1511636493, 0.7429930815], abs=1e-9), backend


TWO_STATE_LAW = """
[law]
name = "userlaw"
inputs = ["F_n"]
coefficient = "mu + z"

[parameters]
alpha = { default = 2.0, unit = "1/s", description = "rate" }
mu0 = { default = 0.3, unit = "-", description = "level" }
c = { default = 1.0, unit = "1/s", description = "relaxation of the second part" }
F_ref = { default = 5.0, unit = "N", description = "reference load" }

[states.mu]
unit = "-"
description = "part one"
rate = "-alpha*(mu + z - mu0 - 0.02*log(F_n/F_ref))"

[states.z]
unit = "-"
description = "part two"
rate = "-alpha*(mu + z - mu0 - 0.02*log(F_n/F_ref)) - c*(z - 0.05)"

[measured]
mu = "mu + z"
"""


def test_a_set_with_a_singular_steady_state_jacobian_is_invalid_in_every_evaluator(tmp_path):
    """With c -> 0 the two rates are the same equation: the steady state is not determined
    (z free). At c = 1e-13 Newton still converges (every evaluator used to accept it, max Re
    -5e-14: 'stable'); the Jacobian's equilibrated condition number is ~1e13, so the set is
    invalid with the reason. c = 1e-9 (condition ~1e9) stays a root with z = 0.05 exactly and
    the slow mode's eigenvalue -c/2 (independent: the law's state Jacobian at fixed F_n has
    the eigenvalues of [[-a, -a], [-a, -a - c]] -> -c/2 for small c, with a = alpha = 2)."""
    model = modelgen.load_model(_composed(tmp_path, TWO_STATE_LAW))
    p = {"c": np.array([1.0, 1e-9, 1e-13, 1e-15])}
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        valid, reason = ev.validity(p)
        assert valid.tolist() == [True, True, False, False], backend
        assert NOT_A_ROOT in reason[2], (backend, reason)
        assert np.allclose(ev.equilibrium(p)["z"][:2], 0.05, atol=1e-9)
        assert ev.max_real(p)[1] == pytest.approx(-0.5e-9, rel=1e-3)
        assert np.isnan(ev.max_real(p)[2:]).all()


EXP_LAW = """
[law]
name = "userlaw"
inputs = ["F_n"]
coefficient = "mu"

[parameters]
alpha = { default = 2.0, unit = "1/s", description = "rate scale" }
mu0 = { default = 0.3, unit = "-", description = "level" }
kk = { default = 10.0, unit = "-", description = "steepness" }
c = { default = 1.0, unit = "-", description = "target of the exponential" }

[states.mu]
unit = "-"
description = "coefficient of friction"
rate = "-alpha*(exp(kk*(mu - mu0)) - c)"

[measured]
mu = "mu"
"""


def test_one_singular_set_does_not_make_the_numpy_batch_invalid(tmp_path):
    """At c = -1 the rate has no root and its Jacobian underflows to an exactly singular
    matrix: numpy.linalg.solve raised for the whole batch and the NumPy evaluator returned NaN
    for every set, the defaults included (C and the reference gave mu = 0.3). Independent:
    mu = mu0 + ln(c)/kk."""
    model = modelgen.load_model(_composed(tmp_path, EXP_LAW))
    c = np.array([1.0, 0.5, 1e-3, -1.0])
    expected = 0.3 + np.log(c[:3]) / 10.0
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        mu = ev.equilibrium({"c": c})["mu"]
        assert np.allclose(mu[:3], expected, atol=1e-10), backend
        assert np.isnan(mu[3])
        assert ev.validity({"c": c})[0].tolist() == [True, True, True, False]


def test_docs_command_still_loads_such_laws(tmp_path, capsys):
    """The per-set checks do not change what is refused at load: the laws above load."""
    path = _composed(tmp_path, TWO_STATE_LAW)
    assert main(["docs", str(path), "--out", str(tmp_path / "docs")]) == 0
    capsys.readouterr()


# ---------------------------------------------------------------- FE models: mu at the defaults

FE_DATA = Path(__file__).parent / "data" / "fe_hoffmann"


def _fe_model(folder, law: str, defaults: str) -> Path:
    import shutil

    for item in FE_DATA.iterdir():
        if item.is_file():
            shutil.copy(item, folder / item.name)
    law_file = Path(modelgen.__file__).parent / "models" / f"{law}.toml"
    path = folder / "fe_user.toml"
    path.write_text(f'[model]\nname = "fe_user"\nmechanics = "hoffmann_matrices.toml"\nfriction = "{law_file}"\n\n'
                    f"[defaults]\n{defaults}\n")
    return path


def _ostermeyer_steady_mu(gamma, m=1.0, k1=17.5, k2=18.0, k=10.0, g=9.81, v=1.0, beta=10.0, eps=10.0, T0=20.0):
    """Independent: mu = gamma (T0 + eps r)/(beta + r), r = F_n v, F_n the static normal force
    of the Hoffmann model at coefficient mu (K x = (0, m g) with K12 += mu k2), by brentq."""
    from scipy.optimize import brentq

    def F_n(mu):
        K = np.array([[k1 + k / 2, -k / 2 + mu * k2], [-k / 2, k2 + k / 2]])
        x = np.linalg.solve(K, [0.0, -m * g])
        return -k2 * x[1]

    return brentq(lambda mu: gamma * (T0 + eps * F_n(mu) * v) / (beta + F_n(mu) * v) - mu, 0.0, 10.0)


@pytest.mark.parametrize("law, defaults, shown", [
    ("coulomb", "mu = 2.5", "2.5"),
    ("ostermeyer", "gamma = 0.5", f"{_ostermeyer_steady_mu(0.5):.6g}"),
])
def test_a_matrix_model_with_a_coefficient_outside_0_2_at_its_defaults_is_refused_at_load(tmp_path, capsys, law,
                                                                                          defaults, shown):
    """The law-based models refuse a steady coefficient outside [0, 2] at the defaults; the same
    law composed with matrix mechanics was loaded and studied (Coulomb mu = 2.5; Ostermeyer with
    gamma = 0.5: mu0 = gamma T_p0/(beta + r0) = 2.43, computed here by brentq). Independent: the
    same composition with the law-based Hoffmann mechanics is refused too, at the same value."""
    path = _fe_model(tmp_path, law, defaults)
    with pytest.raises(modelgen.errors.ModelFileError) as info:
        modelgen.load_model(path)
    text = str(info.value)
    assert f"{law}.toml: key 'law.coefficient': the steady coefficient of friction is {shown}" in text
    assert "outside [0, 2]" in text and "\n" not in text
    # the value comes from the composed file's [defaults], which is named (the law file holds 0.4 / 0.0736)
    assert f"(with the [defaults] of {path}: {defaults})" in text
    capsys.readouterr()
    assert main(["docs", str(path), "--out", str(tmp_path / "docs")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{law}.toml" in err and "Traceback" not in err
    law_based = tmp_path / "law_based.toml"
    law_file = Path(modelgen.__file__).parent / "models" / f"{law}.toml"
    law_based.write_text(f'[model]\nname = "lb_user"\nmechanics = "hoffmann.toml"\nfriction = "{law_file}"\n\n'
                         f"[defaults]\n{defaults}\n")
    with pytest.raises(modelgen.errors.ModelFileError) as info:
        modelgen.load_model(law_based).evaluator("reference")
    assert f"coefficient of friction is {shown}" in str(info.value)


def test_a_matrix_model_inside_0_2_still_loads(tmp_path):
    model = modelgen.load_model(_fe_model(tmp_path, "coulomb", "mu = 1.9"))
    assert model.parameters["mu"] == 1.9


# ---------------------------------------------------------------- Hoffmann 2002 against the closed form


def _hoffmann_eigenvalues(mu, m=1.0, k1=17.5, k2=18.0, k=10.0, c1=0.7471, c2=0.5985):
    """Independent: the minimal model's first-order matrix built by hand (Hoffmann et al.
    2002: M = m I, C = diag(c1, c2), K = [[k1 + k/2, -k/2 + mu k2], [-k/2, k2 + k/2]])."""
    K = np.array([[k1 + k / 2, -k / 2 + mu * k2], [-k / 2, k2 + k / 2]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K / m, -np.diag([c1, c2]) / m]])
    return np.linalg.eigvals(A)


def test_undamped_hoffmann_below_its_flutter_boundary_is_marginal_counted_stable():
    """Undamped, the minimal model's eigenvalues are purely imaginary below the closed-form
    flutter boundary mu* = ((k1 - k2)^2 + k^2)/(2 k k2) = 0.27847 (Hoffmann et al. 2002): max Re
    is round-off, +-3e-16, and its sign decided 'stable' for 13 and 'unstable' for 171 of 200
    such sets in the C evaluator. Now every evaluator calls such a set marginal: valid, max Re
    minus its round-off bound (counted stable: no mode grows), the reason from ``neutral``; just
    above mu* the set is unstable with the independent growth rate."""
    k1, k2, k = 17.5, 18.0, 10.0
    mu_star = ((k1 - k2) ** 2 + k ** 2) / (2 * k * k2)
    mus = np.concatenate([np.linspace(0.0, 0.999 * mu_star, 40), [1.01 * mu_star, 0.4]])
    p = {"c1": np.zeros(mus.size), "c2": np.zeros(mus.size), "mu": mus}
    model = modelgen.load_model("hoffmann_coulomb")
    expected = np.array([_hoffmann_eigenvalues(x, c1=0.0, c2=0.0).real.max() for x in mus[-2:]])
    assert expected[0] > 0.03
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        values = ev.max_real(p)
        assert ((values[:40] < 0) & (values[:40] > -1e-10)).all(), backend
        assert np.allclose(values[40:], expected, rtol=1e-9), backend
        assert ev.validity(p)[0].all()
        reason = ev.neutral(p, ev.max_real(p, neutral=False))
        assert all(r.startswith("marginal: max Re") for r in reason[:40]) and not any(reason[40:])
        # is_stable agrees with max_real in every evaluator (generated: Routh-Hurwitz with the
        # marginal screen): a marginal set is stable
        assert ev.is_stable(p)[:40].all() and not ev.is_stable(p)[40:].any(), backend
    damped = {"mu": np.array([0.2, 0.3, 0.5])}
    assert [model.evaluator(b).is_stable(damped).tolist() for b in BACKENDS] == [[True, True, False]] * 3
    # a matrix model's evaluator answers is_stable too (its max_real has no marginal rule)
    fe = modelgen.load_model(FE_DATA / "hoffmann_matrix_coulomb.toml").evaluator("sparse")
    assert fe.is_stable(damped).tolist() == [True, True, False]


def test_damped_hoffmann_critical_coefficient_matches_an_independent_bisection():
    """The default (damped) model's stability boundary: brentq on the hand-built matrices'
    eigenvalues gives mu_c = 0.391628; the tool's max Re changes sign at the same mu to 1e-9
    (its raw max Re, ``neutral=False``; at the root itself the set is marginal, counted stable),
    and the damped sets next to it keep their verdicts (|max Re| >> round-off)."""
    from scipy.optimize import brentq

    mu_c = brentq(lambda x: _hoffmann_eigenvalues(x).real.max(), 0.05, 1.5, xtol=1e-14)
    assert mu_c == pytest.approx(0.391628, abs=1e-6)
    ev = modelgen.load_model("hoffmann_coulomb").evaluator("c")
    tool = brentq(lambda x: float(ev.max_real({"mu": np.array([x])}, neutral=False)[0]), 0.05, 1.5, xtol=1e-14)
    assert tool == pytest.approx(mu_c, abs=1e-9)
    assert -1e-10 < ev.max_real({"mu": np.array([tool])})[0] < 0      # on the boundary: marginal
    assert ev.neutral({"mu": np.array([tool])}, np.array([0.0]))[0].startswith("marginal: max Re")
    values = ev.max_real({"mu": np.array([mu_c - 1e-3, mu_c + 1e-3])})
    assert values[0] < 0 < values[1]


# ---------------------------------------------------------------- laws written from the docs alone

CLIPPED_LAW = """
[law]
name = "userlaw"
inputs = ["v_r"]
coefficient = "max(0.2, min(0.5, mu_a - slope*v_r))"

[parameters]
mu_a = { default = 0.45, unit = "-", description = "coefficient at rest" }
slope = { default = 0.05, unit = "s/m", description = "fall with sliding speed" }
"""


def test_a_law_without_states_using_min_max_loads_on_a_cold_cache(tmp_path):
    """docs/model-files.md allows ``min``/``max`` and a law without states. lambdify prints
    them as ``reduce(maximum, ...)``; the law facts' functions kept that function as it was,
    and caching the facts failed: ``modelgen docs`` on a fresh cache ended with a
    PicklingError traceback, exit 1. It now writes the docs (and the facts are cached)."""
    import os
    import subprocess
    import sys

    path = _composed(tmp_path, CLIPPED_LAW)
    env = {**os.environ, "MODELGEN_CACHE_DIR": str(tmp_path / "cache")}
    run = subprocess.run([sys.executable, "-m", "modelgen", "docs", str(path), "--out", str(tmp_path / "docs")],
                         capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "Traceback" not in run.stderr


def _clipped_law_max_real(v_belt, m=1.0, k1=17.5, k2=18.0, k=10.0, c1=0.7471, c2=0.5985, g=9.81):
    """Independent: mu(v) = max(0.2, min(0.5, 0.45 - 0.05 v)); the tangential force +mu F_n
    linearised adds F_n0 mu'(v) to the tangential damping (delta v_r = -delta x1')."""
    mu0 = max(0.2, min(0.5, 0.45 - 0.05 * v_belt))
    slope = -0.05 if 0.2 < 0.45 - 0.05 * v_belt < 0.5 else 0.0
    K = np.array([[k1 + k / 2, -k / 2 + mu0 * k2], [-k / 2, k2 + k / 2]])
    x = np.linalg.solve(K, [0.0, -m * g])
    F_n0 = -k2 * x[1]
    C = np.diag([c1 + F_n0 * slope, c2])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K / m, -C / m]])
    return np.linalg.eigvals(A).real.max()


def test_a_clipped_speed_law_gives_the_independent_eigenvalues(tmp_path):
    model = modelgen.load_model(_composed(tmp_path, CLIPPED_LAW))
    v = np.array([0.5, 1.0, 3.0, 7.0])
    expected = [_clipped_law_max_real(x) for x in v]
    for backend in BACKENDS:
        assert np.allclose(model.evaluator(backend).max_real({"v_belt": v}), expected, rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------------- the same brake in other units

MODELS = Path(modelgen.__file__).parent / "models"
G_MM_MS = dict(m=1000.0, k1=0.0175, k2=0.018, k=0.010, c1=0.7471, c2=0.5985, g=9.81e-3, v_belt=1.0)
T_MM_S = dict(m=1e-3, k1=0.0175, k2=0.018, k=0.010, c1=0.7471e-3, c2=0.5985e-3, g=9810.0, v_belt=1000.0)
#: Ostermeyer's parameters in those units: r = F_n v_r is the same number in g mm ms (N, m/s
#: read as g mm/ms^2, mm/ms) and 1000x in t mm s (mm/s); the rates are per ms in g mm ms
OSTERMEYER_UNITS = {"g_mm_ms": dict(alpha=0.1e-3, delta=0.5e-3),
                    "t_mm_s": dict(alpha=0.1e-3, beta=10.0e3, gamma=73.6, epsilon=0.01)}


@pytest.mark.slow
@pytest.mark.parametrize("law", ["coulomb", "ostermeyer"])
def test_the_same_brake_in_g_mm_ms_and_t_mm_s_gives_the_same_eigenvalues(tmp_path, law):
    """The Hoffmann brake written in g, mm, ms (eigenvalues in 1/ms: 1e-3 of those in 1/s) and
    in t, mm, s (the FE convention: M in t, K in N/mm; eigenvalues in 1/s) through the
    composed file's [defaults]: the same eigenvalues to 1e-13, so the same verdicts."""
    si = modelgen.load_model(f"hoffmann_{law}").evaluator("c").eigenvalues({})[0]
    for units, base, factor in (("g_mm_ms", G_MM_MS, 1e3), ("t_mm_s", T_MM_S, 1.0)):
        values = {**base, **(OSTERMEYER_UNITS[units] if law == "ostermeyer" else {})}
        path = tmp_path / f"{units}.toml"
        path.write_text(f'[model]\nname = "u_{units}_{law}"\nmechanics = "{MODELS / "hoffmann.toml"}"\n'
                        f'friction = "{MODELS / f"{law}.toml"}"\n\n[defaults]\n'
                        + "\n".join(f"{k} = {v!r}" for k, v in values.items()) + "\n")
        lam = modelgen.load_model(path).evaluator("c").eigenvalues({})[0] * factor
        assert np.max(np.abs(lam - si)) <= 1e-13 * np.max(np.abs(si)), units
        assert (lam.real.max() > 0) == (si.real.max() > 0)


# ---------------------------------------------------------------- the shipped FE model M0, damaged

def _m0_variant(tmp_path, change):
    import scipy.io

    from modelgen.fe import m0

    source = m0.locate()
    if source is None:
        pytest.skip("the M0 matrices are not on this machine")
    folder = tmp_path / "m0"
    folder.mkdir()
    for item in source.glob("*.mat"):
        (folder / item.name).symlink_to(item)
    K = scipy.io.loadmat(source / "BKLL00.mat")["BKLL"].tocsc()
    replaced = change(K)
    if replaced is not None:
        (folder / "BKLL00.mat").unlink()
        if not isinstance(replaced, str):
            scipy.io.savemat(folder / "BKLL00.mat", {"BKLL": replaced})
    return m0.write_model(folder, tmp_path / "model"), K


def _nan_entry(K):
    K = K.tolil()
    K[3, 3] = np.nan
    return K.tocsc()


def _asymmetric(K):
    K = K.tolil()
    K[0, 5] += 1e-3 * abs(K).max()
    return K.tocsc()


@pytest.mark.parametrize("change, expected", [
    (_asymmetric, "key 'symmetry': 'K1' is declared symmetric but max|A - A^T|/max|A| = 0.001 > tolerance 1e-12"),
    (lambda K: "missing", "key 'matrices.K1': matrix file"),
    (_nan_entry, "non-finite entries (first: NaN at row 4, column 4)"),
    (lambda K: K[:-1, :-1], "matrix 'K1' is 4668 x 4668 but 'M1' is 4669 x 4669"),
    (lambda K: (K + 1j * K).tocsc(), "has complex entries (the QEP matrices must be real)"),
], ids=["asymmetric", "missing", "nan", "shape", "complex"])
def test_m0_with_a_damaged_stiffness_matrix_is_refused_in_one_line(tmp_path, capsys, change, expected):
    path, _ = _m0_variant(tmp_path, change)
    assert main(["cea", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "m0_mechanics.toml" in err and expected in err, err


def test_m0_with_a_dense_or_zero_imaginary_stiffness_reads_the_same_matrix(tmp_path):
    """A dense K1 (savemat of the full array) and a complex K1 with zero imaginary part are
    read into the same float64 matrix as the sparse original, bit for bit."""
    import scipy.sparse as sps

    for change in (lambda K: K.toarray(), lambda K: K.astype(complex).tocsc()):
        folder = tmp_path / str(id(change))
        folder.mkdir()
        path, K = _m0_variant(folder, change)
        read = modelgen.load_model(path).system.matrices["K1"]
        assert (sps.csr_matrix(read) != sps.csr_matrix(K)).nnz == 0


@pytest.mark.slow
def test_fe_study_counts_an_undamped_brake_below_its_flutter_boundary_marginal_stable(tmp_path):
    """The Hoffmann brake as matrices (tests/data/fe_hoffmann) without damping: below the
    closed-form flutter boundary mu* = 0.2785 every eigenvalue is on the imaginary axis, marginal
    within its accuracy: the study's step enters such a set's max Re as -tolerance (counted
    stable, no mode grows) and counts it marginal, as the law-based evaluators do, while a set
    above mu* is unstable with the independent growth rate."""
    from modelgen.fe.study import FEStability, FEStudyOptions

    path = _fe_model(tmp_path, "coulomb", "c1 = 0.0\nc2 = 0.0")
    step = FEStability(modelgen.load_model(path), FEStudyOptions(solver="full"))
    mu = np.array([0.1, 0.25, 0.35])
    values = step.max_real({"mu": mu}, np.arange(3))
    assert (values[:2] < 0).all()
    assert values[2] == pytest.approx(_hoffmann_eigenvalues(0.35, c1=0.0, c2=0.0).real.max(), rel=1e-9)
    assert list(step.reasons({"mu": mu}, np.arange(3))) == ["", "", ""]
    assert step.report["verdicts"]["marginal"] == 2


@pytest.mark.parametrize("settings, kind", [([], "flutter"), (["--set", "k1=-40"], "divergence")])
def test_fe_divergence_and_flutter_are_both_unstable_with_the_independent_eigenvalue(tmp_path, capsys, settings,
                                                                                      kind):
    """A negative tangential stiffness (k1 = -40 N/m) gives a real eigenvalue +5.538 1/s with
    zero imaginary part (static divergence); the default set flutters (+0.01203 +- 4.773i).
    Both are unstable; the growth rate is numpy's of the hand-built matrices."""
    import json

    path = FE_DATA / "hoffmann_matrix_coulomb.toml"
    assert main(["cea", str(path), *settings, "--format", "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    k1 = -40.0 if settings else 17.5
    expected = _hoffmann_eigenvalues(0.4, k1=k1)
    top = max(out["eigenvalues"], key=lambda e: e["re"])
    assert top["re"] == pytest.approx(expected.real.max(), rel=1e-10)
    assert top["verdict"] == kind and out["verdict"] == kind
    assert (top["im"] == 0.0) == (kind == "divergence")


def test_the_admissibility_checks_steady_coefficient_is_a_root_not_an_asymptote(tmp_path):
    """``identify.admissible.steady_coefficients`` (the fit-time [0, 2] check's steady state,
    its own batched Newton) accepted a small rate as a steady state: for the Gaussian law at
    mu0 = 1.5, kk = 30 it returned mu = 0.699, a point 0.8 from the root where the rate is
    only small. It now gives NaN there (not a steady state), and the root where there is one
    (independent: mu = mu0 + 0.02 ln(F_n/F_ref))."""
    from modelgen.identify.admissible import steady_coefficients

    model = modelgen.load_model(_composed(tmp_path, GAUSS_LAW))
    F_n = np.array([5.0, 10.0, 20.0])
    assert np.isnan(steady_coefficients(model.law, {"mu0": 1.5, "kk": 30.0}, {"F_n": F_n})).all()
    for mu0 in (0.3, 1.5):
        values = steady_coefficients(model.law, {"mu0": mu0, "kk": 0.1}, {"F_n": F_n})
        assert np.allclose(values, mu0 + 0.02 * np.log(F_n / 5.0), rtol=0, atol=1e-9)


@pytest.mark.slow
def test_m0_in_t_mm_s_gives_the_same_eigenvalues(tmp_path, capsys):
    """All eight M0 matrices scaled by 1e-3 (M in t, D in N s/mm, K in N/mm from kg, N s/m,
    N/m): the pencil is scaled as a whole, so the same 18 eigenvalues (1/s, rad/s) to 1e-10
    and the same verdict (measured: 4e-12)."""
    import json

    import scipy.io

    from modelgen.fe import m0

    source = m0.locate()
    if source is None:
        pytest.skip("the M0 matrices are not on this machine")
    results = []
    for name, factor in (("kg", 1.0), ("t", 1e-3)):
        folder = tmp_path / name
        folder.mkdir()
        for item in source.glob("*.mat"):
            data = scipy.io.loadmat(item)
            var = next(k for k in data if not k.startswith("__"))
            scipy.io.savemat(folder / item.name, {var: data[var] * factor})
        assert main(["cea", str(m0.write_model(folder, folder / "model")), "--format", "json"]) == 0
        results.append(json.loads(capsys.readouterr().out))
    a, b = (np.array(sorted((complex(e["re"], e["im"]) for e in r["eigenvalues"]), key=lambda z: (z.real, z.imag)))
            for r in results)
    assert a.size == b.size >= 10
    assert np.max(np.abs(a - b) / np.abs(a)) < 1e-10
    assert results[0]["verdict"] == results[1]["verdict"]


def test_a_stiff_undamped_brake_below_its_flutter_boundary_is_marginal_too(tmp_path):
    """The same brake with stiffnesses 1e15 times larger (1.75e16 N/m): the eigenvalues (1.3e8
    rad/s) and their round-off (max Re ~ 1e-8..1e-7 1/s) are larger too, above the former
    fixed screen of 1e-8 1/s; the marginal bound and its screen scale with ||A||, so the sets
    are still marginal (counted stable), and mu* is unchanged (a ratio)."""
    path = tmp_path / "stiff.toml"
    path.write_text(f'[model]\nname = "stiff_coulomb"\nmechanics = "{MODELS / "hoffmann.toml"}"\n'
                    f'friction = "{MODELS / "coulomb.toml"}"\n\n[defaults]\n'
                    "k1 = 1.75e16\nk2 = 1.8e16\nk = 1.0e16\nc1 = 0.0\nc2 = 0.0\n")
    ev = modelgen.load_model(path).evaluator("c")
    mus = np.linspace(0.0, 0.27, 28)
    raw = ev.max_real({"mu": mus}, neutral=False)
    assert np.abs(raw).max() > 1e-8
    assert (ev.max_real({"mu": mus}) < 0).all()
    assert all(r.startswith("marginal") for r in ev.neutral({"mu": mus}, raw))
    above = ev.max_real({"mu": np.array([0.3])})[0]
    assert above == pytest.approx(_hoffmann_eigenvalues(0.3, k1=1.75e16, k2=1.8e16, k=1e16, c1=0.0, c2=0.0)
                                  .real.max(), rel=1e-8)


def test_a_study_counts_marginal_applications_stable_and_says_so(tmp_path):
    """The study's stability step of a law-based model: applications whose nominal set is
    marginal (the undamped brake below mu*) are counted stable, and the step's summary names
    them (results.MODEL.marginal: the console and the report print its sentence); P(stable) is
    then the share below the closed-form flutter boundary. Before, such sets were NaN: the
    study called 323 of the default procedure's 461 applications failed and the Coulomb law
    inadequate for its own data."""
    from modelgen.uq.study import _EvaluatorStep

    model = modelgen.load_model("hoffmann_coulomb")
    step = _EvaluatorStep(model.evaluator("c"), "c")
    k1, k2, k = 17.5, 18.0, 10.0
    mu_star = ((k1 - k2) ** 2 + k ** 2) / (2 * k * k2)
    mus = np.linspace(0.1, 0.5, 41)
    n = mus.size
    values = step.max_real({"c1": np.zeros(n), "c2": np.zeros(n), "mu": mus}, np.arange(100, 100 + n))
    below = mus < mu_star
    assert ((values < 0) == below).all()
    summary = step.marginal_summary()
    assert summary["applications"] == int(below.sum()) == 18
    assert summary["ids"] == list(range(100, 100 + int(below.sum())))
    assert summary["sentence"].startswith("18 applications counted stable are only marginally stable")
    damped = _EvaluatorStep(model.evaluator("c"), "c")
    damped.max_real({"mu": mus}, np.arange(n))
    assert damped.marginal_summary() is None


def test_a_marginal_application_the_study_then_leaves_out_is_not_counted_marginal(tmp_path):
    """The undamped brake with k = 100 N/m has its flutter boundary at mu* = 2.778 (closed
    form), so a fitted coefficient of 2.5 is marginal, and the study then marks it
    inadmissible (its steady coefficient is outside [0, 2]): it is not counted stable, and
    results.MODEL.marginal counted it among the 'applications counted stable' all the same."""
    from modelgen.uq.study import StudyOptions, _analyse, _EvaluatorStep
    from modelgen.uq.tasks import AppRecord, law_of

    (tmp_path / "userlaw.toml").write_text(
        '[law]\nname = "userlaw"\ninputs = []\ncoefficient = "mu*q"\n\n[parameters]\n'
        'mu = { default = 0.4, unit = "-", description = "level" }\n'
        'q = { default = 1.0, unit = "-", description = "factor" }\n\n[measured]\nmu = "mu*q"\n')
    path = tmp_path / "m.toml"
    path.write_text(f'[model]\nname = "weak_userlaw"\nmechanics = "{MODELS / "hoffmann.toml"}"\n'
                    'friction = "userlaw.toml"\n\n[defaults]\nk = 100.0\nc1 = 0.0\nc2 = 0.0\n')
    k1, k2, k = 17.5, 18.0, 100.0
    assert ((k1 - k2) ** 2 + k ** 2) / (2 * k * k2) == pytest.approx(2.778, abs=1e-3)
    model = modelgen.load_model(path)
    step = _EvaluatorStep(model.evaluator("c"), "c", law_of(model))
    records = [AppRecord("weak_userlaw", i, "ok", "", params={"mu": mu, "q": 1.0})
               for i, mu in enumerate([0.5, 1.5, 2.5, 2.9])]
    study = _analyse(model, records, StudyOptions(), None, step)
    assert [r.status for r in records] == ["ok", "ok", "inadmissible", "inadmissible"]
    assert (study.nominal[:2] < 0).all() and np.isnan(study.nominal[2:]).all()
    summary = step.marginal_summary(records)
    assert summary["ids"] == [0, 1] and summary["applications"] == 2
    assert summary["sentence"].startswith("2 applications counted stable are only marginally stable")
    assert step.marginal_entry(records) == {"marginal": summary}
    assert step.marginal_entry([r for r in records if r.application >= 2]) == {}
