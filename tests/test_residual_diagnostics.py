"""The equation-error regressions' residual correlation times are a diagnostic the study does
not keep: ``FitOptions.residual_diagnostics`` False skips them (two FFTs per rate, about 3 %
of the default study's fits) and changes nothing else; the study's fit tasks turn it off and
give the records of the fits with it on."""

from __future__ import annotations

import numpy as np
import pytest

import modelgen
from modelgen.identify.fit import fit_application, fit_applications, prepare
from modelgen.identify.gauss_newton import correlation_time
from modelgen.uq.tasks import band_record, fit_chunk


@pytest.fixture(scope="module")
def apps():
    import tempfile
    from pathlib import Path

    from modelgen.cli import main
    from modelgen.data.read import open_procedure

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rig.parquet"
        main(["data", "synth", "--out", str(path), "--applications", "3", "--seed", "5", "--duration", "20"])
        return list(open_procedure(path).applications())


@pytest.fixture(scope="module")
def law():
    return prepare(modelgen.load_model("hoffmann_ostermeyer").law)


def _direct_correlation_time(e: np.ndarray) -> float:
    """1 + 2 sum of the residuals' autocorrelations up to the first lag at which it is not
    positive, the autocovariance summed directly (no FFT)."""
    e = e - e.mean()
    c0 = float(e @ e)
    total = 0.0
    for k in range(1, e.size):
        rho = float(e[:-k] @ e[k:]) / c0
        if rho <= 0:
            break
        total += rho
    return max(1.0, 1.0 + 2.0 * total)


def test_correlation_time_is_the_integrated_autocorrelation():
    """On AR(1) noise of lag-1 correlation 0.6 (integrated time (1 + 0.6) / (1 - 0.6) = 4
    for the infinite series): the FFT's sum equals the direct one, near 4."""
    rng = np.random.default_rng(3)
    w = rng.standard_normal(20000)
    e = np.empty_like(w)
    e[0] = w[0]
    for t in range(1, e.size):
        e[t] = 0.6 * e[t - 1] + w[t]
    tau = correlation_time(e)
    assert tau == pytest.approx(_direct_correlation_time(e), rel=1e-9)
    assert 3.0 < tau < 5.0


def test_residual_diagnostics_off_drops_only_the_correlation_times(apps, law):
    on = [fit_application(app, law) for app in apps]
    off = [fit_application(app, law, {"residual_diagnostics": False}) for app in apps]
    states = law.library.states
    assert any(f.status == "ok" for f in on)
    for a, b in zip(on, off):
        keys = {f"correlation_time_{s}" for s in states}
        assert keys <= set(a.diagnostics)
        assert all(a.diagnostics[k] >= 1.0 for k in keys)
        assert not keys & set(b.diagnostics)
        assert {k: v for k, v in a.diagnostics.items() if k not in keys} == b.diagnostics
        assert (a.status, a.reason, a.params) == (b.status, b.reason, b.params)
        np.testing.assert_array_equal(a.covariance, b.covariance)


def test_the_study_fit_tasks_give_the_records_of_the_full_fits(apps, law):
    """:func:`fit_chunk` (residual diagnostics off) against the fits with every diagnostic:
    the same parameters, covariances, bands, grid refits and adequacy statistics."""
    laws = {"hoffmann_ostermeyer": law}
    alphas = (0.0, 0.5, 1.0)
    mine = fit_chunk((laws, apps, alphas, None))
    full = [row[name] for row in fit_applications(apps, laws, None, lambda m, e: band_record(m, e, alphas))
            for name in laws]
    assert len(mine) == len(full) == len(apps)
    for a, b in zip(mine, full):
        assert (a.status, a.reason, a.params, a.adequacy) == (b.status, b.reason, b.params, b.adequacy)
        np.testing.assert_array_equal(a.covariance, b.covariance)
        np.testing.assert_array_equal(a.grid_params, b.grid_params)
        assert a.bands == b.bands
