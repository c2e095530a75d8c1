"""Model and law files written from docs/model-files.md alone (tenth round): answers checked
against independent computations (numpy/scipy written from the physics)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq
from test_hostile_round9_models import BACKENDS, _unmeasured_law

import modelgen
from modelgen import paths

MODELS = paths.models_dir()

TAIL_RATE = "-a*(z + 0.5*tanh(z) - z2*v_r)/(1 + (z - z2*v_r)**4) + 0*z1"


def _tail_hoffmann(z2, mu0=0.3, c=0.05, a=2.0, m=1.0, k1=17.5, k2=18.0, k=10.0, c1=0.7471, c2=0.5985, v=1.0,
                   g=9.81):
    """Independent max Re and z: the Hoffmann brake with mu = mu0 + c z and the tail law,
    linearised by hand at the root of z + tanh(z)/2 = z2 v (brentq), v_r = v - x1'."""
    s = z2 * v
    z = brentq(lambda x: x + 0.5 * np.tanh(x) - s, -200, 200)
    mu = mu0 + c * z
    K11, K22, K12 = k1 + k / 2, k2 + k / 2, -k / 2
    x1, x2 = np.linalg.solve([[K11, K12 + mu * k2], [K12, K22]], [0.0, -m * g])
    Fn = -k2 * x2
    q = 1 + (z - s) ** 4                       # the denominator (the numerator vanishes at the root)
    A = np.zeros((5, 5))
    A[0, 2] = A[1, 3] = 1.0
    A[2] = [-K11 / m, (-K12 - mu * k2) / m, -c1 / m, 0.0, Fn * c / m]
    A[3] = [-K12 / m, -K22 / m, 0.0, -c2 / m, 0.0]
    A[4] = [0.0, 0.0, -a * z2 / q, 0.0, -a * (1 + 0.5 / np.cosh(z) ** 2) / q]
    return np.linalg.eigvals(A).real.max(), z


@pytest.mark.slow
def test_a_steady_state_beyond_a_flat_tail_is_found_at_load(tmp_path):
    """z' = -a (z + tanh(z)/2 - z2 v_r)/(1 + (z - z2 v_r)^4) at the default z2 = 5 was refused
    at load, 'the steady state is not finite at the default parameters (Newton runs along an
    asymptote ...)': Newton from each of 1, 0.5, 0.1, 10 and 0 ran onto the flat tail. The
    load-time steady state now also starts from the limited relaxation along the law's rates
    (the fits' and simulate's start): z = 4.50012 (brentq) and the brake's max Re +0.0790 1/s
    at z2 = 5, -0.0979 at z2 = 1.2 (hand linearisation), in every evaluator."""
    _unmeasured_law(tmp_path, TAIL_RATE, z2=5.0)            # loads (was a ModelFileError)
    model = modelgen.load_model(tmp_path / "m.toml")
    assert model.symbolic.equilibrium is None
    sets = {"z2": [5.0, 1.2]}
    expected = [_tail_hoffmann(z2) for z2 in sets["z2"]]
    assert expected[0][0] == pytest.approx(0.079044, abs=1e-6) and expected[1][0] < 0
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        assert ev.equilibrium(sets)["z"] == pytest.approx([z for _, z in expected], rel=1e-10), backend
        assert ev.max_real(sets) == pytest.approx([e for e, _ in expected], rel=1e-8), backend
        assert ev.is_stable(sets).tolist() == [False, True], backend


CUBIC_LAW = """
[law]
name = "cubic"
inputs = ["v_r"]
coefficient = "mu"

[parameters]
alpha = { default = 5.0, unit = "1/s", description = "rate", sign = "positive" }
mu_a = { default = 0.3, unit = "-", description = "first root" }
mu_b = { default = 0.5, unit = "-", description = "middle root" }
mu_c = { default = 0.7, unit = "-", description = "third root" }

[states.mu]
rate = "-alpha*(mu - mu_a)*(mu - mu_b)*(mu - mu_c)"

[measured]
v_r = "velocity"
coefficient = "mu"

[fit]
fixed = ["mu_a", "mu_b", "mu_c"]
"""


def _cubic(folder):
    (folder / "cubic.toml").write_text(CUBIC_LAW)
    path = folder / "m.toml"
    path.write_text(f'[model]\nname = "hoffmann_cubic"\nmechanics = "{MODELS / "hoffmann.toml"}"\n'
                    'friction = "cubic.toml"\n')
    return modelgen.load_model(path)


def test_several_relaxing_steady_states_are_named_with_their_verdicts(tmp_path):
    """mu' = -alpha (mu - 0.3)(mu - 0.5)(mu - 0.7) relaxes at 0.3 and at 0.7 (slope -0.4 1/s at
    both, alpha = 5). The evaluators use 0.7 (of the relaxing roots the one closest to the
    unloaded position), where the brake flutters (+0.306 1/s; frozen-coefficient eigenvalues,
    scipy), while at 0.3 it is stable (-0.186): this was said only in the derived notes. The
    model now carries both roots with their verdicts and a sentence saying P(stable) is not
    determined; every output of the study takes it from there."""
    from test_hostile_round9_models import _frozen_hoffmann

    model = _cubic(tmp_path)
    used, other = (_frozen_hoffmann(mu, -0.4).real.max() for mu in (0.7, 0.3))
    assert used == pytest.approx(0.30605, abs=1e-5) and other == pytest.approx(-0.18586, abs=1e-5)
    sym = model.symbolic
    assert [r["states"] for r in sym.steady_alternatives] == [{"mu": pytest.approx(0.7)}, {"mu": pytest.approx(0.3)}]
    assert [r["max_real"] for r in sym.steady_alternatives] == pytest.approx([used, other], abs=1e-10)
    assert model.evaluator("reference").max_real({"alpha": [5.0]}) == pytest.approx([used], abs=1e-10)
    text = sym.steady_ambiguity
    assert "steady state not unique" in text and "mu = 0.7 (brake max Re +0.306 1/s at the defaults, unstable)" in text
    assert "also relaxing: mu = 0.3 (brake max Re -0.186 1/s at the defaults, stable)" in text, text
    assert "P(stable) is not determined" in text
    # a law with one relaxing root says nothing
    assert modelgen.load_model(MODELS / "hoffmann_ostermeyer.toml").symbolic.steady_ambiguity == ""


def test_several_relaxing_steady_states_leave_p_stable_not_determined_in_every_output(tmp_path):
    """The study's outputs of such a model (fed its model-level facts, as the study does):
    the adequacy verdict's P(stable) is not determined with the sentence first (console,
    headline and report take it from there), summary.json gets a ``steady_state`` entry, and
    every applications.csv row's reason names the roots; a model with a unique relaxing root
    is unchanged."""
    from types import SimpleNamespace

    from modelgen.report.write import _row
    from modelgen.uq.study import _steady_ambiguity

    model = _cubic(tmp_path)
    ms = SimpleNamespace(label="cubic", model=model, name="hoffmann_cubic", summary={}, parameter_names=(),
                         nominal=np.array([0.306]), lower=np.array([0.3]), upper=np.array([0.31]), fe=None)
    fit = {"p_stable_determined": True, "sentence": "", "verdict": "adequate"}
    out = _steady_ambiguity(ms, fit)
    assert out["p_stable_determined"] is False and out["sentence"].startswith("cubic: steady state not unique")
    rec = SimpleNamespace(application=1, status="ok", strategy="equation-error", reason="", coulomb={}, bands={},
                          params={}, adequacy={})
    assert _row(ms, 0, rec, {})["reason"] == model.symbolic.steady_ambiguity
    plain = SimpleNamespace(**{**vars(ms), "model": modelgen.load_model(MODELS / "hoffmann_ostermeyer.toml")})
    assert _steady_ambiguity(plain, fit) is fit and _row(plain, 0, rec, {})["reason"] == ""


QUAD_LAW = """
[law]
name = "quad"
inputs = ["v_r"]
coefficient = "mu"

[parameters]
alpha = { default = 5.0, unit = "1/s", description = "rate", sign = "positive" }
mu_a = { default = 0.2, unit = "-", description = "first root" }
mu_b = { default = 0.35, unit = "-", description = "second root" }

[states.mu]
rate = "-alpha*(mu - mu_a)*(mu - mu_b)"
"""


@pytest.mark.slow
def test_a_closed_form_branch_where_the_law_grows_is_not_read_as_squeal(tmp_path):
    """Closed form (degree 2): the branch chosen at the defaults is mu = mu_b = 0.35, where the
    law relaxes (-alpha (mu_b - mu_a) = -0.75 1/s). With mu_a = 0.38, 0.5, 0.6 the same branch
    is one where the law grows (+0.15, +0.75, +1.25 1/s) and every evaluator gave exactly that
    as the brake's max Re (unstable). Such a set is now invalid with the reason, NaN, as the
    Newton path's; the sets where the branch relaxes keep the frozen-coefficient values."""
    from test_hostile_round9_models import _frozen_hoffmann

    (tmp_path / "quad.toml").write_text(QUAD_LAW)
    path = tmp_path / "m.toml"
    path.write_text(f'[model]\nname = "hoffmann_quad"\nmechanics = "{MODELS / "hoffmann.toml"}"\n'
                    'friction = "quad.toml"\n')
    model = modelgen.load_model(path)
    assert model.symbolic.equilibrium is not None
    swapped = (0.38, 0.5, 0.6)
    sets = {"mu_a": [0.2, 0.3, *swapped]}
    relaxing = [_frozen_hoffmann(0.35, -5.0 * (0.35 - a)).real.max() for a in (0.2, 0.3)]
    growing = [-5.0 * (0.35 - a) for a in swapped]
    assert max(relaxing) < 0 and growing == pytest.approx([0.15, 0.75, 1.25])
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        values = ev.max_real(sets)
        assert values[:2] == pytest.approx(relaxing, abs=1e-10), backend
        assert np.isnan(values[2:]).all(), (backend, values)
        assert ev.is_stable(sets).tolist() == [True, True, False, False, False], backend
        valid, reason = ev.validity(sets)
        assert valid.tolist() == [True, True, False, False, False], backend
        for text, slope in zip(reason[2:], growing):
            assert "friction law's own dynamics grow" in text and f"{slope:+.3g} 1/s" in text, (backend, text)
            assert "closed form's branch" in text, text
