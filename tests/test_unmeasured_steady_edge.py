"""An unmeasured state started at its steady state (``[fit] initial_state = {z = "steady"}``)
fitted by output error on data simulated from the truth: the fit finds the truth within its
stated uncertainty, or it is not ``ok`` and says why — never ``ok`` at a wrong answer.

The law z' = -a (z + tanh(z)/2 - z2 v_r)/(1 + (z - z2 v_r)^4), mu = mu0 + c z (no closed-form
steady state): the fits' steady start was casadi's Newton from z = 1, which has no root to go
to once z2 v_r exceeds about 1.5 (NaN start). With the truth z2 = 5 and the file's default
1.2, the optimiser was confined to where the start existed and stopped at its edge: 2 of 3
applications ``ok`` with z2 = 1.9 ± 0.4 and mu0 = 0.45 ± 0.02 (truth 5 and 0.3, noise 1e-4)."""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

sys.path.insert(0, str(Path(__file__).parent))
from test_hostile_round9_models import MODELS, TWO_ROOT_UNMEASURED  # noqa: E402

import modelgen  # noqa: E402
from modelgen.data import Application  # noqa: E402
from modelgen.identify import casadi_law, least_squares  # noqa: E402

RATE = "-a*(z + 0.5*tanh(z) - z2*v_r)/(1 + (z - z2*v_r)**4) + 0*z1"
TRUTH = {"mu0": 0.3, "c": 0.05, "a": 2.0, "z1": 0.2, "z2": 5.0}
FREE = ("mu0", "a", "z2")


def _law(folder: Path):
    text = (TWO_ROOT_UNMEASURED.replace("RATE", RATE).replace("z2 = { default = 3.0", "z2 = { default = 1.2")
            .replace("initial_state", 'fixed = ["c", "z1"]\ninitial_state'))
    (folder / "twocas.toml").write_text(text)
    (folder / "m.toml").write_text(f'[model]\nname = "hoffmann_twocas"\nmechanics = "{MODELS / "hoffmann.toml"}"\n'
                                   'friction = "twocas.toml"\n')
    return modelgen.load_model(folder / "m.toml").law


@functools.cache
def _applications(noise: float, seed: int = 0) -> tuple:
    """Three applications of 10 s at 100 Hz, speed steps among 0.2-1 m/s every 2 s (linear
    between samples), z from its steady root (brentq) integrated by scipy's RK45 at rtol
    1e-10 — independently of the project's simulator."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(3):
        t = np.arange(1000) / 100.0
        levels = rng.choice([0.2, 0.4, 0.6, 0.8, 1.0], size=6)
        v = levels[np.minimum((t // 2).astype(int), 5)]

        def rate(tt, z, t=t, v=v):
            s = TRUTH["z2"] * np.interp(tt, t, v)
            return [-TRUTH["a"] * (z[0] + 0.5 * np.tanh(z[0]) - s) / (1 + (z[0] - s) ** 4)]

        z0 = brentq(lambda x, s=TRUTH["z2"] * v[0]: x + 0.5 * np.tanh(x) - s, -50, 50)
        z = solve_ivp(rate, (0, t[-1]), [z0], t_eval=t, rtol=1e-10, atol=1e-12, max_step=0.01).y[0]
        mu = TRUTH["mu0"] + TRUTH["c"] * z + noise * rng.standard_normal(t.size)
        out.append(Application(id=i + 1, time=t, mu=mu, temperature=25 + 0 * t, normal_force=200 + 0 * t,
                               velocity=v.copy(), rate_hz=100.0))
    return tuple(out)


def _fits(tmp_path, noise: float) -> list:
    law = _law(tmp_path)
    return [least_squares.OutputError(law).fit(app) for app in _applications(noise)]


def _z(est) -> dict:
    law = est.law
    se = np.sqrt(np.diag(est.covariance_))
    return {n: (est.params_[n] - TRUTH[n]) / se[law.params.index(n)] for n in FREE}


@pytest.mark.slow
def test_no_application_is_ok_at_a_wrong_answer(tmp_path):
    """Before: applications 2 and 3 ``ok`` with mu0 0.453 ± 0.018 and 0.303 ± 0.0004, z2 1.93
    ± 0.39 and 4.83 ± 0.03 (|z| 6-8). Then each was ``ok`` within |z| <= 3 of the truth;
    application 3 at a = 2.011 ± 0.0056 (z +2.0), of which 1.5 standard errors are the grid's
    step for the one-sample speed jumps (the data's speed goes through the sample interval;
    :func:`test_the_tail_law_at_low_noise_is_not_ok_at_its_jump_bias`): it is now not ``ok``,
    saying why; 1 and 2 are ``ok`` within 3 standard errors."""
    fits = _fits(tmp_path, 1e-3)
    wrong = [(i + 1, est.params_, _z(est)) for i, est in enumerate(fits)
             if est.status_ == "ok" and not all(abs(v) <= 3.0 for v in _z(est).values())]
    assert not wrong
    for est in fits:
        if est.status_ != "ok":
            assert est.reason_.startswith("inputs not resolved by the sampling: with each jump"), est.reason_
    assert [est.status_ for est in fits] == ["ok", "ok", "non-identifiable"]
    assert 1.0 < fits[2].diagnostics_["input_shift_se"] < 2.0


@pytest.mark.slow
def test_a_fit_stopped_at_the_edge_of_the_evaluable_region_is_not_ok(tmp_path, monkeypatch):
    """With the former steady start (Newton from z = 1, no relaxation first) the start does not
    exist beyond z2 v_r of about 1.5 and the fits stop at that edge: not ``ok``, the reason
    naming the edge, every fitted parameter NaN (before: ``ok`` at z2 = 1.9 ± 0.4)."""
    monkeypatch.setattr(casadi_law, "_relaxed", lambda flow, others, n: np.ones(n))
    monkeypatch.setattr(casadi_law, "_COMPILED", {})
    fits = _fits(tmp_path, 1e-4)
    assert not any(est.status_ == "ok" for est in fits), [(e.status_, e.params_) for e in fits]
    edge = [est for est in fits if "edge of where the law can be evaluated" in est.reason_]
    assert len(edge) >= 2
    for est in edge:
        assert est.status_ == "non-identifiable" and all(np.isnan(est.params_[n]) for n in FREE)
        assert est.diagnostics_["edge_step_se"] > least_squares.EDGE_STEP_SE


def test_simulate_starts_at_the_relaxing_root_beyond_the_tail(tmp_path):
    """``modelgen.simulate_law``'s steady start of the same law: Newton, implicit-Euler
    pseudo-transient and continuation all stopped on the tail from z = 1 at z2 v_r = 5
    (``no steady state of z at the first input``); the limited relaxation reaches brentq's root."""
    _law(tmp_path)
    for z2, v in ((5.0, 1.0), (20.0, 4.0), (-7.0, 0.2)):
        sim = modelgen.simulate_law(tmp_path / "twocas.toml", {"time": np.array([0.0, 1.0]), "v_r": np.array([v, v])},
                                    params={**TRUTH, "z2": z2})
        root = brentq(lambda x, s=z2 * v: x + 0.5 * np.tanh(x) - s, -200, 200)
        assert sim["z"][0] == pytest.approx(root, rel=1e-12), (z2, v)
        assert sim.attrs["start_method"] == {"z": "relaxation"}


def _own_simulation(P: np.ndarray, t: np.ndarray, v: np.ndarray, sub: int = 2) -> np.ndarray:
    """mu (m, n) of the law for the parameter rows P (m, 3: mu0, a, z2), RK4 at dt / sub with
    the speed linear between samples (the generator's convention), z from its steady root
    (Newton on z + tanh(z)/2 = z2 v_0, monotone) -- numpy, written from the law alone."""
    mu0, a, z2 = np.atleast_2d(P).T
    s0 = z2 * v[0]
    z = s0 / 1.5
    for _ in range(60):
        z = z - (z + 0.5 * np.tanh(z) - s0) / (1.0 + 0.5 / np.cosh(z) ** 2)
    out = np.empty((mu0.size, t.size))
    out[:, 0] = z

    def rate(z, vv):
        s = z2 * vv
        return -a * (z + 0.5 * np.tanh(z) - s) / (1.0 + (z - s) ** 4)

    for k in range(t.size - 1):
        h = (t[k + 1] - t[k]) / sub
        for j in range(sub):
            va, vb = (v[k] + (v[k + 1] - v[k]) * f for f in (j / sub, (j + 1) / sub))
            k1 = rate(z, va)
            k2 = rate(z + 0.5 * h * k1, 0.5 * (va + vb))
            k3 = rate(z + 0.5 * h * k2, 0.5 * (va + vb))
            z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + rate(z + h * k3, vb))
        out[:, k + 1] = z
    return mu0[:, None] + TRUTH["c"] * out


def _own_jacobian(P: np.ndarray, t, v) -> tuple[np.ndarray, np.ndarray]:
    """Model (m, n) and its central-difference Jacobian (m, n, 3) for the rows of P, one batch."""
    P = np.atleast_2d(P)
    h = 1e-6 * np.maximum(np.abs(P), 1e-3)
    rows = [P] + [P + np.eye(3)[j] * h[:, [j]] for j in range(3)] + [P - np.eye(3)[j] * h[:, [j]] for j in range(3)]
    sims = _own_simulation(np.vstack(rows), t, v).reshape(7, P.shape[0], t.size)
    return sims[0], np.stack([(sims[1 + j] - sims[4 + j]) / (2 * h[:, [j]]) for j in range(3)], axis=-1)


@pytest.mark.slow
def test_the_tail_law_at_low_noise_is_not_ok_at_its_jump_bias(tmp_path, monkeypatch):
    """Application 3 at COF noise 1e-4: ``ok`` with a = 2.0085 ± 0.0008 (z +10.7). Not a
    covariance too small: scipy's least squares on the same samples (the law integrated here
    with the speed linear between samples) gives a = 2.0003 ± 0.0005 (z +0.5), and a parametric
    bootstrap (data re-simulated from that fit, new noise, refitted here) has SD(a) of the
    same size as modelgen's standard error. The fit is biased: its grid integrates each one-sample
    speed jump as a step at the half sample, the data (and a rig) went through the interval;
    the law's rate is steep in the speed there (``(1 + (z - z2 v)^4)`` small while the speed
    passes the state), so the path within that one sample moves a by 10 standard errors.
    Now the fit is not ``ok`` and says so; with the check off it is ``ok`` at the bias."""
    from scipy.optimize import least_squares as scipy_least_squares

    from modelgen.identify import input_resolution

    app = _applications(1e-4)[2]
    t, v, mu = app.time, np.asarray(app.velocity), np.asarray(app.mu)
    truth = np.array([TRUTH[n] for n in FREE])
    # the independent fit: scipy least squares, Gauss-Newton standard errors from its residual
    res = scipy_least_squares(lambda p: _own_simulation(p, t, v)[0] - mu, truth * 1.01,
                              jac=lambda p: _own_jacobian(p, t, v)[1][0], method="lm", xtol=1e-12)
    s2 = res.fun @ res.fun / (t.size - 3)
    own_se = np.sqrt(np.diag(s2 * np.linalg.inv(res.jac.T @ res.jac)))
    assert np.all(np.abs(res.x - truth) <= 3 * own_se), (res.x, own_se)
    # parametric bootstrap: re-simulated from the fit, new noise, refitted by Gauss-Newton (batched)
    rng = np.random.default_rng(7)
    B = 24
    data = _own_simulation(res.x, t, v)[0] + 1e-4 * rng.standard_normal((B, t.size))
    P = np.repeat(res.x[None, :], B, axis=0)
    for _ in range(4):
        model, J = _own_jacobian(P, t, v)
        P = P + np.array([np.linalg.lstsq(J[b], data[b] - model[b], rcond=None)[0] for b in range(B)])
    boot_sd = P.std(axis=0, ddof=1)
    # modelgen's fit as it was (the check off): ok, its standard error of the bootstrap's size, 10+ se off
    monkeypatch.setattr(input_resolution, "INPUT_SHIFT_SE", np.inf)
    law = _law(tmp_path)
    before = least_squares.OutputError(law).fit(app)
    se_a = np.sqrt(before.covariance_[before.law.params.index("a"), before.law.params.index("a")])
    assert before.status_ == "ok" and _z(before)["a"] > 8.0
    assert 0.5 < se_a / boot_sd[1] < 2.5, (se_a, boot_sd)
    assert abs(before.params_["a"] - res.x[1]) > 8 * boot_sd[1]
    # now: the jump's path moves the fit beyond its standard errors, and the fit says so
    monkeypatch.undo()
    now = least_squares.OutputError(law).fit(app)
    assert now.status_ == "non-identifiable"
    assert now.reason_.startswith("inputs not resolved by the sampling: with each jump of an input a ramp")
    assert now.diagnostics_["input_shift_se"] > 8.0
    assert all(np.isnan(now.params_[n]) for n in FREE)


@pytest.mark.slow
def test_the_tail_law_fit_whose_misfit_is_a_jumps_path_is_not_ok(tmp_path, monkeypatch):
    """Application 2 at COF noise 1e-4 (speed jumps of 0.8 m/s, 1 -> 0.2 -> 1 -> 0.2): ``ok``
    at a = 2.062 ± 0.089 with a cost of 59.8 (applications 1 and 3: 0.07, 0.31) and standard
    errors ~10x the others'. Not a wrong start: started from the truth or from the optimum
    below, modelgen's fit returns to the same point, and its own cost at the truth is 341. The
    independent fit (scipy, the speed linear between samples) reaches the noise level (residual
    RMS 1.02e-4) at a = 1.996 ± 0.0095 from every start; modelgen's estimate leaves it 12x the
    squared residual. Each jump sweeps z2 v past the state, where the rate is steep in the
    speed, and the state then sticks on the law's flat tail (rate ~0.05 1/s), so the step at the
    half sample leaves an offset of z for seconds: a structured misfit, which inflated the
    standard errors the input check measured in (0.85). The ramp explains 92 % of it (cost
    59.8 -> 4.7 in one step); in the standard errors of that fit the shift is 3.05: not ``ok``."""
    from scipy.optimize import least_squares as scipy_least_squares

    from modelgen.identify import input_resolution

    app = _applications(1e-4)[1]
    t, v, mu = app.time, np.asarray(app.velocity), np.asarray(app.mu)
    truth = np.array([TRUTH[n] for n in FREE])

    def residual(p):
        return _own_simulation(p, t, v, sub=4)[0] - mu

    own = [scipy_least_squares(residual, start, method="lm", xtol=1e-12, ftol=1e-14).x
           for start in (truth * 1.01, np.array([0.3, 2.0, 1.2]), np.array([0.28, 3.0, 6.0]))]
    assert np.allclose(own, own[0], rtol=1e-5)
    ssr = residual(own[0]) @ residual(own[0])
    assert 0.8e-4 < np.sqrt(ssr / (t.size - 3)) < 1.2e-4          # the noise level: the law fits the record
    monkeypatch.setattr(input_resolution, "INPUT_SHIFT_SE", np.inf)
    law = _law(tmp_path)
    before = least_squares.OutputError(law).fit(app)
    assert before.status_ == "ok"
    p = np.array([before.params_[n] for n in FREE])
    assert residual(p) @ residual(p) > 8.0 * ssr                   # far from the law's best fit
    assert abs(p[1] - own[0][1]) > 0.05
    monkeypatch.undo()
    now = least_squares.OutputError(law).fit(app)
    assert now.status_ == "non-identifiable"
    assert now.reason_.startswith("inputs not resolved by the sampling: with each jump of an input a ramp")
    assert 2.0 < now.diagnostics_["input_shift_se"] < 5.0
    assert all(np.isnan(now.params_[n]) for n in FREE)


def test_explained_misfit_is_the_root_of_the_cost_ratio():
    """One Gauss-Newton step: a change that removes half the residual's part outside the
    Jacobian's columns halves its norm (factor 2 in the cost's root); one adding to it is 1."""
    from modelgen.identify import input_resolution

    rng = np.random.default_rng(2)
    J = rng.standard_normal((50, 3))
    outside = rng.standard_normal(50)
    outside -= J @ np.linalg.lstsq(J, outside, rcond=None)[0]
    r = outside + 0.0                                              # at an optimum: r orthogonal to J
    along = J @ np.array([0.3, -1.0, 2.0])
    assert input_resolution.explained_misfit(J, r, -0.5 * outside + along) == pytest.approx(2.0, rel=1e-10)
    assert input_resolution.explained_misfit(J, r, 0.5 * outside) == 1.0
