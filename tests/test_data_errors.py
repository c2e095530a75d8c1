"""Bad inputs: file-level problems exit 2 with one line; application problems are recorded."""

from __future__ import annotations

import numpy as np
import pytest

from lawdata import write_columns
from modelgen.cli import main
from modelgen.data import open_procedure

N = 300  # samples per application in the hand-made files


def table(n_apps=3, n=N, **overrides):
    """Column dict of a clean procedure: n_apps applications of n samples at 100 Hz."""
    cols = {
        "time": np.arange(n_apps * n) * 0.01,
        "application": np.repeat(np.arange(1, n_apps + 1), n),
        "mu": 0.4 + 0.01 * np.sin(np.arange(n_apps * n) / 50.0),
        "temperature": np.linspace(100.0, 150.0, n_apps * n),
        "normal_force": np.full(n_apps * n, 200.0),
        "velocity": np.full(n_apps * n, 3.0),
    }
    cols.update(overrides)
    return cols


def run_info(path, capsys, *extra):
    code = main(["data", "info", str(path), *extra])
    err = capsys.readouterr().err.strip()
    return code, err


def assert_error(path, capsys, *needles, extra=()):
    code, err = run_info(path, capsys, *extra)
    assert code == 2
    assert err.count("\n") == 0 and "Traceback" not in err
    assert str(path) in err
    for needle in needles:
        assert needle in err, err


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_missing_column(tmp_path, capsys, suffix):
    cols = table()
    del cols["velocity"]       # (a file without a temperature column is read without it: test_no_temperature_column.py)
    path = write_columns(tmp_path / f"m{suffix}", cols)
    assert_error(path, capsys, "missing column 'velocity'")


def test_missing_mapped_column(tmp_path, capsys):
    path = write_columns(tmp_path / "m.csv", table())
    assert_error(path, capsys, "missing column 'COF' (mapped to mu)", extra=("--columns", "mu=COF"))


def test_bad_column_mapping(tmp_path, capsys):
    path = write_columns(tmp_path / "m.csv", table())
    code, err = run_info(path, capsys, "--columns", "friction=COF")
    assert code == 2 and "unknown name 'friction'" in err


def test_text_in_numeric_column_csv(tmp_path, capsys):
    mu = table()["mu"].astype(object)
    mu[417] = "0.4o"
    path = write_columns(tmp_path / "t.csv", table(mu=[str(v) for v in mu]))
    assert_error(path, capsys, "column 'mu' is not numeric", "row 418", "'0.4o'")


def test_text_in_numeric_column_parquet(tmp_path, capsys):
    temp = [f"{v:.3f}" for v in table()["temperature"]]
    temp[5] = "hot"
    path = write_columns(tmp_path / "t.parquet", table(temperature=temp))
    assert_error(path, capsys, "column 'temperature' is not numeric", "row 6", "'hot'")


def test_empty_file(tmp_path, capsys):
    for name in ("e.csv", "e.parquet"):
        path = tmp_path / name
        path.write_bytes(b"")
        assert_error(path, capsys, "file is empty")


def test_header_only(tmp_path, capsys):
    path = tmp_path / "h.csv"
    path.write_text("time,application,mu,temperature,normal_force,velocity\n")
    assert_error(path, capsys, "no data rows")
    empty = {k: np.zeros(0) for k in table()}
    assert_error(write_columns(tmp_path / "h.parquet", empty), capsys, "no data rows")


def test_unknown_file_type(tmp_path, capsys):
    path = tmp_path / "proc.xlsx"
    path.write_bytes(b"PK\x03\x04")
    assert_error(path, capsys, "unknown file type '.xlsx'")


def test_unreadable(tmp_path, capsys):
    assert_error(tmp_path / "nothere.csv", capsys, "no such file")
    folder = tmp_path / "dir.parquet"
    folder.mkdir()
    assert_error(folder, capsys, "is a directory")
    garbage = tmp_path / "g.parquet"
    garbage.write_bytes(b"not parquet at all" * 10)
    assert_error(garbage, capsys, "not a readable Parquet file")


@pytest.mark.parametrize("value,needle", [(2.5, "application id 2.5 at row 301 is not an integer"),
                                          (0, "application id 0 at row 301"),
                                          (np.nan, "application id missing at row 301")])
def test_bad_application_ids(tmp_path, capsys, value, needle):
    ids = table()["application"].astype(float)
    ids[300] = value
    assert_error(write_columns(tmp_path / "ids.parquet", table(application=ids)), capsys, needle)


def test_split_application_is_refused(tmp_path, capsys):
    ids = table()["application"].copy()
    ids[700:750] = 2  # rows of application 2 reappear inside application 3
    assert_error(write_columns(tmp_path / "split.csv", table(application=ids)), capsys,
                 "rows of application 2 are not contiguous", "row 701")
    ids = np.repeat([2, 1, 3], N)
    assert_error(write_columns(tmp_path / "order.csv", table(application=ids)), capsys,
                 "applications out of order", "row 301")


# --- problems inside one application: recorded, never dropped -------------------------

def reasons(path):
    proc = open_procedure(path)
    apps = list(proc.applications())
    assert [a.id for a in apps] == [1, 2, 3]  # nothing dropped
    return {a.id: (a.status, a.reason) for a in apps}, proc


def test_nan_run(tmp_path):
    """A dropout up to --max-gap is bridged and counted; a longer one fails with the time."""
    mu = table()["mu"].copy()
    mu[350:362] = np.nan          # 0.12 s: bridged
    mu[700:760] = np.nan          # 0.6 s > 0.5 s: fails
    got, proc = reasons(write_columns(tmp_path / "nan.csv", table(mu=mu)))
    assert got[1] == ("ok", "") and got[2] == ("ok", "")
    record = proc.index[1].decisions()
    assert (record["n_bridged"], record["n_nonfinite"], record["n_analysed"]) == (12, 12, 300)
    status, reason = got[3]
    assert status == "failed"
    assert reason == ("missing samples: 60 in a row (0.6 s; NaN/inf in mu) from row 701 (t=7 s), "
                      "longer than the longest bridged gap (0.5 s)")
    info = proc.info()
    assert info["n_failed"] == 1 and info["problems"][0].startswith("application 3 (row 601): missing samples")
    assert info["preparation"]["n_bridged"] == 12 and info["preparation"]["applications_bridged"] == 1
    # the same file with a longer allowed gap: nothing fails, 72 samples bridged
    wide = open_procedure(tmp_path / "nan.csv", max_gap=0.7)
    assert wide.n_ok == 3 and wide.preparation()["n_bridged"] == 72


def test_inf_in_parquet(tmp_path):
    force = table()["normal_force"].copy()
    force[10] = np.inf
    force[400:460] = -np.inf
    got, proc = reasons(write_columns(tmp_path / "inf.parquet", table(normal_force=force)))
    assert got[1] == ("ok", "") and proc.index[0].decisions()["n_bridged"] == 1
    app = next(proc.applications())
    assert np.isnan(app.normal_force[10]) and app.missing.sum() == 1
    assert got[2][0] == "failed" and "NaN/inf in normal_force" in got[2][1]


def test_time_backwards(tmp_path):
    time = table()["time"].copy()
    time[650] = time[648]
    got, _ = reasons(write_columns(tmp_path / "back.csv", table(time=time)))
    status, reason = got[3]
    assert status == "failed"
    assert "time runs backwards at row 651" in reason
    assert got[2] == ("ok", "")


def test_gap(tmp_path):
    time = table()["time"].copy()
    time[150:] += 2.0
    got, _ = reasons(write_columns(tmp_path / "gap.parquet", table(time=time)))
    status, reason = got[1]
    assert status == "failed" and "gap of 2.01 s (sampling step 0.01 s) before row 151" in reason
    # a jump between applications is no gap: application 2 and 3 are fine
    assert got[2] == ("ok", "") and got[3] == ("ok", "")


def test_non_uniform_sampling_is_resampled(tmp_path):
    """A stamp off the grid by 0.3 steps is data: the application is resampled onto the
    uniform grid, the interpolated samples counted, the values an independent np.interp."""
    cols = table()
    time = cols["time"].copy()
    time[400] += 0.003
    got, proc = reasons(write_columns(tmp_path / "jit.csv", table(time=time)))
    assert got[2] == ("ok", "")
    rec = proc.index[1].decisions()
    assert rec["n_resampled"] == 1 and rec["n_analysed"] == N
    assert "irregular sampling" in rec["reader_notes"]
    app = list(proc.applications())[1]
    assert app.rate_hz == pytest.approx(100.0)
    rows = slice(N, 2 * N)
    expected = np.interp(app.time, time[rows], cols["mu"][rows])
    assert np.allclose(app.time, 3.0 + 0.01 * np.arange(N), rtol=0, atol=1e-12)
    assert np.max(np.abs(app.mu - expected)) < 1e-12
    assert app.mu[100] != cols["mu"][400] and app.mu[99] == cols["mu"][399]


def test_rounded_time_stamps_are_uniform(tmp_path):
    """300 Hz stamped to the millisecond: steps of 3 and 4 ms, still one uniform grid."""
    time = np.round(np.arange(3 * N) / 300.0 + 1000.0, 3)
    got, proc = reasons(write_columns(tmp_path / "ms.csv", table(time=time)))
    assert all(v == ("ok", "") for v in got.values())
    assert proc.index[0].rate_hz == pytest.approx(300.0, rel=1e-3)


def test_too_short(tmp_path):
    ids = np.r_[np.ones(400), np.full(50, 2), np.full(450, 3)]
    got, proc = reasons(write_columns(tmp_path / "short.csv", table(application=ids)))
    assert got[2] == ("failed", "too short: 50 sample(s), need at least 100")
    assert proc.index[1].n_samples == 50 and proc.index[1].rate_hz == pytest.approx(100.0)


def test_impossible_values_flagged(tmp_path):
    """Sustained non-physical values fail the application; an isolated one is a missing sample."""
    force = table()["normal_force"].copy()
    force[20:30] = -5.0
    mu = table()["mu"].copy()
    mu[320:325] = 2.4
    mu[700] = -0.1               # isolated: bridged and counted
    got, proc = reasons(write_columns(tmp_path / "phys.parquet", table(normal_force=force, mu=mu)))
    assert got[1] == ("failed", "negative normal force: -5 at row 21 (t=0.2 s) (10 consecutive sample(s), "
                                "more than 3; 10 sample(s) in total)")
    assert got[2][0] == "failed" and "mu outside [0, 2]: 2.4 at row 321" in got[2][1]
    assert got[3] == ("ok", "")
    assert proc.index[2].decisions()["n_excursions"] == 1 and proc.index[2].decisions()["n_bridged"] == 1


def test_info_cli_lists_problems(tmp_path, capsys):
    mu = table()["mu"].copy()
    mu[5] = np.nan
    mu[100:200] = np.nan
    path = write_columns(tmp_path / "p.csv", table(mu=mu))
    assert main(["data", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "applications  3 (2 ok, 1 failed)" in out
    assert "application 1 (row 1): missing samples: 100 in a row (1 s; NaN/inf in mu) from row 101" in out
    assert "rate          100 Hz" in out
