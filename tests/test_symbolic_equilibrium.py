"""Steady state of the shipped models against the nonlinear system and the paper's eqs. (11)-(17)."""

import numpy as np
import pytest
import sympy as sp

import modelgen

RNG = np.random.default_rng(20191213)


@pytest.fixture(scope="module", params=["hoffmann_coulomb", "hoffmann_ostermeyer"])
def model(request):
    return modelgen.load_model(request.param)


def random_sets(model, n=1000, spread=0.3):
    return {name: value * RNG.uniform(1 - spread, 1 + spread, n) for name, value in model.parameters.items()}


def nonlinear_rhs(model):
    sym = model.symbolic
    return sp.lambdify(list(sym.states) + list(sym.params), list(sym.rhs), modules="numpy")


def test_equilibrium_residual_of_nonlinear_system(model):
    params = random_sets(model)
    ev = model.evaluator("reference")
    eq = ev.equilibrium(params)
    valid, reason = ev.validity(params)
    assert valid.all(), set(reason)
    sym = model.symbolic
    n = len(valid)
    states = []
    for s in sym.states:
        name = str(s)
        states.append(np.zeros(n) if name.endswith("_dot") else eq[name])
    rhs = nonlinear_rhs(model)(*states, *[params[p] for p in model.parameters])
    residual = np.max(np.abs(np.array([np.broadcast_to(r, (n,)) for r in rhs])), axis=0)
    assert residual.shape == (1000,)
    assert residual.max() < 1e-10


def test_ostermeyer_equilibrium_equals_paper_eqs_13_14():
    model = modelgen.load_model("hoffmann_ostermeyer")
    p = random_sets(model, 200)
    eq = model.evaluator("reference").equilibrium(p)
    r = -p["k2"] * eq["x2"] * p["v_belt"]  # eq. (17)
    T_p0 = p["T0"] + p["epsilon"] * np.abs(r)  # eq. (13)
    mu0 = p["gamma"] * T_p0 / (p["beta"] + np.abs(r))  # eq. (14)
    np.testing.assert_allclose(eq["T_p"], T_p0, rtol=1e-12)
    np.testing.assert_allclose(eq["mu"], mu0, rtol=1e-12)


def test_ostermeyer_x0_equals_paper_eq_12_and_corrected_eqs_11_15_16():
    model = modelgen.load_model("hoffmann_ostermeyer")
    p = random_sets(model, 200)
    eq = model.evaluator("reference").equilibrium(p)
    K11 = p["k1"] + p["k"] / 2
    K22 = p["k2"] + p["k"] / 2
    K12 = -p["k"] / 2
    m, g, k2, v = p["m"], p["g"], p["k2"], p["v_belt"]
    z0 = eq["x2"]
    np.testing.assert_allclose(eq["x1"], -z0 * K22 / K12 - m * g / K12, rtol=1e-11)  # eq. (12)
    P = K12 - K11 * K22 / K12
    den = v * k2 * (k2 * p["gamma"] * p["epsilon"] + P)
    # eqs. (15)-(16) as printed: A with +K11/K12*m*g*k2*v, B with K22
    A_paper = (P * p["beta"] + k2 * p["gamma"] * p["T0"] - K11 / K12 * m * g * k2 * v) / den
    B_paper = (K22 / K12 * m * g * p["beta"]) / den
    # consistent derivation: z0 solves z^2 + A z + B = 0 with
    A = -(P * p["beta"] + k2 * p["gamma"] * p["T0"] + K11 / K12 * m * g * k2 * v) / den
    B = (K11 / K12 * m * g * p["beta"]) / den
    np.testing.assert_allclose(z0, -A / 2 - np.sqrt((A / 2) ** 2 - B), rtol=1e-11)  # eq. (11), corrected A, B
    z_paper = -A_paper / 2 - np.sqrt((A_paper / 2) ** 2 - B_paper + 0j)
    assert np.all(np.abs(z_paper - z0) > 1e-3 * np.abs(z0))  # the printed (15)-(16) do not solve the system


def test_ostermeyer_default_operating_point():
    eq = modelgen.load_model("hoffmann_ostermeyer").evaluator("reference").equilibrium()
    r = -18.0 * eq["x2"][0]
    assert eq["mu"][0] == pytest.approx(0.4, abs=5e-4)
    assert r == pytest.approx(7.52, abs=0.01)
    assert eq["T_p"][0] == pytest.approx(20 + 10 * r, rel=1e-12)


def test_coulomb_equilibrium_is_the_linear_solve():
    model = modelgen.load_model("hoffmann_coulomb")
    p = random_sets(model, 50)
    eq = model.evaluator("reference").equilibrium(p)
    for i in range(50):
        K11 = p["k1"][i] + p["k"][i] / 2
        K22 = p["k2"][i] + p["k"][i] / 2
        K12 = -p["k"][i] / 2
        # F_r = mu*k2*x2 moved into the stiffness: [[K11, K12 + mu k2], [K21, K22]] x = [0, -m g]
        Keff = np.array([[K11, K12 + p["mu"][i] * p["k2"][i]], [K12, K22]])
        x = np.linalg.solve(Keff, [0.0, -p["m"][i] * p["g"][i]])
        np.testing.assert_allclose([eq["x1"][i], eq["x2"][i]], x, rtol=1e-12)
        assert eq["F_r"][i] == pytest.approx(p["mu"][i] * p["k2"][i] * x[1], rel=1e-12)


def test_invalid_sets_are_nan_not_exceptions():
    ev = modelgen.load_model("hoffmann_ostermeyer").evaluator("reference")
    params = {"v_belt": [1.0, -1.0, 0.0]}
    valid, reason = ev.validity(params)
    assert valid.tolist() == [True, False, False]
    assert all(reason[1:] != "")
    assert np.isnan(ev.max_real(params)[1:]).all()
    M, D, K = ev.matrices(params)
    assert np.isnan(K[1:]).all() and np.isfinite(K[0]).all()
    assert np.isnan(ev.equilibrium(params)["mu"][1:]).all()
