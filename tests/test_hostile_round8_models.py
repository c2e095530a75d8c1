"""Hostile inputs, round 8: model and law files written from docs/model-files.md alone.

Each file is of a kind a user writes (a piecewise falling characteristic, a law without a
declared similarity studied at ``--operating-point model``, ...), and each number is checked
against an independent computation (hand-linearised matrices and ``scipy.linalg.eigvals``)
or the file is refused in one line naming the file and the field.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl

import modelgen

BACKENDS = ("reference", "numpy", "c")

# the falling characteristic mu_k + (mu_s - mu_k)*max(0, 1 - v_r/v_s), written with sign()
SIGN_LAW = """
[law]
name = "falling_sign"
inputs = ["v_r"]
coefficient = "mu_k + 0.5*(mu_s - mu_k)*(1 - v_r/v_s)*(1 + sign(1 - v_r/v_s))"

[parameters]
mu_s = { default = 0.9, unit = "-", description = "static", sign = "positive" }
mu_k = { default = 0.3, unit = "-", description = "kinetic", sign = "positive" }
v_s = { default = 2.0, unit = "m/s", description = "speed where the fall ends", sign = "positive" }

[measured]
v_r = "velocity"
coefficient = "mu"

[similarity]
quantity = "v_r"

[similarity.exponents]
mu_s = {}
mu_k = {}
v_s = { quantity = 1 }
"""


def _hoffmann_max_real(mu: float, slope: float, m=1.0, k1=17.5, k2=18.0, k=10.0, c1=0.7471, c2=0.5985,
                       v=1.0, g=9.81) -> float:
    """max Re of the Hoffmann brake (docs/model-files.md) with a coefficient ``mu`` and its
    slope d(mu)/d(v_r) at the belt speed, linearised by hand: the friction force mu(v - x1')
    F_n(x2) adds ``slope*F_n`` to the tangential damping and ``mu*k2`` to K[0, 1]."""
    K = np.array([[k1 + k / 2, -k / 2 + mu * k2], [-k / 2, k2 + k / 2]])
    x2 = np.linalg.solve(K, [0.0, -m * g])[1]
    D = np.diag([c1 + slope * (-k2 * x2), c2])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K / m, -D / m]])
    return float(sl.eigvals(A).real.max())


@pytest.mark.slow
def test_a_law_with_sign_of_a_quotient_linearises_like_the_same_law_written_with_max(tmp_path):
    """sympy differentiates ``sign(u)`` only where it can prove ``u`` real; ``1 - v_r/v_s``
    it cannot (``v_s`` might be 0), so ``Derivative(sign(...), x1_dot)`` stayed in D and the
    model was refused: "D[2, 0] of the linearised system is not finite at the default
    parameters". The law is the falling characteristic of the docs' table of functions."""
    (tmp_path / "law.toml").write_text(SIGN_LAW)
    (tmp_path / "model.toml").write_text('[model]\nname = "hoffmann_falling_sign"\nmechanics = "hoffmann.toml"\n'
                                         'friction = "law.toml"\n')
    model = modelgen.load_model(tmp_path / "model.toml")
    v_s = np.array([0.5, 2.0, 4.0])
    params = {k: np.full(v_s.size, v) for k, v in model.parameters.items()} | {"v_s": v_s}
    # v_r = 1: flat beyond v_s = 0.5 (mu = mu_k), falling with slope -(mu_s - mu_k)/v_s below
    expected = [_hoffmann_max_real(0.3 + 0.6 * max(0.0, 1 - 1 / vs), -0.6 / vs if vs > 1 else 0.0) for vs in v_s]
    assert expected[0] < 0 < expected[1]
    for backend in BACKENDS:
        got = model.evaluator(backend).max_real(params)
        np.testing.assert_allclose(got, expected, rtol=1e-9, err_msg=backend)


@pytest.mark.slow
@pytest.mark.parametrize("coefficient", [
    "mu_k + (mu_s - mu_k)*max(0, 1 - v_r/v_s)",
    "mu_k + (mu_s - mu_k)*(1 - min(1, v_r/v_s))",
    "mu_k + 0.5*(mu_s - mu_k)*(abs(1 - v_r/v_s) + (1 - v_r/v_s))",
    "mu_k + 0.5*(mu_s - mu_k)*(1 - v_r/v_s)*(1 + sign(1 - v_r/v_s))",
])
def test_a_steady_state_on_a_kink_of_the_law_is_invalid_not_the_mean_of_both_sides(tmp_path, coefficient):
    """The falling characteristic ends at v_s; with v_s = v_belt = 1 the brake slides exactly
    on the kink. The one-sided linearisations give -0.186 (flat side, stable) and +1.931 1/s
    (falling side); the evaluators took sympy's Heaviside(0) = 1/2, the mean slope, and said
    +0.794 1/s, unstable, which is neither. Now that set is invalid with the reason, and a
    set beside the kink keeps its side's value."""
    law = SIGN_LAW.replace('coefficient = "mu_k + 0.5*(mu_s - mu_k)*(1 - v_r/v_s)*(1 + sign(1 - v_r/v_s))"',
                           f'coefficient = "{coefficient}"')
    (tmp_path / "law.toml").write_text(law)
    (tmp_path / "model.toml").write_text('[model]\nname = "hoffmann_kink"\nmechanics = "hoffmann.toml"\n'
                                         'friction = "law.toml"\n')
    model = modelgen.load_model(tmp_path / "model.toml")
    v_s = np.array([1.0 - 1e-9, 1.0, 1.0 + 1e-9])
    params = {k: np.full(v_s.size, v) for k, v in model.parameters.items()} | {"v_s": v_s}
    flat, falling = _hoffmann_max_real(0.3, 0.0), _hoffmann_max_real(0.3, -0.6)
    for backend in BACKENDS:
        ev = model.evaluator(backend)
        got = ev.max_real(params)
        assert got[0] == pytest.approx(flat, rel=1e-6) and got[2] == pytest.approx(falling, rel=1e-6), backend
        assert np.isnan(got[1]), backend
        assert "lies on a kink" in ev.validity(params)[1][1]


# a first-order lag towards a falling level; no [similarity]: studied at --operating-point model
LAG_LAW = """
[law]
name = "lag"
inputs = ["v_r"]
coefficient = "z"

[parameters]
mu0 = { default = 0.5, unit = "-", description = "friction at rest", sign = "positive" }
a = { default = 0.02, unit = "s/m", description = "speed weakening" }
tau = { default = 0.2, unit = "s", description = "lag", sign = "positive" }

[states.z]
rate = "(mu0 - a*v_r - z)/tau"

[measured]
v_r = "velocity"
z = "mu"
"""


def _lag_max_real(mu0, a, tau, m=1.0, k1=17.5, k2=18.0, k=10.0, c1=0.7471, c2=0.5985, v=1.0, g=9.81):
    """max Re of the Hoffmann brake with the lag law, from the Jacobian of its first-order
    system (x1, x2, x1', x2', z) built by hand at the steady state z0 = mu0 - a v."""
    z0 = mu0 - a * v
    K = np.array([[k1 + k / 2, -k / 2 + z0 * k2], [-k / 2, k2 + k / 2]])
    x2 = np.linalg.solve(K, [0.0, -m * g])[1]
    J = np.zeros((5, 5))
    J[0, 2] = J[1, 3] = 1.0
    J[2, :2], J[2, 2], J[2, 4] = -K[0] / m, -c1 / m, -k2 * x2 / m     # the friction force z F_n
    J[3, :2], J[3, 3] = -K[1] / m, -c2 / m
    J[4, 2], J[4, 4] = a / tau, -1.0 / tau                              # v_r = v - x1'
    return float(sl.eigvals(J).real.max()), z0


@pytest.mark.slow
def test_a_law_without_similarity_whose_parameter_is_named_mu0_at_the_model_operating_point(tmp_path):
    """Three defects met by one law a user writes (the docs' own spring-slider example names
    a parameter ``mu0``):

    * ``--operating-point model`` ("needs no [similarity]") was refused after the whole
      identification: the map to model units at s = 1 still asked for the declaration;
    * applications.csv wrote the fitted ``mu0`` and the study's column ``mu0`` (the law's
      steady coefficient) into one key of the row: both columns held the steady coefficient,
      the estimate was lost; the parameter is now ``parameter_mu0``;
    * the report's "mean width of the COF band" read the band ``mu``, which a law whose
      coefficient is the state ``z`` does not have: a traceback after every result was computed.
    """
    import csv
    import re
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from lawdata import law_procedure, write_procedure

    from modelgen.cli import main

    (tmp_path / "lag.toml").write_text(LAG_LAW)
    model = tmp_path / "model.toml"
    model.write_text('[model]\nname = "hoffmann_lag"\nmechanics = "hoffmann.toml"\nfriction = "lag.toml"\n')
    apps, truth = law_procedure(str(model), "steps", n_apps=6, seed=1, duration=10.0)
    write_procedure(apps, tmp_path / "rig.csv")
    out = tmp_path / "out"
    status = main(["-q", "run", "--data", str(tmp_path / "rig.csv"), "--models", f"{model},hoffmann_coulomb",
                   "--operating-point", "model", "--bootstrap", "50", "--no-sweeps", "--identification-draws", "0",
                   "--no-extremes-check", "--out", str(out)])
    assert status == 0
    with open(out / "applications.csv") as f:
        header = next(csv.reader(f))
        f.seek(0)
        rows = [r for r in csv.DictReader(f) if r["model"] == "hoffmann_lag"]
    assert len(header) == len(set(header)), "a column twice"
    assert len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    widths = []
    for i, r in enumerate(rows):
        mu0, a, tau = float(r["parameter_mu0"]), float(r["a"]), float(r["tau"])
        assert mu0 == pytest.approx(truth["mu0"][i], rel=0.01)       # the estimate, not the steady coefficient
        max_re, z0 = _lag_max_real(mu0, a, tau)
        assert float(r["mu0"]) == pytest.approx(z0, rel=1e-12)      # the study's steady coefficient
        assert float(r["max_re_nominal"]) == pytest.approx(max_re, rel=1e-9, abs=1e-12)
        widths.append(float(r["band_z_hi"]) - float(r["band_z_lo"]))
    html = (out / "report.html").read_text()
    cells = re.search(r"mean width of the COF band</td><td>([^<]*)</td><td>([^<]*)</td>", html)
    assert cells and float(cells.group(1)) == pytest.approx(np.mean(widths), rel=1e-3)


@pytest.mark.parametrize("name", ["status", "mu_mean", "law", "condition_number"])
def test_a_law_parameter_named_like_a_column_of_parameters_csv_keeps_its_estimate(name):
    """parameters.csv: a law parameter called ``status`` or ``mu_mean`` shared one key of the
    row with the table's own column: the estimate was overwritten by the smoothed COF mean
    (or replaced the status). It is written as ``parameter_<name>``, and the table's column
    keeps its value."""
    from modelgen.identify.base import ApplicationFit
    from modelgen.identify.fit import parameter_rows

    fit = ApplicationFit(application=3, law="user_law", status="ok", reason="", params={name: 0.123, "b": 2.0},
                         coulomb={"mu_mean": 0.45, "mu_min": 0.4, "mu_max": 0.5},
                         diagnostics={"condition_number": 17.0}, strategy="output-error")
    row = parameter_rows([fit])[0]
    assert row[f"parameter_{name}"] == 0.123 and row["b"] == 2.0
    assert (row["status"], row["law"], row["mu_mean"], row["condition_number"]) == ("ok", "user_law", 0.45, 17.0)


@pytest.mark.parametrize("text, ignored", [
    ("mu_k + (mu_s - mu_k)*exp(-v_r/v_s)  # falling", "# falling"),
    ("mu_k #+ (mu_s - mu_k)*exp(-v_r/v_s)", "#+ (mu_s - mu_k)*exp(-v_r/v_s)"),
])
def test_a_hash_inside_an_expression_is_refused_not_read_as_a_comment(tmp_path, capsys, text, ignored):
    """Python's parser reads ``#`` as a comment: ``"mu_k #+ (mu_s - mu_k)*exp(-v_r/v_s)"`` was the
    constant ``mu_k``, the rest of the law silently dropped. Now one line naming the file, the
    key and the text that would be ignored, exit status 2."""
    from modelgen.cli import main

    law = (Path(modelgen.__file__).parent / "models" / "stribeck.toml").read_text()
    law = law.replace('coefficient = "mu_k + (mu_s - mu_k)*exp(-v_r/v_s)"', f'coefficient = "{text}"')
    (tmp_path / "law.toml").write_text(law)
    (tmp_path / "model.toml").write_text('[model]\nname = "hashed"\nmechanics = "hoffmann.toml"\n'
                                         'friction = "law.toml"\n')
    assert main(["generate", str(tmp_path / "model.toml"), "--out", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "law.toml" in err[0] and "'law.coefficient'" in err[0], err
    assert f"{ignored!r} would be ignored" in err[0], err
    assert not (tmp_path / "gen").exists()


def test_an_algebraic_trial_step_far_out_is_silent():
    """A trial step of the algebraic least squares far out along a signed parameter (exp(θ)
    overflows against a zero column of the Jacobian) printed numpy's "invalid value
    encountered in multiply" on standard error in the middle of a study of a user's
    Stribeck-type law; such a step is a rejected step like any other, silently (as output
    error's already was)."""
    import sys
    import warnings

    sys.path.insert(0, str(Path(__file__).parent))
    from lawdata import law_procedure

    from modelgen.identify.base import prepare
    from modelgen.identify.least_squares import AlgebraicLeastSquares

    apps, _ = law_procedure("hoffmann_stribeck", "stop", n_apps=1, seed=3, duration=5.0)
    apps[0].mu[100:120] = np.nan       # samples without a measured coefficient: rows of zero weight
    est = AlgebraicLeastSquares(prepare(modelgen.load_model("hoffmann_stribeck").law)).fit(apps[0])
    theta = np.full(len(est.transform_.names), 800.0)      # exp(800) overflows
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r, J = est._residual(theta)
    assert r.shape[0] == J.shape[0]


@pytest.mark.parametrize("override, shown", [
    ("v_s = 1000.0", "1000 lies outside [0.001, 100], the fit.bounds.v_s of 'v_s'"),
    ("mu_k = 0.01", "0.01 lies outside [0.1, inf], the admissible.bounds.mu_k of 'mu_k'"),
])
def test_a_composed_default_outside_the_laws_bounds_is_refused_naming_it(tmp_path, capsys, override, shown):
    """The law file's own default is held to its ``[fit] bounds`` and ``[admissible] bounds``;
    a composed file's ``[defaults]`` override was not: the fits then started outside the
    bounds (``v_s = 1000`` against [0.001, 100]) and the model's own default law was outside
    the region it declares physical. Now one line naming the composed file and the key."""
    from modelgen.cli import main

    law = (Path(modelgen.__file__).parent / "models" / "stribeck.toml").read_text()
    law = law.replace("mu_k = [0.0, inf]", "mu_k = [0.1, inf]")
    (tmp_path / "law.toml").write_text(law)
    model = tmp_path / "model.toml"
    model.write_text(f'[model]\nname = "overridden"\nmechanics = "hoffmann.toml"\nfriction = "law.toml"\n\n'
                     f'[defaults]\n{override}\n')
    assert main(["generate", str(model), "--out", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    key = override.split(" ")[0]
    assert len(err) == 1 and f"model.toml: key 'defaults.{key}'" in err[0] and shown in err[0], err
    # inside both it loads
    model.write_text('[model]\nname = "overridden"\nmechanics = "hoffmann.toml"\nfriction = "law.toml"\n\n'
                     '[defaults]\nv_s = 50.0\nmu_k = 0.2\n')
    assert modelgen.load_model(model).parameters["v_s"] == 50.0


def test_a_steady_state_at_the_branch_point_of_a_square_root_says_so(tmp_path):
    """``mu_k + 0.1*sqrt(v_r - v0)`` at ``v0 = v_belt``: the steady state is real (the square
    root is 0) but its slope is infinite, so no linearisation exists and the set is invalid.
    Its reason said "no real steady state (discriminant < 0)", which is false there."""
    (tmp_path / "law.toml").write_text("""
[law]
name = "rootlaw"
inputs = ["v_r"]
coefficient = "mu_k + 0.1*sqrt(v_r - v0)"
[parameters]
mu_k = { default = 0.4, unit = "-", description = "kinetic", sign = "positive" }
v0 = { default = 0.5, unit = "m/s", description = "onset", sign = "positive" }
[measured]
v_r = "velocity"
coefficient = "mu"
""")
    (tmp_path / "model.toml").write_text('[model]\nname = "hoffmann_root"\nmechanics = "hoffmann.toml"\n'
                                         'friction = "law.toml"\n')
    model = modelgen.load_model(tmp_path / "model.toml")
    params = {k: np.full(3, v) for k, v in model.parameters.items()} | {"v0": np.array([0.5, 1.0, 1.5])}
    # v0 = 0.5: mu = 0.4 + 0.1 sqrt(0.5), rising with the slope 0.05/sqrt(0.5)
    expected = _hoffmann_max_real(0.4 + 0.1 * np.sqrt(0.5), 0.05 / np.sqrt(0.5))
    for backend in ("reference", "numpy"):
        ev = model.evaluator(backend)
        got = ev.max_real(params)
        assert got[0] == pytest.approx(expected, rel=1e-9) and np.isnan(got[1:]).all()
        reasons = ev.validity(params)[1]
        assert "(= 0: a double root or a branch point)" in reasons[1], reasons


def test_an_initial_state_setting_for_a_measured_state_is_refused_not_ignored(tmp_path, capsys):
    """``[fit] initial_state = { mu = "steady" }`` on the Ostermeyer law, whose ``mu`` is the
    measured COF column: the fits start a measured state at its measured value, so the
    setting was silently ignored. Now one line naming the key."""
    from modelgen.cli import main

    law = (Path(modelgen.__file__).parent / "models" / "ostermeyer.toml").read_text()
    (tmp_path / "law.toml").write_text(law + '\n[fit]\ninitial_state = { mu = "steady" }\n')
    (tmp_path / "model.toml").write_text('[model]\nname = "steady_mu"\nmechanics = "hoffmann.toml"\n'
                                         'friction = "law.toml"\n')
    assert main(["generate", str(tmp_path / "model.toml"), "--out", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "law.toml: key 'fit.initial_state.mu': 'mu' is measured (column 'mu')" in err[0], err
