"""The friction law as a compiled unit (``lawsim.unit``) and the one integrator (``lawsim.exponential``)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from modelgen import paths
from modelgen.codegen.simulate import simulate_law
from modelgen.identify.bands import simulator
from modelgen.lawsim import exponential, stiff
from modelgen.lawsim.unit import law_unit
from modelgen.symbolic.derive import friction_law
from modelgen.symbolic.spec import read_law

RSF = Path(__file__).parent / "data" / "rsfmodel"
OSTERMEYER = (0.1, 10.0, 0.0736, 0.5, 10.0, 20.0)


def _inputs(T: int, dt: float):
    t = np.arange(T) * dt
    return t, np.vstack([10 + 2 * np.sin(t), 1 + 0.1 * np.cos(3 * t)])


def _edited_ostermeyer(tmp_path) -> Path:
    """The shipped Ostermeyer law file under its own name, with the temperature relaxing twice as fast."""
    text = (paths.models_dir() / "ostermeyer.toml").read_text()
    rate = 'rate = "-delta*(T_p - T0 - epsilon*abs(r))"'
    edited = text.replace(rate, rate.replace("-delta", "-2*delta"))
    assert edited != text
    path = tmp_path / "ostermeyer.toml"
    path.write_text(edited)
    return path


def test_an_edited_law_with_a_shipped_name_is_simulated_with_its_own_equations(tmp_path):
    edited = _edited_ostermeyer(tmp_path)
    shipped_unit, own_unit = law_unit(paths.models_dir() / "ostermeyer.toml"), law_unit(edited)
    assert shipped_unit.name == own_unit.name == "ostermeyer"
    assert shipped_unit.key != own_unit.key and shipped_unit.path != own_unit.path
    dt, T = 0.01, 801
    _, u = _inputs(T, dt)
    shipped = simulate_law("ostermeyer", OSTERMEYER, [0.3, 20.0], u, dt)
    own = simulate_law(edited, OSTERMEYER, [0.3, 20.0], u, dt)
    # the fits' simulator built from the edited file's derived law integrates the edited equations too
    fitted = simulator(friction_law(read_law(edited))[0]).simulate(np.array(OSTERMEYER), [0.3, 20.0], u, dt)
    np.testing.assert_array_equal(fitted, own)
    # T_p' = -k delta (T_p - T0 - eps r), k = 1 shipped, 2 edited: each against its own Radau solution
    t_end = (T - 1) * dt

    def reference(k):
        def rate(t, s):
            return [0.0, -k * 0.5 * (s[1] - 20.0 - 10.0 * abs((10 + 2 * np.sin(t)) * (1 + 0.1 * np.cos(3 * t))))]
        return solve_ivp(rate, (0, t_end), [0.3, 20.0], method="Radau", rtol=1e-11, atol=1e-11).y[1, -1]

    assert own[1, -1] - shipped[1, -1] > 5.0
    assert abs(own[1, -1] - reference(2)) < 1e-4 * reference(2)
    assert abs(shipped[1, -1] - reference(1)) < 1e-4 * reference(1)


def test_the_unit_is_a_module_in_the_cache_loaded_without_symbolic_work(tmp_path):
    unit = law_unit(_edited_ostermeyer(tmp_path))
    assert unit.path is not None and unit.path.is_file() and unit.key[:20] in unit.path.name
    text = unit.path.read_text()
    assert "-2*delta" in text.replace(" ", "") or "2*delta" in text
    from modelgen.lawsim import unit as unit_module

    unit_module._UNITS.clear()
    again = law_unit(tmp_path / "ostermeyer.toml")
    assert again.path == unit.path and again.linear and again.states == ("mu", "T_p")
    # a fresh process loads the module from the cache without importing sympy
    code = ("import sys; from modelgen.lawsim.unit import law_unit; "
            f"u = law_unit({str(tmp_path / 'ostermeyer.toml')!r}); "
            "print(u.path, 'sympy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == [str(unit.path), "False"]
    unit.path.write_text(text.replace("2*delta", "3*delta"))       # a garbled entry is regenerated
    unit_module._UNITS.clear()
    fresh = law_unit(tmp_path / "ostermeyer.toml")
    assert "3*delta" not in fresh.path.read_text()


def _radau(unit, q, x0, t, u):
    """An independent reference: scipy's Radau at tight tolerances; ``u`` samples (inputs linear
    between them) or a function of time."""
    def f(tt, x):
        ui = list(u(tt)) if callable(u) else [np.interp(tt, t, row) for row in u]
        return [float(np.ravel(r)[0]) if r is not None else 0.0
                for r in unit.rates([np.array(v) for v in x], ui, list(q))]
    with np.errstate(invalid="ignore"):           # trial stages outside the law's domain are rejected
        return solve_ivp(f, (t[0], t[-1]), x0, method="Radau", t_eval=t, rtol=1e-11, atol=1e-12).y


@pytest.mark.parametrize("law, q, x0", [
    ("ostermeyer.toml", OSTERMEYER, [0.3, 20.0]),
    ("ratestate.toml", None, [2.0]),
])
def test_the_integrator_agrees_with_radau_to_its_second_order_error(law, q, x0):
    """The shipped laws with states are linear in them: every step is exact for the input
    held at its interval mean, so against inputs linear within a step the error is second
    order (so is the sampling of the smooth inputs). The tolerance is that error estimated
    from the step size itself (Richardson: (x_h - x_{h/2}) * 4/3), checked against Radau on
    the smooth inputs, and the observed order is 2."""
    spec = read_law(paths.models_dir() / law)
    unit = law_unit(spec)
    q = np.array(q if q is not None else [p.default for p in spec.parameters.values()])
    t_end, h = 8.0, 0.02

    def inputs(t):
        return np.vstack([10 + 2 * np.sin(t), 1 + 0.5 * np.cos(3 * t)])[-len(unit.inputs):]

    def run(step):
        t = np.linspace(0, t_end, round(t_end / step) + 1)
        return exponential.integrate(unit, q[None], np.array(x0)[None], inputs(t)[None], step)[0]

    coarse, fine = run(h), run(h / 2)[:, ::2]
    ref = _radau(unit, q, x0, np.linspace(0, t_end, round(t_end / h) + 1), inputs)
    err_h, err_h2 = np.abs(coarse - ref).max(), np.abs(fine - ref).max()
    estimate = np.abs(coarse - fine).max() * 4 / 3
    assert 0.5 * estimate <= err_h <= 2.0 * estimate
    assert 3.0 < err_h / err_h2 < 5.0


def test_a_nonlinear_law_is_integrated_to_the_stiff_tolerance():
    """A stiff two-state rate-and-state spring-slider: per application LSODA with the exact
    Jacobian (:mod:`modelgen.lawsim.stiff`, the generator's own for such laws); against Radau
    within a hundred times its relative tolerance."""
    spec = read_law(RSF / "spring_dieterich2.toml")
    unit = law_unit(spec)
    assert not unit.linear
    q = np.array([p.default for p in spec.parameters.values()])
    dt = 0.1
    t = np.arange(0, 40 + dt / 2, dt)
    v = np.interp(t, [0, 9.95, 10.05, 40], [1, 1, 10, 10])
    x0 = np.array([0.6, 5.0, 50.0])
    X = exponential.integrate(unit, q[None], x0[None], v[None, None], dt)[0]
    ref = _radau(unit, q, x0, t, v[None])
    rel = np.abs(X - ref).max(axis=1) / np.abs(ref).max(axis=1)
    assert rel.max() < 100 * stiff.RTOL


BLOWUP = """
[law]
name = "blowup"
title = "x' = c v x^2: leaves the finite numbers at t = 1/(c v x0)"
inputs = ["v"]
coefficient = "x"

[parameters]
c = { default = 1.0, unit = "-", description = "growth" }

[states.x]
rate = "c*v*x*x"
"""


def test_a_diverging_law_gives_nan_for_the_fits_and_an_error_otherwise(tmp_path):
    from modelgen.errors import UserError

    path = tmp_path / "blowup.toml"
    path.write_text(BLOWUP)
    unit = law_unit(path)
    assert not unit.linear
    v = np.full((1, 1, 300), 1.0)
    X = exponential.integrate(unit, np.array([[1.0]]), np.array([[1.0]]), v, 0.01, diverged="nan")
    assert np.isnan(X[0, 0, -1])
    with pytest.raises(UserError, match="blowup"):
        exponential.integrate(unit, np.array([[1.0]]), np.array([[1.0]]), v, 0.01)
