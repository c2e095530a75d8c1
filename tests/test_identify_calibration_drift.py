"""Calibrated standard errors under drifting sensors (issue 16, item 3): Ostermeyer output
error on the brake schedule with the generator's COF and temperature sensor drifts on and
no model-error process (``benchmarks/bench_fit_calibration.py --generators drift``).

Within one application a drift is a sensor offset plus a slope. The offset is the same law
with other parameters (``T0 + c`` exactly; a COF offset to first order in ``gamma``): the
truth as measured. The slope is not, and plain output error puts it into the law's shape
parameters, a bias its noise-based standard error cannot contain (the residual is
orthogonal to what the parameters absorb). The level trend fitted beside the law
(``output-error-trend1``: offset-free slope per output, :mod:`modelgen.identify.trend`) is
the physical model of a drifting sensor, and its standard errors, marginal over the
slopes, cover the truth as measured."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from modelgen import load_model
from modelgen.identify.calibration import Generator, calibrate, coverage_tolerance, robust_sd, robust_sd_tolerance
from modelgen.paths import models_dir

OSTERMEYER = {"alpha": (1.0e-4, 0.15), "beta": (3000.0, 0.06), "gamma": (10.7, 0.04), "delta": (0.08, 0.10),
              "epsilon": (0.04, 0.08), "T0": (110.0, 0.04)}


def _bench():
    from benchmark_module import benchmark

    return benchmark("bench_fit_calibration")


def _drift(applications: int) -> Generator:
    """The generator's sensor drifts at their defaults (COF random walk sd 0.001, temperature
    0 -> 1.5 C over the procedure), model-error process off."""
    return Generator("drift", str(models_dir() / "ostermeyer.toml"), "ak_master", OSTERMEYER, {}, False,
                     applications)


def test_a_drifting_sensor_slope_is_not_put_into_the_law():
    """One application's noise-free twin with a temperature-sensor slope of 0.4 C and a COF
    slope of 0.001 over the application (zero mean: the truth as measured is unchanged),
    against the same fit without them: plain output error takes the temperature slope for
    the law's heating (delta 11 standard errors off, measured), the trend fit is not moved
    (the slopes are in its span: < 0.01 standard errors)."""
    from modelgen.identify.base import prepare
    from modelgen.identify.calibration import TWIN_NOISE, _fit, _se, _twin_fit, applications

    g = Generator("law", str(models_dir() / "ostermeyer.toml"), "ak_master", OSTERMEYER,
                  {"mu_drift": 0.0, "temperature_drift": 0.0}, False, 1)
    law = prepare(load_model("hoffmann_ostermeyer").law)
    names = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")
    proc = g.generate(1001)
    app, still = applications(proc)[0], applications(g.generate(1001, TWIN_NOISE))[0]
    s = (app.time - app.time.mean()) / (0.5 * np.ptp(app.time))
    moved = {}
    for strategy in ("output-error", "output-error-trend1"):
        fits = []
        for drift in ({}, {"temperature": 0.2 * s, "mu": 0.0005 * s}):
            est = _fit(dataclasses.replace(app, **{k: getattr(app, k) + v for k, v in drift.items()}), law, strategy)
            assert est.status_ == "ok", est.reason_
            quiet = dataclasses.replace(still, **{k: getattr(still, k) + v for k, v in drift.items()})
            ref = _twin_fit(quiet, law, strategy, est)
            fits.append((np.array([ref.params_[n] for n in names]), _se(est, names)))
        moved[strategy] = (fits[1][0] - fits[0][0]) / fits[0][1]
    assert abs(moved["output-error"][names.index("delta")]) > 5.0, moved
    assert np.all(np.abs(moved["output-error-trend1"]) < 0.01), moved


@pytest.mark.slow
@pytest.mark.parametrize("strategy, calibrated", [("output-error-trend1", True), ("output-error", False)])
def test_ostermeyer_output_error_under_sensor_drift_covers_the_truth_as_measured(strategy, calibrated):
    """A small simulation-based calibration against a known truth: 3 procedures of 4
    applications with the generator's drifts. The trend fit's z against the truth as
    measured (the generator's parameters with the application's mean sensor offsets folded
    in) has a pooled robust SD within the tolerance of the sample size (3 of its standard
    errors: 1 +- 0.41; measured 1.01) and every parameter's interval covers it at least
    0.95 less 3 binomial standard errors (0.76; measured 10 or 12 of 12); plain output
    error's standard errors, right about the noise alone, fail the same check (pooled 1.98,
    delta covering 5 of 12)."""
    cell = calibrate(load_model("hoffmann_ostermeyer").law, strategy, _drift(4), [1000, 1001, 1002],
                     effective=_bench().as_measured)
    assert cell.n == 12
    z = cell.z("measured")
    assert np.all(np.isfinite(z))
    pooled = robust_sd(z.ravel())
    cover = cell.coverage("measured")
    ok = abs(pooled - 1.0) < robust_sd_tolerance(z.size) and np.all(cover >= 0.95 - coverage_tolerance(cell.n))
    assert ok == calibrated, (pooled, cover)


def test_sensor_offsets_are_per_output_and_checked():
    """``+offset`` (every output's constant) and ``+offset=mu`` (the COF channel's) add a
    constant column to those outputs' trends only; an unknown output is refused."""
    from modelgen.identify.base import prepare
    from modelgen.identify.calibration import _output_error
    from modelgen.identify.trend import TrendOutputError, trend_basis

    law = prepare(load_model("hoffmann_ostermeyer").law)
    assert _output_error(law, "output-error-trend1", None).constant == set()
    assert _output_error(law, "output-error-trend1+offset", None).constant == set(law.outputs)
    est = _output_error(law, "output-error-trend1+offset=mu", None)
    assert est.constant == {"mu"} and est._degrees() == [2 if name == "mu" else 1 for name in law.outputs]
    B = trend_basis(11, 2, constant=True)
    assert B.shape == (11, 3) and np.allclose(B[:, 0], 1.0) and np.allclose(B[:, 1:], trend_basis(11, 2))
    with pytest.raises(ValueError, match="trend degrees"):
        TrendOutputError(law, degree=1, constant=["x"])
    # an offset on an output without a trend has no column to sit in: refused, not dropped
    flat = {name: (0 if name == "mu" else 1) for name in law.outputs}
    with pytest.raises(ValueError, match="offsets of \\['mu'\\]"):
        TrendOutputError(law, degree=flat, constant=["mu"])
    every = TrendOutputError(law, degree=flat, constant=True)
    assert every.constant == set(law.outputs) - {"mu"} and every._degrees() == [0 if n == "mu" else 2
                                                                                  for n in law.outputs]
