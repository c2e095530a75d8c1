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
