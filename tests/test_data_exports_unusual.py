"""Measurement files as lab software exports them, written from docs/data.md alone.

The same samples in another dialect (semicolons, decimal commas, a byte-order mark,
CRLF line ends, a units row, another column order) must give the very same fit as the
Parquet file; what the reader cannot read is one line naming the file, exit status 2.
"""

import warnings

import numpy as np
import pandas as pd
import pytest

from modelgen.cli import main

COLUMNS = ["time", "application", "mu", "temperature", "normal_force", "velocity"]


@pytest.fixture(scope="module")
def procedure(tmp_path_factory):
    folder = tmp_path_factory.mktemp("exports")
    path = folder / "rig.parquet"
    assert main(["data", "synth", "--out", str(path), "--applications", "3", "--seed", "4",
                 "--duration", "15"]) == 0
    return path, pd.read_parquet(path)


def _csv(path, frame, sep=";", decimal=",", units=None, encoding="utf-8", bom=False, crlf=False):
    lines = [sep.join(frame.columns)] + ([sep.join(units)] if units else [])
    for row in frame.itertuples(index=False):
        fields = ["" if isinstance(v, float) and np.isnan(v) else repr(v) if isinstance(v, float) else str(v)
                  for v in row]
        lines.append(sep.join(f.replace(".", decimal) for f in fields))
    data = (("\r\n" if crlf else "\n").join(lines) + "\n").encode(encoding)
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + data)
    return path


def _fit(data, out):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        status = main(["fit", "--data", str(data), "--out", str(out), "--quiet"])
    return status, [w for w in caught if issubclass(w.category, RuntimeWarning)]


def test_semicolon_decimal_comma_bom_crlf_units_row_reordered_is_the_parquet_fit(procedure, tmp_path, capsys):
    path, frame = procedure
    assert _fit(path, tmp_path / "ref")[0] == 0
    order = ["velocity", "mu", "application", "normal_force", "time", "temperature"]
    units = {"time": "[s]", "application": "[-]", "mu": "[-]", "temperature": "[°C]", "normal_force": "[N]",
             "velocity": "[m/s]"}
    export = _csv(tmp_path / "export.csv", frame[order], units=[units[c] for c in order], bom=True, crlf=True)
    assert _fit(export, tmp_path / "csv")[0] == 0
    ref = pd.read_csv(tmp_path / "ref" / "parameters.csv")
    got = pd.read_csv(tmp_path / "csv" / "parameters.csv")
    assert list(got["status"]) == list(ref["status"])
    for name in ("alpha", "beta", "gamma", "delta", "epsilon", "T0", "se_alpha", "se_T0"):
        np.testing.assert_allclose(got[name], ref[name], rtol=1e-12, err_msg=name)


def test_latin1_units_row_is_named_as_an_encoding_problem(procedure, tmp_path, capsys):
    # the header is ASCII, only the units row holds the Latin-1 degree sign (byte 0xb0):
    # it used to be refused as "column 'temperature' is in '\ufffdC' ... expects °C"
    _, frame = procedure
    export = _csv(tmp_path / "latin1.csv", frame, units=["s", "-", "-", "°C", "N", "m/s"], encoding="latin-1")
    assert _fit(export, tmp_path / "out")[0] == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "latin1.csv" in err[0] and "units row (line 2) is not UTF-8 text" in err[0]
    assert "'temperature'" in err[0] and "is in" not in err[0]


def test_application_with_a_single_sample_fails_quietly_with_its_reason(procedure, tmp_path):
    _, frame = procedure
    one = pd.DataFrame([dict(time=1e4, application=2, mu=0.4, temperature=100.0, normal_force=200.0,
                             velocity=5.0)])
    data = pd.concat([frame[frame.application == 1], one, frame[frame.application == 3]])
    path = tmp_path / "single.parquet"
    data[COLUMNS].to_parquet(path)
    status, runtime_warnings = _fit(path, tmp_path / "out")
    assert status == 0
    assert not runtime_warnings, [str(w.message) for w in runtime_warnings]   # was: Mean of empty slice
    table = pd.read_csv(tmp_path / "out" / "parameters.csv")
    assert list(table["application"]) == [1, 2, 3]
    row = table[table.application == 2].iloc[0]
    assert row["status"] == "failed" and row["reason"].startswith("too short: 1 sample(s)")


def test_time_column_in_minutes_is_never_an_ok_equation_error_fit(procedure, tmp_path, monkeypatch):
    # the same samples with the time column in minutes: a record of 0.25 "s" whose friction
    # relaxes in 0.05 "s". The TVR weight (0.003 s^2) then smooths the dynamics away, and the
    # equation-error fit used to be `ok` with delta 0.17 +- 0.014 where the data say 5.1 (z = -350)
    path, frame = procedure
    assert _fit(path, tmp_path / "seconds")[0] == 0
    seconds = pd.read_csv(tmp_path / "seconds" / "parameters.csv")
    assert (seconds["status"] == "ok").sum() >= 2
    minutes = frame.copy()
    minutes["time"] = minutes["time"] / 60.0
    data = tmp_path / "minutes.parquet"
    minutes.to_parquet(data)
    assert _fit(data, tmp_path / "minutes")[0] == 0
    table = pd.read_csv(tmp_path / "minutes" / "parameters.csv")
    assert not (table["status"] == "ok").any(), table[["status", "delta", "se_delta"]]
    # read as 6 kHz, the fit takes 10-ms block means of 60 samples: then not determined; analysed
    # per sample, the smoothing check names the time column
    from modelgen.identify import base

    monkeypatch.setattr(base, "AVERAGE_STEP", 0.0)
    assert _fit(data, tmp_path / "minutes-per-sample")[0] == 0
    table = pd.read_csv(tmp_path / "minutes-per-sample" / "parameters.csv")
    assert not (table["status"] == "ok").any(), table[["status", "delta", "se_delta"]]
    for reason in table["reason"]:
        assert "the TV smoothing leaves structure in" in reason and "time column is in seconds" in reason


def test_time_column_in_kiloseconds_fails_each_application_with_a_reason_in_words(procedure, tmp_path, capsys):
    # sampled at 10 us by its time column: the TV smoothing's system is singular; the reason
    # used to be "LinAlgError: 1200th leading minor not positive definite (_basic.py:1029)"
    path, frame = procedure
    scaled = frame.copy()
    scaled["time"] = scaled["time"] / 1000.0
    data = tmp_path / "kiloseconds.parquet"
    scaled.to_parquet(data)
    assert _fit(data, tmp_path / "out")[0] == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no usable application out of 3" in err[0]
    assert "ValueError" not in err[0] and "the TV smoothing of 'mu' is numerically singular" in err[0]
    table = pd.read_csv(tmp_path / "out" / "parameters.csv")
    assert list(table["status"]) == ["failed"] * 3
    for reason in table["reason"]:
        assert "the TV smoothing of 'mu' is numerically singular at the sampling step 1e-05 s" in reason
        assert "is the time column in seconds?" in reason and "leading minor" not in reason
        assert not reason.startswith("ValueError") and ".py:" not in reason


def _ar1(rng, n, phi):
    white = rng.standard_normal(n + 200)
    out = np.empty_like(white)
    out[0] = white[0]
    for i in range(1, white.size):
        out[i] = phi * out[i - 1] + white[i]
    return out[200:]


def test_noise_coloured_by_an_anti_aliasing_filter_is_not_taken_for_smoothing_bias(tmp_path, monkeypatch):
    # a 1 kHz rig whose sensor noise is AR(1) with phi = 0.8 (same variance as the synthetic
    # white noise): raw - smoothed has lag-1 correlation 0.8 because the noise has. The
    # smoothing check used to refuse every application
    from modelgen.identify import equation_error

    path = tmp_path / "rig.parquet"
    assert main(["data", "synth", "--out", str(path), "--applications", "3", "--seed", "4", "--duration", "15",
                 "--rate", "1000", "--no-model-error", "--artefacts", "none"]) == 0
    frame, truth = pd.read_parquet(path), pd.read_parquet(tmp_path / "rig.truth.parquet")
    rng = np.random.default_rng(7)
    for column in ("mu", "temperature"):
        for rows in frame.groupby("application").groups.values():
            noise = frame.loc[rows, column].to_numpy() - truth.loc[rows, column].to_numpy()
            coloured = _ar1(rng, len(rows), 0.8)
            frame.loc[rows, column] = truth.loc[rows, column].to_numpy() + coloured / coloured.std() * noise.std()
    data = tmp_path / "coloured.parquet"
    frame.to_parquet(data)
    assert _fit(data, tmp_path / "out")[0] == 0
    table = pd.read_csv(tmp_path / "out" / "parameters.csv")
    assert not table["reason"].astype(str).str.contains("TV smoothing").any(), table["reason"]
    ok = table[table.status == "ok"]
    assert len(ok) >= 2
    params = ["alpha", "beta", "gamma", "delta", "epsilon", "T0"]
    first = truth.groupby("application")[params].first()
    z = np.concatenate([(ok[p] - first.loc[ok.application, p].to_numpy()) / ok[f"se_{p}"] for p in params])
    # the standard errors take the noise as AR(1): with it white they were about 2 times too
    # small (median |z| 2.7, a third beyond 3)
    z = z[np.isfinite(z)]
    assert np.median(np.abs(z)) < 1.2 and np.mean(np.abs(z) < 3) > 0.85, z
    # the residual is as correlated as before: the former fixed limit refuses every application
    # (analysed per sample: the 10-ms block means the fit takes of 1-kHz data have a lag-1
    # correlation of the noise well below 0.8)
    from modelgen.identify import base

    monkeypatch.setattr(base, "AVERAGE_STEP", 0.0)
    monkeypatch.setattr(equation_error, "NOISE_LAG1_MARGIN", -1.0)
    assert _fit(data, tmp_path / "fixed")[0] == 0
    fixed = pd.read_csv(tmp_path / "fixed" / "parameters.csv")
    assert fixed["reason"].astype(str).str.contains("the TV smoothing leaves structure in").all()


@pytest.mark.parametrize("phi", [0.0, 0.3, 0.6, 0.8])
def test_the_noise_colour_is_read_from_second_differences_whatever_the_slow_signal(phi):
    from modelgen.identify.equation_error import _noise_lag1

    t = np.arange(50000) * 1e-3
    slow = 50.0 * np.sin(0.5 * t) + 20.0 * t       # 50 times the noise, varying over seconds
    for seed in range(3):
        noise = _ar1(np.random.default_rng(seed), t.size, phi)
        assert abs(_noise_lag1(noise + slow) - phi) < 0.05


def test_the_covariance_of_ar1_noise_is_one_backward_recursion():
    from modelgen.identify.noise import coloured

    rng = np.random.default_rng(1)
    P, phi = rng.standard_normal((300, 3)), 0.7
    sigma = phi ** np.abs(np.subtract.outer(np.arange(300), np.arange(300)))
    Q = coloured(P, phi)
    np.testing.assert_allclose(Q.T @ Q, P.T @ sigma @ P, rtol=1e-10, atol=1e-10)
