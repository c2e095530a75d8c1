"""The warm path's shortcuts give exactly what the general routines they replace give.

Each shortcut (a neighbour comparison for ``np.unique`` on a sorted grid, a fast FFT
length without scipy, a block diagonal without scipy.linalg, the population's resamples
read from one transformation) is compared with the routine it stands for, bit for bit:
the default study's numbers must not move by them.
"""

from __future__ import annotations

import numpy as np

from modelgen.identify import population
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


def _reference_replicates(x, C, pop, n_replicates, seed, tol, max_iter):
    """The replicates as refitted before: every resample transformed and inverted anew."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED]))
    out = []
    for _ in range(n_replicates):
        rows = rng.integers(0, x.shape[0], x.shape[0])
        try:
            out.append(population.fit_population(x[rows], C[rows], pop.names, pop.log, max_iter=max_iter,
                                                 tol=tol, start=(pop.mean, pop.cov)))
        except (ValueError, np.linalg.LinAlgError):
            continue
    return out


def test_population_replicates_equal_refitting_each_resample():
    """Resamples read from one transformation and inversion are the resamples refitted from
    scratch, to the last bit, including applications that determine only some components
    (several observation patterns) and a log component."""
    rng = np.random.default_rng(4)
    n = 60
    truth = np.column_stack([rng.lognormal(0.0, 0.3, n), rng.normal(2.0, 0.5, n), rng.lognormal(-1.0, 0.2, n)])
    sd = np.array([0.05, 0.1, 0.02])
    x = truth + rng.standard_normal((n, 3)) * sd
    C = np.broadcast_to(np.diag(sd**2), (n, 3, 3)).copy()
    x[::7, 1] = np.nan                       # some applications do not determine p1
    C[::7, 1, :] = np.nan
    C[::7, :, 1] = np.nan
    pop = population.fit_population(x, C, ("a", "b", "c"))
    assert pop.log.tolist() == [True, True, True]
    got = population.replicate_populations(x, C, pop, n_replicates=6, seed=3, tol=1e-4, max_iter=500)
    expected = _reference_replicates(x, C, pop, 6, 3, 1e-4, 500)
    assert len(got) == len(expected) == 6
    for g, e in zip(got, expected):
        assert np.array_equal(g.mean, e.mean) and np.array_equal(g.cov, e.cov)
        assert g.iterations == e.iterations and g.log_likelihood == e.log_likelihood
