"""MAD matrices, coupling terms, state matrix and eigenvalues of the shipped models."""

import numpy as np
import pytest
import scipy.linalg
import sympy as sp

import modelgen

RNG = np.random.default_rng(7)


@pytest.fixture(scope="module")
def ostermeyer():
    return modelgen.load_model("hoffmann_ostermeyer")


@pytest.fixture(scope="module")
def coulomb():
    return modelgen.load_model("hoffmann_coulomb")


def random_sets(model, n, spread=0.3):
    return {name: value * RNG.uniform(1 - spread, 1 + spread, n) for name, value in model.parameters.items()}


def test_coupling_magnitudes_equal_paper_eqs_6_to_10(ostermeyer):
    p = random_sets(ostermeyer, 100)
    ev = ostermeyer.evaluator("reference")
    eq = ev.equilibrium(p)
    M, D, K = ev.matrices(p)
    z0, mu0 = eq["x2"], eq["mu"]
    r = -p["k2"] * z0 * p["v_belt"]
    # X = (x1, x2, F_r, mu, T_p): paper rows 4, 5 are indices 3, 4
    np.testing.assert_allclose(np.abs(D[:, 3, 0]), np.abs(p["alpha"] * mu0 * p["k2"] * z0), rtol=1e-12)  # (6)
    np.testing.assert_allclose(np.abs(D[:, 4, 0]), np.abs(p["delta"] * p["epsilon"] * p["k2"] * z0), rtol=1e-12)  # (7)
    np.testing.assert_allclose(np.abs(K[:, 3, 1]), np.abs(p["alpha"] * mu0 * p["k2"] * p["v_belt"]), rtol=1e-12)  # (8)
    np.testing.assert_allclose(np.abs(K[:, 4, 1]), np.abs(p["delta"] * p["epsilon"] * p["k2"] * p["v_belt"]),
                               rtol=1e-12)  # (9)
    np.testing.assert_allclose(K[:, 3, 3], p["alpha"] * (p["beta"] + np.abs(r)), rtol=1e-12)  # (10)
    # signs from eq. (1) (-df/dx in the matrices): opposite to the printed (6)-(9) under r > 0
    assert np.all(D[:, 3, 0] < 0) and np.all(D[:, 4, 0] > 0)
    assert np.all(K[:, 3, 1] < 0) and np.all(K[:, 4, 1] > 0)


def test_mad_matrices_coulomb_equal_paper_eq_4(coulomb):
    p = random_sets(coulomb, 20)
    M, D, K = coulomb.evaluator("reference").matrices(p)
    for i in range(20):
        m, k, k1, k2, mu = (p[n][i] for n in ("m", "k", "k1", "k2", "mu"))
        np.testing.assert_allclose(M[i], np.diag([m, m, 0.0]), rtol=1e-14)
        np.testing.assert_allclose(D[i], np.diag([p["c1"][i], p["c2"][i], 0.0]), rtol=1e-14)
        K_paper = [[k1 + k / 2, -k / 2, 1.0], [-k / 2, k2 + k / 2, 0.0], [0.0, -mu * k2, 1.0]]
        np.testing.assert_allclose(K[i], K_paper, rtol=1e-14)


def finite_pencil_eigenvalues(M, D, K):
    """Finite eigenvalues of det(l^2 M + l D + K) = 0 by the companion linearisation."""
    n = M.shape[0]
    eye, Z = np.eye(n), np.zeros((n, n))
    A = np.block([[Z, eye], [-K, -D]])
    B = np.block([[eye, Z], [Z, M]])
    values = scipy.linalg.eig(A, B, right=False)
    return np.sort_complex(values[np.isfinite(values)])


@pytest.mark.parametrize("name,n_finite", [("hoffmann_coulomb", 4), ("hoffmann_ostermeyer", 6)])
def test_state_matrix_eigenvalues_are_the_finite_mad_eigenvalues(name, n_finite):
    model = modelgen.load_model(name)
    p = random_sets(model, 30)
    ev = model.evaluator("reference")
    assert ev.n_finite == n_finite == model.symbolic.n_finite
    lam = ev.eigenvalues(p)
    M, D, K = ev.matrices(p)
    for i in range(30):
        pencil = finite_pencil_eigenvalues(M[i], D[i], K[i])
        assert pencil.shape == (n_finite,)
        distance = np.abs(lam[i][:, None] - pencil[None, :])
        assert distance.min(axis=1).max() < 1e-8 and distance.min(axis=0).max() < 1e-8
    assert np.all(np.diff(lam.real, axis=1) <= 0)
    np.testing.assert_array_equal(ev.max_real(p), lam[:, 0].real)


def test_state_matrix_is_the_jacobian_of_the_nonlinear_rhs(ostermeyer):
    sym = ostermeyer.symbolic
    f = sp.lambdify([list(sym.states), list(sym.params)], list(sym.rhs), modules="numpy")
    ev = ostermeyer.evaluator("reference")
    p = {k: float(v) for k, v in ostermeyer.parameters.items()}
    eq = ev.equilibrium(p)
    y0 = np.array([0.0 if str(s).endswith("_dot") else eq[str(s)][0] for s in sym.states])
    pv = list(p.values())
    h = 1e-6
    J = np.empty((len(y0), len(y0)))
    for j in range(len(y0)):
        e = np.zeros(len(y0))
        e[j] = h * max(1.0, abs(y0[j]))
        J[:, j] = (np.array(f(y0 + e, pv)) - np.array(f(y0 - e, pv))) / (2 * e[j])
    np.testing.assert_allclose(ev.state_matrix(p)[0], J, rtol=1e-6, atol=1e-7)


def crossing(ev, params, lo, hi, tol=1e-10, threshold=0.0):
    """mu where max Re(lambda) rises through threshold (bisection)."""
    f = lambda mu: ev.max_real({**params, "mu": mu}, neutral=False)[0] - threshold  # noqa: E731
    assert f(lo) <= 0 < f(hi)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) <= 0 else (lo, mid)
    return 0.5 * (lo + hi)


def test_coulomb_loses_stability_between_0_35_and_0_40(coulomb):
    ev = coulomb.evaluator("reference")
    mu = np.linspace(0.30, 0.45, 151)
    re = ev.max_real({"mu": mu})
    assert re[mu <= 0.35].max() < 0 and re[mu >= 0.40].min() > 0
    mu_s = crossing(ev, {}, 0.35, 0.40)
    assert 0.35 < mu_s < 0.40


def test_undamped_coulomb_crossing_is_the_flutter_boundary(coulomb):
    ev = coulomb.evaluator("reference")
    d = dict(coulomb.parameters)
    K11, K22 = d["k1"] + d["k"] / 2, d["k2"] + d["k"] / 2
    K12 = K21 = -d["k"] / 2
    # With c1 = c2 = 0 and F_r = mu*k2*x2 the system is m x'' + [[K11, K12 + mu k2], [K21, K22]] x = 0;
    # omega^2 = eigenvalues of that matrix / m turn complex (flutter) when its discriminant
    # (K11 - K22)^2 + 4 (K12 + mu k2) K21 changes sign:
    mu_c = -((K11 - K22) ** 2 + 4 * K12 * K21) / (4 * K21 * d["k2"])
    undamped = {"c1": 0.0, "c2": 0.0}
    # below mu_c every eigenvalue is on the imaginary axis (a marginal set: counted stable, at
    # minus its round-off bound), above it one pair has Re > 0
    assert abs(ev.max_real({**undamped, "mu": mu_c * 0.99}, neutral=False)[0]) < 1e-9
    assert -1e-9 < ev.max_real({**undamped, "mu": mu_c * 0.99})[0] < 0
    assert ev.max_real({**undamped, "mu": mu_c * 1.01})[0] > 1e-3
    mu_num = crossing(ev, undamped, 0.5 * mu_c, 1.5 * mu_c, threshold=1e-6)
    assert mu_num == pytest.approx(mu_c, rel=1e-6)


def test_coupling_dictionary_names_and_shapes(ostermeyer, coulomb):
    c = ostermeyer.symbolic.coupling
    assert c["df_mu_dxdot"].shape == (2, 2) and c["df_mu_dx"].shape == (2, 2) and c["df_x_dmu"].shape == (2, 1)
    x2_0, = [s for s in ostermeyer.symbolic.equilibrium_symbols if str(s) == "x2_0"]
    k2 = [s for s in ostermeyer.symbolic.params if str(s) == "k2"][0]
    assert sp.simplify(c["df_x_dmu"][0] + k2 * x2_0) == 0  # friction force on x1 is mu*F_n = -mu*k2*x2
    assert coulomb.symbolic.coupling["df_mu_dx"].shape == (0, 2)


def test_backends(coulomb):
    from modelgen.errors import UserError
    from modelgen.reference import ReferenceEvaluator

    assert isinstance(coulomb.evaluator("reference"), ReferenceEvaluator)
    with pytest.raises(UserError, match="unknown backend"):
        coulomb.evaluator("fortran")
    auto = coulomb.evaluator("auto")
    mu = np.linspace(0.2, 0.6, 9)
    np.testing.assert_allclose(auto.max_real({"mu": mu}), coulomb.evaluator("reference").max_real({"mu": mu}),
                               rtol=1e-9, atol=1e-12)
