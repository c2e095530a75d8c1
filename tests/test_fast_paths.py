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
