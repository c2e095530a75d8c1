"""The warm path's shortcuts give exactly what the general routines they replace give.

Each shortcut (a neighbour comparison for ``np.unique`` on a sorted grid, a fast FFT
length without scipy, a block diagonal without scipy.linalg) is compared with the routine
it stands for, bit for bit: the default study's numbers must not move by them.
"""

from __future__ import annotations

import numpy as np

from modelgen.identify.base import downsample
from modelgen.identify.equation_error import _block_diagonal
from modelgen.identify.gauss_newton import fast_length


def test_fast_length_is_scipys_next_fast_len_for_real_transforms():
    from scipy.fft import next_fast_len

    sizes = list(range(1, 20001)) + [2**20 + 1, 3**12 - 1, 5**8 + 7, 99999989, 12345677]
    assert [fast_length(n) for n in sizes] == [next_fast_len(n, real=True) for n in sizes]


def test_downsample_is_the_unique_rounded_grid():
    for n in list(range(0, 40)) + [1000, 4999, 123457]:
        for points in (0, 1, 2, 3, 7, 39, 40, 500, 2000, 10**6):
            expected = np.unique(np.linspace(0, n - 1, min(points, n)).round().astype(int))
            got = downsample(n, points)
            assert got.dtype == expected.dtype and np.array_equal(got, expected), (n, points)


def test_block_diagonal_is_scipys():
    from scipy.linalg import block_diag

    rng = np.random.default_rng(0)
    for shapes in ([(3, 3)], [(3, 3), (2, 2)], [(2, 3), (4, 1), (1, 1)]):
        blocks = [rng.standard_normal(s) for s in shapes]
        expected = block_diag(*blocks)
        got = _block_diagonal(blocks)
        assert got.dtype == expected.dtype and np.array_equal(got, expected)


def _grams(rng, k, lead, rank=None):
    X = rng.standard_normal(lead + (40, k)) * 10.0 ** rng.uniform(-6, 6, size=k)
    if rank is not None and rank < k:           # exactly collinear columns: a zero eigenvalue
        X[..., rank:] = X[..., :1] * rng.uniform(0.5, 2.0, size=k - rank)
    return np.swapaxes(X, -1, -2) @ X


def test_pinv_hermitian_is_numpys_to_the_bit():
    from modelgen.identify.dense import pinv_hermitian

    rng = np.random.default_rng(3)
    for k in (1, 2, 3, 4, 6):
        for lead in ((), (1,), (57,)):
            for rank in (None, 1, k - 1):
                A = _grams(rng, k, lead, rank)
                for rcond in (1e-15, 1e-9, 1e-3) + ((rng.uniform(1e-12, 1e-4, size=lead),) if lead else ()):
                    expected = np.linalg.pinv(A, rcond=rcond, hermitian=True)
                    got = pinv_hermitian(A, rcond)
                    assert got.shape == expected.shape and got.tobytes() == expected.tobytes(), (k, lead, rank)
    # a cut that matters: the small direction is dropped, as NumPy drops it
    A = np.diag([1.0, 1e-12])
    assert pinv_hermitian(A, 1e-9)[1, 1] == 0.0 and pinv_hermitian(A, 1e-15)[1, 1] == 1e12


def test_svd_thin_and_eigh_are_numpys_to_the_bit():
    import pytest

    from modelgen.identify.dense import eigh, svd_thin

    rng = np.random.default_rng(4)
    for m, k in ((5, 1), (40, 3), (1500, 4), (3, 3)):
        X = rng.standard_normal((m, k)) * 10.0 ** rng.uniform(-6, 6, size=k)
        for got, expected in zip(svd_thin(X), np.linalg.svd(X, full_matrices=False)):
            assert got.tobytes() == expected.tobytes()
        G = X.T @ X
        for got, expected in zip(eigh(G), np.linalg.eigh(G)):
            assert got.tobytes() == expected.tobytes()
    with pytest.raises(np.linalg.LinAlgError):        # as numpy.linalg.svd: no silent NaN
        svd_thin(np.full((4, 2), np.nan))
    w, v = eigh(np.full((2, 2), np.nan))              # numpy.linalg.eigh returns NaN here, and so does this
    assert np.isnan(w).all() and np.isnan(v).all()


def test_to_parameters_of_one_vector_per_rate_is_the_general_map():
    from modelgen.uq.tasks import prepared_law
    from modelgen.workspace import Workspace

    rng = np.random.default_rng(5)
    workspace = Workspace(("hoffmann_ostermeyer",))
    lib = prepared_law(workspace, workspace.model("hoffmann_ostermeyer")).library
    for scale in (1e-3, 1.0, 1e3):
        coefs = [scale * rng.standard_normal(rate.size) for rate in lib.rates]
        got = lib.to_parameters(coefs)
        expected = lib.to_parameters_reference(coefs)
        assert got.shape == (len(lib.parameters),) and got.tobytes() == expected.tobytes()
        # the general map row by row: the same numbers for a stack of coefficient vectors
        stacked = lib.to_parameters([np.stack([c, 2.0 * c]) for c in coefs])
        assert stacked[0].tobytes() == expected.tobytes()
    zero = [np.zeros(rate.size) for rate in lib.rates]        # 0/0 in the map: NaN, no warning raised
    assert np.array_equal(lib.to_parameters(zero), lib.to_parameters_reference(zero), equal_nan=True)
