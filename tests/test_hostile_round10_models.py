"""Model and law files written from docs/model-files.md alone (tenth round): answers checked
against independent computations (numpy/scipy written from the physics)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq
from test_hostile_round9_models import BACKENDS, _unmeasured_law

import modelgen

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
