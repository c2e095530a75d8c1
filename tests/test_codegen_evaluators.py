"""Generated evaluators (C, NumPy) against the sympy reference and against each other."""

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import modelgen
from modelgen.errors import UserError

MODELS = ("hoffmann_coulomb", "hoffmann_ostermeyer")


@pytest.fixture(scope="module", params=MODELS)
def trio(request):
    model = modelgen.load_model(request.param)
    return model, model.evaluator("c"), model.evaluator("numpy"), model.evaluator("reference")


def sample(model, seed, n=64, spread=0.3):
    rng = np.random.default_rng(seed)
    return {k: v * rng.uniform(1 - spread, 1 + spread, n) for k, v in model.parameters.items()}


def close(a, b, rtol=1e-12):
    """Relative agreement, each entry measured against its typical magnitude over the
    sample (RMS over sets): entries such as k/2 - k2*mu_0 pass through zero, where an
    entry-by-entry relative error only measures float64 cancellation."""
    a, b = np.asarray(a), np.asarray(b)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    a, b = np.nan_to_num(a), np.nan_to_num(b)
    typical = np.sqrt(np.mean(b**2, axis=0))
    typical[typical == 0] = 1.0
    return np.all(np.abs(a - b) <= rtol * typical)


def test_backends(trio):
    model, c, npy, _ = trio
    assert c.backend == "c" and npy.backend == "numpy"
    assert c.parameter_names == tuple(model.parameters)
    assert c.n_finite == (4 if model.name == "hoffmann_coulomb" else 6)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_equilibrium_and_matrices_agree(trio, seed):
    model, c, npy, ref = trio
    params = sample(model, seed)
    eq = [np.array(list(ev.equilibrium(params).values())).T for ev in (c, npy, ref)]
    assert close(eq[0], eq[2]) and close(eq[1], eq[2])
    for name in ("state_matrix",):
        out = [getattr(ev, name)(params) for ev in (c, npy, ref)]
        assert close(out[0], out[2]) and close(out[1], out[2])
    mats = [np.stack(ev.matrices(params), axis=1) for ev in (c, npy, ref)]
    assert close(mats[0], mats[2]) and close(mats[1], mats[2])


def test_against_exact_sympy(trio):
    """A few sets evaluated by sympy itself at 30 digits (no lambdify in between)."""
    model, c, npy, _ = trio
    sym = model.symbolic
    params = sample(model, 11, n=3)
    exact_A, exact_eq = [], []
    for i in range(3):
        values = {s: sp.Float(params[str(s)][i], 30) for s in sym.params}
        eq = {e: sp.sympify(sym.equilibrium[e]).xreplace(values).evalf(30) for e in sym.equilibrium_symbols}
        exact_A.append(np.array(sym.A.xreplace(values).xreplace(eq).evalf(30).tolist(), dtype=float))
        exact_eq.append([float(eq[e]) for e in sym.equilibrium_symbols])
    for ev in (c, npy):
        assert close(ev.state_matrix(params), np.array(exact_A))
        assert close(np.array(list(ev.equilibrium(params).values())).T, np.array(exact_eq))


def test_eigenvalues_and_stability(trio):
    model, c, npy, ref = trio
    params = sample(model, 3, n=2000)
    lam_c, lam_n = c.eigenvalues(params), npy.eigenvalues(params)
    A = ref.state_matrix(params)
    lam_ref = np.linalg.eigvals(A)
    dist = np.abs(lam_c[:, :, None] - lam_ref[:, None, :]).min(axis=1)
    assert (dist / np.abs(lam_ref).max(axis=1, keepdims=True)).max() < 1e-9
    assert np.abs(lam_c - lam_n).max() / np.abs(lam_n).max() < 1e-9
    mr = c.max_real(params)
    assert np.allclose(mr, lam_c[:, 0].real, rtol=0, atol=1e-13)
    assert np.allclose(npy.max_real(params), mr, rtol=0, atol=1e-10)
    margin = np.abs(mr) > 1e-8
    assert (c.is_stable(params) == (mr < 0))[margin].all()
    assert (npy.is_stable(params) == (mr < 0))[margin].all()
    assert 0 < (mr < 0).sum() < len(mr) or model.name == "hoffmann_ostermeyer"


def test_char_poly_roots_are_eigenvalues(trio):
    model, c, npy, _ = trio
    params = sample(model, 4, n=50)
    coef = c.char_poly(params)
    assert np.allclose(coef[:, 0], 1.0)
    assert close(npy.char_poly(params), coef)
    lam = c.eigenvalues(params)
    for k in range(50):
        roots = np.roots(coef[k])
        assert np.abs(np.sort_complex(roots) - np.sort_complex(lam[k])).max() < 1e-7 * np.abs(lam[k]).max()


def test_coulomb_stability_boundary():
    ev = modelgen.load_model("hoffmann_coulomb").evaluator("c")
    mr = ev.max_real({"mu": [0.35, 0.40]})
    assert mr[0] < 0 < mr[1]


def test_modes(trio):
    model, c, _, _ = trio
    freq, zeta = c.modes({})
    lam = c.eigenvalues({})[0]
    assert np.allclose(freq[0], np.abs(lam.imag) / (2 * np.pi))
    assert np.allclose(zeta[0], -lam.real / np.abs(lam))


def test_invalid_sets_give_nan_and_reason(trio):
    model, c, npy, _ = trio
    params = {"g": np.array([9.81, -9.81, 9.81])}  # preload pulls the mass off the belt
    ref_valid, ref_reason = trio[3].validity(params)
    for ev in (c, npy):
        valid, reason = ev.validity(params)
        assert valid.tolist() == [True, False, True] == ref_valid.tolist()
        assert reason[0] == "" and reason[1] != "" and reason[1] == ref_reason[1]
        assert np.isnan(ev.max_real(params)[1]) and np.isfinite(ev.max_real(params)[[0, 2]]).all()
        assert np.isnan(ev.eigenvalues(params)[1]).all()
        assert np.isnan(ev.state_matrix(params)[1]).all()
        assert np.isnan(ev.matrices(params)[0][1]).all()
        assert np.isnan(ev.equilibrium(params)["x2"][1])
        assert not ev.is_stable(params)[1]


def test_wrong_sign_or_non_finite_law_parameters_are_invalid_with_the_reason(trio):
    """A friction-law parameter of the wrong sign for the law's declared admissible region
    (a negative coefficient of friction reverses the friction force: Coulomb at mu = -0.3
    evaluates as a stable brake) and a NaN parameter are invalid sets with the reason, on
    every backend; mu = 0 (the region's closed end) and the other sets keep their values."""
    model, c, npy, ref = trio
    name = "mu" if model.name == "hoffmann_coulomb" else "alpha"
    values = np.array([0.3, -0.3, np.nan, 0.0]) * (1 if name == "mu" else 1 / 3)
    params = {name: values}
    expected = ["", f"outside the friction law's admissible region ({name} < 0)", f"parameter {name} is not finite", ""]
    good = model.evaluator("reference").max_real({name: values[[0, 3]]})
    for ev in (c, npy, ref):
        valid, reason = ev.validity(params)
        assert reason.tolist() == expected and valid.tolist() == [True, False, False, True]
        lam = ev.max_real(params)
        assert np.isnan(lam[[1, 2]]).all() and np.allclose(lam[[0, 3]], good, rtol=1e-10)
        assert np.isnan(ev.eigenvalues(params)[[1, 2]]).all()
        assert np.isnan(ev.equilibrium(params)["x2"][[1, 2]]).all()
        assert not ev.is_stable(params)[[1, 2]].any()


@pytest.mark.parametrize("count", [1, 2, 4, 5, 8, 9, 17, 601])
def test_paired_max_real(trio, count):
    """max_real runs sets 8k..8k+7 through the lockstep kernel: the same numbers as the
    single path (eigenvalues), for full and partial groups, with an invalid set in a group."""
    model, c, _, _ = trio
    params = sample(model, 11, n=count)
    params["g"][count // 2] *= -1.0
    valid = c.validity(params)[0]
    assert not valid[count // 2]
    mr = c.max_real(params)
    assert np.array_equal(np.isnan(mr), ~valid)
    assert np.array_equal(mr[valid], c.eigenvalues(params)[valid].real.max(axis=1))
    if count == 1:
        return
    lam = np.linalg.eigvals(c.state_matrix(params)[valid])
    assert (np.abs(mr[valid] - lam.real.max(axis=1)) / np.abs(lam).max(axis=1)).max() < 1e-9


def test_parameter_errors(trio):
    model, c, _, _ = trio
    with pytest.raises(UserError, match="unknown parameter"):
        c.max_real({"nope": 1.0})
    with pytest.raises(UserError, match="length"):
        c.max_real({"m": [1.0, 2.0], "k": [1.0, 2.0, 3.0]})
    with pytest.raises(UserError, match="backend"):
        model.evaluator("fortran")


def test_rhs_jacobian_finite_difference_linearisation(trio):
    """Eigenvalues of the finite-difference Jacobian of the generated nonlinear rhs at the
    generated equilibrium equal the evaluator's eigenvalues."""
    model, c, npy, _ = trio
    params = sample(model, 5, n=5, spread=0.2)
    eq = c.equilibrium(params)
    names = c.state_names
    lam = c.eigenvalues(params)
    for i in range(5):
        one = {k: v[i] for k, v in params.items()}
        y0 = np.array([0.0 if n.endswith("_dot") else eq[n][i] for n in names])
        assert np.abs(c.rhs(y0, one)).max() < 1e-10
        h = 1e-6 * np.maximum(np.abs(y0), 1e-2)
        cols = [(c.rhs(y0 + h[j] * np.eye(len(y0))[j], one) - c.rhs(y0 - h[j] * np.eye(len(y0))[j], one))
                / (2 * h[j]) for j in range(len(y0))]
        fd = np.array(cols).T
        assert np.allclose(c.jacobian(y0, one), fd, rtol=1e-6, atol=1e-6)
        assert np.allclose(npy.jacobian(y0, one), c.jacobian(y0, one), rtol=1e-13, atol=1e-13)
        lam_fd = np.linalg.eigvals(fd)
        dist = np.abs(lam[i][:, None] - lam_fd[None, :]).min(axis=0)
        assert dist.max() < 1e-6 * np.abs(lam[i]).max()


def test_results_do_not_depend_on_thread_count(trio):
    model, c, _, _ = trio
    params = sample(model, 9, n=5000)
    try:
        c.set_threads(1)
        one = c.eigenvalues(params), c.max_real(params), c.is_stable(params)
        c.set_threads(2)
        two = c.eigenvalues(params), c.max_real(params), c.is_stable(params)
    finally:
        c.set_threads(0)
    for a, b in zip(one, two):
        assert np.array_equal(a, b, equal_nan=True) if a.dtype != bool else np.array_equal(a, b)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_validity_agrees_on_wide_ranges(trio, seed):
    """Far from the defaults many sets are invalid; all backends flag the same sets with
    the same reason and put NaN exactly there."""
    model, c, npy, ref = trio
    rng = np.random.default_rng(seed)
    params = {k: v * rng.uniform(-1.0, 3.0, 300) for k, v in model.parameters.items()}
    valid_r, reason_r = ref.validity(params)
    assert 0 < valid_r.sum() < len(valid_r)
    for ev in (c, npy):
        valid, reason = ev.validity(params)
        assert np.array_equal(valid, valid_r)
        assert np.array_equal(reason, reason_r)
        mr = ev.max_real(params)
        assert np.array_equal(np.isnan(mr), ~valid)
