"""Friction laws written from docs/model-files.md alone in unusual but valid forms.

Each model is checked against an independent computation: the steady state solved by
scipy from the equations of motion written out here, the state matrix by central
differences of the same right-hand side, its eigenvalues by numpy.
"""

import math

import numpy as np
import pytest
from scipy.optimize import fsolve

import modelgen
from modelgen.models import __file__ as _models_init
from pathlib import Path

MECHANICS = Path(_models_init).parent / "hoffmann.toml"
P = dict(m=1.0, k1=17.5, k2=18.0, k=10.0, c1=0.7471, c2=0.5985, v_belt=1.0, g=9.81)

LAW = """
[law]
name = "{name}"
inputs = ["F_n", "v_r"]
coefficient = "μ"

[parameters]
"μk" = {{ default = 0.35, unit = "-", description = "base level", sign = "positive" }}
c = {{ default = 0.05, unit = "-", description = "speed gain", sign = "positive" }}
v0 = {{ default = 2.0, unit = "m/s", description = "speed scale", sign = "positive" }}
gT = {{ default = 0.0004, unit = "1/C", description = "temperature gain" }}
"τ" = {{ default = 3.0, unit = "s", description = "relaxation time", sign = "positive" }}
"δ" = {{ default = 0.08, unit = "1/s", description = "thermal rate", sign = "positive" }}
"ε" = {{ default = 0.04, unit = "C/W", description = "heating", sign = "positive" }}
T1 = {{ default = 50.0, unit = "C", description = "reference temperature" }}
Ta = {{ default = 100.0, unit = "C", description = "base temperature" }}

[definitions]
P = {{ expression = "abs(F_n*v_r)", unit = "W", description = "load-speed product" }}

[states."μ"]
rate = "-(μ - μk - {speed} - gT*(Θ - Ta))/τ"

[states."Θ"]
rate = "-δ*(Θ - Ta - ε*P/(Ta - T1))"
"""

LAWP = dict(mu_k=0.35, c=0.05, v0=2.0, gT=0.0004, tau=3.0, delta=0.08, eps=0.04, T1=50.0, Ta=100.0)


def _model(tmp_path, name, speed):
    (tmp_path / "hoffmann.toml").write_text(MECHANICS.read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / f"{name}.toml").write_text(LAW.format(name=name, speed=speed), encoding="utf-8")
    model = tmp_path / f"hoffmann_{name}.toml"
    model.write_text(f'[model]\nname = "hoffmann_{name}"\nmechanics = "hoffmann.toml"\nfriction = "{name}.toml"\n')
    return modelgen.load_model(str(model))


def _rhs(y, speed):
    p, q = P, LAWP
    x1, x2, v1, v2, mu, theta = y
    K11, K22, K12 = p["k1"] + p["k"] / 2, p["k2"] + p["k"] / 2, -p["k"] / 2
    F_n, v_r = -p["k2"] * x2, p["v_belt"] - v1
    F_r = -mu * F_n
    return np.array([
        v1, v2,
        (-(p["c1"] * v1 + K11 * x1 + K12 * x2) - F_r) / p["m"],
        (-(p["c2"] * v2 + K12 * x1 + K22 * x2) - p["m"] * p["g"]) / p["m"],
        -(mu - q["mu_k"] - speed(v_r) - q["gT"] * (theta - q["Ta"])) / q["tau"],
        -q["delta"] * (theta - q["Ta"] - q["eps"] * abs(F_n * v_r) / (q["Ta"] - q["T1"])),
    ])


def _max_re_independent(speed):
    y0 = np.array([0.0, -0.5, 0.0, 0.0, 0.4, 110.0])
    y = fsolve(lambda y: _rhs(y, speed), y0, xtol=1e-13)
    assert np.max(np.abs(_rhs(y, speed))) < 1e-10
    h = 1e-6
    J = np.column_stack([(_rhs(y + h * e, speed) - _rhs(y - h * e, speed)) / (2 * h) for e in np.eye(6)])
    return float(np.max(np.linalg.eigvals(J).real))


def test_quadratic_steady_state_with_a_function_of_the_parameters(tmp_path):
    # tanh(v_belt/v0) in the coefficients of the steady state's quadratic in x2: the
    # quadratic formula used to run sympy's full simplify on it (no answer in minutes)
    model = _model(tmp_path, "quadfn", "c*tanh(v_r/v0)")
    expected = _max_re_independent(lambda v: LAWP["c"] * math.tanh(v / LAWP["v0"]))
    for backend in ("reference", "numpy"):
        got = float(model.evaluator(backend=backend).max_real({})[0])
        assert got == pytest.approx(expected, abs=1e-6), backend


@pytest.mark.slow
def test_sign_times_abs_law_in_every_evaluator(tmp_path):
    # d/dv sign(v - v0)*abs(v - v0) = 2*abs(v - v0) + DiracDelta terms: the reference
    # evaluator (sympy lambdify) used to stop with NameError: name 'DiracDelta' is not defined
    model = _model(tmp_path, "signabs", "c*sign(v_r - v0)*abs(v_r - v0)/v0")
    expected = _max_re_independent(
        lambda v: LAWP["c"] * math.copysign(1.0, v - LAWP["v0"]) * abs(v - LAWP["v0"]) / LAWP["v0"])
    for backend in ("reference", "numpy"):
        got = float(model.evaluator(backend=backend).max_real({})[0])
        assert got == pytest.approx(expected, abs=1e-6), backend


def test_law_complex_at_every_contact_state_is_refused_at_load_naming_its_rate(tmp_path, capsys):
    # sqrt(-F_n) is complex wherever the pad is in contact: the search for the steady state
    # at the defaults used to stop with "the derivation failed: ZeroDivisionError: complex
    # division by zero" (Python's scalar arithmetic), naming no key
    from modelgen.cli import main

    _model(tmp_path, "negsqrt", "c*sqrt(-F_n)")
    status = main(["docs", str(tmp_path / "hoffmann_negsqrt.toml"), "--out", str(tmp_path / "docs")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1
    assert "negsqrt.toml" in err[0] and "key 'states.μ.rate'" in err[0]
    assert "the steady state is not finite at the default parameters" in err[0]
    assert "ZeroDivisionError" not in err[0]


def test_unsigned_parameter_far_out_maps_without_a_numpy_warning():
    # an output-error fit stepping an unsigned parameter far out (theta = 800) used to print
    # "RuntimeWarning: invalid value encountered in multiply" (0 * exp(800)) on stderr
    import warnings

    from modelgen.identify.base import prepare
    from modelgen.identify.least_squares import Transform
    from modelgen.symbolic.derive import friction_law
    from modelgen.symbolic.spec import read_law

    law = prepare(friction_law(read_law(Path(modelgen.__file__).parent / "models" / "ratestate.toml"))[0])
    tr = Transform(law, ("mu_0", "a", "b", "D_c"), {})
    theta = tr.to_theta({"mu_0": 0.4, "a": 0.01, "b": 0.004, "D_c": 0.5})
    theta[2] = 800.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        full = dict(zip(law.params, tr.full(theta)))
    assert full["b"] == 800.0 and full["a"] == pytest.approx(0.01) and full["mu_0"] == pytest.approx(0.4)
