"""Rate-and-state fitted to a real velocity-step record (issue 18, acceptance 2): modelgen's
output-error fit agrees with an independent scipy fit (our own forward model) within the
combined standard errors.

The record: the committed TR2 sepiolite slice (``tests/data/real/README.md``; a step 0.2 ->
2 um/s, 1995 samples after the reader's resampling), read through the ``velocity_step_rig``
profile (speed = TV-regularised derivative of the displacement). v_0 is held at 10 um/s, the
record's scale (``modelgen fit --set v_0=1e-5,D_c=1e-5``); at the law file's 1 m/s / 0.5 m the
fit starts in a flat region and reports mu_0, b, D_c not separable.

Independent model: the spring-free Dieterich-Ruina law with the ageing law, in psi = ln theta,
psi' = exp(-psi) - v/D_c, the measured speed linear between samples (modelgen's default input
convention), integrated by scipy's RK45 together with the sensitivities of psi to ln D_c and
psi_0 (an exact Jacobian); fitted by scipy.optimize.least_squares (mu_0, a, b, ln D_c, psi_0)
to the raw COF, standard errors s^2 (J^T J)^-1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REAL = Path(__file__).parent / "data" / "real" / "velocity_steps"
RECORD = REAL / "velstep3_TR2_exp013_sepiolite_rows7700-9699.txt"
V0 = 1e-5   # m/s, the record's scale


def _record():
    from modelgen.data import open_profiled

    app = next(open_profiled("velocity_step_rig", str(RECORD)).applications())
    return app, np.asarray(app.time, float), np.asarray(app.velocity, float), np.asarray(app.mu, float)


def _scipy_fit(t, v, mu):
    """(values, standard errors) of mu_0, a, b, D_c by our own forward model and least squares."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import least_squares

    memo = {}

    def solve(p):
        key = tuple(p)
        if key not in memo:
            dc = np.exp(p[3])

            def rhs(tt, y):
                vv = np.interp(tt, t, v)
                e = np.exp(-y[0])
                return [e - vv / dc, -e * y[1] + vv / dc, -e * y[2]]

            sol = solve_ivp(rhs, (t[0], t[-1]), [p[4], 0.0, 1.0], t_eval=t, method="RK45", rtol=1e-8, atol=1e-12)
            assert sol.success
            memo.clear()
            memo[key] = sol.y
        return memo[key]

    def residual(p):
        y = solve(p)
        return p[0] + p[1] * np.log(v / V0) + p[2] * (y[0] + np.log(V0) - p[3]) - mu

    def jacobian(p):
        y = solve(p)
        return np.column_stack([np.ones_like(t), np.log(v / V0), y[0] + np.log(V0) - p[3],
                                p[2] * (y[1] - 1.0), p[2] * y[2]])

    start = [mu.mean(), 0.01, 0.01, np.log(1e-5), np.log(1e-5 / v[0])]   # generic, not modelgen's
    fit = least_squares(residual, start, jac=jacobian, method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    r, jac = fit.fun, fit.jac
    cov = np.linalg.inv(jac.T @ jac) * (r @ r) / (r.size - jac.shape[1])
    se = np.sqrt(np.diag(cov))
    p = fit.x
    dc = np.exp(p[3])
    return ({"mu_0": p[0], "a": p[1], "b": p[2], "D_c": dc},
            {"mu_0": se[0], "a": se[1], "b": se[2], "D_c": dc * se[3]})


@pytest.fixture(scope="module")
def fits():
    from modelgen.identify.base import with_values
    from modelgen.identify.fit import fit_application, prepare
    from modelgen.model import load_model

    app, t, v, mu = _record()
    law = with_values(prepare(load_model("hoffmann_ratestate").symbolic.friction_law), {"v_0": V0, "D_c": 1e-5})
    ours = fit_application(app, law)
    return ours, _scipy_fit(t, v, mu)


@pytest.mark.slow
def test_real_record_is_identifiable_at_its_scale(fits):
    ours, _ = fits
    assert ours.status == "ok", ours.reason
    assert ours.params["v_0"] == V0
    assert ours.params["b"] < 0          # velocity strengthening beyond a: b of either sign


@pytest.mark.slow
def test_agrees_with_independent_scipy_fit(fits):
    ours, (theirs, their_se) = fits
    names = list(ours.params)
    se = np.sqrt(np.diag(ours.covariance))
    for p in ("mu_0", "a", "b", "D_c"):
        own_se = se[names.index(p)]
        combined = np.hypot(own_se, their_se[p])
        assert abs(ours.params[p] - theirs[p]) <= combined, (p, ours.params[p], own_se, theirs[p], their_se[p])
        # and far tighter than that: the same optimum of the same objective
        assert abs(ours.params[p] - theirs[p]) <= 0.05 * combined, (p, ours.params[p], theirs[p])


@pytest.mark.slow
def test_default_scale_is_reported_not_invented(fits):
    """At the law file's v_0 = 1 m/s the fit says which parameters the data do not determine
    (never an ok with wrong values): from D_c = 0.5 m it did not move off the flat start (not
    separable); started at the record's scale (0.5 s times its mean speed, docs/identification.md,
    *The data's units*) it runs D_c onto its lower [fit] bound, a boundary solution."""
    from modelgen.identify.fit import fit_application, prepare
    from modelgen.model import load_model

    app, *_ = _record()
    res = fit_application(app, prepare(load_model("hoffmann_ratestate").symbolic.friction_law))
    assert res.status == "non-identifiable"
    assert "not separable" in res.reason or "on its lower [fit] bound 1e-07: a boundary solution" in res.reason


def test_set_refuses_bad_values():
    from modelgen.errors import UserError
    from modelgen.identify.base import with_values
    from modelgen.identify.fit import prepare
    from modelgen.model import load_model

    law = prepare(load_model("hoffmann_ratestate").symbolic.friction_law)
    with pytest.raises(UserError, match="not a parameter"):
        with_values(law, {"q": 1.0})
    with pytest.raises(UserError, match="declared sign"):
        with_values(law, {"v_0": -1.0})
    with pytest.raises(UserError, match=r"\[fit\] bounds"):
        with_values(law, {"D_c": 1e-9})


@pytest.mark.parametrize("setting, message", [("v_0=-1", "declared sign"), ("q=1", "not a parameter"),
                                              ("v_0=fast", "not a number")])
def test_cli_set_refuses_bad_values(tmp_path, capsys, setting, message):
    from modelgen.cli import main

    code = main(["fit", "--data", str(RECORD), "--profile", "velocity_step_rig", "--model", "hoffmann_ratestate",
                 "--set", setting, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "--set" in err and message in err and "\n" not in err
