"""The equation-error fit reads each measured column's noise colour (its lag-1 correlation
from the second differences, ``_noise_lag1``) once: the smoothing-residual check takes the
value the noise model found for the same column and samples, and computes it where the
samples differ (a sample missing in another column the law reads). The same fits either way."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import modelgen
from modelgen.identify import equation_error as ee
from modelgen.identify.fit import fit_application, prepare


@pytest.fixture(scope="module")
def apps():
    import tempfile
    from pathlib import Path

    from modelgen.cli import main
    from modelgen.data.read import open_procedure

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rig.parquet"
        main(["data", "synth", "--out", str(path), "--applications", "2", "--seed", "7", "--duration", "20",
              "--artefacts", "none"])
        return list(open_procedure(path).applications())


@pytest.fixture(scope="module")
def law():
    return prepare(modelgen.load_model("hoffmann_ostermeyer").law)


def _with_gap(app):
    """The application with a few velocity samples missing: the samples every column is present
    in are no longer those of the states' own columns."""
    velocity = np.array(app.velocity, dtype=np.float64)
    velocity[velocity.size // 3: velocity.size // 3 + 5] = np.nan
    return dataclasses.replace(app, velocity=velocity)


def _fits(apps, law, monkeypatch, recompute: bool):
    calls = [0]
    plain = ee._noise_lag1

    def counted(raw):
        calls[0] += 1
        return plain(raw)

    monkeypatch.setattr(ee, "_noise_lag1", counted)
    if recompute:      # the previous behaviour: the check computes it again
        monkeypatch.setattr(ee.EquationError, "_known_noise_lag1", lambda self, column, raw, rows, f: counted(f))
    out = [fit_application(app, law, {"strategy": "equation-error"}) for app in apps]
    monkeypatch.undo()
    return out, calls[0]


def _same(a, b):
    assert (a.status, a.reason, a.params) == (b.status, b.reason, b.params)
    np.testing.assert_array_equal(a.covariance, b.covariance)
    assert a.diagnostics.keys() == b.diagnostics.keys()
    for k, v in a.diagnostics.items():
        assert v == b.diagnostics[k] or (v != v and b.diagnostics[k] != b.diagnostics[k]), k


def test_each_column_noise_colour_is_read_once(apps, law, monkeypatch):
    columns = {law.column(name) for name in (*law.states, *law.inputs)}
    once, n_once = _fits(apps, law, monkeypatch, recompute=False)
    twice, n_twice = _fits(apps, law, monkeypatch, recompute=True)
    assert any(f.status == "ok" for f in once)
    assert n_once == len(apps) * len(columns)                       # before: and once more per state
    assert n_twice == len(apps) * (len(columns) + len(law.states))
    for a, b in zip(once, twice):
        _same(a, b)


def test_other_samples_compute_it_again(apps, law, monkeypatch):
    gapped = [_with_gap(app) for app in apps]
    once, n_once = _fits(gapped, law, monkeypatch, recompute=False)
    twice, n_twice = _fits(gapped, law, monkeypatch, recompute=True)
    assert n_once == n_twice                     # the states' samples differ from the fit's: computed again
    for a, b in zip(once, twice):
        _same(a, b)
