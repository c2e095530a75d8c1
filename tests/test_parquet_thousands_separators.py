"""A Parquet file whose number columns are stored as text (a frame pandas wrote with object
columns, a database export) with a thousands separator in them ("1,234.5" N) was refused,
'column ... is not numeric', while the same values in a CSV file are read. The Parquet text
column is read by the CSV rules: an unambiguous grouping without its separator, anything else
refused in one line naming the file, the column and the row. A text column of plain numbers
and a numeric column read as before, bit for bit."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from modelgen.cli import main
from modelgen.data import open_procedure
from modelgen.errors import DataFileError

N = 400
SIGNALS = ("time", "mu", "temperature", "normal_force", "velocity")


def _values():
    k = np.arange(N)
    # the clock passes 1000 s and the force 1000 N inside the application
    return {"time": np.round(999.0 + 0.01 * k, 2), "mu": np.round(0.4 + 0.002 * np.sin(k / 9), 6),
            "temperature": np.round(100 + 0.1 * k, 2), "normal_force": np.round(900.0 + 0.75 * k, 2),
            "velocity": np.full(N, 2.0)}


def _grouped(x: float, sep: str) -> str:
    """``x`` with two decimals, its digits grouped by three with ``sep`` (written independently
    of the reader)."""
    whole, frac = f"{x:.2f}".split(".")
    groups = []
    while len(whole) > 3:
        groups.insert(0, whole[-3:])
        whole = whole[:-3]
    return sep.join([whole, *groups]) + "." + frac


def _write(path, text=None, sep=None, rows_per_group=None):
    """The procedure as Parquet: every column float64, or those in ``text`` as strings (the
    time and force grouped with ``sep`` when given, else plain ``%.2f``)."""
    v = _values()
    table = {"time": v["time"], "application": np.ones(N, dtype=np.int64)}
    table.update({k: v[k] for k in SIGNALS[1:]})
    for name in text or ():
        digits = 6 if name == "mu" else 2
        table[name] = [(_grouped(x, sep) if sep is not None and name in ("time", "normal_force")
                        else f"{x:.{digits}f}") for x in v[name]]
    pq.write_table(pa.table(table), path, row_group_size=rows_per_group)
    return path


def _arrays(path):
    (app,) = list(open_procedure(path).applications())
    assert app.status == "ok", app.reason
    return {k: getattr(app, k) for k in SIGNALS}


def _same(a, b):
    for k in SIGNALS:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


@pytest.mark.parametrize("sep", [",", " ", "'", "\u202f"])
def test_grouped_text_reads_as_the_numeric_file(tmp_path, sep):
    numeric = _arrays(_write(tmp_path / "numeric.parquet"))
    grouped = _arrays(_write(tmp_path / "grouped.parquet", text=SIGNALS, sep=sep, rows_per_group=150))
    _same(grouped, numeric)
    v = _values()
    assert numeric["normal_force"].max() == pytest.approx(v["normal_force"].max()) and v["normal_force"].max() > 1000


def test_plain_text_and_numeric_read_as_before(tmp_path):
    """A text column of plain numbers reads as the numeric file (as before the change)."""
    numeric = _arrays(_write(tmp_path / "numeric.parquet"))
    text = _arrays(_write(tmp_path / "text.parquet", text=SIGNALS))
    _same(text, numeric)
    v = _values()
    assert np.array_equal(numeric["normal_force"], v["normal_force"])   # the values written, independently


def _refusal(path, capsys) -> str:
    assert main(["data", "info", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_an_ambiguous_grouping_is_refused_naming_file_column_row(tmp_path, capsys):
    path = _write(tmp_path / "amb.parquet", text=("normal_force",))
    table = pq.read_table(path).to_pydict()
    table["normal_force"][7] = "1,234"            # 1234, or 1.234 with a decimal comma?
    pq.write_table(pa.table(table), path)
    with pytest.raises(DataFileError, match=r"column 'normal_force' is not numeric: row 8 holds '1,234' "
                                            r"\(a thousands separator or a decimal comma"):
        open_procedure(path)
    line = _refusal(path, capsys)
    assert "amb.parquet" in line and "row 8" in line and "'normal_force'" in line


def test_a_bad_grouping_and_text_after_a_grouped_field_are_named(tmp_path):
    path = _write(tmp_path / "bad.parquet", text=("normal_force",), sep=",")
    table = pq.read_table(path).to_pydict()
    assert table["normal_force"][200] == "1,050.00"
    table["normal_force"][300] = "1,23,4.5"         # not groups of three
    pq.write_table(pa.table(table), path)
    with pytest.raises(DataFileError, match=r"row 301 holds '1,23,4.5'"):
        open_procedure(path)
    table["normal_force"][300] = "abc"              # other text after read grouped fields: that row named
    pq.write_table(pa.table(table), path)
    with pytest.raises(DataFileError, match=r"column 'normal_force' is not numeric: row 301 holds 'abc'"):
        open_procedure(path)


@pytest.mark.parametrize("marker", ["n/a", "NA", "NULL", "#N/A"])
def test_a_missing_value_marker_beside_grouped_fields_is_a_missing_value(tmp_path, marker):
    """A missing-value marker is a missing value in a plain CSV; in a text column that holds
    grouped numbers (Parquet, or a CSV read as text past its first grouped field) it was refused,
    'row 301 holds 'n/a''. It reads as the numeric file with that sample missing does."""
    path = _write(tmp_path / "marker.parquet", text=("normal_force",), sep=",")
    table = pq.read_table(path).to_pydict()
    table["normal_force"][300] = marker
    pq.write_table(pa.table(table), path)
    numeric = _write(tmp_path / "numeric.parquet")
    table = pq.read_table(numeric).to_pydict()
    table["normal_force"][300] = None
    pq.write_table(pa.table(table), numeric)
    got, want = _arrays(path), _arrays(numeric)
    for name in SIGNALS:
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    csv = tmp_path / "marker.csv"
    lines = ["time,application,mu,temperature,normal_force,velocity"]
    for k in range(N):
        force = marker if k == 300 else f'"{_grouped(_values()["normal_force"][k], ",")}"'
        v = _values()
        lines.append(f'{v["time"][k]:.2f},1,{v["mu"][k]:.6f},{v["temperature"][k]:.2f},{force},{v["velocity"][k]:.1f}')
    csv.write_text("\n".join(lines) + "\n")
    got = _arrays(csv)
    for name in SIGNALS:
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
