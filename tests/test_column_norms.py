"""The regressions' column norms (:func:`modelgen.identify.covariance.column_norms`) are
``numpy.linalg.norm(X, axis=0)`` to the bit, and the Euclidean norms of an independent sum."""

import math

import numpy as np

from modelgen.identify.covariance import column_norms


def test_column_norms_are_numpys_to_the_bit_and_the_plain_sum_of_squares():
    rng = np.random.default_rng(3)
    cases = [rng.normal(size=(5149, 4)) * [1e-3, 1.0, 1e4, 7.0], rng.normal(size=(7, 1)),
             np.asfortranarray(rng.normal(size=(300, 6))), rng.normal(size=(40, 9))[::3, 1::2],
             np.array([[0.0, 1e-200, np.inf], [0.0, 3e-200, 1.0], [0.0, -2e-200, 2.0]]),
             np.array([[np.nan, 3.0], [1.0, 4.0]]), np.zeros((0, 3))]
    for X in cases:
        got = column_norms(X)
        assert np.array_equal(got, np.linalg.norm(X, axis=0), equal_nan=True)
        plain = [math.sqrt(sum(float(v) * float(v) for v in X[:, j])) if X.shape[0] else 0.0
                 for j in range(X.shape[1])]
        np.testing.assert_allclose(got, plain, rtol=1e-13)


def test_compiled_column_norms_are_the_numpy_reductions_bytes():
    """The compiled pass (``dense.column_norms``, ``mg_column_sumsq``) gives the bytes of the
    NumPy reduction for every shape and layout: C-contiguous k >= 2 compiled (rows summed in
    order), a single column, other layouts and empty matrices by NumPy itself."""
    from modelgen.identify import dense

    assert dense._sumsq_kernel() is not None            # the test machine has a C compiler
    rng = np.random.default_rng(11)
    for m in (0, 1, 2, 3, 7, 8, 9, 16, 17, 129, 1000, 5000):
        for k in range(1, 10):
            X = rng.normal(size=(m, k)) * 10.0 ** rng.uniform(-150, 150, size=k)
            for Y in (X, np.asfortranarray(X), rng.normal(size=(m, k + 2))[:, 1:k + 1]):
                assert dense.column_norms(Y).tobytes() == column_norms(Y).tobytes(), (m, k)
    X = np.array([[np.nan, 3.0, 1.0], [1.0, np.inf, 2.0]])
    assert dense.column_norms(X).tobytes() == column_norms(X).tobytes()
    # a row order that matters: one large value among many small ones, summed in row order
    X = np.column_stack([np.r_[1.0, np.full(4999, 1e-8)], np.r_[np.full(4999, 1e-8), 1.0]])
    assert dense.column_norms(X).tobytes() == column_norms(X).tobytes()
