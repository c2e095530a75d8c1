"""Steady states of friction laws without a closed form (solved by Newton per parameter set):
several relaxing roots named as the closed form's are, and the per-set solve across a flat
tail. Law files written from docs/model-files.md; roots and eigenvalues checked against
independent scipy computations (brentq on the law's rate, the Hoffmann brake linearised by hand)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import scipy.linalg as sl
from scipy.optimize import brentq

import modelgen
from modelgen import paths

MODELS = paths.models_dir()

# mu' = -alpha ((mu - mu_b)^3 - d^2 (mu - mu_b)) + alpha e tanh(10 mu v_r): a cubic bent by a
# tanh of the state, so sympy gives no closed form; three roots at the defaults, two relaxing
CUBIC_TANH_LAW = """
[law]
name = "cubictanh"
inputs = ["v_r"]
coefficient = "mu"

[parameters]
alpha = { default = 5.0, unit = "1/s", description = "rate", sign = "positive" }
mu_b = { default = 0.5, unit = "-", description = "middle of the roots" }
d = { default = 0.2, unit = "-", description = "half spread of the roots" }
e = { default = 0.001, unit = "-", description = "transcendental shift" }

[states.mu]
rate = "-alpha*((mu - mu_b)**3 - d**2*(mu - mu_b)) + alpha*e*tanh(10*mu*v_r)"

[measured]
v_r = "velocity"
coefficient = "mu"
"""


def _on_hoffmann(folder, name, text):
    """The Hoffmann brake with the law file ``text`` (its name ``name``) written in ``folder``."""
    (folder / f"{name}.toml").write_text(text)
    path = folder / "m.toml"
    path.write_text(f'[model]\nname = "hoffmann_{name}"\nmechanics = "{MODELS / "hoffmann.toml"}"\n'
                    f'friction = "{name}.toml"\n')
    return modelgen.load_model(path)


def _cubic_tanh(folder, text=CUBIC_TANH_LAW):
    return _on_hoffmann(folder, "cubictanh", text)


def _rate(mu, v=1.0, alpha=5.0, mu_b=0.5, d=0.2, e=0.001):
    y = mu - mu_b
    return -alpha * (y ** 3 - d ** 2 * y) + alpha * e * np.tanh(10 * mu * v)


def _roots_by_brentq(v=1.0):
    """Every root of the rate in [-2, 3] (a sign-change scan, then brentq), with d(rate)/d(mu)."""
    xs = np.linspace(-2.0, 3.0, 50001)
    values = _rate(xs, v)
    out = []
    for i in np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:])):
        r = brentq(_rate, xs[i], xs[i + 1], args=(v,), xtol=1e-15)
        h = 1e-6
        out.append((r, (_rate(r + h, v) - _rate(r - h, v)) / (2 * h)))
    return out


def _hoffmann_max_real(mu, v=1.0, alpha=5.0, e=0.001, m=1.0, k1=17.5, k2=18.0, k=10.0, c1=0.7471, c2=0.5985,
                       g=9.81):
    """The Hoffmann brake with the coefficient mu as the law's state, linearised by hand at the
    law's root mu: states (x1, x2, x1', x2', mu); v_r = v - x1', F_r = -mu F_n, F_n = -k2 x2."""
    K11, K22, K12 = k1 + k / 2, k2 + k / 2, -k / 2
    _, x2 = np.linalg.solve([[K11, K12 + mu * k2], [K12, K22]], [0.0, -m * g])
    Fn = -k2 * x2
    y = mu - 0.5
    dmu = -alpha * (3 * y ** 2 - 0.04) + alpha * e * 10 * v / np.cosh(10 * mu * v) ** 2
    dv = alpha * e * 10 * mu / np.cosh(10 * mu * v) ** 2
    A = np.zeros((5, 5))
    A[0, 2] = A[1, 3] = 1.0
    A[2] = [-K11 / m, (-K12 - mu * k2) / m, -c1 / m, 0.0, Fn / m]
    A[3] = [-K12 / m, -K22 / m, 0.0, -c2 / m, 0.0]
    A[4] = [0.0, 0.0, -dv, 0.0, dmu]
    return sl.eigvals(A).real.max()


def test_several_relaxing_roots_of_a_newton_law_are_named_with_their_verdicts(tmp_path):
    """No closed form (tanh of the state): the rate has three roots at the defaults, 0.31386
    and 0.71149 relaxing (slopes -0.319, -0.471 1/s), 0.47459 growing (+0.190). Newton per set
    took 0.31386 (brake stable, -0.146 1/s) and said nothing, while at 0.71149 the brake
    flutters (+0.315). The other roots are now searched at load (deflated Newton) and the
    relaxing ones named with their verdicts, as the closed form's, in the sympy-free facts the
    study reads; the evaluators keep the root they used."""
    found = _roots_by_brentq()
    assert [s < 0 for _, s in found] == [True, False, True]
    relaxing = [r for r, s in found if s < 0]
    verdicts = [_hoffmann_max_real(r) for r in relaxing]
    assert verdicts[0] < 0 < verdicts[1]
    model = _cubic_tanh(tmp_path)
    sym = model.symbolic
    assert sym.equilibrium is None
    roots = sym.steady_alternatives
    assert [r["states"]["mu"] for r in roots] == pytest.approx(relaxing, rel=1e-11)
    assert [r["max_real"] for r in roots] == pytest.approx(verdicts, abs=1e-10)
    for backend in ("reference", "numpy", "c"):
        ev = model.evaluator(backend)
        assert ev.equilibrium({})["mu"] == pytest.approx([relaxing[0]], rel=1e-11), backend
        assert ev.max_real({}) == pytest.approx([verdicts[0]], abs=1e-10), backend
    text = sym.steady_ambiguity
    assert "steady state not unique: the friction law relaxes at 2 steady states" in text
    assert "mu = 0.313861 (brake max Re -0.146 1/s at the defaults, stable), the one Newton reaches" in text, text
    assert "also relaxing: mu = 0.711491 (brake max Re +0.315 1/s at the defaults, unstable)" in text, text
    assert "P(stable) is not determined" in text
    assert model.facts.steady_alternatives == roots
    # the study's outputs (summary, adequacy verdict, applications.csv rows) read the facts
    from modelgen.report.write import _row
    from modelgen.uq.study import _steady_ambiguity, steady_alternatives

    ms = SimpleNamespace(label="cubictanh", model=model, name="hoffmann_cubictanh", summary={}, parameter_names=(),
                         nominal=np.array([-0.146]), lower=np.array([-0.2]), upper=np.array([0.3]), fe=None)
    out = _steady_ambiguity(ms, {"p_stable_determined": True, "sentence": ""})
    assert out["p_stable_determined"] is False and out["sentence"].startswith("cubictanh: steady state not unique")
    assert steady_alternatives(ms) == roots
    rec = SimpleNamespace(application=1, status="ok", strategy="equation-error", reason="", coulomb={}, bands={},
                          params={}, adequacy={})
    assert _row(ms, 0, rec, {})["reason"] == text


def test_a_newton_law_with_one_relaxing_root_names_none(tmp_path):
    """e = 0.02 shifts the cubic past its fold: one root (0.82012, relaxing, brentq), nothing
    named; the search does not invent roots."""
    model = _cubic_tanh(tmp_path, CUBIC_TANH_LAW.replace("default = 0.001", "default = 0.02"))
    assert model.symbolic.equilibrium is None
    assert model.symbolic.steady_alternatives == [] and model.symbolic.steady_ambiguity == ""
    xs = np.linspace(-2.0, 3.0, 50001)
    values = _rate(xs, e=0.02)
    assert np.count_nonzero(np.sign(values[:-1]) != np.sign(values[1:])) == 1
    root = brentq(lambda x: _rate(x, e=0.02), 0.5, 1.0, xtol=1e-15)
    assert model.evaluator("reference").equilibrium({})["mu"] == pytest.approx([root], rel=1e-11)


@pytest.mark.slow
def test_the_per_set_steady_state_is_found_across_a_flat_tail(tmp_path):
    """z' = -a (z + tanh(z)/2 - z2 v_r)/(1 + (z - z2 v_r)^4) loads at z2 = 5 (root 4.50012);
    at z2 = 20 and 50 every evaluator said 'steady state not found (Newton did not converge)':
    Newton's basin around the root is about 0.7 wide (the rate's slope vanishes where
    (1 + y^4) = 4 y^3 (y + tanh/2 ...)), beyond it the residual falls along the flat tail,
    and the continuation from the defaults fails on its first step. A set where both fail now
    follows the limited relaxation of the law states from the guess (mechanics held), then
    Newton: z = 19.5 and 49.5 (brentq) in every evaluator, and at z2 = 20 the brake's max Re
    of the hand linearisation."""
    from test_hostile_round9_models import _unmeasured_law
    from test_hostile_round10_models import TAIL_RATE, _tail_hoffmann

    _unmeasured_law(tmp_path, TAIL_RATE, z2=5.0)
    model = modelgen.load_model(tmp_path / "m.toml")
    assert model.symbolic.equilibrium is None
    sets = {"z2": [5.0, 20.0, 50.0]}
    truth = [_tail_hoffmann(z2) for z2 in sets["z2"]]
    for backend in ("reference", "numpy", "c"):
        ev = model.evaluator(backend)
        assert ev.validity(sets)[0].tolist() == [True, True, True], backend
        assert ev.equilibrium(sets)["z"] == pytest.approx([z for _, z in truth], rel=1e-12), backend
        assert ev.max_real(sets) == pytest.approx([e for e, _ in truth], rel=1e-8), backend


@pytest.mark.slow
def test_the_state_matrix_of_a_rational_rate_is_not_expanded_into_cancellation(tmp_path):
    """The same law's state matrix: the derivation's tidy form (sympy's cancel) expanded
    d/dv_r of -a N/(1 + (z - z2 v_r)^4) over the common denominator into polynomials of degree
    8 in z and z2 v_r, whose terms (50^8 = 3.9e13 at z2 = 50) cancel to a value of order 100:
    the entry d(z')/d(x1') came out -85 (reference) instead of -a z2 (3 y^4 + 2 y^3 - 1)/(1 +
    y^4)^2 = -94.1 (y = -1/2), and the brake's max Re was 0.479 (reference), 0.391 (NumPy, C)
    against 0.394 (hand linearisation); at z2 = 12 it was 1.7e-6 off. An expression is now kept
    as it is when its tidy form has more than twice its operations (+10): every evaluator gives
    the hand linearisation's max Re to 1e-8 from z2 = 1.2 to 50 (the shipped models' generated
    code is unchanged)."""
    from test_hostile_round9_models import _unmeasured_law
    from test_hostile_round10_models import TAIL_RATE, _tail_hoffmann

    _unmeasured_law(tmp_path, TAIL_RATE, z2=5.0)
    model = modelgen.load_model(tmp_path / "m.toml")
    sets = {"z2": [1.2, 5.0, 8.0, 12.0, 20.0, 50.0, -7.0]}
    truth = [_tail_hoffmann(z2)[0] for z2 in sets["z2"]]
    for backend in ("reference", "numpy", "c"):
        assert model.evaluator(backend).max_real(sets) == pytest.approx(truth, rel=1e-8), backend


# q' = -kr (sin(wn (q - cc)) + 0.5 (q - cc) v_r): relaxing roots every ~0.3 in q, both signs
WAVY_LAW = """
[law]
name = "wavy"
inputs = ["v_r"]
coefficient = "q"

[parameters]
kr = { default = 0.5, unit = "1/s", description = "relaxation rate", sign = "positive" }
wn = { default = 20.0, unit = "-", description = "wave number" }
cc = { default = 0.4, unit = "-", description = "centre" }

[states.q]
rate = "-kr*(sin(wn*(q - cc)) + 0.5*(q - cc)*v_r)"

[measured]
v_r = "velocity"
coefficient = "mu"
"""


def _wavy_max_real(q, v=1.0, kr=0.5, wn=20.0, cc=0.4, m=1.0, k1=17.5, k2=18.0, k=10.0, c1=0.7471, c2=0.5985,
                   g=9.81):
    """The Hoffmann brake with the wavy law's state as its coefficient, linearised by hand."""
    K11, K22, K12 = k1 + k / 2, k2 + k / 2, -k / 2
    _, x2 = np.linalg.solve([[K11, K12 + q * k2], [K12, K22]], [0.0, -m * g])
    Fn = -k2 * x2
    dq = -kr * (wn * np.cos(wn * (q - cc)) + 0.5 * v)
    dv = -kr * 0.5 * (q - cc)
    A = np.zeros((5, 5))
    A[0, 2] = A[1, 3] = 1.0
    A[2] = [-K11 / m, (-K12 - q * k2) / m, -c1 / m, 0.0, Fn / m]
    A[3] = [-K12 / m, -K22 / m, 0.0, -c2 / m, 0.0]
    A[4] = [0.0, 0.0, -dv, 0.0, dq]     # v_r = v - x1'
    return sl.eigvals(A).real.max()


def test_newton_starts_at_a_root_with_a_physical_coefficient(tmp_path):
    """The linearisation at zero led Newton to q = -0.51862, where the law relaxes, and the model
    was refused at load for its coefficient -0.518617, outside [0, 2], while seven roots with a
    coefficient in [0, 2] relax too (brentq). The start is now a relaxing root with a coefficient
    of friction in the law's range (q = 1.01275 from the state start 1); the roots named beside
    it are such roots too (the search reaches some, not all: docs/model-files.md), so P(stable)
    is not determined."""
    rate = lambda q: -0.5 * (np.sin(20.0 * (q - 0.4)) + 0.5 * (q - 0.4))   # noqa: E731
    xs = np.linspace(-3.0, 4.0, 70001)
    signs = np.sign(rate(xs))
    roots = [brentq(rate, xs[i], xs[i + 1], xtol=1e-15) for i in np.nonzero(signs[:-1] != signs[1:])[0]]
    relaxing = [r for r in roots if np.cos(20.0 * (r - 0.4)) * 20.0 + 0.5 > 0]
    assert sum(0.0 <= r <= 2.0 for r in relaxing) == 7
    model = _on_hoffmann(tmp_path, "wavy", WAVY_LAW)
    chosen = min(relaxing, key=lambda r: abs(r - 1.0127))
    assert chosen == pytest.approx(1.0127494, abs=1e-6)
    for backend in ("reference", "numpy", "c"):
        ev = model.evaluator(backend)
        assert ev.equilibrium({})["q"] == pytest.approx([chosen], rel=1e-11), backend
        assert ev.max_real({}) == pytest.approx([_wavy_max_real(chosen)], abs=1e-9), backend
    named = [r["states"]["q"] for r in model.symbolic.steady_alternatives]
    assert len(named) >= 2 and named[0] == pytest.approx(chosen, rel=1e-11)
    assert all(0.0 <= q <= 2.0 and min(abs(q - r) for r in relaxing) < 1e-9 for q in named)
    assert "P(stable) is not determined" in model.symbolic.steady_ambiguity
