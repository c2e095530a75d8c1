"""The hand-written small-matrix eigen kernel against LAPACK (numpy.linalg.eigvals)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from modelgen.codegen import build
from modelgen.codegen.numeric import hurwitz_stable


@pytest.fixture(scope="module")
def kernel():
    return build.kernel()


def kernel_eigvals(kernel, a):
    a = np.ascontiguousarray(a, dtype=np.float64)
    n_mat, n, _ = a.shape
    wr, wi = np.empty((n_mat, n)), np.empty((n_mat, n))
    kernel.mg_eigvals_batch(n_mat, n, a.ctypes.data, wr.ctypes.data, wi.ctypes.data)
    return wr + 1j * wi


def matching_error(lam, ref):
    """Largest distance from each reference eigenvalue to its nearest kernel eigenvalue,
    relative to the spectral radius (set by set)."""
    dist = np.abs(lam[:, :, None] - ref[:, None, :]).min(axis=1)
    return (dist / np.abs(ref).max(axis=1, keepdims=True)).max()


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 10), seed=st.integers(0, 2**32 - 1),
       scale=st.sampled_from([1e-300, 1e-150, 1e-6, 1.0, 1e6, 1e150, 1e300]))
def test_random_matrices_match_lapack(kernel, n, seed, scale):
    rng = np.random.default_rng(seed)
    a = scale * rng.standard_normal((200, n, n))
    lam = kernel_eigvals(kernel, a)
    assert np.isfinite(lam).all()
    assert matching_error(lam, np.linalg.eigvals(a)) < 1e-9


@pytest.mark.parametrize("n", [1, 2, 6])
def test_subnormal_matrices_match_lapack(kernel, n):
    """Entries below DBL_MIN: the prescaling by 2^-e (e = ilogb of the largest, below -1022)
    overflowed to inf and every eigenvalue came out NaN (a Hypothesis case, n = 1, scale 1e-300
    times a small normal draw). Both paths: the one-matrix kernel and the lockstep batch."""
    a = 1e-310 * np.random.default_rng(4).standard_normal((64, n, n))
    lam, ref = kernel_eigvals(kernel, a), np.linalg.eigvals(a)
    assert np.isfinite(lam).all() and matching_error(lam, ref) < 1e-9
    out = np.empty(64)
    kernel.mg_max_real_batch(64, n, np.ascontiguousarray(a).ctypes.data, out.ctypes.data)
    assert np.isfinite(out).all() and np.abs(out - ref.real.max(axis=1)).max() <= 1e-9 * np.abs(ref).max()


def test_badly_scaled_matrices_match_lapack(kernel):
    # balancing matters: rows/columns scaled over 12 orders of magnitude
    rng = np.random.default_rng(1)
    d = 10.0 ** rng.uniform(-6, 6, (500, 6))
    a = d[:, :, None] * rng.standard_normal((500, 6, 6)) / d[:, None, :]
    assert matching_error(kernel_eigvals(kernel, a), np.linalg.eigvals(a)) < 1e-9


def test_sorted_descending_and_conjugate_pairs(kernel):
    a = np.random.default_rng(2).standard_normal((1000, 6, 6))
    lam = kernel_eigvals(kernel, a)
    assert (np.diff(lam.real, axis=1) <= 0).all()
    # conjugate pairs come out exactly conjugate
    assert np.allclose(np.sort_complex(lam), np.sort_complex(lam.conj()), rtol=0, atol=1e-12)


def test_max_real_batch(kernel):
    a = np.random.default_rng(3).standard_normal((5000, 6, 6))
    out = np.empty(5000)
    kernel.mg_max_real_batch(5000, 6, a.ctypes.data, out.ctypes.data)
    ref = np.linalg.eigvals(a).real.max(axis=1)
    assert np.abs(out - ref).max() < 1e-12 * np.abs(np.linalg.eigvals(a)).max()


def max_real_batch(kernel, a, paired, lanes=2):
    a = np.ascontiguousarray(a, dtype=np.float64)
    out = np.empty(len(a))
    lockstep = {2: kernel.mg_max_real2_batch, 4: kernel.mg_max_real4_batch, 8: kernel.mg_max_real8_batch}
    fn = lockstep[lanes] if paired else kernel.mg_max_real_batch
    fn(len(a), a.shape[1], a.ctypes.data, out.ctypes.data)
    return out


@pytest.mark.parametrize("count", [1, 2, 3, 8, 19, 501])
@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 9])
def test_paired_max_real_equals_single(kernel, count, n):
    """Matrices 2k, 2k+1 run in lockstep through mg_max_real2 (odd last one alone), and
    4k..4k+3 through mg_max_real4 (four AVX2 lanes where the CPU has them), 8k..8k+7
    through mg_max_real8 (eight AVX-512 lanes, else narrower). Partners
    of very different scale and structure deflate at different times; an invalid (NaN)
    matrix gives NaN without touching its partner."""
    rng = np.random.default_rng(100 * n + count)
    a = rng.standard_normal((count, n, n)) * 10.0 ** rng.choice([-200, -5, 0, 5, 200], (count, 1, 1))
    if count >= 3:
        a[1] = np.triu(a[1])                     # deflates at once, partner keeps sweeping
        a[2] = 0.0
    if count >= 8:
        a[5, 0, n - 1] = np.nan                  # invalid partner of a valid matrix
        a[6] = np.eye(n)[np.roll(np.arange(n), 1)]
    paired = max_real_batch(kernel, a, True)
    assert np.array_equal(paired, max_real_batch(kernel, a, False), equal_nan=True)
    for lanes in (4, 8):
        assert np.array_equal(max_real_batch(kernel, a, True, lanes=lanes), paired, equal_nan=True)
    valid = np.isfinite(a).all(axis=(1, 2))
    assert np.isnan(paired[~valid]).all() and np.isfinite(paired[valid]).all()
    lam = np.linalg.eigvals(a[valid])
    scale = np.maximum(np.abs(lam).max(axis=1), np.finfo(float).tiny)
    assert (np.abs(paired[valid] - lam.real.max(axis=1)) / scale).max() < 1e-9


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 10), seed=st.integers(0, 2**32 - 1),
       scale=st.sampled_from([1e-300, 1e-150, 1e-6, 1.0, 1e6, 1e150, 1e300]))
def test_paired_max_real_random_matrices(kernel, n, seed, scale):
    rng = np.random.default_rng(seed)
    a = scale * rng.standard_normal((201, n, n))
    paired = max_real_batch(kernel, a, True)
    assert np.array_equal(paired, max_real_batch(kernel, a, False))
    for lanes in (4, 8):
        assert np.array_equal(max_real_batch(kernel, a, True, lanes=lanes), paired)
    lam = np.linalg.eigvals(a)
    assert (np.abs(paired - lam.real.max(axis=1)) / np.abs(lam).max(axis=1)).max() < 1e-9


@pytest.mark.parametrize("name", ["zero", "identity", "upper", "shift", "cycle", "reducible"])
def test_structured_matrices(kernel, name):
    rng = np.random.default_rng(7)
    a = {
        "zero": np.zeros((5, 5)),
        "identity": np.eye(5),
        "upper": np.triu(rng.standard_normal((6, 6))),
        "shift": np.eye(6, k=1),                            # nilpotent: all eigenvalues 0
        "cycle": np.eye(6)[[1, 2, 3, 4, 5, 0]],             # sixth roots of unity
        "reducible": np.block([[rng.standard_normal((3, 3)), rng.standard_normal((3, 3))],
                               [np.zeros((3, 3)), rng.standard_normal((3, 3))]]),
    }[name]
    ref = np.linalg.eigvals(a)
    lam = kernel_eigvals(kernel, a[None])
    scale = max(np.abs(ref).max(), 1.0)
    assert np.abs(lam[0][:, None] - ref[None, :]).min(axis=1).max() <= 1e-12 * scale


def test_nan_input_gives_nan(kernel):
    a = np.eye(4)[None].copy()
    a[0, 1, 2] = np.nan
    assert np.isnan(kernel_eigvals(kernel, a)).all()


def test_known_spectrum(kernel):
    # companion-like block with eigenvalues -1 +- 2i, 0.5, -3
    q = np.random.default_rng(4).standard_normal((4, 4))
    d = np.array([[-1.0, 2.0, 0, 0], [-2.0, -1.0, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, -3.0]])
    a = (q @ d @ np.linalg.inv(q))[None]
    lam = kernel_eigvals(kernel, a)[0]
    assert np.allclose(lam, [0.5, -1 + 2j, -1 - 2j, -3.0], rtol=0, atol=1e-12)


def test_coalescing_eigenvalues_error_is_sqrt_eps(kernel):
    """A defective double eigenvalue (the flutter boundary) is ill-conditioned: a
    perturbation eps*|A| moves it by ~sqrt(eps*|A|). Kernel and LAPACK then disagree by
    that much, but max Re stays within a few sqrt(eps)*|A| of the exact value."""
    rng = np.random.default_rng(5)
    errors = []
    for _ in range(200):
        jordan = np.array([[0.0, 1.0, 0, 0], [0, 0.0, 0, 0], [0, 0, -2.0, 5.0], [0, 0, -5.0, -2.0]])
        jordan[0, 0] = jordan[1, 1] = -0.3      # double eigenvalue -0.3, one Jordan block
        q = rng.standard_normal((4, 4))
        a = q @ jordan @ np.linalg.inv(q)
        out = np.empty(1)
        kernel.mg_max_real_batch(1, 4, np.ascontiguousarray(a[None]).ctypes.data, out.ctypes.data)
        errors.append(abs(out[0] + 0.3) / np.linalg.norm(a, 2))
    errors = np.array(errors)
    assert errors.max() < 50 * np.sqrt(np.finfo(float).eps)
    # genuinely worse than a simple eigenvalue (~eps): the split of the double root is
    # sqrt(eps)-sized whenever it lands along the real axis
    assert np.mean(errors > 1e-11) > 0.1


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 10), seed=st.integers(0, 2**32 - 1))
def test_hurwitz_matches_roots(kernel, n, seed):
    rng = np.random.default_rng(seed)
    roots = rng.standard_normal((300, n)) * 0.5 - 0.2 + 1j * rng.standard_normal((300, n))
    # real polynomials: pair each complex root with its conjugate
    roots[:, 1::2] = roots[:, 0::2][:, : roots[:, 1::2].shape[1]].conj()
    if n % 2:
        roots[:, -1] = roots[:, -1].real
    coef = np.array([np.poly(r).real for r in roots])
    stable_true = roots.real.max(axis=1) < 0
    margin = np.abs(roots.real).min(axis=1) > 1e-6
    out = np.empty(300, dtype=np.int8)
    kernel.mg_hurwitz_batch(300, n, np.ascontiguousarray(coef).ctypes.data, out.ctypes.data)
    assert ((out == 1) == stable_true)[margin].all()
    assert (hurwitz_stable(coef) == stable_true)[margin].all()
    assert (hurwitz_stable(-coef) == stable_true)[margin].all()  # sign of c0 does not matter


def test_polynomial_roots_alternative(kernel):
    rng = np.random.default_rng(6)
    a = rng.standard_normal((500, 6, 6))
    coef = np.ascontiguousarray(np.array([np.poly(m) for m in a]))
    wr, wi = np.empty((500, 6)), np.empty((500, 6))
    kernel.mg_poly_roots_batch(500, 6, coef.ctypes.data, wr.ctypes.data, wi.ctypes.data)
    ref = np.array([np.roots(c) for c in coef])
    assert matching_error(wr + 1j * wi, ref) < 1e-9


def test_a_matrix_on_which_bottom_shifts_cycle_converges_on_every_path(kernel):
    """The Hoffmann state matrix of a set far from the defaults (eigenvalues -7.70 ± 1.02i and
    9.46 ± 1.15i): with exceptional shifts from the window's bottom alone the double-shift
    QR cycled for 60 sweeps without a deflation, and the kernel returned NaN for a valid set
    where LAPACK gives 9.4629 (found by the evaluators' property test, seed 2841). Shifts
    from the top and the bottom by turns, as LAPACK's dlahqr, converge; so does the same
    matrix among partners in every lockstep width."""
    a = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                  [82.43163262, 28.60244269, 1.52807851, 0.0], [-16.20051875, 60.85608054, 0.0, 2.000313]])
    ref = np.linalg.eigvals(a)
    lam = kernel_eigvals(kernel, a[None])[0]
    assert np.abs(lam[:, None] - ref[None, :]).min(axis=1).max() <= 1e-12 * np.abs(ref).max()
    batch = np.stack([a, -a, a.T, 2.0 * a, a, np.eye(4), a, -a, a])
    want = np.linalg.eigvals(batch).real.max(axis=1)
    single = max_real_batch(kernel, batch, False)
    assert np.abs(single - want).max() <= 1e-12 * np.abs(want).max()
    for lanes in (2, 4, 8):
        assert np.array_equal(max_real_batch(kernel, batch, True, lanes=lanes), single)
