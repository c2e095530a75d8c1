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
