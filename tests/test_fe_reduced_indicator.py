"""A reduced eigenvalue comes with an error indicator measured on the full model.

The 300-DOF chain of ``test_fe_reduced_region`` (friction coupling eight times as strong, reduced
from snapshots at mu = 0.2, 0.5, 0.8 in 0-800 rad/s, d = 278). Between snapshots, at mu = 0.6, a
near-defective cluster near 230 rad/s has a reduced eigenvalue 2.96 + 229.8i 1/s where the full
model's nearest is 7.6 1/s away, and at mu = 0.35 the reduced max Re is 0.065 1/s off; plain
calls reported nothing. ``red.error_indicators`` gives the lifted eigenpair's residual weighted by
its condition (one sparse mat-vec per term and a d x d LU per eigenvalue); ``red.max_real``
records it (``red.errors``) and warns when it reaches |max Re|. The residual alone is no bound
there (0.013 1/s for the eigenvalue 7.6 off).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg
from test_fe_accuracy_bounds import chain
from test_fe_reduced_region import reduced  # noqa: F401  (the fixture)

from modelgen.fe.reduce import UncertifiedWarning


def full_eigenvalues(mu: float) -> np.ndarray:
    """Every eigenvalue of the chain in Im >= 0 by scipy's QZ of the companion pencil in
    λ/γ, γ² = ‖K‖/‖M‖ (the matrices of the fixture, written again here)."""
    M, D, K0, KR = (A.toarray() for A in chain())
    D = 1e-5 * K0 + 0.5 * M
    K = K0 + mu * 8 * KR
    n = M.shape[0]
    g = np.sqrt(np.linalg.norm(K) / np.linalg.norm(M))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K / g**2, -D / g]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    lam = g * scipy.linalg.eigvals(A, B)
    return lam[np.isfinite(lam) & (lam.imag >= 0)]


@pytest.mark.slow          # the fixture's three sparse snapshot solves and two dense QZ of 600: 10-14 s
def test_the_indicator_is_never_below_the_error(reduced):  # noqa: F811
    model, red = reduced
    lam = red.eigenvalues({"mu": [0.6, 0.35]})
    indicators = red.error_indicators({"mu": [0.6, 0.35]}, lam, every=True)
    for mu, lam_i, e_i in zip((0.6, 0.35), lam, indicators):
        truth = full_eigenvalues(mu)
        error = np.array([np.abs(truth - v).min() for v in lam_i])
        assert lam_i.size == e_i.size and np.all(np.isfinite(e_i))
        assert np.all(error <= e_i)                                   # never below the error it indicates
        if mu == 0.6:
            odd = np.argmin(np.abs(lam_i - (2.959 + 229.82j)))
            assert error[odd] == pytest.approx(7.57, abs=0.05) and e_i[odd] > 1e3
            assert error[0] < 1e-6 and e_i[0] < 0.1                     # the top mode, 115.47 1/s, is good
        else:
            assert error[0] == pytest.approx(0.0653, rel=0.02) and e_i[0] > 1.0
    top = red.error_indicators({"mu": [0.6, 0.35]}, lam)
    assert np.array_equal(top, [e[0] for e in indicators])


@pytest.mark.slow          # the fixture (shared with the test above when run together)
def test_max_real_records_and_warns(reduced):  # noqa: F811
    model, red = reduced
    with warnings.catch_warnings():
        warnings.simplefilter("error", UncertifiedWarning)
        values = red.max_real({"mu": [0.6, 0.8]})
    assert values[0] == pytest.approx(115.469, rel=1e-5) and red.errors.shape == (2,)
    assert np.all(red.errors < np.abs(values))
    # at the snapshot mu = 0.2 the reduced max Re is -0.242 1/s (the full one 1.6e-4 away) and its
    # indicator 0.99: the reduced model does not certify the sign, and says so
    with pytest.warns(UncertifiedWarning, match="1 of 2 sets: the reduced max Re is not certified"):
        values = red.max_real({"mu": [0.6, 0.2]})
    assert values[1] == pytest.approx(-0.2422, abs=1e-3) and red.errors[1] > abs(values[1])
    assert abs(values[1] - full_eigenvalues(0.2).real.max()) < 1e-3
