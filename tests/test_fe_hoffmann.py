"""The Hoffmann minimal model written as matrices reproduces the symbolic model (both laws)."""

from pathlib import Path

import numpy as np
import pytest

import modelgen
from modelgen.evaluator import sort_descending

DATA = Path(__file__).parent / "data" / "fe_hoffmann"


def _matched(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance from each eigenvalue of a to its nearest in b, relative to max |b|."""
    assert a.shape == b.shape
    return float(np.abs(a[:, None] - b[None, :]).min(axis=1).max() / np.abs(b).max())


@pytest.mark.parametrize("law, params", [
    ("coulomb", {"mu": [0.1, 0.35, 0.39, 0.45, 0.8], "c1": [0.7471, 0.5, 1.0, 0.2, 0.7471],
                 "k": [10.0, 12.0, 8.0, 10.0, 15.0]}),
    ("ostermeyer", {"gamma": [0.05, 0.0736, 0.1, 0.0736], "beta": [8.0, 10.0, 12.0, 10.0],
                    "alpha": [0.1, 0.3, 0.05, 1.0], "v_belt": [1.0, 0.8, 1.5, 1.0], "k2": [18.0, 18.0, 20.0, 15.0]}),
])
def test_matrix_form_equals_symbolic_eigenvalues(law, params):
    matrix = modelgen.load_model(DATA / f"hoffmann_matrix_{law}.toml")
    symbolic = modelgen.load_model(f"hoffmann_{law}").evaluator()
    expected = symbolic.eigenvalues(params)
    got = matrix.evaluator().eigenvalues(params)
    assert len(got) == expected.shape[0]
    for lam, ref in zip(got, expected):
        assert lam.size == ref.size == symbolic.n_finite
        assert _matched(lam, ref) <= 1e-10 and _matched(ref, lam) <= 1e-10
        np.testing.assert_array_equal(lam, sort_descending(lam[None, :])[0])
    assert np.allclose(matrix.evaluator().max_real(params), symbolic.max_real(params), rtol=0, atol=1e-10)


def test_operating_point_equals_the_symbolic_steady_state():
    params = {"gamma": [0.05, 0.0736, 0.1], "k2": [18.0, 15.0, 22.0]}
    matrix = modelgen.load_model(DATA / "hoffmann_matrix_ostermeyer.toml").evaluator().equilibrium(params)
    symbolic = modelgen.load_model("hoffmann_ostermeyer").evaluator().equilibrium(params)
    np.testing.assert_allclose(matrix["mu"], symbolic["mu"], rtol=1e-13)
    np.testing.assert_allclose(matrix["T_p"], symbolic["T_p"], rtol=1e-13)
    np.testing.assert_allclose(matrix["F_n"], -np.array(params["k2"]) * symbolic["x2"], rtol=1e-13)


def test_bordered_matrices_and_invalid_sets():
    ost = modelgen.load_model(DATA / "hoffmann_matrix_ostermeyer.toml").evaluator()
    M, D, K = ost.matrices({})
    assert M[0].shape == (5, 5)  # x1, x2, mu, T_p, the coefficient's algebraic row
    assert np.linalg.matrix_rank(M[0].toarray()) == 2
    np.testing.assert_array_equal(D[0].toarray()[2:4, 2:4], np.eye(2))
    coulomb = modelgen.load_model(DATA / "hoffmann_matrix_coulomb.toml").evaluator()
    assert coulomb.matrices({})[0][0].shape == (2, 2)
    # v_belt < 0: not sliding -> NaN with the reason, like the symbolic evaluators
    valid, reason = coulomb.validity({"v_belt": [1.0, -1.0]})
    assert valid.tolist() == [True, False] and reason[1] == "not sliding (v_r <= 0)"
    lam = coulomb.eigenvalues({"v_belt": [1.0, -1.0]})
    assert lam[0].size == 4 and np.isnan(lam[1]).all()
    assert np.isnan(coulomb.max_real({"v_belt": -1.0})[0])
