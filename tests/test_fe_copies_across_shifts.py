"""An ill-conditioned eigenvalue found by two shifts is one eigenvalue, not two.

A 400-DOF mass-spring chain whose every other DOF is massless (rotational DOFs of a shell model
with lumped masses: stiffness, no mass) with a circulatory friction coupling, at mu = 0.9. Its
band holds 199 eigenvalues (the dense QZ of the scaled companion pencil, and scipy's QZ of a
pencil scaled here); the sparse path listed 204: five eigenvalues near 224-269 rad/s each found
by two shifts whose values differ by 2.6e-4 to 3.6e-4 (1.2e-6 to 1.6e-6 relative, beyond the
1e-6 of the merge), their accuracy 0.08-0.15 1/s by the dense solve.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
from test_fe_accuracy_bounds import COMPOSED, MECHANICS

import modelgen
from modelgen.fe.cea import CEAOptions

N = 400


def chain():
    rng = np.random.default_rng(7)
    m = rng.uniform(0.5, 2.0, N)
    k = rng.uniform(1e5, 1e6, N + 1)
    m[1::2] = 0.0
    K0 = sp.diags([k[:-1] + k[1:], -k[1:-1], -k[1:-1]], [0, 1, -1]).tocsr()
    KR = sp.lil_matrix((N, N))
    for i in range(0, N - 1, 7):
        a = rng.uniform(1e4, 1e5)
        KR[i, i + 1] += 4 * a
        KR[i + 1, i] -= 4 * a
    M = sp.diags(m).tocsr()
    return M, (1e-5 * K0 + 0.5 * M).tocsr(), K0, KR.tocsr()


def reference(matrices, mu: float) -> np.ndarray:
    """scipy's QZ of the companion pencil with the DOFs scaled by their stiffness and λ by 1000."""
    M, D, K0, KR = (A.toarray() for A in matrices)
    K = K0 + mu * KR
    s = 1 / np.sqrt(np.diag(K))
    Ms, Ds, Ks = (s[:, None] * A * s[None, :] for A in (M, D, K))
    w = 1000.0
    A = np.block([[np.zeros((N, N)), np.eye(N)], [-Ks, -w * Ds]])
    B = np.block([[np.eye(N), np.zeros((N, N))], [np.zeros((N, N)), w * w * Ms]])
    with np.errstate(all="ignore"):
        lam = w * scipy.linalg.eigvals(A, B)
    return lam[np.isfinite(lam) & (lam.real > -100) & (lam.imag >= 0) & (lam.imag <= 4000)]


@pytest.mark.slow          # a sparse solve of 800 states and two dense QZ of 800: 10-20 s
def test_an_eigenvalue_found_by_two_shifts_is_listed_once(tmp_path):
    matrices = chain()
    for name, matrix in zip(("M", "D", "K0", "KR"), matrices):
        sp.save_npz(tmp_path / f"{name}.npz", matrix)
    (tmp_path / "chain.toml").write_text(MECHANICS.replace("2500.0]", "4000.0]"))
    (tmp_path / "chain_coulomb.toml").write_text(COMPOSED)
    model = modelgen.load_model(tmp_path / "chain_coulomb.toml")
    sparse = model.evaluator().solve({"mu": 0.9})[0]
    dense = model.evaluator(options=CEAOptions(dense_below=2 * N)).solve({"mu": 0.9})[0]
    assert sparse.method == "arnoldi" and sparse.complete and dense.method == "dense"
    lam = reference(matrices, 0.9)
    assert lam.size == dense.eigenvalues.size == 199
    found = sparse.eigenvalues
    assert found.size == 199                                  # was 204
    gaps = np.abs(found[:, None] - found[None, :]) + np.diag(np.full(found.size, np.inf))
    assert gaps.min() > 1e-2                                  # the reference has no two closer than that
    assert np.abs(lam[:, None] - found[None, :]).min(axis=1).max() < 1e-2   # each of its eigenvalues is there
    assert found[0].real == pytest.approx(103.0259462599, rel=1e-10)
