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
    ± 0.39 and 4.83 ± 0.03 (|z| 6-8). Now each is ``ok`` within |z| <= 3 of the truth."""
    fits = _fits(tmp_path, 1e-3)
    wrong = [(i + 1, est.params_, _z(est)) for i, est in enumerate(fits)
             if est.status_ == "ok" and not all(abs(v) <= 3.0 for v in _z(est).values())]
    assert not wrong
    for est in fits:
        if est.status_ != "ok":
            assert "edge of where the law can be evaluated" in est.reason_, est.reason_
    assert [est.status_ for est in fits] == ["ok"] * 3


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
