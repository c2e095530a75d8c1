"""The reduced model's eigenvalues by LAPACK's double-shift QR (modelgen.fe.hqr) and the band's
eigenvalues by continuation, against scipy.linalg.eigvals on mass-spring chains with a friction
coupling (written here from the equations of motion, not from modelgen's assembly)."""

import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg

import modelgen
from modelgen.fe import continuation, hqr
from modelgen.fe.cea import in_region, open_right
from modelgen.fe.example import write_example


def chain(n, mu, omega=0.0, seed=0):
    """``(M, D, K)`` of a chain of ``n`` masses between two walls: springs k_i, Rayleigh damping,
    a gyroscopic coupling ``omega G`` of neighbouring pairs and a friction coupling of each pair
    (2j, 2j+1): the normal force of one mass drives the other, ``+mu k`` on one side of K only
    (circulatory, not symmetric), which makes the chain flutter for large ``mu``."""
    rng = np.random.default_rng(seed)
    m = rng.uniform(0.5, 2.0, n)
    k = rng.uniform(1e3, 1e5, n + 1)
    K = np.diag(k[:-1] + k[1:]) - np.diag(k[1:-1], 1) - np.diag(k[1:-1], -1)
    pairs = np.arange(0, n - 1, 2)
    K[pairs, pairs + 1] += mu * k[pairs]
    G = np.zeros((n, n))
    G[pairs, pairs + 1], G[pairs + 1, pairs] = 1.0, -1.0
    M = np.diag(m)
    return M, 1e-4 * (K + K.T) / 2 + 0.5 * M + omega * G, K


def first_order(M, D, K):
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ D]])


def matched(got, want):
    """Largest distance of an eigenvalue to the nearest of the other set, both ways, relative
    to the largest modulus."""
    gaps = np.abs(got[:, None] - want[None, :])
    return max(gaps.min(axis=0).max(), gaps.min(axis=1).max()) / np.abs(want).max()


@pytest.fixture
def no_dgeev(monkeypatch):
    """numpy.linalg.eigvals refused: the values must come from dlahqr."""
    def refused(*args, **kwargs):
        raise AssertionError("numpy.linalg.eigvals was called")

    monkeypatch.setattr(hqr.np.linalg, "eigvals", refused)


@pytest.mark.parametrize("n, mu", [(40, 0.0), (60, 0.4), (85, 0.8), (120, 1.5)])
def test_every_eigenvalue_is_scipys_for_chains_with_friction(n, mu):
    assert hqr.available()
    A = np.array([first_order(*chain(n, mu, omega, seed)) for omega, seed in ((0.0, 1), (30.0, 2), (300.0, 3))])
    want = [scipy.linalg.eigvals(a) for a in A]
    got = hqr.eigenvalues(A)
    assert got.shape == (3, 2 * n)
    for g, w in zip(got, want):
        assert matched(g, w) < 1e-11
        assert abs(g.real.max() - w.real.max()) < 1e-12 * np.abs(w).max()
        # a real matrix: the complex ones come in exact conjugate pairs, as dgeev gives them
        assert np.array_equal(np.sort_complex(g[g.imag > 0].conj()), np.sort_complex(g[g.imag < 0]))
    if mu >= 0.8:
        assert max(g.real.max() for g in got) > 0  # the friction coupling flutters: a growing mode is found


def test_dlahqr_is_what_runs_and_a_matrix_does_not_depend_on_the_stack(no_dgeev):
    A = np.array([first_order(*chain(60, 0.5, 10.0 * s, s)) for s in range(4)])
    stacked = hqr.eigenvalues(A)
    for s in range(4):
        assert np.array_equal(hqr.eigenvalues(A[s:s + 1])[0], stacked[s])
        assert np.array_equal(hqr.eigenvalues(A[[3 - s, s]])[1], stacked[s])


def test_eigenvalues_isolated_by_the_balancing_permutation_are_kept(no_dgeev):
    """Rows and columns that hold only their diagonal entry are split off by dgebal's
    permutation (outside ilo..ihi): dlahqr does not compute those, the diagonal holds them."""
    rng = np.random.default_rng(4)
    m = 100
    a = rng.standard_normal((m, m))
    a[[3, 50], :] = 0.0  # rows with only the diagonal: eigenvalues 7 and -2
    a[3, 3], a[50, 50] = 7.0, -2.0
    a[:, [20, 80]] = 0.0  # columns with only the diagonal: 11 and 0.5
    a[20, 20], a[80, 80] = 11.0, 0.5
    got = hqr.eigenvalues(a[None])[0]
    want = scipy.linalg.eigvals(a)
    assert matched(got, want) < 1e-12
    for value in (7.0, -2.0, 11.0, 0.5):
        assert np.abs(got - value).min() < 1e-12


def test_other_sizes_non_finite_entries_and_failures_go_to_dgeev(monkeypatch):
    small = np.array([first_order(*chain(20, 0.3))])  # 40 states: below hqr.SIZES
    assert np.array_equal(hqr.eigenvalues(small), np.linalg.eigvals(small))
    a = np.array([first_order(*chain(50, 0.3))])
    assert np.array_equal(hqr.eigenvalues(a[0]), np.linalg.eigvals(a[0]))  # one matrix, not a stack
    bad = a.copy()
    bad[0, 3, 4] = np.nan
    with pytest.raises(np.linalg.LinAlgError):  # as numpy.linalg.eigvals: not a silent NaN
        hqr.eigenvalues(bad)
    monkeypatch.setattr(hqr._Workspace, "solve", lambda self, functions, a: None)  # LAPACK reports info > 0
    assert np.array_equal(hqr.eigenvalues(a), np.linalg.eigvals(a))
    monkeypatch.setattr(hqr, "_FUNCTIONS", [None])  # no capsules (another scipy)
    assert np.array_equal(hqr.eigenvalues(a), np.linalg.eigvals(a))


REGION = (-50.0, 200.0, 0.0, 600.0)


def test_the_continuations_band_eigenvalues_are_scipys_on_a_chain_family():
    """Sets of a chain family affine in the coefficient (``K(mu) = K0 + mu K1``) and the speed
    (``D(w) = D0 + w G``): every set the continuation accepts has exactly scipy's eigenvalues in
    the reported part of the plane."""
    n = 40
    M, D0, K0 = chain(n, 0.0, 0.0, seed=5)
    K1 = chain(n, 1.0, 0.0, seed=5)[2] - K0
    G = chain(n, 0.0, 1.0, seed=5)[1] - D0
    Mi = np.linalg.inv(M)
    terms = np.zeros((2, n, 2 * n))  # the rows n: of the first-order matrix, per unit coefficient
    terms[0, :, :n] = -Mi @ K1
    terms[1, :, n:] = -Mi @ G
    rng = np.random.default_rng(6)
    coef = np.stack([rng.uniform(0.30, 0.31, 96), rng.uniform(2.0, 2.2, 96)])
    A = np.array([first_order(M, D0 + w * G, K0 + mu * K1) for mu, w in coef.T])
    values, stats = continuation.region_eigenvalues(A, terms, coef, slice(n, 2 * n), REGION)
    assert stats["accepted"] >= 48
    reported = open_right(REGION)
    for v, a in zip(values, A):
        if v is None:
            continue
        want = scipy.linalg.eigvals(a)
        want, got = want[in_region(want, reported)], v[in_region(v, reported)]
        assert got.size == want.size > 0
        assert matched(got, want) < 1e-11
        assert abs(got.real.max() - want.real.max()) < 1e-9


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    paths = write_example(tmp_path_factory.mktemp("fe_hqr"), n_disc=40, n_pad=8)
    model = modelgen.load_model(paths["coulomb"])
    return model.reduced({"Omega": [40.0, 80.0], "mu": [0.3, 0.6]}, (-300.0, 300.0, 0.0, 5000.0), dimension=44)


def test_the_reduced_model_takes_dlahqr_and_one_point_per_call_equals_the_batch(reduced, monkeypatch):
    assert 75 <= reduced.size <= 256
    calls = []
    qr = hqr.eigenvalues
    monkeypatch.setattr(hqr, "eigenvalues", lambda A: calls.append(A.shape[0]) or qr(A))
    sets = {"Omega": np.array([47.0, 55.0, 63.0, 71.0, 77.0]), "mu": np.array([0.35, 0.42, 0.5, 0.58, 0.31])}
    batched = reduced.all_eigenvalues(sets, region=reduced.region)
    one = [reduced.all_eigenvalues({"Omega": w, "mu": m}, region=reduced.region)[0]
           for w, m in zip(sets["Omega"], sets["mu"])]
    A, _ = reduced.state_matrices(sets)
    for b, o, a in zip(batched, one, A):
        assert np.array_equal(b, o)  # a point's eigenvalues do not depend on the other points of the call
        assert b.size == a.shape[0] and matched(b, scipy.linalg.eigvals(a)) < 1e-11
    assert sum(calls) == 2 * len(one)  # every set by dlahqr (no continuation group: too few sets)
    reduced.hqr = False
    try:
        previous = reduced.all_eigenvalues(sets, region=reduced.region)
    finally:
        reduced.hqr = True
    for b, p in zip(batched, previous):  # dgeev, the previous implementation: the same to rounding
        assert matched(b, p) < 1e-11


def test_the_blas_limit_covers_scipys_own_blas_loaded_after_numpy():
    """numpy and scipy wheels each bundle an OpenBLAS; dlahqr's Hessenberg step runs scipy's. A
    limit set up before scipy.linalg was loaded left scipy's library at its own thread count: a
    limit entered once scipy is in use covers it, also after an earlier limit without scipy."""
    code = ("import numpy\n"
            "from modelgen.runtime.blas import blas_threads\n"
            "with blas_threads(1):\n"
            "    pass\n"
            "import scipy.sparse\n"
            "with blas_threads(1):\n"
            "    import scipy.linalg\n"
            "    from threadpoolctl import threadpool_info\n"
            "    print(max(i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "OPENBLAS_NUM_THREADS": "2"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1"
