"""Hostile measurement files and data options: one line naming the file, column or row and
exit 2 (or, for a problem inside one application, a recorded reason) — never a traceback,
never a hang, never a silently wrong answer."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import string
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from modelgen.cli import main
from modelgen.data import open_procedure
from modelgen.errors import DataFileError

N = 150
COLS = ("time", "application", "mu", "temperature", "normal_force", "velocity")


@contextlib.contextmanager
def deadline(seconds: int = 20):
    """Fail (instead of hanging the suite) if the block takes longer than ``seconds``."""
    def expire(signum, frame):
        raise TimeoutError(f"no answer within {seconds} s (a hang)")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def columns(n_apps=3, ids=None):
    ids = np.repeat(np.arange(1, n_apps + 1), N) if ids is None else np.repeat(ids, N)
    k = np.arange(ids.size)
    return {"time": k * 0.01, "application": ids, "mu": 0.4 + 0.01 * np.sin(k / 30.0),
            "temperature": 100.0 + 0.01 * k, "normal_force": np.full(ids.size, 200.0),
            "velocity": np.full(ids.size, 3.0)}


def csv_text(cols, header=None) -> str:
    header = header or list(cols)
    rows = zip(*(cols[c].tolist() for c in cols))
    return ",".join(header) + "\n" + "".join(",".join(f"{v:.17g}" if isinstance(v, float) else str(v) for v in r)
                                             + "\n" for r in rows)


def info(path, *extra):
    """Run ``modelgen data info`` -> (exit status, stdout, stderr lines), with a deadline."""
    import io
    from contextlib import redirect_stderr, redirect_stdout

    out, err = io.StringIO(), io.StringIO()
    with deadline(), redirect_stdout(out), redirect_stderr(err):
        code = main(["data", "info", str(path), *extra])
    return code, out.getvalue(), err.getvalue().strip().splitlines()


def refused(path, needle, *extra):
    code, _, err = info(path, *extra)
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith("modelgen: ") and "Traceback" not in err[0], err
    assert needle in err[0], err[0]
    return err[0]


# --- files, one case each -------------------------------------------------------------

def _dup_parquet(p):
    c = columns()
    arrays = [pa.array(c[k]) for k in COLS] + [pa.array(c["mu"] * 2)]
    pq.write_table(pa.Table.from_arrays(arrays, names=list(COLS) + ["mu"]), p)


def _dup_csv(p):
    c = columns()
    p.write_text(csv_text({**c, "mu2": c["mu"] * 2}, header=list(COLS) + ["mu"]))


def _bytes(data):
    return lambda p: p.write_bytes(data)


def _text(text, encoding="utf-8"):
    return lambda p: p.write_text(text, encoding=encoding)


def _parquet(**override):
    def make(p):
        cols = {**columns(), **override}
        pq.write_table(pa.table(cols), p)
    return make


GOOD_CSV = csv_text(columns())
HEADER = ",".join(COLS) + "\n"

CASES = [
    ("dup.parquet", _dup_parquet, "column 'mu' appears 2 times (columns 3, 7)"),
    ("dup.csv", _dup_csv, "column 'mu' appears 2 times (columns 3, 7)"),
    ("utf16.csv", _text(GOOD_CSV, "utf-16"), "encoded as UTF-16 (byte-order mark)"),
    ("utf16le.csv", _text(GOOD_CSV, "utf-16-le"), "holds NUL bytes"),
    ("utf32.csv", _text(GOOD_CSV, "utf-32"), "encoded as UTF-32"),
    ("latin1.csv", _text(GOOD_CSV.replace("temperature", "temperature_°C", 1), "latin-1"),
     "header is not UTF-8 text (byte 0xb0"),
    ("latin1-value.csv", _bytes(GOOD_CSV.replace("\n0.02,1,", "\n0.02,1,0.4@", 1).encode().replace(b"@", b"\xb0")),
     "column 'mu' holds bytes that are not UTF-8 text"),
    ("garbage.csv", _bytes(bytes(range(256)) * 8), "holds NUL bytes"),
    ("garbage2.csv", _bytes(b"\xff\xd8\xff\xe0" + b"\x13\x37" * 500), "header is not UTF-8 text (byte 0xff"),
    ("garbage3.csv", _bytes(b"time,application\n\x13\x37\x01\x02\n"), "Expected 2 columns, got 1"),
    ("garbage.parquet", _bytes(b"PAR1" + b"\x00\xff" * 300 + b"PAR1"), "not a readable Parquet file"),
    ("huge-row.csv", _bytes(HEADER.encode() + b"1," * (3 << 20) + b"1\n"), "not a readable CSV file"),
    ("short-row.csv", _text(HEADER + "0,1,0.4\n" + "0.01,1,0.4,100,200,3\n"), "not a readable CSV file"),
    ("text-id.csv", _text(GOOD_CSV.replace("\n0.02,1,", "\n0.02,A1,", 1)),
     "column 'application' is not numeric: row 3 holds 'A1'"),
    ("long-text.csv", _text(GOOD_CSV.replace("\n0.02,1,0.4", "\n0.02,1," + "x" * 5000, 1)),
     "column 'mu' is not numeric: row 3 holds 'xxxxxxxx"),
    ("nan-id.csv", _text(GOOD_CSV.replace("\n0.02,1,", "\n0.02,nan,", 1)), "application id missing at row 3"),
    ("empty-id.csv", _text(GOOD_CSV.replace("\n0.02,1,", "\n0.02,,", 1)), "application id missing at row 3"),
    ("frac-id.csv", _text(GOOD_CSV.replace("\n0.02,1,", "\n0.02,1.5,", 1)),
     "application id 1.5 at row 3 is not an integer"),
    ("neg-id.parquet", _parquet(application=np.repeat([-1, 1, 2], N)), "application id -1 at row 1"),
    ("big-float-id.parquet", _parquet(application=np.repeat([2.0**53, 2.0**53 + 2, 2.0**53 + 4], N)),
     "cannot be read exactly: floating-point ids must be below 2**53"),
    ("int64-overflow.csv", _text(GOOD_CSV.replace("\n0.02,1,", "\n0.02,99999999999999999999,", 1)),
     "cannot be read exactly"),
    ("uint64.parquet", _parquet(application=pa.array(np.repeat(np.array([1, 2, 2**63 + 5], dtype=np.uint64), N))),
     "is too large (ids are integers below 2**63)"),
    ("bool.parquet", _parquet(mu=np.zeros(3 * N, dtype=bool)), "column 'mu' is not numeric (type bool)"),
    ("timestamp.parquet", _parquet(mu=pa.array(np.arange(3 * N).astype("datetime64[ms]"))),
     "column 'mu' is not numeric (type timestamp"),
    ("nested.parquet", _parquet(velocity=pa.array([[1.0]] * (3 * N))), "column 'velocity' is not numeric (type list"),
]


@pytest.mark.parametrize("name, make, needle", CASES, ids=[c[0] for c in CASES])
def test_hostile_file_is_one_line(tmp_path, name, make, needle):
    path = tmp_path / name
    make(path)
    line = refused(path, needle)
    assert str(path) in line
    with pytest.raises(DataFileError):
        with deadline():
            open_procedure(path)


@pytest.mark.parametrize("kind", ["datetime64[ms]", "datetime64[ns]", "timedelta64[us]"])
def test_parquet_time_as_timestamps_is_read_in_seconds(tmp_path, kind):
    cols = columns()
    start = np.datetime64("2024-05-01T08:00:00", "ms") if kind.startswith("datetime") else np.timedelta64(0, "ms")
    cols["time"] = pa.array((start + (np.arange(3 * N) * 10).astype("timedelta64[ms]")).astype(kind))
    path = tmp_path / "stamps.parquet"
    pq.write_table(pa.table(cols), path)
    proc = open_procedure(path)
    assert proc.n_ok == 3 and proc.index[0].rate_hz == pytest.approx(100.0, rel=1e-9)
    app = next(proc.applications())
    np.testing.assert_allclose(app.time, np.arange(N) * 0.01, rtol=0, atol=1e-12)   # s since the first stamp


def test_one_file_column_for_two_names(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text(GOOD_CSV)
    refused(path, "file column 'mu' would be read as both time and mu", "--columns", "time=mu")
    refused(path, "file column 'velocity' would be read as both normal_force and velocity",
            "--columns", "normal_force=velocity")


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_ids_above_2_53_are_read_exactly(tmp_path, suffix):
    ids = np.array([2**53 + 1, 2**53 + 2, 2**62 + 7], dtype=np.int64)   # not representable as float64
    path = tmp_path / f"big{suffix}"
    cols = columns(ids=ids)
    if suffix == ".csv":
        path.write_text(csv_text(cols))
    else:
        pq.write_table(pa.table(cols), path)
    proc = open_procedure(path)
    assert [a.id for a in proc.applications()] == [int(i) for i in ids]
    assert proc.n_ok == 3
    code, out, _ = info(path, "--json")
    assert code == 0 and [a["id"] for a in json.loads(out)["applications"]] == [int(i) for i in ids]


def test_ids_up_to_10_12_do_not_exhaust_memory(tmp_path):
    path = tmp_path / "sparse.parquet"
    pq.write_table(pa.table(columns(ids=np.array([1, 10**6, 10**12]))), path)
    code, out, _ = info(path, "--json")
    problems = json.loads(out)["problems"]
    assert code == 0
    assert problems == ["application ids skipped: 2, 3, 4, 5, 6, 7, 8, 9, 10, 11 ... (999999999997 in total)"]


def test_integer_text_ids_with_spaces_and_decimal_point(tmp_path):
    text = GOOD_CSV.replace("\n0.02,1,", "\n0.02, 1 ,", 1).replace("\n0.03,1,", "\n0.03,1.0,", 1)
    path = tmp_path / "ws.csv"
    path.write_text(text)
    proc = open_procedure(path)
    assert [a.id for a in proc.index] == [1, 2, 3] and proc.n_ok == 3


def test_a_huge_row_is_read_and_recorded(tmp_path):
    path = tmp_path / "huge.csv"
    path.write_bytes(HEADER.encode() + b"1" * (5 << 20) + b",1,0.4,100,200,3\n")
    code, out, err = info(path)
    assert code == 0 and "application 1 (row 1): too short: 1 sample(s)" in out, err


def test_utf8_bom_and_blank_lines_are_fine(tmp_path):
    path = tmp_path / "bom.csv"
    path.write_text(GOOD_CSV.replace("\n0.5,", "\n\n0.5,", 1), encoding="utf-8-sig")
    code, out, err = info(path)
    assert code == 0 and "applications  3 (3 ok, 0 failed)" in out, err


def test_fifo_named_csv_is_refused_without_hanging(tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    refused(fifo, "is a FIFO (named pipe), not a regular measurement file")


def test_device_named_csv_is_refused(tmp_path):
    dev = tmp_path / "zero.csv"
    dev.symlink_to("/dev/zero")
    refused(dev, "is a device, not a regular measurement file")


def test_unusable_paths(tmp_path):
    refused(tmp_path / ("x" * 300 + ".csv"), "cannot read")
    refused(tmp_path / "missing" / "p.csv", "no such file")
    (tmp_path / "folder.csv").mkdir()
    refused(tmp_path / "folder.csv", "is a directory")


def test_plot_to_an_unwritable_place_is_refused_before_any_work(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text(GOOD_CSV)
    (tmp_path / "file.txt").write_text("")
    refused(path, "--plot: cannot write here", "--plot", str(tmp_path / "file.txt" / "overview.png"))
    refused(path, "--plot: cannot write here", "--plot", "/proc/overview.png")
    refused(path, "is a directory", "--plot", str(tmp_path))
    # nothing is read before the check: the same with a file that does not exist at all
    refused(tmp_path / "nothere.csv", "--plot: cannot write here", "--plot", "/proc/overview.png")
    assert not list(tmp_path.glob("*.png")) and not list(tmp_path.glob(".*probe"))


@pytest.mark.parametrize("option, value, needle", [
    ("--max-gap", "-1", "--max-gap"), ("--max-gap", "nan", "max gap (--max-gap)"),
    ("--max-gap", "inf", "max gap (--max-gap)"), ("--max-gap", "1e999", "max gap (--max-gap)"),
    ("--contact-threshold", "1e-400", "contact"), ("--force-offset", "", "--force-offset"),
    ("--force-offset", "1e999", "--force-offset"), ("--columns", "mu=", "empty column name"),
])
def test_bad_data_options(tmp_path, option, value, needle):
    path = tmp_path / "p.csv"
    path.write_text(GOOD_CSV)
    refused(path, needle, option, value)


def test_bad_api_options():
    from modelgen.data.options import ReadOptions
    from modelgen.errors import UserError

    for kw in ({"contact": True}, {"max_gap": "0.5"}, {"contact_hold": 0}, {"max_excursion": 1.5},
               {"spike_sigmas": 0}, {"force_offset": float("nan")}, {"nonsense": 1}):
        with pytest.raises(UserError):
            ReadOptions.coerce(**kw)
    with pytest.raises(UserError, match="column mapping"):
        open_procedure("x.csv", columns=["mu"])


# --- random inputs --------------------------------------------------------------------

def _check_open(path: Path) -> None:
    with deadline(10):
        try:
            proc = open_procedure(path)
        except DataFileError as exc:
            assert "\n" not in str(exc) and str(path) in str(exc)
            return
        proc.info(per_application=True)
        for app in proc.applications():
            assert app.status in ("ok", "failed") and (app.status == "ok") == (app.reason == "")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=3000), st.sampled_from([".csv", ".parquet"]))
def test_random_bytes_as_a_measurement_file(data, suffix):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"f{suffix}"
        path.write_bytes(data)
        _check_open(path)


TOKENS = st.sampled_from(["", "0", "1", "2", "-1", "0.4", "200", "1e400", "-1e-400", "nan", "NaN", "inf",
                          "-inf", "1.5", "9007199254740993", "99999999999999999999", "abc", "0x10", " 3 ",
                          '"1"', '"a,b"', "1,2", "null", "N/A", "°", "\t", "1e3", "+2", "00012", "1_000"])
NAMES = st.sampled_from(list(COLS) + ["COF", "mu", "", " time", "x"])


@st.composite
def small_csv(draw):
    header = draw(st.lists(NAMES, min_size=1, max_size=8))
    if draw(st.booleans()):
        header = list(COLS) + header[:2]
    n_rows = draw(st.integers(0, 12))
    width = len(header) + draw(st.sampled_from([0, 0, 0, -1, 1]))
    rows = [",".join(draw(st.lists(TOKENS, min_size=max(width, 0), max_size=max(width, 0)))) for _ in range(n_rows)]
    newline = draw(st.sampled_from(["\n", "\r\n"]))
    return newline.join([",".join(header), *rows]) + draw(st.sampled_from(["", newline]))


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_csv())
def test_random_small_csv_texts(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "f.csv"
        path.write_text(text)
        code, out, err = info(path, "--json")
        assert code in (0, 2)
        if code == 2:
            assert len(err) == 1 and err[0].startswith("modelgen: ") and str(path) in err[0]
        else:
            summary = json.loads(out)
            assert summary["n_applications"] == summary["n_ok"] + summary["n_failed"] >= 1


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.sampled_from([np.nan, np.inf, -np.inf, -5.0, 0.0, 1e308, 2.5, -1e-300]),
                min_size=1, max_size=40), st.integers(0, 3 * N - 1), st.sampled_from(COLS))
def test_random_bad_values_inside_applications_are_recorded(values, at, column):
    """Any values anywhere: the file opens, every application is kept and either analysed
    or failed with a reason (no exception)."""
    cols = {k: np.asarray(v, dtype=np.float64) for k, v in columns().items()}
    stop = min(at + len(values), 3 * N)
    if column == "application":
        column = "mu"
    cols[column][at:stop] = values[:stop - at]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "v.parquet"
        pq.write_table(pa.table({**cols, "application": columns()["application"]}), path)
        proc = open_procedure(path)
        assert [a.id for a in proc.index] == [1, 2, 3]
        for summary in proc.index:
            assert summary.status == "ok" or summary.reason


def test_printable_messages_only():
    """A message never carries control characters from the file (one line on a terminal)."""
    from modelgen.data.read import _brief

    assert _brief(ValueError("bad\x00byte\x1b[31m\nsecond line")) == "bad?byte?[31m"
    assert all(c in string.printable or not c.isascii() for c in _brief(ValueError("x" * 500)))
    assert len(_brief(ValueError("x" * 500))) < 200
