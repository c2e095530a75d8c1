"""Time-domain checks: the nonlinear generated rhs against the eigenvalues; the law simulator."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import modelgen
from modelgen.codegen.simulate import simulate_batch, simulate_law
from modelgen.errors import UserError


@pytest.fixture(scope="module")
def ostermeyer():
    model = modelgen.load_model("hoffmann_ostermeyer")
    return model, model.evaluator("c")


def measured_growth(ev, params, t_end):
    """Integrate the nonlinear model from equilibrium + a small push along the leading
    mode; return the fitted growth rate of that mode's amplitude and the predicted one."""
    eq = ev.equilibrium(params)
    y0 = np.array([0.0 if n.endswith("_dot") else eq[n][0] for n in ev.state_names])
    A = ev.state_matrix(params)[0]
    lam, right = np.linalg.eig(A)
    lead = np.argmax(lam.real)
    left = np.linalg.inv(right)[lead]                      # left eigenvector of the leading mode
    push = 1e-6 * np.real(right[:, lead]) / np.abs(right[:, lead]).max()
    t = np.linspace(0.0, t_end, 2001)
    sol = solve_ivp(lambda _, y: ev.rhs(y, params), (0.0, t_end), y0 + push, t_eval=t,
                    method="DOP853", rtol=1e-11, atol=1e-15)
    amplitude = np.abs(left @ (sol.y - y0[:, None]))
    slope = np.polyfit(t, np.log(amplitude), 1)[0]
    return slope, ev.max_real(params)[0]


def test_unstable_set_grows_at_predicted_rate(ostermeyer):
    _, ev = ostermeyer
    slope, predicted = measured_growth(ev, {"alpha": 1.0}, 30.0)
    assert predicted > 0.1
    assert abs(slope - predicted) <= 0.02 * predicted


def test_stable_set_decays_at_predicted_rate(ostermeyer):
    _, ev = ostermeyer
    slope, predicted = measured_growth(ev, {"c1": 1.5, "c2": 1.5}, 10.0)
    assert predicted < -0.1 and slope < 0
    assert abs(slope - predicted) <= 0.02 * abs(predicted)


def test_equilibrium_is_a_rest_point_of_the_nonlinear_rhs(ostermeyer):
    model, ev = ostermeyer
    rng = np.random.default_rng(0)
    params = {k: v * rng.uniform(0.7, 1.3, 100) for k, v in model.parameters.items()}
    eq = ev.equilibrium(params)
    y = np.array([np.zeros(100) if n.endswith("_dot") else eq[n] for n in ev.state_names])
    scale = np.abs(y).max(axis=0) + 1
    assert (np.abs(ev.rhs(y, params)).max(axis=0) / scale < 1e-12).all()


def law_inputs(steps=3001, dt=0.01):
    t = np.arange(steps) * dt
    return t, np.vstack([10 + 2 * np.sin(t), 1 + 0.1 * np.cos(3 * t)])


def test_law_simulation_matches_adaptive_integrator(ostermeyer):
    model, _ = ostermeyer
    law = {k: model.parameters[k] for k in ("alpha", "beta", "gamma", "delta", "epsilon", "T0")}
    t, u = law_inputs()
    states = simulate_law("ostermeyer", law, [0.3, 20.0], u, 0.01)
    al, be, ga, de, ep, T0 = law.values()

    def rates(tt, s):
        r = abs((10 + 2 * np.sin(tt)) * (1 + 0.1 * np.cos(3 * tt)))
        return [-al * ((be + r) * s[0] - ga * s[1]), -de * (s[1] - T0 - ep * r)]

    ref = solve_ivp(rates, (0, t[-1]), [0.3, 20.0], t_eval=t, rtol=1e-12, atol=1e-12).y
    # the scheme interpolates the sampled inputs linearly: error O(dt^2 |u''|)
    assert np.abs(states - ref).max() / np.abs(ref).max() < 1e-5
    # constant inputs: the matrix-exponential steps are exact against the closed-form steady state
    const = simulate_law(model, law, [0.3, 20.0], np.vstack([np.full(20001, 10.0), np.ones(20001)]), 0.01)
    T_ss = T0 + ep * 10.0
    assert abs(const[1, -1] - T_ss) < 1e-9 * T_ss
    assert abs(const[0, -1] - ga * T_ss / (be + 10.0)) < 1e-9


def test_law_simulation_c_numpy_and_batch_agree(ostermeyer):
    model, _ = ostermeyer
    _, u = law_inputs(501)
    rng = np.random.default_rng(2)
    names = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")
    q = np.array([[model.parameters[k] for k in names]]) * rng.uniform(0.8, 1.2, (4, 6))
    x0 = np.array([[0.3, 20.0]]) * rng.uniform(0.8, 1.2, (4, 2))
    uu = np.stack([u * f for f in rng.uniform(0.8, 1.2, 4)])
    c = simulate_batch(model, q, x0, uu, 0.01, backend="c")
    one = simulate_law(model, q[2], x0[2], uu[2], 0.01)
    n = simulate_batch(model, q, x0, uu, 0.01, backend="numpy")     # the prefix scan in NumPy
    assert c.shape == (4, 2, 501)
    assert np.abs(c - n).max() <= 1e-12 * np.abs(n).max()
    assert np.array_equal(one, c[2])


def test_law_simulation_errors(ostermeyer):
    model, _ = ostermeyer
    with pytest.raises(UserError, match="inputs"):
        simulate_law(model, {}, [0.3, 20.0], np.ones(10), 0.01)
    with pytest.raises(UserError, match="unknown friction-law parameter"):
        simulate_law(model, {"m": 1.0}, [0.3, 20.0], np.ones((2, 10)), 0.01)
    with pytest.raises(UserError, match="dt"):
        simulate_law(model, {}, [0.3, 20.0], np.ones((2, 10)), 0.0)
    with pytest.raises(UserError, match="unknown backend"):
        simulate_law(model, {}, [0.3, 20.0], np.ones((2, 10)), 0.01, backend="fortran")
    with pytest.raises(UserError, match="no such law file"):
        simulate_law("no_such_law", {}, [0.3, 20.0], np.ones((2, 10)), 0.01)
