"""Steady states start where the law is defined; a law not finite at its defaults is refused at load.

A law with ``log(F_n)`` — written from docs/model-files.md alone — has no closed-form steady
state in the minimal model, and at all zeros (the former Newton start) ``F_n = 0``.
"""

from __future__ import annotations


import numpy as np
import pytest

import modelgen
from modelgen.cli import main
from modelgen.errors import ModelFileError

LAW = """
[law]
name = "loglaw"
inputs = ["F_n"]
coefficient = "mu"

[parameters]
alpha = {{ default = 2.0, unit = "1/s", description = "relaxation rate" }}
mu0 = {{ default = 0.4, unit = "-", description = "coefficient at the reference load" }}
cl = {{ default = 0.02, unit = "-", description = "load sensitivity" }}
F_ref = {{ default = {f_ref}, unit = "N", description = "reference load" }}

[states.mu]
unit = "-"
description = "coefficient of friction"
rate = "-alpha*(mu - mu0 - cl*log(F_n/F_ref - {offset}))"

[measured]
mu = "mu"
"""


def _write(folder, f_ref=5.0, offset=0.0):
    (folder / "loglaw.toml").write_text(LAW.format(f_ref=f_ref, offset=offset))
    (folder / "m.toml").write_text('[model]\nname = "hoffmann_loglaw"\nmechanics = "hoffmann.toml"\n'
                                   'friction = "loglaw.toml"\n')
    return folder / "m.toml"


def test_a_log_law_finite_at_its_defaults_works(tmp_path):
    model = modelgen.load_model(_write(tmp_path))
    sym = model.symbolic
    assert sym.equilibrium is None                       # solved by Newton
    params = {"cl": np.array([0.01, 0.05, 0.1]), "k2": np.array([15.0, 18.0, 25.0])}
    ev = model.evaluator("reference")
    eq = ev.equilibrium(params)
    # independent check of the law at the steady state: mu = mu0 + cl*log(F_n/F_ref), F_n = -k2*x2
    F_n = -params["k2"] * eq["x2"]
    assert np.allclose(eq["mu"], 0.4 + params["cl"] * np.log(F_n / 5.0), rtol=0, atol=1e-10)
    assert np.all(F_n > 0)
    assert np.all(np.isfinite(ev.max_real(params)))
    assert np.allclose(model.evaluator("numpy").max_real(params), ev.max_real(params), rtol=1e-8, atol=1e-10)


def test_a_law_not_finite_at_its_defaults_is_refused_at_load_in_one_line(tmp_path):
    path = _write(tmp_path, offset=2.0)        # log(9.81/5 - 2) < 0 at the defaults
    with pytest.raises(ModelFileError) as info:
        modelgen.load_model(path).evaluator("reference")  # derived and checked at load
    text = str(info.value)
    assert "loglaw.toml: key 'states.mu.rate': the steady state is not finite at the default parameters" in text
    assert "\n" not in text
    assert main(["docs", str(path), "--out", str(tmp_path / "docs")]) == 2


EXP_LAW = """
[law]
name = "explaw"
inputs = ["F_n"]
coefficient = "mu"

[parameters]
alpha = {{ default = 2.0, unit = "1/s", description = "rate scale" }}
F_ref = {{ default = 5.0, unit = "N", description = "reference load" }}

[states.mu]
unit = "-"
description = "coefficient of friction"
rate = "{rate}"

[measured]
mu = "mu"
"""


@pytest.mark.parametrize("rate", ["-alpha*exp(10*mu)", "-alpha*exp(mu)", "-alpha*exp(mu - F_n/F_ref)"])
def test_an_asymptote_is_not_a_steady_state(tmp_path, rate, capsys):
    """``exp(mu)`` only tends to zero as ``mu -> -inf``: Newton's residual falls below any
    tolerance (``-2 exp(10 mu)`` is 2e-13 at ``mu = -2.99``) while the state runs away. It used
    to load with that ``mu`` as the steady state (and a finite max Re); it is refused at load,
    naming the file and the state's rate."""
    (tmp_path / "explaw.toml").write_text(EXP_LAW.format(rate=rate))
    path = tmp_path / "m.toml"
    path.write_text('[model]\nname = "hoffmann_explaw"\nmechanics = "hoffmann.toml"\nfriction = "explaw.toml"\n')
    with pytest.raises(ModelFileError) as info:
        modelgen.load_model(path).evaluator("reference")
    text = str(info.value)
    assert "explaw.toml: key 'states.mu.rate': the steady state is not finite at the default parameters" in text
    assert "asymptote" in text and "\n" not in text
    capsys.readouterr()
    assert main(["docs", str(path), "--out", str(tmp_path / "docs")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "explaw.toml" in err and "states.mu.rate" in err


def test_is_root_tells_a_root_from_an_asymptote():
    from modelgen.symbolic.steady_start import is_root

    f = lambda x: np.array([-2 * np.exp(10 * x[0])])              # noqa: E731
    J = lambda x: np.array([[-20 * np.exp(10 * x[0])]])           # noqa: E731
    assert not is_root(f, J, np.array([-3.0]))                    # residual 2e-13, step 0.1
    g = lambda x: np.array([x[0] ** 2 - 2.0, x[1] - x[0]])        # noqa: E731
    G = lambda x: np.array([[2 * x[0], 0.0], [-1.0, 1.0]])        # noqa: E731
    r = np.sqrt(2.0)
    assert is_root(g, G, np.array([r, r]))
    assert not is_root(g, G, np.array([r + 1e-3, r]))             # a step of 3.5e-4 is left
    h = lambda x: np.array([x[0] ** 2])                           # noqa: E731  double root: singular
    H = lambda x: np.array([[2 * x[0]]])                          # noqa: E731
    assert not is_root(h, H, np.array([0.0]))


LINEAR_LAW = """
[law]
name = "linlaw"
inputs = ["v_r"]
coefficient = "{coefficient}"

[parameters]
alpha = {{ default = 2.0, unit = "1/s", description = "relaxation rate" }}
mu0 = {{ default = {mu0}, unit = "-", description = "level at rest" }}
c = {{ default = 0.02, unit = "s/m", description = "speed slope" }}
{states}
[measured]
{measured} = "mu"
v_r = "velocity"
"""
STATE = '\n[states.mu]\nunit = "-"\ndescription = "coefficient of friction"\nrate = "-alpha*(mu - mu0 - c*v_r)"\n'


def _linear(folder, mu0, algebraic=False, defaults=""):
    coefficient = "mu0 + c*v_r + 0*alpha" if algebraic else "mu"
    (folder / "linlaw.toml").write_text(LINEAR_LAW.format(coefficient=coefficient, mu0=mu0,
                                                          states="" if algebraic else STATE,
                                                          measured="coefficient" if algebraic else "mu"))
    path = folder / "m.toml"
    path.write_text('[model]\nname = "hoffmann_linlaw"\nmechanics = "hoffmann.toml"\nfriction = "linlaw.toml"\n'
                    + defaults)
    return path


@pytest.mark.parametrize("mu0, algebraic, shown", [(-0.1, False, "-0.08"), (2.5, False, "2.52"),
                                                   (-0.1, True, "-0.08"), (2.5, True, "2.52")])
def test_a_steady_coefficient_outside_the_physical_range_at_the_defaults_is_refused(tmp_path, mu0, algebraic,
                                                                                   shown, capsys):
    """mu = mu0 + c*v_r at the Hoffmann operating point v_r = v_belt = 1: -0.08 (negative) or
    2.52 (above the reader's 2). Such a law, with or without a state and without an
    [admissible] table, used to load and run; it is refused at load in one line naming the
    law file, the value and where it is taken."""
    path = _linear(tmp_path, mu0, algebraic)
    with pytest.raises(ModelFileError) as info:
        modelgen.load_model(path).evaluator("reference")
    text = str(info.value)
    assert text.startswith(f"{tmp_path / 'linlaw.toml'}: key 'law.coefficient': the steady coefficient of friction "
                           f"is {shown} at the steady state of 'hoffmann_linlaw' at the default parameters "
                           "(operating point v_r = 1), outside [0, 2]"), text
    capsys.readouterr()
    assert main(["docs", str(path), "--out", str(tmp_path / "docs")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_the_physical_range_is_judged_at_the_model_defaults_only(tmp_path):
    """The composed file's [defaults] are the model's defaults (mu0 = 0.3 repairs the law's
    -0.1); values given later (``--set``, a fit) are not judged at load but by the fit-time
    checks, and the evaluators take them as they are."""
    model = modelgen.load_model(_linear(tmp_path, -0.1, defaults="[defaults]\nmu0 = 0.3\n"))
    ev = model.evaluator("reference")
    eq = ev.equilibrium({"mu0": np.array([0.3, -0.5])})
    assert np.allclose(eq["mu"], [0.32, -0.48], rtol=0, atol=1e-12)


def test_a_badly_scaled_root_is_a_root():
    """The root test is independent of units: an equation in N/m (1e9) beside one in the
    coefficient of friction (1e-3) is a nonsingular system, its root a root."""
    from modelgen.symbolic.steady_start import is_root

    def f(x):
        return np.array([1e9 * (x[0] - 1e-3) + 1e6 * x[1], 1e-3 * (x[1] - 0.4)])

    def J(x):
        return np.array([[1e9, 1e6], [0.0, 1e-3]])

    root = np.array([1e-3 - 1e-3 * 0.4, 0.4])
    assert np.linalg.cond(J(root)) > 1e12          # the raw condition number would refuse it
    assert is_root(f, J, root)


def test_a_coefficient_out_of_range_from_the_composed_defaults_names_them(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('[model]\nname = "hoffmann_c25"\nmechanics = "hoffmann.toml"\nfriction = "coulomb.toml"\n'
                    "[defaults]\nmu = 2.5\n")
    with pytest.raises(ModelFileError) as info:
        modelgen.load_model(path).evaluator("reference")
    text = str(info.value)
    assert "coulomb.toml: key 'law.coefficient': the steady coefficient of friction is 2.5 at the steady state of " \
           f"'hoffmann_c25' at the default parameters (with the [defaults] of {path}: mu = 2.5), outside [0, 2]" in text


def test_the_load_check_and_the_per_set_check_judge_a_root_alike():
    """At load (:func:`is_root`) and per parameter set (:func:`modelgen.lawsim.steady.is_root_batch`,
    the evaluators and the fit-time check) a root is one rule. This Jacobian's equilibrated
    condition is 8.5e11 in the 2-norm, which the load check used, and 1.0e12 in the infinity
    norm, which the per-set check uses: the law's defaults were a root at load and the same
    point 'not a root' in every evaluator. A well-conditioned Jacobian is a root for both."""
    from modelgen.lawsim.steady import is_root_batch
    from modelgen.symbolic.steady_start import is_root

    near = np.array([[0.014631406532973627, 0.014331193588713764, 0.03409243381916486],
                     [0.18818901422919884, 0.18433087704137133, 0.43851746265978603],
                     [0.31575657100843335, 0.30928357094027414, 0.735777930517713]])
    x = np.zeros(3)
    for jac, expected in ((near, False), (np.array([[2.0, 1.0, 0.0], [0.0, 3.0, 1.0], [1.0, 0.0, 4.0]]), True)):
        batch = bool(is_root_batch(x[:, None], (jac @ x)[:, None], jac[None])[0])
        assert batch is expected
        assert is_root(lambda z, a=jac: a @ z, lambda z, a=jac: a, x) is batch
