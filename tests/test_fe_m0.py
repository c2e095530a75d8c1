"""The M0 disc brake (4669 DOF) where its matrices are available (skipped otherwise).

Located by ``modelgen.fe.m0.locate``: ``$MODELGEN_M0_DIR``, ``../shared/brake-fe/m0`` beside
the checkout, ``/work/shared/brake-fe/m0``.
"""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sla

import modelgen
from modelgen.fe import m0

FOLDER = m0.locate()
pytestmark = pytest.mark.skipif(FOLDER is None, reason="M0 matrices not found (set MODELGEN_M0_DIR)")


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    return modelgen.load_model(m0.write_model(FOLDER, tmp_path_factory.mktemp("m0")))


def test_m0_full_solve_in_the_band(model):
    assert model.system.n == 4669
    ev = model.evaluator()
    result = ev.solve({"Omega": 4 * np.pi})[0]
    assert result.complete and result.coverage == 1.0 and result.rejected == 0
    assert result.eigenvalues.size == 18 and np.all(result.residuals < 1e-9)
    unstable = result.eigenvalues[result.eigenvalues.real > 1e-2]
    assert unstable.size == 4
    # independent check of the most unstable pair: scipy's own shift-invert (its LU, its
    # operator) on the companion pencil near it
    M, D, K = (X[0] for X in ev.matrices({"Omega": 4 * np.pi}))
    n = M.shape[0]
    A = sp.bmat([[None, sp.identity(n)], [-K, -D]], format="csc")
    B = sp.bmat([[sp.identity(n), None], [None, M]], format="csc")
    lam = sla.eigs(A, k=2, M=B, sigma=unstable[0] + 50.0, which="LM", return_eigenvectors=False)
    nearest = lam[np.argmin(np.abs(lam - unstable[0]))]
    assert abs(nearest - unstable[0]) / abs(unstable[0]) < 1e-10
