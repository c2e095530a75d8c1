"""The M0 disc brake (4669 DOF) where its matrices are available (skipped otherwise).

Located by ``modelgen.fe.m0.locate``: ``$MODELGEN_M0_DIR``, ``../shared/brake-fe/m0`` beside
the checkout, ``/work/shared/brake-fe/m0``.
"""

import numpy as np
import pytest

import modelgen
from modelgen.fe import m0
from modelgen.fe.cea import CEAOptions

FOLDER = m0.locate()
pytestmark = pytest.mark.skipif(FOLDER is None, reason="M0 matrices not found (set MODELGEN_M0_DIR)")


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    return modelgen.load_model(m0.write_model(FOLDER, tmp_path_factory.mktemp("m0")))


@pytest.mark.slow
def test_m0_full_solve_in_the_band(model):
    assert model.system.n == 4669
    ev = model.evaluator()
    result = ev.solve({"Omega": 4 * np.pi})[0]
    assert result.complete and result.coverage == 1.0 and result.rejected == 0
    assert result.eigenvalues.size == 18 and np.all(result.residuals < 1e-9)
    unstable = result.eigenvalues[result.eigenvalues.real > 1e-2]
    assert unstable.size == 4
    # another shift layout (fewer eigenvalues per shift, other start vector) finds the same spectrum
    other = model.evaluator(options=CEAOptions(per_shift=12, seed=5)).solve({"Omega": 4 * np.pi})[0]
    assert len(other.shifts) > len(result.shifts) and other.eigenvalues.size == 18
    assert np.abs(other.eigenvalues - result.eigenvalues).max() / np.abs(result.eigenvalues).max() < 1e-10
    # the unstable modes (Hz) as listed in docs/fe.md
    np.testing.assert_allclose(np.sort(unstable.imag / (2 * np.pi)), [784.99, 2769.23, 4179.08, 5790.14], rtol=1e-5)


def independent_assembly(omega, mu, mu_ref=0.4, omega_ref=1.0, f_ref=1600.0):
    """M0's (M, D, K) straight from scipy.io.loadmat, the whole friction term scaled by kappa
    (../shared/brake-fe/m0/README.md)."""
    import scipy.io
    import scipy.sparse as sp

    files = {"M1": "BMLL", "D1": "BDLL", "DG": "BYLL", "DR": "BDIWLL", "D4": "BHLL", "K1": "BKLL",
             "KR": "BKQLL", "KG": "BWLL"}
    m = {k: sp.csr_matrix(scipy.io.loadmat(str(FOLDER / f"{v}00.mat"))[v], dtype=float) for k, v in files.items()}
    kappa = mu / mu_ref
    D = m["D1"] - m["DR"] + kappa * (omega_ref / omega) * m["DR"] + (omega / omega_ref) * m["DG"] \
        + m["D4"] / (2 * np.pi * f_ref)
    K = m["K1"] + kappa * m["KR"] + ((omega / omega_ref) ** 2 - 1) * m["KG"]
    return m["M1"], D, K, m


def test_m0_assembly_equals_an_independent_one_at_mu_03_and_06(model):
    omega = 4 * np.pi
    M, D, K = model.evaluator().matrices({"Omega": omega, "mu": [0.3, 0.6]})
    for i, mu in enumerate((0.3, 0.6)):
        mine = independent_assembly(omega, mu)
        for ours, theirs in zip((M[i], D[i], K[i]), mine[:3]):
            assert abs(ours - theirs).max() <= 1e-14 * abs(theirs).max()
    m = mine[3]
    assert abs(m["D1"] - m["DR"]).max() == 0   # the files' D1 is the friction damping at Omega_ref
    # the friction damping DR*Omega_ref/Omega scales with the coefficient: it doubles from 0.3 to 0.6
    friction = (D[1] - D[0]) - (0.6 - 0.3) / 0.4 / omega * m["DR"]
    assert abs(friction).max() <= 1e-13 * abs(m["DR"]).max() / omega


@pytest.mark.slow
def test_m0_eigenpairs_at_mu_06_are_those_of_an_independent_assembly(model):
    """modelgen's region eigenpairs at (4 pi, 0.6) have a backward error at round-off in
    the independently assembled QEP (an assembly of another friction convention fails by
    orders of magnitude); 17 eigenvalues as the independent solve found. (The whole band
    against an independent shift-invert Arnoldi, at mu = 0.3 and 0.6:
    benchmarks/m0_independent.py, max relative difference 6e-13.)"""
    from scipy.sparse.linalg import norm

    omega = 4 * np.pi
    result = model.evaluator().solve({"Omega": omega, "mu": 0.6}, vectors=True)[0]
    assert result.complete and result.eigenvalues.size == 17
    assert result.eigenvalues[0].real == pytest.approx(284.5457, abs=1e-3)
    M, D, K, m = independent_assembly(omega, 0.6)
    scale = [norm(A) for A in (M, D, K)]
    old_D = m["D1"] + 1.5 * (1 / omega - 1) * m["DR"] + omega * m["DG"] + m["D4"] / (2 * np.pi * 1600.0)
    for lam, x in zip(result.eigenvalues, result.vectors.T):
        weight = (abs(lam) ** 2 * scale[0] + abs(lam) * scale[1] + scale[2]) * np.linalg.norm(x)
        assert np.linalg.norm(lam ** 2 * (M @ x) + lam * (D @ x) + K @ x) / weight < 1e-10
    lam, x = result.eigenvalues[0], result.vectors[:, 0]
    weight = (abs(lam) ** 2 * scale[0] + abs(lam) * norm(old_D) + scale[2]) * np.linalg.norm(x)
    assert np.linalg.norm(lam ** 2 * (M @ x) + lam * (old_D @ x) + K @ x) / weight > 1e-6
