"""Sparse regression: exact Ostermeyer support from noise-free data with the full library."""

import numpy as np
import pytest

import modelgen
from modelgen.identify.bands import simulator
from modelgen.identify.library import polynomial
from modelgen.identify.sparse import SparseRegression
from modelgen.identify.tvr import smooth

TRUE = np.array([1e-4, 3000.0, 10.7, 0.08, 0.04, 110.0])   # alpha beta gamma delta epsilon T0


@pytest.fixture(scope="module")
def noise_free():
    """200 s of the Ostermeyer law driven by a varying friction power, sampled at 100 Hz."""
    law = modelgen.load_model("hoffmann_ostermeyer").symbolic.friction_law
    dt = 0.01
    t = np.arange(0.0, 200.0, dt)
    r = 250 + 2250 * (0.5 - 0.5 * np.cos(2 * np.pi * t / 80)) ** 2 + 300 * np.sin(2 * np.pi * t / 13) ** 2
    Fn = np.full_like(t, 300.0)
    mu, T = simulator(law).simulate(TRUE, [0.3, 60.0], np.array([Fn, r / Fn]), dt)
    return dt, r, mu, T


@pytest.mark.parametrize("degree", [2, 3])
def test_recovers_exact_ostermeyer_support_with_tvr_derivatives(noise_free, degree):
    dt, r, mu, T = noise_free
    mus, dmu = smooth(mu, dt, 1e-5, tol=1e-6)
    Ts, dT = smooth(T, dt, 1e-5, tol=1e-6)
    lib = polynomial(("mu", "T_p"), "r", degree=degree)
    Theta = lib.evaluate({"mu": mus, "T_p": Ts, "r": r}, 0)
    model = SparseRegression().fit(Theta, np.column_stack([dmu, dT]))
    names = lib.term_names(0)
    support = [sorted(names[k] for k in np.flatnonzero(model.support_[j])) for j in range(2)]
    assert support == [sorted(["mu", "T_p", "mu*r"]), sorted(["1", "T_p", "r"])]
    a, b, g, d, e, T0 = TRUE
    want = np.zeros((2, len(names)))
    want[0, names.index("mu")], want[0, names.index("T_p")], want[0, names.index("mu*r")] = -a * b, a * g, -a
    want[1, names.index("1")], want[1, names.index("T_p")], want[1, names.index("r")] = d * T0, -d, d * e
    np.testing.assert_allclose(model.coef_, want, rtol=1e-3, atol=0)
    pred = model.predict(Theta)
    assert pred.shape == (mu.size, 2)
    assert model.condition_number_ > 100      # the library is far from orthogonal


def test_fixed_threshold_and_single_target():
    rng = np.random.default_rng(0)
    X = rng.standard_normal((500, 6))
    y = 2.0 * X[:, 1] - 0.5 * X[:, 4] + 1e-3 * rng.standard_normal(500)
    m = SparseRegression(threshold=0.05).fit(X, y)
    assert m.coef_.shape == (6,)
    np.testing.assert_array_equal(m.support_, [False, True, False, False, True, False])
    np.testing.assert_allclose(m.coef_[[1, 4]], [2.0, -0.5], atol=2e-4)
    searched = SparseRegression().fit(X, y)
    np.testing.assert_array_equal(searched.support_, m.support_)


def test_penalty_weight_of_eq21_trades_terms_for_fit():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((2000, 5))
    y = X[:, 0] + 0.1 * X[:, 1] + 0.01 * X[:, 2] + 1e-4 * rng.standard_normal(2000)
    counts = [np.count_nonzero(SparseRegression(epsilon=eps).fit(X, y).support_)
              for eps in (1e-9, 1e-5, 1e-3, 0.1, 1.0)]
    # dropping x2 costs ~1e-4 of relative error, x1 ~1e-2, x0 ~1: the penalty decides
    assert counts == [3, 3, 2, 1, 0]
