"""Output error whose start the comparison grid does not resolve.

The adequacy benchmark's Ostermeyer positive control (the law's own 10-s stop brakings at a
quarter of its gamma, ``benchmarks/bench_adequacy.py``): 100-300 N at 3-8 m/s make the
coefficient relax at alpha (beta + |F_n v|) up to 240 1/s, 11-19 relaxation times per 0.1-s
comparison step at the equation-error estimate. The explicit RK4 steps diverged from the
first node on, so the start (within 10 % of the truth) overflowed and 6 of 10 applications
failed with "overflow at the start" before the grid was ever refined for the law. Now the
grid is refined at the start as it is at the solution.

Checked against an independent computation: the fitted law integrated by scipy's implicit
Radau method along the measured inputs reproduces the measured coefficient at its noise level,
and the estimates lie within a few per cent of the generator's truth.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from lawdata import NOISE, law_procedure
from scipy.integrate import solve_ivp

import modelgen
from modelgen.identify.base import FitOptions
from modelgen.identify.fit import fit_application, prepare

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def stops():
    law = modelgen.load_model("hoffmann_ostermeyer").law
    apps, truth = law_procedure("hoffmann_ostermeyer", "stop", n_apps=10, seed=4, duration=10.0, speeds=(3.0, 8.0),
                                nominal={"gamma": law.defaults["gamma"] / 4.0})
    return prepare(law), apps, truth


def _radau_mu(app, p: dict) -> np.ndarray:
    """The Ostermeyer law (docs: mu' = -alpha((beta + |r|) mu - gamma T), T' = -delta(T - T0 -
    epsilon |r|), r = F_n v) integrated implicitly along the measured inputs from the first
    measured sample."""
    t = np.asarray(app.time, dtype=float)
    force, speed = np.asarray(app.normal_force, dtype=float), np.asarray(app.velocity, dtype=float)

    def rate(time, x):
        r = abs(np.interp(time, t, force) * np.interp(time, t, speed))
        return [-p["alpha"] * ((p["beta"] + r) * x[0] - p["gamma"] * x[1]),
                -p["delta"] * (x[1] - p["T0"] - p["epsilon"] * r)]

    x0 = [float(np.mean(app.mu[:5])), float(np.mean(app.temperature[:5]))]
    sol = solve_ivp(rate, (t[0], t[-1]), x0, method="Radau", t_eval=t, rtol=1e-8, atol=1e-10, max_step=0.05)
    assert sol.success
    return sol.y[0]


@pytest.mark.parametrize("index", [1, 3])
def test_a_start_the_grid_does_not_resolve_is_refined_not_failed(stops, index):
    """Applications 2 and 4 of the benchmark's seed: 'failed' (overflow at the start) before."""
    law, apps, truth = stops
    with warnings.catch_warnings():
        warnings.simplefilter("error")               # no numpy overflow warning on the way
        fit = fit_application(apps[index], law, FitOptions(strategy="output-error"))
    assert fit.status in ("ok", "non-identifiable"), fit.reason
    assert fit.diagnostics["oe_step_law"] < 0.1       # the grid refined for the law
    for name in ("alpha", "beta", "gamma", "delta", "epsilon"):
        assert fit.params[name] == pytest.approx(truth[name][index], rel=0.03), name
    p = {k: (v if np.isfinite(v) else truth[k][index]) for k, v in fit.params.items()}
    rms = float(np.sqrt(np.mean((_radau_mu(apps[index], p)[50:] - apps[index].mu[50:]) ** 2)))
    assert rms < 1.5 * NOISE["mu"]


def test_a_start_that_overflows_where_no_grid_helps_is_failed_with_its_reason(stops, monkeypatch):
    """Where the grid may not be refined (here: refinement and sub-stepping turned off), the
    start overflows and the fit fails with that reason: no numpy warning, no NaN status."""
    from modelgen.identify import grid, least_squares

    law, apps, _ = stops
    monkeypatch.setattr(least_squares, "MAX_SUBSTEPS", 1)
    monkeypatch.setattr(grid, "stride_for", lambda worst, stride: stride)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit = fit_application(apps[1], law, FitOptions(strategy="output-error"))
    assert fit.status == "failed"
    assert fit.reason.startswith("least squares: the residual's sum of squares or its normal equations overflow "
                                 "in double precision at the start")
