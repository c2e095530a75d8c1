"""Numbers with a thousands separator (a spreadsheet's ``"1,234.5"`` in a quoted CSV field, the
German export's ``1.234,5``, the Swiss ``1'234.5``, a space ``1 234.5``) made the plain CSV
reader refuse the file ('not numeric'), and a reading profile likewise. They are read where
the grouping is unambiguous (groups of three digits, the decimal mark after them, or a
separator that is no decimal mark), the same numbers as the file without separators bit for
bit; ``1,234`` in a file with a decimal point (1234, or 1.234 with a decimal comma?) is
refused in one line naming the file, the column and the row. Files read before read as before."""

from __future__ import annotations

import numpy as np
import pytest

from modelgen.data import open_procedure, open_profiled
from modelgen.data.grouping import grouped_value
from modelgen.errors import DataFileError

N = 400
SIGNALS = ("time", "mu", "temperature", "normal_force", "velocity")


def _grouped(x: float, sep: str, dec: str) -> str:
    """``x`` with two decimals, its digits grouped by three with ``sep``, decimal mark ``dec``."""
    whole, frac = f"{x:.2f}".split(".")
    groups = []
    while len(whole) > 3:
        groups.insert(0, whole[-3:])
        whole = whole[:-3]
    return sep.join([whole, *groups]) + dec + frac


def _values():
    k = np.arange(N)
    # the clock passes 1000 s and the force 1000 N inside the application: plain and grouped numbers mixed
    return {"time": 999.0 + 0.01 * k, "mu": 0.4 + 0.002 * np.sin(k / 9), "temperature": 100 + 0.1 * k,
            "normal_force": 900.0 + 0.75 * k, "velocity": np.full(N, 2.0)}


def _write(path, sep=None, dec=".", delimiter=",", quote=False):
    """The file with every time and force written with ``sep`` (None: plain, as ``%.2f``)."""
    v = _values()
    lines = [delimiter.join(("time", "application", "mu", "temperature", "normal_force", "velocity"))]
    def num(name, i, digits=2):
        x = float(v[name][i])
        if sep is not None and name in ("time", "normal_force"):
            text = _grouped(x, sep, dec)
        else:
            text = f"{x:.{digits}f}".replace(".", dec)
        return f'"{text}"' if quote else text

    for i in range(N):
        lines.append(delimiter.join((num("time", i), "1", num("mu", i, 6), num("temperature", i),
                                     num("normal_force", i), num("velocity", i, 1))))
    path.write_text("\n".join(lines) + "\n")
    return path


def _arrays(path):
    (app,) = list(open_procedure(path).applications())
    assert app.status == "ok", app.reason
    return {name: getattr(app, name) for name in SIGNALS}


@pytest.mark.parametrize("sep, dec, delimiter, quote", [
    (",", ".", ",", True),          # "1,000.01" quoted in a comma-separated file (a spreadsheet)
    (".", ",", ";", False),         # 1.000,01 in a semicolon export with a decimal comma (German locale)
    ("'", ".", ",", False),         # 1'000.01 (Swiss)
    (" ", ".", ";", False),         # 1 000.01 (a space, ISO 31-0)
    ("\u202f", ",", ";", False),    # a narrow no-break space with a decimal comma (French locale)
])
def test_grouped_numbers_read_as_the_plain_file(tmp_path, sep, dec, delimiter, quote):
    plain = _arrays(_write(tmp_path / "plain.csv"))
    grouped = _arrays(_write(tmp_path / "grouped.csv", sep, dec, delimiter, quote))
    for name in SIGNALS:
        assert np.array_equal(plain[name], grouped[name]), name
    assert plain["normal_force"].max() > 1000 > plain["normal_force"].min()     # both kinds were read
    assert plain["time"][-1] == pytest.approx(1002.99)


def test_a_grouped_number_past_the_first_block_is_read(tmp_path, monkeypatch):
    """The float reader reads the first blocks; the rows from the one that holds a grouped
    number on are read as text, every row once."""
    import modelgen.data.read as read

    monkeypatch.setattr(read, "CSV_BLOCK_BYTES", 4096)
    plain = _arrays(_write(tmp_path / "plain.csv"))
    grouped = _arrays(_write(tmp_path / "grouped.csv", ",", ".", ",", True))
    for name in SIGNALS:
        assert np.array_equal(plain[name], grouped[name]), name


def test_an_ambiguous_grouping_is_refused_naming_the_row(tmp_path):
    path = _write(tmp_path / "plain.csv")
    lines = path.read_text().splitlines()
    fields = lines[301].split(",")
    fields[4] = '"1,234"'            # 1234 N, or 1.234 N with a decimal comma?
    lines[301] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFileError) as err:
        open_procedure(path)
    text = str(err.value)
    assert "normal_force" in text and "row 301 holds '1,234'" in text and "cannot be told apart" in text, text
    assert str(path) in text and "\n" not in text
    # groups of other than three digits are no thousands grouping
    fields[4] = "1'23.5"
    lines[301] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFileError, match=r"row 301 holds \"1'23.5\" \(a thousands separator groups three"):
        open_procedure(path)


@pytest.mark.parametrize("text, decimal, value", [
    ("1,234.5", ".", 1234.5), ("-12,345,678.25", ".", -12345678.25), ("1,234,567", ".", 1234567.0),
    ("1.234,5", ",", 1234.5), ("1.234.567", ",", 1234567.0), ("1 234", ".", 1234.0), ("1'234,5", ",", 1234.5),
    ("1,234", ".", str), ("1.234", ",", str), ("0,410", ".", None), ("1,2345.5", ".", None),
    ("1,234 567.5", ".", str),
    ("12,34.5", ".", None), ("1,2,3", ".", str), ("1'23.5", ".", str), ("1.234,5", ".", None), ("1,234.5", ",", None),
    ("3.00", ",", None), ("abc", ".", None), ("0.4o", ".", None),
])
def test_grouping_rules(text, decimal, value):
    got = grouped_value(text, decimal)
    if value is str or value is None:
        assert got is None if value is None else isinstance(got, str), got
    else:
        assert got == value


def test_files_read_before_read_the_same(tmp_path, monkeypatch):
    """The float reader is the one every file that was read before goes through: the
    default procedure's CSV form (17-digit numbers) reads the values numpy reads, a decimal
    comma file those of its decimal point form, and the real exports of the test suite read
    through their profiles, none of them reaching the grouping (made to fail here)."""
    from pathlib import Path

    import modelgen.data.export as export
    import modelgen.data.read as read
    from modelgen.data import synthesize

    def never(*args, **kwargs):
        raise AssertionError("a file read before reached the thousands-separator path")

    monkeypatch.setattr(read, "_csv_rest", never)
    monkeypatch.setattr(export, "grouped_value", never)
    real = Path(__file__).parent / "data" / "real"
    for profile, folder in (("cetr_umt_linear", "cetr_umt2"), ("velocity_step_rig", "velocity_steps")):
        proc = open_profiled(profile, [str(real / folder)])
        assert proc.n_ok == len(proc.index) > 0
    path = tmp_path / "p.csv"
    synthesize(str(path), n_applications=2, seed=1, duration=3.0)
    table = np.genfromtxt(path, delimiter=",", names=True)
    apps = list(open_procedure(path).applications(analysed=False))
    for name in SIGNALS:
        assert np.array_equal(np.concatenate([getattr(a, name) for a in apps]), table[name]), name
    de = _write(tmp_path / "de.csv", None, ",", ";")
    plain = _arrays(_write(tmp_path / "plain.csv"))
    for name, values in _arrays(de).items():
        assert np.array_equal(values, plain[name]), name


def test_a_reading_profile_reads_them_too(tmp_path):
    profile = tmp_path / "rig.toml"
    profile.write_text('[file]\nseparator = ";"\ndecimal = ","\n[columns]\ntime = { column = "time" }\n'
                       'mu = { column = "mu" }\nnormal_force = { column = "normal_force" }\n'
                       'velocity = { column = "velocity" }\ntemperature = { column = "temperature" }\n')
    folder = tmp_path / "exports"
    folder.mkdir()
    _write(folder / "a.csv", ".", ",", ";")
    (app,) = list(open_profiled(str(profile), [str(folder)]).applications())
    plain = _arrays(_write(tmp_path / "plain.csv"))
    assert app.status == "ok", app.reason
    for name in SIGNALS:
        assert np.array_equal(getattr(app, name), plain[name]), name


def test_text_after_a_grouped_field_is_named_by_its_own_row(tmp_path):
    """Other text below a field read with its grouping: the message named the grouped field
    ('row 6 holds '1,050.5'', a number the reader reads), not the text that stopped it."""
    lines = ["time,application,mu,temperature,normal_force,velocity"]
    for i in range(300):
        force = '"1,050.5"' if i == 5 else ("abc" if i == 200 else "150")
        lines.append(f"{i * 0.01:.2f},1,0.4,100,{force},2")
    path = tmp_path / "mixed.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFileError, match=r"column 'normal_force' is not numeric: row 201 holds 'abc'$"):
        open_procedure(path)
