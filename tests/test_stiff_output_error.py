"""Output error where the law relaxes faster than the sampling: sub-stepped between the
grid's nodes to the truth, else flagged ``not resolved`` (never ``ok`` with a wrong value)."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from benchmark_module import benchmark

from modelgen import load_model
from modelgen.identify import input_resolution, least_squares

RATE_STATE = "hoffmann_ratestate"


@functools.cache
def _ramps(seed: int):
    """Rate-and-state at D_c = 0.05 m on the fast ramps of benchmarks/bench_ramps.py (the
    ageing law integrated by scipy's DOP853, independently of the project's simulator):
    12.5 ms relaxation at 4 m/s, h·|λ| = 1.6 at the finest grid of two 100 Hz samples; COF
    noise / 1000 and the speed exact, so any error is the fit's own."""
    ramps = benchmark("bench_ramps")
    keep = ramps.shs.NOISE["velocity"]
    ramps.shs.NOISE["velocity"] = 0.0
    try:
        return ramps.procedure(seed, 0.05, 0.3, noise_scale=1e-3)
    finally:
        ramps.shs.NOISE["velocity"] = keep


@pytest.fixture(scope="module")
def stiff():
    return _ramps(5)


@pytest.mark.parametrize(("seed", "index", "tolerance"), [(5, 1, 2e-3), (5, 3, 2e-3), (101, 4, 5e-3)])
def test_a_law_faster_than_the_sampling_is_sub_stepped_to_the_truth(seed, index, tolerance, monkeypatch):
    """Before: one RK4 step per two samples, ``ok`` with a 0.6 % (seed 5, application 2),
    4.6 % (seed 5, application 4) and 18 % (seed 101, application 5: a regular grid, whose
    node values are not the windows' means where the law relaxes within a window) off, at z
    of 8 and more; with sub-steps between the grid's nodes and window means compared, a, b,
    D_c within 0.2 % (0.5 %). At this noise (COF / 1000, the speed exact) the ramps' corners
    between the 0.02 s nodes move the fits by 5.9-11.7 of their standard errors: not ``ok``
    by the input check (:mod:`modelgen.identify.input_resolution`), which is off here, where
    the sub-steps' accuracy against the truth is measured."""
    apps, truth = _ramps(seed)
    est = least_squares.OutputError(load_model(RATE_STATE).law).fit(apps[index])
    assert est.status_ == "non-identifiable" and est.diagnostics_["input_shift_se"] > 3.0
    assert est.reason_.startswith("inputs not resolved by the sampling: with the inputs' monotone cubic")
    monkeypatch.setattr(input_resolution, "INPUT_SHIFT_SE", np.inf)
    est = least_squares.OutputError(load_model(RATE_STATE).law).fit(apps[index])
    assert est.status_ == "ok" and est.diagnostics_["oe_substeps"] >= 2
    assert est.diagnostics_["oe_step_relaxations"] <= 0.25
    for p in ("a", "b", "D_c"):
        assert abs(est.params_[p] / truth[p] - 1.0) < tolerance, p


def test_a_law_the_grid_cannot_resolve_is_flagged(stiff, monkeypatch):
    """Without sub-steps (``MAX_SUBSTEPS = 1``) the same fit is not ``ok`` with a wrong value:
    it is flagged not resolved, its parameters NaN."""
    apps, _ = stiff
    monkeypatch.setattr(least_squares, "MAX_SUBSTEPS", 1)
    est = least_squares.OutputError(load_model(RATE_STATE).law).fit(apps[3])
    assert est.status_ == "non-identifiable"
    assert est.reason_.startswith("not resolved: the law relaxes faster than the sampling")
    assert est.diagnostics_["oe_step_relaxations"] > 1.0
    assert all(np.isnan(est.params_[p]) for p in ("mu_0", "a", "b", "D_c"))
