"""Reader: round trips of synthetic files, column mapping, streaming order."""

from __future__ import annotations

import re

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pytest

from modelgen.data import open_procedure, synth, synthesize

N_APPS, DURATION, RATE = 20, 10.0, 100.0


@pytest.fixture(scope="module")
def generated():
    return synth.generate(N_APPS, seed=3, duration=DURATION, rate=RATE, schedule="drags")


@pytest.fixture(scope="module", params=["parquet", "csv"])
def written(request, tmp_path_factory):
    path = tmp_path_factory.mktemp("rt") / f"proc.{request.param}"
    synthesize(path, n_applications=N_APPS, seed=3, duration=DURATION, rate=RATE, schedule="drags")
    return path


def test_round_trip_values(written, generated):
    proc = open_procedure(written)
    apps = list(proc.applications())
    assert [a.id for a in apps] == list(range(1, N_APPS + 1))
    assert all(a.status == "ok" and a.reason == "" for a in apps)
    for i, app in enumerate(apps):
        assert app.n_samples == int(DURATION * RATE)
        assert app.rate_hz == pytest.approx(RATE, rel=1e-9)
        assert app.first_row == i * int(DURATION * RATE) + 1
        for col in ("time", "mu", "temperature", "normal_force", "velocity"):
            np.testing.assert_allclose(getattr(app, col), generated.measured[col][i],
                                       rtol=1e-14, atol=0)


def test_info_summary(written, generated):
    info = open_procedure(written).info()
    assert info["n_applications"] == N_APPS and info["n_failed"] == 0
    assert info["n_samples"] == N_APPS * int(DURATION * RATE)
    assert info["rate_hz"]["median"] == pytest.approx(RATE)
    assert info["duration_s"]["median"] == pytest.approx(DURATION)
    mu = generated.measured["mu"]
    assert info["ranges"]["mu"] == pytest.approx([mu.min(), mu.max()])
    means = mu.mean(axis=1)
    assert info["mean_mu"]["mean"] == pytest.approx(means.mean())
    assert info["problems"] == []


@pytest.mark.parametrize("delimiter, decimal", [(";", ","), (";", "."), ("\t", "."), ("\t", ",")])
def test_semicolon_and_tab_separated_exports_with_a_decimal_comma_read_the_same_values(tmp_path, delimiter, decimal):
    import csv

    source = tmp_path / "comma.csv"
    synthesize(source, n_applications=3, seed=3, duration=DURATION, rate=RATE, schedule="drags")
    with open(source, newline="") as fh:
        header, *rows = list(csv.reader(fh))
    path = tmp_path / "export.csv"           # e.g. a spreadsheet in a German locale: 0,41 and ; between fields
    with open(path, "w") as fh:
        fh.write(delimiter.join(header) + "\n")
        for row in rows:
            fh.write(delimiter.join(field.replace(".", decimal) for field in row) + "\n")
    proc = open_procedure(path)
    apps, plain = list(proc.applications()), list(open_procedure(source).applications())
    assert [a.status for a in apps] == ["ok"] * 3
    for app, reference in zip(apps, plain):
        for col in ("time", "mu", "temperature", "normal_force", "velocity"):
            np.testing.assert_array_equal(getattr(app, col), getattr(reference, col))
    assert proc.info()["csv_dialect"] == {"delimiter": delimiter, "decimal_point": decimal, "units_row": None}


@pytest.mark.parametrize("units, problem", [
    (["s", "-", "-", "°C", "N", "m/s"], None),
    (["[s]", "", "[-]", "[degC]", "[N]", "[m/s]"], None),
    (["ms", "-", "-", "°C", "N", "m/s"], "column 'time' is in 'ms' by the units row (line 2); the reader expects s"),
    (["s", "-", "-", "K", "N", "m/s"], "column 'temperature' is in 'K' by the units row (line 2); the reader "
                                      "expects °C"),
    (["s", "-", "-", "°C", "kN", "m/s"], "column 'normal_force' is in 'kN'"),
])
def test_a_units_row_under_the_header_is_checked_and_skipped(tmp_path, units, problem):
    import csv

    from modelgen.errors import DataFileError

    source = tmp_path / "plain.csv"
    synthesize(source, n_applications=2, seed=3, duration=DURATION, rate=RATE, schedule="drags")
    with open(source, newline="") as fh:
        header, *rows = list(csv.reader(fh))
    path = tmp_path / "with_units.csv"
    with open(path, "w") as fh:
        fh.write(";".join(header) + "\n" + ";".join(units) + "\n")
        fh.writelines(";".join(f.replace(".", ",") for f in row) + "\n" for row in rows)
    if problem:
        with pytest.raises(DataFileError, match=re.escape(problem)):
            list(open_procedure(path).applications())
        return
    proc = open_procedure(path)
    for app, reference in zip(proc.applications(), open_procedure(source).applications()):
        assert app.status == "ok" and app.first_row == reference.first_row
        np.testing.assert_array_equal(app.mu, reference.mu)
    assert proc.info()["csv_dialect"]["units_row"] == units


def test_sha256_is_of_file_bytes(written):
    import hashlib

    assert open_procedure(written).sha256 == hashlib.sha256(written.read_bytes()).hexdigest()


def test_column_mapping(tmp_path, generated):
    names = {"mu": "COF", "temperature": "T_disc", "time": "t_s"}
    n = int(DURATION * RATE)
    data = {names.get(c, c): generated.measured[c][:3].ravel() for c in synth.COLUMNS}
    data["comment"] = np.zeros(3 * n)  # extra columns are ignored
    path = tmp_path / "renamed.csv"
    pcsv.write_csv(pa.table(data), path)
    proc = open_procedure(path, columns=names)
    apps = list(proc.applications())
    assert len(apps) == 3
    np.testing.assert_array_equal(apps[2].mu, generated.measured["mu"][2])
    assert proc.info()["columns"] == names


def test_time_may_restart_per_application(tmp_path):
    n = 200
    t = np.tile(np.arange(n) * 0.01, 3)
    table = pa.table({"time": t, "application": np.repeat([1, 2, 5], n),
                      "mu": np.full(3 * n, 0.4), "temperature": np.full(3 * n, 100.0),
                      "normal_force": np.full(3 * n, 200.0), "velocity": np.full(3 * n, 2.0)})
    path = tmp_path / "restart.csv"
    pcsv.write_csv(table, path)
    proc = open_procedure(path)
    assert [a.id for a in proc.applications()] == [1, 2, 5]
    assert all(a.status == "ok" for a in proc.index)
    # skipped ids are reported, not fatal
    assert proc.info()["problems"] == ["application ids skipped: 3, 4"]
    assert proc.info()["reference_power_w"] == pytest.approx(400.0)


def test_applications_span_batches(tmp_path, monkeypatch):
    """An application cut by batch boundaries comes back whole."""
    from modelgen.data import read

    monkeypatch.setattr(read, "BATCH_ROWS", 333)
    path = tmp_path / "p.parquet"
    synthesize(path, n_applications=4, seed=1, duration=5.0, rate=100.0, schedule="drags")
    ref = synth.generate(4, seed=1, duration=5.0, rate=100.0, schedule="drags")
    apps = list(open_procedure(path).applications())
    assert [a.n_samples for a in apps] == [500] * 4
    np.testing.assert_array_equal(apps[3].temperature, ref.measured["temperature"][3])


def test_arrays_are_owned_and_writable(written):
    app = next(open_procedure(written).applications())
    assert app.mu.flags.writeable and app.mu.flags.owndata and app.mu.dtype == np.float64
    app.mu -= app.mu.mean()  # consumers may work in place
