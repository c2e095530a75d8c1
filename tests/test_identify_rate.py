"""Fits do not depend on the sampling rate beyond the information: data sampled faster than
:data:`modelgen.identify.base.AVERAGE_STEP` are fitted on their block means
(benchmarks/bench_rate.py prints the table over 100 Hz - 20 kHz)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import modelgen
from modelgen.cli import main
from modelgen.data.read import open_procedure
from modelgen.identify import base
from modelgen.identify.base import Signals
from modelgen.identify.fit import fit_application, prepare


def _stops(tmp: Path, rate: float, n: int = 3, seed: int = 0):
    path = tmp / f"stops{int(rate)}.parquet"
    assert main(["-q", "data", "synth", "--out", str(path), "--schedule", "stops", "--applications", str(n),
                 "--duration", "5", "--rate", str(rate), "--seed", str(seed)]) in (0, None)
    truth = pd.read_parquet(tmp / f"stops{int(rate)}.truth.parquet").dropna(subset=["alpha"])
    return list(open_procedure(path).applications()), truth.groupby("application").first()


def test_signals_average_blocks_of_fast_samples(tmp_path):
    """At 2 kHz the identification sees means of 20 samples (NaN samples left out of a block's
    mean, a block without samples NaN, the last partial block dropped); at 100 Hz the data as
    they are."""
    apps, _ = _stops(tmp_path, 2000.0, n=1)
    app = apps[0]
    n = app.time.size
    mu = app.mu.copy()
    mu[3] = np.nan                  # one missing sample in the first block
    mu[20:40] = np.nan              # the whole second block missing
    app = replace(app, mu=mu)
    sig = Signals(app)
    assert sig.averaged == 20 and sig.n == n // 20
    assert sig.dt == pytest.approx(0.01)
    assert sig.raw("mu")[0] == pytest.approx(np.mean(np.delete(mu[:20], 3)))
    assert np.isnan(sig.raw("mu")[1])
    assert sig.raw("velocity")[-1] == pytest.approx(app.velocity[(n // 20 - 1) * 20:(n // 20) * 20].mean())
    assert sig.time[0] == pytest.approx(app.time[:20].mean())
    assert Signals(app, average_step=0).n == n
    slow, _ = _stops(tmp_path, 100.0, n=1)
    assert Signals(slow[0]).app is slow[0]


@pytest.mark.slow
def test_twenty_kilohertz_stops_are_fitted_as_well_as_at_100_hz(tmp_path):
    """The same three 5-s stops (seed 0) at 20 kHz: none is rejected for the TV smoothing's
    bias, all are ``ok`` (at 100 Hz one is), and where both rates are ``ok`` the parameters
    agree within 15 % (alpha, beta, gamma; T0 within 2 %). Before (every sample analysed
    at 20 kHz) the second stop was rejected: 'the TV smoothing's own bias ... does not settle'."""
    law = prepare(modelgen.load_model("hoffmann_ostermeyer").law)
    fits = {}
    for rate in (100.0, 20000.0):
        apps, _ = _stops(tmp_path, rate)
        fits[rate] = [fit_application(app, law) for app in apps]
    fast = fits[20000.0]
    assert not [f.reason for f in fast if "smoothing's own bias" in (f.reason or "")]
    assert [f.status for f in fast] == ["ok"] * 3, [f.reason for f in fast]
    assert all(f.diagnostics["rate_hz"] == pytest.approx(20000.0) for f in fast)
    assert all(f.diagnostics["averaged_samples"] == 200 for f in fast)
    both = [(s, f) for s, f in zip(fits[100.0], fast) if s.status == "ok"]
    assert both
    for s, f in both:
        for p, tol in (("alpha", 0.15), ("beta", 0.15), ("gamma", 0.15), ("T0", 0.02)):
            assert abs(f.params[p] / s.params[p] - 1) < tol, (p, s.params[p], f.params[p])
    assert base.AVERAGE_STEP == 0.01
