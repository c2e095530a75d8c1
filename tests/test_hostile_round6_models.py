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
    damped sets on both sides of mu_c (200 for the reference evaluator)."""
    mus = np.concatenate([np.linspace(0.0, 0.999 * MU_STAR, 40), [1.01 * MU_STAR, 0.4]])
    undamped = {"c1": np.zeros(mus.size), "c2": np.zeros(mus.size), "mu": mus}
    model = modelgen.load_model("hoffmann_coulomb")
    for backend in BACKENDS:
        damped = {"mu": np.random.default_rng(6).uniform(0.0, 1.0, 200 if backend == "reference" else 2000)}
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


# ---------------------------------------------------------------- masses in every set

ONE_DOF = """
[mechanics]
name = "one_dof"
title = "one mass on a belt"

[parameters]
m = { default = 1.0, unit = "kg", description = "mass" }
kx = { default = 20.0, unit = "N/m", description = "spring" }
c = { default = 0.1, unit = "N s/m", description = "damper" }
N = { default = 10.0, unit = "N", description = "normal load" }
v_belt = { default = 0.1, unit = "m/s", description = "belt speed" }

[coordinates.x1]
unit = "m"
description = "tangential"
mass = "m"
force = "-(c*dot(x1) + kx*x1) - F_r"

[contact]
F_n = { expression = "N", unit = "N", description = "normal force" }
v_r = { expression = "v_belt - dot(x1)", unit = "m/s", description = "sliding speed" }

[operating_point]
description = "steady sliding"
quantities = ["F_n", "v_r"]

[friction]
coefficient = "mu"

[algebraic.F_r]
unit = "N"
description = "friction force, F_r = -mu F_n: the belt drags the mass along"
residual = "F_r + mu*F_n"

[[validity]]
condition = "v_r > 0"
reason = "not sliding"
"""


def _one_dof(folder) -> Path:
    (folder / "one_dof.toml").write_text(ONE_DOF)
    path = folder / "one.toml"
    path.write_text(f'[model]\nname = "one_dof_stribeck"\nmechanics = "one_dof.toml"\n'
                    f'friction = "{MODELS / "stribeck.toml"}"\n')
    return path


def _stribeck_slope(v, mu_s=0.5, mu_k=0.38, v_s=0.5):
    return -(mu_s - mu_k) / v_s * np.exp(-v / v_s)


def test_a_one_dof_stribeck_oscillator_has_the_negative_damping_of_its_falling_characteristic(tmp_path):
    """One mass on a belt, m x'' + c x' + kx x = mu(v_belt - x') N: linearised,
    m s^2 + (c + N mu'(v)) s + kx = 0 with mu' = -(mu_s - mu_k)/v_s exp(-v/v_s) < 0 (negative
    damping). Roots by numpy at four speeds: unstable (Re +1.036 at 0.05 m/s) until N |mu'|
    falls below c (Re -0.028 at 2 m/s); the static x1 = mu(v) N / kx."""
    ev_all = {b: modelgen.load_model(_one_dof(tmp_path)).evaluator(b) for b in BACKENDS}
    v = np.array([0.05, 0.1, 0.5, 2.0])
    expected = np.array([np.roots([1.0, 0.1 + 10.0 * _stribeck_slope(x), 20.0]).real.max() for x in v])
    assert expected[0] == pytest.approx(1.0358049, abs=1e-7) and expected[-1] < 0
    for backend, ev in ev_all.items():
        assert np.allclose(ev.max_real({"v_belt": v}), expected, rtol=1e-10, atol=1e-13), backend
        mu = 0.38 + 0.12 * np.exp(-v / 0.5)
        assert np.allclose(ev.equilibrium({"v_belt": v})["x1"], mu * 10.0 / 20.0, rtol=1e-12)


def test_a_set_whose_mass_is_not_positive_is_invalid_with_the_reason_not_a_verdict(tmp_path):
    """The load-time check sees the defaults only: a set with m = -1 was 'valid' with max Re
    +3.64 (counted as squeal) and m = 0 'valid' with max Re NaN and no reason. Now every
    evaluator calls both invalid with the reason; m = 1e-12 is a valid, very light mass whose
    independent root is 1.865e12 1/s (m s^2 + (c + N mu') s + kx = 0)."""
    p = {"m": np.array([1.0, 0.0, -1.0, 1e-12])}
    tiny = np.roots([1e-12, 0.1 + 10.0 * _stribeck_slope(0.1), 20.0]).real.max()
    for backend in BACKENDS:
        ev = modelgen.load_model(_one_dof(tmp_path)).evaluator(backend)
        valid, reason = ev.validity(p)
        assert valid.tolist() == [True, False, False, True], backend
        assert reason[1] == reason[2] == "mass of coordinate x1 is not positive"
        values = ev.max_real(p)
        assert np.isnan(values[1:3]).all() and values[3] == pytest.approx(tiny, rel=1e-8)
        assert not ev.is_stable(p)[1:].any()


def test_a_free_body_or_a_spring_less_sliding_mass_is_refused_at_load_naming_the_coordinate(tmp_path, capsys):
    """A free body whose position the model depends on (no stiffness, no load, but the normal
    force reads its position: the steady state is not determined; a free body the model does
    not depend on is a rigid-body coordinate, tests/test_hostile_round7_models.py)
    and a sliding mass without a spring (the friction force accelerates it: no steady state)
    are refused at load in one line naming the coordinate's force; a zero mass names the mass,
    and a force divided by a parameter whose default is 0 names the force."""
    cases = {
        "free": ONE_DOF.replace("[contact]", '[coordinates.x3]\nunit = "m"\ndescription = "free body"\n'
                                'mass = "m"\nforce = "-c*dot(x3)"\n\n[contact]').replace(
            'expression = "N", unit = "N"', 'expression = "N*(1 + x3)", unit = "N"'),
        "springless": ONE_DOF.replace("kx = { default = 20.0", "kx = { default = 0.0"),
        "massless": ONE_DOF.replace('mass = "m"', 'mass = "0"'),
        "divides by a zero default": ONE_DOF.replace("- F_r\"", "- F_r/q\"").replace(
            "v_belt = { default", 'q = { default = 0.0, unit = "-", description = "divisor" }\nv_belt = { default'),
    }
    shown = {"free": ("coordinates.x3.force", "not determined"), "springless": ("coordinates.x1.force", "not finite"),
             "massless": ("coordinates.x1.mass", "must be positive"),
             "divides by a zero default": ("coordinates.x1.force", "not finite")}
    for name, text in cases.items():
        folder = tmp_path / name.replace(" ", "_")
        folder.mkdir()
        (folder / "one_dof.toml").write_text(text)
        path = folder / "one.toml"
        path.write_text(f'[model]\nname = "one_dof_stribeck"\nmechanics = "one_dof.toml"\n'
                        f'friction = "{MODELS / "stribeck.toml"}"\n')
        assert main(["docs", str(path), "--out", str(folder / "d")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "one_dof.toml" in err, err
        assert all(s in err for s in shown[name]), err


# ---------------------------------------------------------------- laws with falling slopes, hand-linearised

def _hoffmann_rhs(y, v_belt, law, c1=0.7471, c2=0.5985, m=1.0, g=9.81):
    """Independent nonlinear Hoffmann model with a law ``law(states, F_n, v_r) -> (mu, rates)``."""
    x1, x2, v1, v2 = y[:4]
    F_n, v_r = -K2 * x2, v_belt - v1
    mu, rates = law(y[4:], F_n, v_r)
    a1 = (-(c1 * v1 + (K1 + K / 2) * x1 - K / 2 * x2) + mu * F_n) / m
    a2 = (-(c2 * v2 - K / 2 * x1 + (K2 + K / 2) * x2) - m * g) / m
    return np.concatenate([[v1, v2, a1, a2], rates])


def _hoffmann_steady(v_belt, law, states0):
    from scipy.optimize import fsolve

    y = fsolve(lambda y: _hoffmann_rhs(y, v_belt, law), np.concatenate([[0.04, -0.42, 0.0, 0.0], states0]),
               xtol=1e-12)
    assert np.max(np.abs(_hoffmann_rhs(y, v_belt, law))) < 1e-10
    return y


@pytest.mark.parametrize("v", [0.02, 0.1, 0.5, 1.0, 3.0])
def test_stribeck_hoffmann_against_hand_linearised_matrices(v):
    """mu(v_r) = mu_k + (mu_s - mu_k) exp(-v_r/v_s): at steady sliding v_r = v_belt, and the
    hand-linearised MDK has D11 = c1 + F_n0 mu'(v) (mu' < 0: negative damping) and
    K12 = -k/2 + mu0 k2. Independent max Re: +0.6935 (0.02 m/s), +0.5787, +0.2289, +0.0666,
    -0.0160 (3 m/s): the falling slope destabilises at low speed."""
    def law(states, F_n, v_r):
        return 0.38 + 0.12 * np.exp(-v_r / 0.5), np.zeros(0)

    y = _hoffmann_steady(v, law, [])
    F_n0, mu0 = -K2 * y[1], law([], 0.0, v)[0]
    Mm = np.eye(2)
    Dm = np.array([[0.7471 + F_n0 * _stribeck_slope(v), 0.0], [0.0, 0.5985]])
    Km = np.array([[K1 + K / 2, -K / 2 + mu0 * K2], [-K / 2, K2 + K / 2]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(Mm, Km), -np.linalg.solve(Mm, Dm)]])
    expected = np.linalg.eigvals(A)
    for backend in BACKENDS:
        ev = modelgen.load_model("hoffmann_stribeck").evaluator(backend)
        lam = ev.eigenvalues({"v_belt": np.array([v])})[0]
        assert np.allclose(np.sort_complex(lam), np.sort_complex(expected), rtol=1e-10, atol=1e-12), backend
        assert ev.equilibrium({"v_belt": np.array([v])})["x2"][0] == pytest.approx(y[1], rel=1e-10)


def _rate_state(D_c, mu_0=0.4, a=0.012, b=0.018, v_0=1.0):
    def law(states, F_n, v_r):
        theta = states[0]
        return (mu_0 + a * np.log(v_r / v_0) + b * np.log(v_0 * theta / D_c), np.array([1.0 - v_r * theta / D_c]))
    return law


@pytest.mark.parametrize("v, D_c", [(0.3, 0.5), (3.0, 0.5), (1.0, 1e-2)])
def test_rate_and_state_linearisation_against_the_flow_map_of_an_own_integration(v, D_c):
    """The ageing law's MAD system against a finite-difference Jacobian of the flow map of an
    own integration of the nonlinear model (scipy DOP853, rtol 1e-12, over T = 1 s, central
    differences): the eigenvalues of Phi(T) are exp(lambda T), so max Re = ln|eig|max / T.
    Independent values: -0.03696 (0.3 m/s), +0.001932 (3 m/s: b > a, velocity weakening),
    +0.02229 (D_c = 0.01 m)."""
    from scipy.integrate import solve_ivp

    law = _rate_state(D_c)
    y0 = _hoffmann_steady(v, law, [D_c / v])
    T, n = 1.0, y0.size
    scale = np.maximum(np.abs(y0), 1e-2)
    Phi = np.empty((n, n))
    for i in range(n):
        ends = []
        for sign in (1.0, -1.0):
            start = y0.copy()
            start[i] += sign * 1e-6 * scale[i]
            sol = solve_ivp(lambda t, y: _hoffmann_rhs(y, v, law), (0.0, T), start, method="DOP853",
                            rtol=1e-12, atol=1e-15)
            ends.append(sol.y[:, -1])
        Phi[:, i] = (ends[0] - ends[1]) / (2e-6 * scale[i])
    independent = np.log(np.abs(np.linalg.eigvals(Phi))).max() / T
    tool = modelgen.load_model("hoffmann_ratestate").evaluator("c").max_real(
        {"v_belt": np.array([v]), "D_c": np.array([D_c])})[0]
    assert tool == pytest.approx(independent, abs=2e-7)


# ------------------------------------------------ published numbers (Ostermeyer et al. 2019, section 2.2)

def _coulomb_state_matrix(mu, c1=0.7471, c2=0.5985, m=1.0):
    Kmat = np.array([[K1 + K / 2, -K / 2 + mu * K2], [-K / 2, K2 + K / 2]])
    return np.block([[np.zeros((2, 2)), np.eye(2)], [-Kmat / m, -np.diag([c1, c2]) / m]])


def test_hoffmann_eigenvalue_loci_and_the_frequency_where_the_modes_merge():
    """Section 2.2's parameters (m = 1 kg, k1 = 17.5, k2 = 18, k = 10 N/m, c1 = 0.7471,
    c2 = 0.5985 N s/m): the paper's eq. (4) with Coulomb friction. Independent loci over
    mu in [0, 1] (numpy on eq. (4) built by hand, with K12 = -k/2 + mu k2 after eliminating
    F_r) match the tool's eigenvalues to 1e-10; undamped, the two modes merge at
    mu* = 100.25/360 = 0.278472 at omega^2 = (K11 + K22)/2 = 22.75, f = 0.759121 Hz, and the
    tool's frequencies just below and above mu* are that frequency; damped, the boundary is mu_c = 0.391628
    (round 5)."""
    ev = modelgen.load_model("hoffmann_coulomb").evaluator("c")
    mus = np.linspace(0.0, 1.0, 101)
    lam = ev.eigenvalues({"mu": mus})
    for i, mu in enumerate(mus):
        expected = np.linalg.eigvals(_coulomb_state_matrix(mu))
        assert np.allclose(np.sort_complex(lam[i]), np.sort_complex(expected), rtol=1e-10, atol=1e-12)
    f_merge = np.sqrt(22.75) / (2 * np.pi)
    assert MU_STAR == pytest.approx(100.25 / 360, rel=1e-15) and f_merge == pytest.approx(0.759121, abs=1e-6)
    undamped = {"c1": np.zeros(2), "c2": np.zeros(2), "mu": np.array([MU_STAR - 1e-9, MU_STAR + 1e-9])}
    f, zeta = ev.modes(undamped)
    assert np.allclose(f, f_merge, rtol=1e-3)               # both pairs within sqrt(1e-9) of the merge
    below = ev.modes({"c1": np.zeros(1), "c2": np.zeros(1), "mu": np.array([0.0])})[0][0]
    expected = np.sqrt(np.linalg.eigvalsh(np.array([[22.5, -5.0], [-5.0, 23.0]]))) / (2 * np.pi)
    assert np.allclose(np.unique(np.round(below, 12)), np.sort(expected), rtol=1e-10)


def test_ostermeyer_steady_state_against_the_closed_form_of_the_papers_statics():
    """Eq. (11)-(17) of the paper give the steady state in closed form as the root of a
    quadratic in z0 = x2_0. As printed they give z0 = -1.1016 at the project's Ostermeyer
    defaults, which does not satisfy eq. (4)'s tangential balance (K11 x0 + K12 z0 + F_r =
    -75.1, not 0); the quadratic derived here from the same statics (eq. (4) rows 1-3, eq. (3)
    at rest) has A = -((K12 - K11 K22/K12) beta + k2 gamma T0 + K11/K12 m g k2 v)/den and
    B = K11/K12 m g beta/den (the print has K22 in B and two signs flipped), and its root
    z0 = -0.417653 is the tool's x2 to 1e-12, with mu0 = 0.399884 and T_p0 = 95.177 (eq. (13), (14))."""
    m, g, v = 1.0, 9.81, 1.0
    K11, K22, K12 = K1 + K / 2, K2 + K / 2, -K / 2
    beta, gamma, eps, T0 = 10.0, 0.0736, 10.0, 20.0
    den = v * K2 * (K2 * gamma * eps + (K12 - K11 * K22 / K12))
    A = -((K12 - K11 * K22 / K12) * beta + K2 * gamma * T0 + K11 / K12 * m * g * K2 * v) / den
    B = K11 / K12 * m * g * beta / den
    roots = -A / 2 + np.array([-1.0, 1.0]) * np.sqrt((A / 2) ** 2 - B)
    z0 = roots[roots < 0][0]                                       # in contact: F_n = -k2 z0 > 0
    r = -K2 * z0 * v
    Tp0 = T0 + eps * abs(r)
    mu0 = gamma * Tp0 / (beta + abs(r))
    x0 = -z0 * K22 / K12 - m * g / K12                             # eq. (12)
    assert K11 * x0 + K12 * z0 + mu0 * K2 * z0 == pytest.approx(0.0, abs=1e-12)
    for backend in BACKENDS:
        eq = modelgen.load_model("hoffmann_ostermeyer").evaluator(backend).equilibrium({})
        assert eq["x2"][0] == pytest.approx(z0, rel=1e-12) and eq["x1"][0] == pytest.approx(x0, rel=1e-12)
        assert eq["mu"][0] == pytest.approx(mu0, rel=1e-12) and eq["T_p"][0] == pytest.approx(Tp0, rel=1e-12)


def test_three_dof_model_against_hand_built_matrices():
    """hoffmann3 with Coulomb friction: M = diag(m, m, m3), D = diag(c1, c2, c3),
    K = [[K11, K12 + mu k2, 0], [K12, K22 + kp, -kp], [0, -kp, k3 + kp]] (F_r = mu k2 x2
    eliminated), statics K x = (0, 0, -F_pre); eigenvalues at 21 coefficients match numpy."""
    m, m3, kp, k3, c1, c2, c3, F_pre = 1.0, 0.2, 60.0, 2.0, 0.7471, 0.5985, 0.1, 9.81
    ev = modelgen.load_model("hoffmann3_coulomb").evaluator("c")
    mus = np.linspace(0.0, 1.0, 21)
    lam, eq = ev.eigenvalues({"mu": mus}), ev.equilibrium({"mu": mus})
    for i, mu in enumerate(mus):
        Kmat = np.array([[K1 + K / 2, -K / 2 + mu * K2, 0.0], [-K / 2, K2 + K / 2 + kp, -kp], [0.0, -kp, k3 + kp]])
        Minv = np.diag([1 / m, 1 / m, 1 / m3])
        A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ Kmat, -Minv @ np.diag([c1, c2, c3])]])
        assert np.allclose(np.sort_complex(lam[i]), np.sort_complex(np.linalg.eigvals(A)), rtol=1e-10, atol=1e-12)
        x = np.linalg.solve(Kmat, [0.0, 0.0, -F_pre])
        assert np.allclose([eq["x1"][i], eq["x2"][i], eq["x3"][i]], x, rtol=1e-12)


# ---------------------------------------------------------------- FE matrices at the edges

FE_DATA = Path(__file__).parent / "data" / "fe_hoffmann"


def _fe_variant(folder, edit) -> Path:
    import shutil

    for item in FE_DATA.iterdir():
        if item.is_file():
            shutil.copy(item, folder / item.name)
    mech = folder / "hoffmann_matrices.toml"
    mech.write_text(edit(mech.read_text()))
    path = folder / "hoffmann_matrix_coulomb.toml"
    path.write_text(path.read_text().replace("../../../modelgen/models/coulomb.toml", str(MODELS / "coulomb.toml")))
    return path


def _fe_max_real(mu, M, D, Kmat):
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, Kmat), -np.linalg.solve(M, D)]])
    return np.linalg.eigvals(A)


KK = np.array([[0.5, -0.5], [-0.5, 0.5]])
E11, E22, E12 = np.diag([1.0, 0.0]), np.diag([0.0, 1.0]), np.array([[0.0, 1.0], [0.0, 0.0]])


def test_fe_rigid_body_mode_is_marginal_counted_stable_by_the_evaluator_as_by_the_study(tmp_path):
    """No tangential stiffness (K = k2 E22 + mu k2 E12, F_n = m g): x1 is a rigid-body
    coordinate, lambda = 0 exactly. The sparse evaluator's max_real returned 0.0 and is_stable
    False ('not stable') while the FE study counts such a mode marginal (-tolerance); now
    max_real applies the study's rule (decisive_max_real) and is_stable agrees. Independent
    (numpy): eigenvalues {0, -c1, -c2/2 +- i sqrt(k2 - c2^2/4)}; with c1 = -0.1 the rigid
    coordinate's second root +0.1 is unstable."""
    path = _fe_variant(tmp_path, lambda s: s.replace('K = "k1*E11 + k2*E22 + k*Kk + mu*k2*E12"',
                                                     'K = "k2*E22 + mu*k2*E12"')
                       .replace('value = "k2*m*g/(K22 - K21*(K12 + mu*k2)/K11)"', 'value = "m*g"'))
    ev = modelgen.load_model(path).evaluator()
    p = {"mu": np.array([0.2, 0.4, 0.2]), "c1": np.array([0.7471, 0.0, -0.1])}
    for i in range(3):
        lam = _fe_max_real(0, np.eye(2), np.diag([p["c1"][i], 0.5985]), 18.0 * E22 + p["mu"][i] * 18.0 * E12)
        assert np.allclose(np.sort_complex(ev.eigenvalues({k: v[i:i + 1] for k, v in p.items()})[0]),
                           np.sort_complex(lam), atol=1e-12)
    assert ev.max_real(p, neutral=False).tolist()[:2] == [0.0, 0.0]
    assert ev.is_stable(p).tolist() == [True, True, False]
    assert ev.max_real(p)[2] == pytest.approx(0.1, rel=1e-12)


def test_fe_asymmetric_damping_gives_the_independent_eigenvalues(tmp_path):
    """A damping matrix that is not symmetric (D + 0.3 E12) is taken as written (not
    symmetrised): the eigenvalues match numpy on the hand-built matrices at three mu."""
    ev = modelgen.load_model(_fe_variant(tmp_path, lambda s: s.replace('D = "c1*E11 + c2*E22"',
                                                                       'D = "c1*E11 + c2*E22 + 0.3*E12"'))).evaluator()
    for mu in (0.2, 0.4, 0.6):
        expected = _fe_max_real(mu, np.eye(2), np.diag([0.7471, 0.5985]) + 0.3 * E12,
                                17.5 * E11 + 18.0 * E22 + 10.0 * KK + mu * 18.0 * E12)
        lam = ev.eigenvalues({"mu": np.array([mu])})[0]
        assert np.allclose(np.sort_complex(lam), np.sort_complex(expected), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("composed", ["hoffmann_matrix_coulomb.toml", "hoffmann_matrix_ostermeyer.toml"])
def test_fe_friction_stiffness_with_the_opposite_sign_is_refused_naming_the_assembly(tmp_path, capsys, composed):
    """The friction force f = mu*F_n*t1 with dF_n = -k2 e2.x gives the circulatory stiffness
    K = ... - mu dg/dx = ... + mu*k2*E12. Written with the opposite sign (- mu*k2*E12) the
    file was read as written and the brake never fluttered (numpy on those matrices: max Re
    -0.3348, -0.3351, -0.3353 at mu = 0.2, 0.4, 0.6, against -0.3325, +0.0120, +0.2261 with the
    right sign): now refused at load, one line naming the file and assembly.K, exit 2."""
    flipped = [_fe_max_real(mu, np.eye(2), np.diag([0.7471, 0.5985]),
                            17.5 * E11 + 18.0 * E22 + 10.0 * KK - mu * 18.0 * E12).real.max() for mu in (0.2, 0.4, 0.6)]
    assert max(flipped) < -0.33
    path = _fe_variant(tmp_path, lambda s: s.replace("+ mu*k2*E12", "- mu*k2*E12"))
    target = tmp_path / composed
    target.write_text(target.read_text().replace("../../../modelgen/models/", str(MODELS) + "/"))
    assert main(["cea", str(target)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "hoffmann_matrices.toml" in err and "'assembly.K'" in err and "sign is flipped" in err
    assert path.exists()


@pytest.mark.parametrize("s", [1.3e-3 * 2 * np.pi / 4.77, 1e6 * 2 * np.pi / 4.77])
def test_fe_model_in_time_units_that_make_1e_3_or_1e6_hz(tmp_path, s):
    """Stiffnesses times s^2 and dampers times s scale every eigenvalue by s (a change of the
    time unit): frequencies of 1e-3 Hz and 1e6 Hz. The tool's eigenvalues (region scaled with
    them) are s times the unscaled numpy eigenvalues to 1e-10 relative."""
    path = _fe_variant(tmp_path, lambda t: t)
    defaults = "".join(f"{name} = {value * s ** 2!r}\n" for name, value in (("k1", 17.5), ("k2", 18.0), ("k", 10.0)))
    defaults += "".join(f"{name} = {value * s!r}\n" for name, value in (("c1", 0.7471), ("c2", 0.5985)))
    path.write_text(path.read_text() + "\n[defaults]\n" + defaults)
    ev = modelgen.load_model(path).evaluator()
    for mu in (0.2, 0.4):
        expected = s * _fe_max_real(mu, np.eye(2), np.diag([0.7471, 0.5985]),
                                    17.5 * E11 + 18.0 * E22 + 10.0 * KK + mu * 18.0 * E12)
        lam = ev.eigenvalues({"mu": np.array([mu])}, region=(-1000 * s, 1000 * s, -1000 * s, 1000 * s))[0]
        assert np.allclose(np.sort_complex(lam), np.sort_complex(expected), rtol=1e-10, atol=1e-13 * s)
        f = np.abs(expected.imag).max() / (2 * np.pi)
        assert 0.5e-3 < f < 2e-3 or 0.5e6 < f < 2e6


def _ostermeyer(alpha=0.1, beta=10.0, gamma=0.0736, delta=0.5, epsilon=10.0, T0=20.0):
    def law(states, F_n, v_r):
        mu, T = states
        r = abs(F_n * v_r)
        return mu, np.array([-alpha * ((beta + r) * mu - gamma * T), -delta * (T - T0 - epsilon * r)])
    return law


def _fd_eigenvalues(v, law, states0):
    """Eigenvalues of a central-difference Jacobian of the independent nonlinear model."""
    y0 = _hoffmann_steady(v, law, states0)
    n = y0.size
    J = np.empty((n, n))
    for i in range(n):
        h = 1e-6 * max(abs(y0[i]), 1e-3)
        e = np.zeros(n)
        e[i] = h
        J[:, i] = (_hoffmann_rhs(y0 + e, v, law) - _hoffmann_rhs(y0 - e, v, law)) / (2 * h)
    return np.linalg.eigvals(J)


@pytest.mark.parametrize("model, params, law, states0", [
    ("hoffmann_ratestate", {"D_c": 1e-6}, _rate_state(1e-6), [1e-6]),      # state time constant 1e-6 s
    ("hoffmann_ratestate", {"D_c": 1e6}, _rate_state(1e6), [1e6]),         # ... 1e6 s
    ("hoffmann_ostermeyer", {"delta": 1e6}, _ostermeyer(delta=1e6), [0.4, 95.0]),
    ("hoffmann_ostermeyer", {"delta": 1e-6}, _ostermeyer(delta=1e-6), [0.4, 95.0]),
    ("hoffmann_ostermeyer", {"alpha": 1e4}, _ostermeyer(alpha=1e4), [0.4, 95.0]),
])
def test_stiff_laws_give_the_eigenvalues_of_an_independent_jacobian(model, params, law, states0):
    """Laws whose state relaxes in 1e-6 s or 1e6 s (rate-and-state D_c/v, Ostermeyer 1/delta,
    1/(alpha (beta + r))): every eigenvalue, from -1e6 to -1e-6 1/s, matches a finite-
    difference Jacobian of the independent nonlinear model to 1e-6 of its magnitude (plus
    1e-7 1/s), and max Re to 1e-5 relative or 1e-7 1/s (the differences' own accuracy: at
    alpha = 1e4 the fast state's -1.7e5 1/s leaves 2e-7 in the slow modes; rate-and-state at
    D_c = 1e6: the slow state's -v/D_c = -1e-6 is the largest)."""
    expected = np.sort_complex(_fd_eigenvalues(1.0, law, states0))
    ev = modelgen.load_model(model).evaluator("c")
    lam = np.sort_complex(ev.eigenvalues({k: np.array([v]) for k, v in params.items()})[0])
    assert np.all(np.abs(lam - expected) <= 1e-6 * np.abs(expected) + 1e-7)
    assert ev.max_real({k: np.array([v]) for k, v in params.items()})[0] == pytest.approx(
        expected.real.max(), rel=1e-5, abs=1e-7)


def _five_dof_text() -> str:
    text = (MODELS / "hoffmann.toml").read_text().replace('name = "hoffmann"', 'name = "hoffmann5"')
    text = text.replace('force = "-(c1*dot(x1) + K11*x1 + K12*x2) - F_r"',
                        'force = "-(c1*dot(x1) + K11*x1 + K12*x2) - ka*(x1 - x3) - F_r"')
    text = text.replace("[definitions]", 'ma = { default = 0.3, unit = "kg", description = "chain mass" }\n'
                        'ka = { default = 7.0, unit = "N/m", description = "chain spring" }\n'
                        'kg = { default = 3.0, unit = "N/m", description = "chain ground spring" }\n'
                        'ca = { default = 0.05, unit = "N s/m", description = "chain damper" }\n\n[definitions]')
    chain = {"x3": "- ka*(x3 - x1) - ka*(x3 - x4)", "x4": "- ka*(x4 - x3) - ka*(x4 - x5)", "x5": "- ka*(x5 - x4)"}
    blocks = "".join(f'[coordinates.{name}]\nunit = "m"\ndescription = "chain mass {name}"\nmass = "ma"\n'
                     f'force = "-(ca*dot({name}) + kg*{name}) {springs}"\n\n' for name, springs in chain.items())
    return text.replace("[contact]", blocks + "[contact]")


@pytest.mark.slow
def test_a_five_dof_mechanics_against_hand_built_matrices(tmp_path):
    """The Hoffmann brake with a three-mass chain (ma, ka, kg, ca) hung on x1: 5 DOF, 10
    finite eigenvalues. Hand-built M = diag(m, m, ma, ma, ma), D = diag(c1, c2, ca, ca, ca),
    K with K12 = -k/2 + mu k2 (F_r = mu k2 x2 eliminated) and the chain's springs; eigenvalues
    at 11 coefficients and the statics K x = (0, -m g, 0, 0, 0) match numpy. Slow (12 s on a
    cold cache: a new model's derivation and C build)."""
    (tmp_path / "hoffmann5.toml").write_text(_five_dof_text())
    path = tmp_path / "m5.toml"
    path.write_text(f'[model]\nname = "hoffmann5_coulomb"\nmechanics = "hoffmann5.toml"\n'
                    f'friction = "{MODELS / "coulomb.toml"}"\n')
    ma, ka, kg, ca = 0.3, 7.0, 3.0, 0.05
    Mm = np.diag([1.0, 1.0, ma, ma, ma])
    Dm = np.diag([0.7471, 0.5985, ca, ca, ca])
    mus = np.linspace(0.0, 1.0, 11)
    for backend in ("numpy", "c"):
        ev = modelgen.load_model(path).evaluator(backend)
        lam, eq = ev.eigenvalues({"mu": mus}), ev.equilibrium({"mu": mus})
        assert lam.shape == (11, 10)
        for i, mu in enumerate(mus):
            Kmat = np.zeros((5, 5))
            Kmat[:2, :2] = [[K1 + K / 2 + ka, -K / 2 + mu * K2], [-K / 2, K2 + K / 2]]
            for a, b in ((0, 2), (2, 3), (3, 4)):
                Kmat[[a, b, a, b], [a, b, b, a]] += [ka if a else 0.0, ka, -ka, -ka]
            Kmat[[2, 3, 4], [2, 3, 4]] += kg
            A = np.block([[np.zeros((5, 5)), np.eye(5)], [-np.linalg.solve(Mm, Kmat), -np.linalg.solve(Mm, Dm)]])
            assert np.allclose(np.sort_complex(lam[i]), np.sort_complex(np.linalg.eigvals(A)), rtol=1e-10,
                               atol=1e-12), (backend, mu)
            x = np.linalg.solve(Kmat, [0.0, -9.81, 0.0, 0.0, 0.0])
            assert np.allclose([eq[f"x{j}"][i] for j in (1, 2, 3, 4, 5)], x, rtol=1e-11)
