"""Equation error on stop brakings: the thermal rate's parameters corrected for the TV
smoothing's own bias on the signal (modelgen/identify/smoothing_bias.py) and for the
regressors' noise, or rejected — never reported confidently wrong.

The Ostermeyer law's own 60-s stops (speeds 3-8, gamma / 4): the contact temperature
leaves its steady state at the start, and its rate goes from 0 to the ramp's within the
thermal time constant. TV smoothing rounds that corner (its derivative at t = 0 is about
-20 C/s where the truth is 0), and delta and T0 are determined almost only there (the
rest of the stop is a ramp, on which T_p, 1 and |r| are collinear). Before the correction
delta was 1.5 % low and T0 26 % low on noise-free data; with noise, 2.3 and 2.3 standard
errors low (95 % intervals covering 35-38 %), and reported.
"""

from __future__ import annotations

import numpy as np
import pytest

import modelgen
from lawdata import law_procedure
from modelgen.identify import equation_error
from modelgen.identify.fit import fit_application, prepare

THERMAL = ("delta", "epsilon", "T0")


def _stops(seed: int, noise_scale: float = 1.0):
    model = modelgen.load_model("hoffmann_ostermeyer")
    return law_procedure("hoffmann_ostermeyer", "stop", n_apps=4, seed=seed, duration=60.0, speeds=(3.0, 8.0),
                         noise_scale=noise_scale, nominal={"gamma": model.law.defaults["gamma"] / 4.0})


@pytest.fixture(scope="module")
def law():
    return prepare(modelgen.load_model("hoffmann_ostermeyer").law)


def test_noise_free_stops_give_the_thermal_rate_to_its_smoothing_bias_removed(law, monkeypatch):
    """Noise-free stops (the smoothing-residual check off: raw - smoothed is then the
    smoothing's bias alone): delta and T0 within 0.05 % and 1 % of the truth (before: -1.5 %,
    -26 %), the correction recorded in standard errors."""
    monkeypatch.setattr(equation_error, "MAX_SMOOTHING_LAG1", 1.01)
    apps, truth = _stops(0, noise_scale=0.0)
    for i, app in enumerate(apps):
        fit = fit_application(app, law)
        rel = {k: fit.params[k] / truth[k][i] - 1.0 for k in THERMAL}
        assert abs(rel["delta"]) < 5e-4 and abs(rel["T0"]) < 1e-2 and abs(rel["epsilon"]) < 1e-4, rel
        # the TVR derivative's bias at the start transient was most of the error, and is named
        assert fit.diagnostics["smoothing_bias_delta"] < -10.0, fit.diagnostics


def test_noisy_stops_report_the_thermal_rate_calibrated_or_not_at_all(law):
    """Five procedures of four noisy stops: every reported delta, epsilon, T0 has its 95 %
    interval calibrated against the truth (median z near 0, coverage near 95 %; before the
    correction delta's and T0's median z were -2.3 and their coverage 35-38 %), and a
    parameter that is not reported says why; alpha, beta, gamma (errors in variables beyond
    one standard error) are rejected with that reason."""
    z = {k: [] for k in THERMAL}
    for seed in range(5):
        apps, truth = _stops(seed)
        for i, app in enumerate(apps):
            fit = fit_application(app, law)
            assert all(np.isnan(fit.params[k]) for k in ("alpha", "beta", "gamma"))
            assert "errors in variables" in fit.reason
            for k in THERMAL:
                if not np.isfinite(fit.params[k]):
                    assert k in fit.reason, fit.reason
                    continue
                se = abs(fit.params[k]) * fit.diagnostics[f"rel_se_{k}"]
                z[k].append((fit.params[k] - truth[k][i]) / se)
    for k, values in z.items():
        values = np.array(values)
        assert values.size >= 18, (k, values.size)
        assert abs(np.median(values)) < 0.6, (k, values)
        assert np.mean(np.abs(values) < 1.96) >= 0.8, (k, values)
