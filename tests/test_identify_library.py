"""Libraries from friction laws: terms, coefficient->parameter map (vs sympy), shifts."""

import pickle

import numpy as np
import pytest
import sympy

import modelgen
from modelgen.identify import library as L


@pytest.fixture(scope="module")
def law():
    return modelgen.load_model("hoffmann_ostermeyer").symbolic.friction_law


def test_known_structure_terms_of_ostermeyer(law):
    lib = L.known_structure(law)
    assert lib.states == ("mu", "T_p")
    assert lib.parameters == ("alpha", "beta", "gamma", "delta", "epsilon", "T0")
    assert sorted(lib.term_names(0)) == sorted(["mu", "T_p", "mu*F_n*v_r"])
    assert sorted(lib.term_names(1)) == sorted(["1", "T_p", "F_n*v_r"])


def test_coefficient_map_inverts_the_law_symbolically(law):
    lib = L.known_structure(law)
    syms = {p.name: p for p in law.params}
    coef_of = {}
    for j, rate in enumerate(lib.rates):
        for k, c in enumerate(rate.coefficients):
            coef_of[sympy.Symbol(lib.coefficient_symbol(j, k))] = sympy.sympify(c, locals=syms)
    for name in lib.parameters:
        expr = sympy.sympify(lib.parameter_map[name]).xreplace(coef_of)
        assert sympy.simplify(expr - syms[name]) == 0
    # and the coefficients are those of the expanded rates (|F_n v_r| = F_n v_r when sliding)
    a, b, g, d, e, T0 = law.params
    expected = [{"mu": -a * b, "T_p": a * g, "mu*F_n*v_r": -a},
                {"1": d * T0, "T_p": -d, "F_n*v_r": d * e}]
    for j in range(2):
        for name, c in zip(lib.term_names(j), lib.rates[j].coefficients):
            assert sympy.simplify(sympy.sympify(c, locals=syms) - expected[j][name]) == 0


def test_numeric_round_trip_and_pickle(law):
    lib = pickle.loads(pickle.dumps(L.known_structure(law)))
    p = dict(alpha=1.2e-4, beta=2900.0, gamma=10.1, delta=0.07, epsilon=0.041, T0=111.0)
    val = {"mu": -p["alpha"] * p["beta"], "T_p": p["alpha"] * p["gamma"], "mu*F_n*v_r": -p["alpha"]}
    valT = {"1": p["delta"] * p["T0"], "T_p": -p["delta"], "F_n*v_r": p["delta"] * p["epsilon"]}
    coefs = [np.array([val[n] for n in lib.term_names(0)]), np.array([valT[n] for n in lib.term_names(1)])]
    got = lib.to_parameters(coefs)
    np.testing.assert_allclose(got, [p[k] for k in lib.parameters], rtol=1e-12)
    batch = lib.to_parameters([np.tile(coefs[0], (4, 1)), np.tile(coefs[1], (4, 1))])
    assert batch.shape == (4, 6)


def test_polynomial_library_sizes():
    assert L.polynomial(("mu", "T_p"), "r", degree=2).rates[0].size == 10
    assert L.polynomial(("mu", "T_p"), "r", degree=3).rates[0].size == 20
    assert L.polynomial(("mu", "T_p"), "r", degree=2).term_names(0)[0] == "1"


def test_shift_expansion_is_exact():
    lib = L.polynomial(("mu", "T_p"), "r", degree=3)
    rng = np.random.default_rng(0)
    vals = {"mu": rng.uniform(0.3, 0.5, 50), "T_p": rng.uniform(80, 120, 50), "r": rng.uniform(200, 900, 50)}
    d = np.array([[0.013, -2.5], [-0.02, 4.0]])
    exps = lib.rates[0].exponents
    basis, terms = L.shift_expansion(exps, 2)
    Psi = L.monomials(vals, lib.variables, basis)
    C = L.shift_matrix(terms, len(basis), d)
    for k in range(2):
        shifted = dict(vals, mu=vals["mu"] + d[k, 0], T_p=vals["T_p"] + d[k, 1])
        np.testing.assert_allclose(Psi @ C[k], lib.evaluate(shifted, 0), rtol=1e-10)


def test_a_law_symmetric_in_two_parameters_is_refused_without_solving(tmp_path, monkeypatch):
    """mu' = -alpha (mu - mu_a)(mu - mu_b)(mu - mu_c): the coefficients (-alpha, alpha (a + b + c),
    -alpha (ab + bc + ca), alpha abc) are unchanged when two roots are interchanged, so every
    solution has twins (six: the permutations of the roots) and the map is not unique. sympy's
    solve of that system ran for over 10 minutes (a whole study printed nothing until its timeout);
    the symmetry is now found first and the law refused in one line, sympy.solve never called.
    Ostermeyer's map (no such symmetry) is unchanged."""
    from test_hostile_round10_models import _cubic

    from modelgen.errors import UserError

    law = _cubic(tmp_path).symbolic.friction_law
    monkeypatch.setattr(sympy, "solve", lambda *a, **k: pytest.fail("sympy.solve called"))
    with pytest.raises(UserError, match=r"uniquely \(they are unchanged when mu_a and mu_b are interchanged\)"):
        L._derive_known_structure(law)
    monkeypatch.undo()
    mu_a, mu_b = (next(p for p in law.params if p.name == n) for n in ("mu_a", "mu_b"))
    assert L._interchangeable([sympy.Eq(sympy.Symbol("c"), mu_a - mu_b)], (mu_a, mu_b)) is None
    assert L._interchangeable([sympy.Eq(sympy.Symbol("c"), mu_a * mu_b)], (mu_a, mu_b)) == (mu_a, mu_b)
