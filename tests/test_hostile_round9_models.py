"""Model and law files written from docs/model-files.md alone (ninth round): answers checked
against independent computations (numpy/scipy written from the physics)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl

import modelgen
from modelgen import paths

MODELS = paths.models_dir()
BACKENDS = ("reference", "numpy", "c")

TWO_ROOT_LAW = """
[law]
name = "tworoot"
inputs = ["v_r"]
coefficient = "mu"

[parameters]
alpha = { default = 5.0, unit = "1/s", description = "rate", sign = "positive" }
mu_a = { default = 0.2, unit = "-", description = "first root" }
mu_b = { default = 0.35, unit = "-", description = "second root" }

[states.mu]
rate = "-alpha*(mu - mu_a)*(mu - mu_b)*(1 + 0.1*tanh(mu))"
"""


def _two_root(folder: Path) -> Path:
    (folder / "tworoot.toml").write_text(TWO_ROOT_LAW)
    path = folder / "m.toml"
    path.write_text(f'[model]\nname = "hoffmann_tworoot9"\nmechanics = "{MODELS / "hoffmann.toml"}"\n'
                    'friction = "tworoot.toml"\n')
    return path


def _frozen_hoffmann(mu, law_eigenvalue, c1=0.7471, c2=0.5985, k1=17.5, k2=18.0, k=10.0, m=1.0):
    """Independent: the Hoffmann brake at a frozen coefficient mu (the law's row decouples: its
    rate does not depend on the motion) plus the law's own eigenvalue d(mu')/d(mu)."""
    K = np.array([[k1 + k / 2, -k / 2 + mu * k2], [-k / 2, k2 + k / 2]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K / m, -np.diag([c1, c2]) / m]])
    return np.concatenate([sl.eigvals(A), [law_eigenvalue]])


def _law_slope(mu, mu_a, mu_b=0.35, alpha=5.0):
    """d/dmu of -alpha (mu - mu_a)(mu - mu_b)(1 + tanh(mu)/10) at a root (mu = mu_a or mu_b)."""
    other = mu_b if mu == mu_a else mu_a
    return -alpha * (mu - other) * (1 + 0.1 * np.tanh(mu))


@pytest.mark.slow
def test_a_newton_root_where_the_law_grows_is_not_read_as_squeal(tmp_path):
    """No closed form (Newton per set, started at the defaults' root mu = 0.35, where the law
    relaxes). With mu_a = 0.38, 0.5 or 0.6 the roots swap their roles: Newton still converges
    to 0.35, now a root where the law grows on its own (+0.155, +0.775, +1.29 1/s), and every
    evaluator called the brake unstable with exactly that max Re -- the law's own growth, not
    the brake's. At the root where the law relaxes, mu = mu_a, the brake is stable at 0.38
    (-0.0175 1/s, below the damped boundary 0.3916) and flutters at +0.132 / +0.226 1/s at 0.5 /
    0.6. Such a set is now invalid with the reason, NaN, not stable; sets whose root relaxes
    are unchanged (frozen-coefficient eigenvalues, numpy)."""
    model = modelgen.load_model(_two_root(tmp_path))
    assert model.symbolic.equilibrium is None
    swapped = (0.38, 0.5, 0.6)
    sets = {"mu_a": [0.2, 0.3, *swapped]}
    relaxing = [_frozen_hoffmann(0.35, _law_slope(0.35, a)).real.max() for a in (0.2, 0.3)]
    growing = [_law_slope(0.35, a) for a in swapped]
    assert max(relaxing) < 0 and min(growing) > 0.15
    # the root where the law relaxes: a verdict of its own (stable at 0.38), not the law's growth
    truth = [_frozen_hoffmann(a, _law_slope(a, a)).real.max() for a in swapped]
    assert truth[0] == pytest.approx(-0.01747, abs=1e-5) and truth[1] == pytest.approx(0.13193, abs=1e-5)
    n = len(swapped)
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        values = ev.max_real(sets)
        assert values[:2] == pytest.approx(relaxing, abs=1e-10), backend
        assert np.isnan(values[2:]).all(), (backend, values)
        assert ev.is_stable(sets).tolist() == [True, True] + [False] * n, backend
        assert np.isnan(ev.eigenvalues(sets)[2:]).all(), backend
        valid, reason = ev.validity(sets)
        assert valid.tolist() == [True, True] + [False] * n, backend
        for text, slope in zip(reason[2:], growing):
            assert "friction law's own dynamics grow" in text and f"{slope:+.3g} 1/s" in text, (backend, text)
        assert ev.equilibrium(sets)["mu"][:2] == pytest.approx([0.35, 0.35], rel=1e-12), backend


def _hoffmann_with_condition(folder: Path, condition: str) -> Path:
    text = (MODELS / "hoffmann.toml").read_text().replace('name = "hoffmann"', 'name = "hoffmann_ge"')
    text += f'\n[[validity]]\ncondition = "{condition}"\nreason = "negative tangential damping"\n'
    (folder / "hoffmann_ge.toml").write_text(text)
    path = folder / "m.toml"
    path.write_text('[model]\nname = "hoffmann_ge_coulomb"\nmechanics = "hoffmann_ge.toml"\n'
                    'friction = "coulomb.toml"\n')
    return path


def test_a_condition_with_ge_keeps_its_boundary_valid(tmp_path):
    """``c1 >= 0`` was read as ``c1 > 0``: the undamped brake (c1 = c2 = 0, mu = 0.2, below its
    flutter boundary ((k1 - k2)^2 + k^2)/(2 k k2) = 0.2785) was invalid, 'negative tangential
    damping', though its condition holds. It is valid now, marginal (purely imaginary
    eigenvalues, scipy) and counted stable; c1 = -0.1 still breaks the condition."""
    model = modelgen.load_model(_hoffmann_with_condition(tmp_path, "c1 >= 0"))
    sets = {"c1": [0.0, 0.5, -0.1], "c2": [0.0, 0.5, 0.5], "mu": [0.2, 0.2, 0.2]}
    undamped = _frozen_hoffmann(0.2, -1.0, c1=0.0, c2=0.0)[:4]
    assert np.abs(undamped.real).max() < 1e-12
    damped = _frozen_hoffmann(0.2, -1.0, c1=0.5, c2=0.5)[:4].real.max()
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        valid, reason = ev.validity(sets)
        assert valid.tolist() == [True, True, False], (backend, reason)
        assert reason[2] == "negative tangential damping", backend
        values = ev.max_real(sets)
        assert -1e-11 < values[0] < 0 and values[1] == pytest.approx(damped, abs=1e-12), (backend, values)
        assert "marginal" in ev.neutral(sets, values)[0], backend
        assert ev.is_stable(sets).tolist() == [True, True, False], backend
    model = modelgen.load_model(_hoffmann_with_condition(tmp_path, "0 <= c1"))
    assert model.evaluator("reference").validity(sets)[0].tolist() == [True, True, False]


def test_an_admissible_condition_with_ge_keeps_its_boundary_inside(tmp_path):
    """``[[admissible.conditions]] mu_k >= 0``: mu_k = 0 was 'negative kinetic friction'."""
    from modelgen.identify import admissible

    text = (MODELS / "stribeck.toml").read_text().replace('name = "stribeck"', 'name = "stribeck_ge"')
    text = text.replace("bounds = { mu_s = [0.0, inf], mu_k = [0.0, inf], v_s = [0.0, inf] }",
                        'bounds = { v_s = [0.0, inf] }\n\n[[admissible.conditions]]\ncondition = "mu_k >= 0"\n'
                        'reason = "negative kinetic friction"')
    assert "mu_k >= 0" in text
    (tmp_path / "stribeck_ge.toml").write_text(text)
    path = tmp_path / "m.toml"
    path.write_text('[model]\nname = "hoffmann_stribeck_ge"\nmechanics = "hoffmann.toml"\n'
                    'friction = "stribeck_ge.toml"\n')
    law = modelgen.load_model(path).symbolic.friction_law
    assert admissible.outside(law, {"mu_k": [0.0, 0.1, -0.1]}) == ["", "", "negative kinetic friction"]


def test_an_unknown_key_of_a_state_lists_pause_among_the_allowed(tmp_path, capsys):
    """``[states.mu] initial = 0.3`` was refused listing 'description, rate, unit': the
    documented ``pause`` key was missing from the list."""
    from modelgen.cli import main

    law = (MODELS / "ratestate.toml").read_text().replace('name = "ratestate"', 'name = "ratestate_typo"')
    law = law.replace("[states.theta]\n", "[states.theta]\ninitial = 0.3\n")
    assert "initial = 0.3" in law
    (tmp_path / "law.toml").write_text(law)
    path = tmp_path / "m.toml"
    path.write_text('[model]\nname = "hoffmann_typo"\nmechanics = "hoffmann.toml"\nfriction = "law.toml"\n')
    assert main(["docs", str(path), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "law.toml" in err and "'states.theta.initial'" in err, err
    assert "allowed here: description, pause, rate, unit" in err, err


SLIP_LAW = """
[law]
name = "sliplaw"
inputs = ["v_r"]
coefficient = "mu0 + A*log(v_r/v0) + B*log(v0*theta/Dc)"

[parameters]
mu0 = { default = 0.4, unit = "-", description = "friction at steady sliding at v0" }
A = { default = 0.01, unit = "-", description = "direct effect" }
B = { default = 0.015, unit = "-", description = "evolution effect" }
v0 = { default = 1.0, unit = "m/s", description = "reference speed" }
Dc = { default = 0.02, unit = "m", description = "critical slip distance" }

[states.theta]
rate = "-v_r*theta/Dc*log(v_r*theta/Dc)"
"""


def _slip_law_hoffmann(Dc, mu0=0.4, A=0.01, B=0.015, v0=1.0, m=1.0, k1=17.5, k2=18.0, k=10.0, c1=0.7471,
                       c2=0.5985, v=1.0, g=9.81):
    """Independent max Re: the Hoffmann brake with the slip law, linearised by hand. Steady
    state theta = Dc/v (ln(v theta/Dc) = 0), mu = mu0 + A ln(v/v0) + B ln(v0/v); friction
    force mu*F_n with F_n = -k2 x2; d(mu)/d(x1') = -A/v, d(mu)/d(theta) = B/theta; the rate
    -s ln(s), s = v_r theta/Dc, has d/d(theta) = -v/Dc and d/d(x1') = theta/Dc at s = 1."""
    theta = Dc / v
    mu = mu0 + A * np.log(v / v0) + B * np.log(v0 * theta / Dc)
    K11, K22, K12 = k1 + k / 2, k2 + k / 2, -k / 2
    x1, x2 = np.linalg.solve([[K11, K12 + mu * k2], [K12, K22]], [0.0, -m * g])
    Fn = -k2 * x2
    A_ = np.zeros((5, 5))
    A_[0, 2] = A_[1, 3] = 1.0
    A_[2] = [-K11 / m, (-K12 - mu * k2) / m, (-c1 - Fn * A / v) / m, 0.0, Fn * B / theta / m]
    A_[3] = [-K12 / m, -K22 / m, 0.0, -c2 / m, 0.0]
    A_[4] = [0.0, 0.0, theta / Dc, 0.0, -v / Dc]
    return np.linalg.eigvals(A_).real.max(), theta


@pytest.mark.slow
def test_newton_far_from_the_defaults_is_continued_from_them(tmp_path):
    """The slip law (no closed form) at Dc = 10x, 100x ... its default 0.02: Newton started at
    the defaults' theta = 0.02 left the domain of the logarithm and every evaluator said
    'steady state not found (Newton did not converge)' for Dc = 0.2, 2, 20, 200 (NaN). Sets
    where Newton fails are now continued from the defaults (Newton along the path to the set):
    theta = Dc, and max Re that of the hand linearisation (stable from Dc = 2 on: -0.00407)."""
    (tmp_path / "sliplaw.toml").write_text(SLIP_LAW)
    path = tmp_path / "m.toml"
    path.write_text(f'[model]\nname = "hoffmann_sliplaw"\nmechanics = "{MODELS / "hoffmann.toml"}"\n'
                    'friction = "sliplaw.toml"\n')
    model = modelgen.load_model(path)
    assert model.symbolic.equilibrium is None
    dcs = [0.02, 0.002, 0.05, 0.2, 2.0, 20.0, 200.0]
    expected = [_slip_law_hoffmann(dc) for dc in dcs]
    assert expected[3][0] > 0 > expected[4][0]          # the verdict turns between Dc = 0.2 and 2
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        values = ev.max_real({"Dc": dcs})
        assert values == pytest.approx([e for e, _ in expected], rel=1e-8, abs=1e-12), (backend, values)
        assert ev.equilibrium({"Dc": dcs})["theta"] == pytest.approx([t for _, t in expected], rel=1e-10)
        assert ev.is_stable({"Dc": dcs}).tolist() == [e < 0 for e, _ in expected], backend


TWO_ROOT_UNMEASURED = """
[law]
name = "twocas"
inputs = ["v_r"]
coefficient = "mu0 + c*z"

[parameters]
mu0 = { default = 0.3, unit = "-", description = "level" }
c = { default = 0.05, unit = "-", description = "state effect" }
a = { default = 2.0, unit = "1/s", description = "rate" }
z1 = { default = 0.2, unit = "-", description = "first root per speed" }
z2 = { default = 3.0, unit = "-", description = "second root per speed" }

[states.z]
rate = "RATE"

[measured]
v_r = "velocity"
coefficient = "mu"

[fit]
initial_state = { z = "steady" }
"""


def _unmeasured_law(folder: Path, rate: str, z2: float = 3.0):
    text = TWO_ROOT_UNMEASURED.replace("RATE", rate).replace("z2 = { default = 3.0", f"z2 = {{ default = {z2}")
    (folder / "twocas.toml").write_text(text)
    path = folder / "m.toml"
    path.write_text(f'[model]\nname = "hoffmann_twocas"\nmechanics = "{MODELS / "hoffmann.toml"}"\n'
                    'friction = "twocas.toml"\n')
    return modelgen.load_model(path).symbolic.friction_law


def test_the_fits_steady_start_is_the_root_where_the_law_relaxes(tmp_path):
    """``[fit] initial_state = {z = "steady"}`` with z' = -a (z - z1 v_r)(z - z2 v_r): sympy
    gives both roots and the fits' casadi start took the rootfinder's from z = 1, i.e. z1 v_r
    = 0.2 at v_r = 1 (where the law grows, d z'/dz = +a (z2 - z1) v_r = +5.6 1/s) but z2 v_r =
    1.5 at v_r = 0.5: each application began on whichever root lay nearer 1. The start is now
    the root where the law relaxes (z2 v_r for a > 0, z1 v_r for a < 0), as simulate's start
    and the brake model's steady state are."""
    from modelgen.identify import casadi_law

    law = _unmeasured_law(tmp_path, "-a*(z - z1*v_r)*(z - z2*v_r)")
    fits = casadi_law.compiled(law, measured_states=(), free_states=())
    for v in (1.0, 0.5, 2.0):
        for a in (2.0, -2.0):
            z = fits.initial_state([0.3, 0.05, a, 0.2, 3.0], [], [], [v])
            relaxing = 3.0 * v if a > 0 else 0.2 * v       # -a (z - z1 v)(z - z2 v): slope -a (z - other root)
            assert z == pytest.approx([relaxing], rel=1e-12), (v, a, z)
    sim = modelgen.simulate_law(tmp_path / "twocas.toml", {"time": np.array([0.0, 1.0]), "v_r": np.array([1.0, 1.0])})
    assert sim["z"][0] == pytest.approx(3.0, rel=1e-10)


def test_the_fits_steady_start_is_the_relaxing_root_beyond_the_tail(tmp_path):
    """No closed form (tanh): casadi's rootfinder from z = 1 stopped on the flat tail of
    z' = -a (z + tanh(z)/2 - z2 v_r)/(1 + (z - z2 v_r)^4) once z2 v_r exceeded about 1.5 (at
    z = -13158 for z2 = 5; the root is 4.5001, brentq), and the start was NaN there: an
    output-error fit could not visit z2 > 1.5 and stopped at that edge. Newton now starts
    where the law's own rates lead from 1 (casadi_law._relaxed): the root for every z2 v_r
    tried (a point that is no root stays NaN: the root test after Newton is unchanged)."""
    from scipy.optimize import brentq

    from modelgen.identify import casadi_law

    law = _unmeasured_law(tmp_path, "-a*(z + 0.5*tanh(z) - z2*v_r)/(1 + (z - z2*v_r)**4) + 0*z1", z2=1.2)
    fits = casadi_law.compiled(law, measured_states=(), free_states=())
    for z2 in (1.2, 2.0, 5.0, 20.0, -7.0):
        for v in (0.2, 1.0, 4.0):
            root = brentq(lambda x, s=z2 * v: x + 0.5 * np.tanh(x) - s, -200, 200)
            got = fits.initial_state([0.3, 0.05, 2.0, 0.2, z2], [], [], [v])
            assert got == pytest.approx([root], rel=1e-10, abs=1e-12), (z2, v)

