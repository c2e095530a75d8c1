"""Fifth hostile round, the measurement side: lab exports, CLI arguments and output folders
written from the docs alone (README.md, docs/data.md, each command's --help), as a user with
a real rig export would. Each test asserts the numbers read against the numbers written, or
a one-line refusal naming the file, line or column (exit status 2).
"""

import numpy as np
import pytest

from cli_checks import one_line_refusal

from modelgen.cli import main
from modelgen.data import open_profiled

PROFILE = """
[profile]
name = "tr7"
[file]
separator = "tab"
decimal = ","
units_row = true
encoding = "cp1252"
pattern = "*.txt"
[applications]
split = "file"
[columns]
time = { column = "Zeit", unit = "ms" }
mu = { column = "Reibwert" }
normal_force = { column = "Kraft", unit = "N" }
"""


def _export(path, n=300, interrupt=None):
    """A German rig export (cp1252, tab, decimal comma, metadata lines, a units row): ``n``
    rows of time in ms, force and COF; ``interrupt`` replaces data line 101 of the file
    (a logger's marker line, a row with a field missing)."""
    t = np.arange(n) * 10.0
    mu = 0.4 + 0.01 * np.sin(t / 500.0)
    lines = ["Prüfstand: TR-7", "Bediener: Müller", "", "Zeit\tKraft\tReibwert", "ms\tN\t-"]
    lines += [f"{ti:.0f}\t{100 + k % 7:.1f}\t{m:.6f}".replace(".", ",") for k, (ti, m) in enumerate(zip(t, mu))]
    if interrupt is not None:
        lines[100] = interrupt(lines[100])
    path.write_bytes(("\r\n".join(lines) + "\r\n").encode("cp1252"))
    return path, t / 1000.0, mu


def test_a_profiled_export_is_read_number_for_number(tmp_path):
    (tmp_path / "rig.toml").write_text(PROFILE)
    path, t, mu = _export(tmp_path / "run_001.txt")
    app = next(open_profiled(tmp_path / "rig.toml", path).applications())
    assert app.status == "ok" and app.time.size == 300
    assert np.allclose(app.time - app.time[0], t - t[0], rtol=0, atol=1e-12)
    assert np.allclose(app.mu, np.round(mu, 6), rtol=0, atol=1e-12)


@pytest.mark.parametrize("interrupt, needle", [
    (lambda line: "Pause", "'Pause'"),                               # a logger's marker line
    (lambda line: line.rsplit("\t", 1)[0], "2 field(s)"),              # the last field lost
])
def test_a_line_inside_the_data_of_a_profiled_export_is_refused_not_the_end_of_its_data(tmp_path, capsys,
                                                                                          interrupt, needle):
    """Before, such a line ended the block: the 204 rows after it went into the file's
    metadata ("after the last block") and the application was analysed on its first 95
    rows (here "too short"; with a longer record `ok` on a part of its data), without a
    word that anything was left out."""
    (tmp_path / "rig.toml").write_text(PROFILE)
    path, _, _ = _export(tmp_path / "run_001.txt", interrupt=interrupt)
    line = one_line_refusal(capsys, ["data", "info", "--profile", tmp_path / "rig.toml", path])
    assert "run_001.txt" in line and "line 101" in line and needle in line and "204 data row(s) follow" in line


def test_a_line_whose_time_is_not_a_number_names_the_time_column_not_the_first(tmp_path, capsys):
    """The line that would end the data has every field, but its time (the export's second
    column) is text: the refusal named 'its first column', which holds a number there."""
    (tmp_path / "p.toml").write_text('[profile]\nname = "p"\n[columns]\ntime = { column = "t" }\n'
                                     'mu = { column = "mu" }\n')
    rows = ["mu,t"] + [f"0.4,{k * 0.01:.2f}" for k in range(300)]
    rows[101] = "0.4,Pause"
    (tmp_path / "e.csv").write_text("\n".join(rows) + "\n")
    line = one_line_refusal(capsys, ["data", "info", "--profile", tmp_path / "p.toml", tmp_path / "e.csv"])
    assert "e.csv" in line and "line 102 holds '0.4,Pause', not a data row (its time column 't' is not a number)" \
        in line and "199 data row(s) follow" in line


def test_a_summary_row_after_the_data_of_a_profiled_export_stays_metadata(tmp_path):
    """A trailing summary row (nothing after it) is not data and ends the block as before."""
    (tmp_path / "rig.toml").write_text(PROFILE)
    path, _, _ = _export(tmp_path / "run_001.txt")
    path.write_bytes(path.read_bytes() + "Mittelwert\t103,0\t0,40\r\n".encode("cp1252"))
    proc = open_profiled(tmp_path / "rig.toml", path)
    app = next(proc.applications())
    assert app.status == "ok" and app.time.size == 300
    assert proc.file_metadata["run_001.txt"]["after the last block"] == {"text": ["Mittelwert\t103,0\t0,40"]}


def _plain_csv(path, n_apps=2, n=200):
    rows = ["time,application,mu,temperature,normal_force,velocity"]
    for app in range(1, n_apps + 1):
        rows += [f"{k * 0.01:.2f},{app},0.4,100,150,2" for k in range(n)]
    return rows


@pytest.mark.parametrize("broken, fields, far", [("3.48,1,0.4,100", 4, False), ("Pause", 1, False),
                                                 pytest.param("3.48,1,0.4,100", 4, True, marks=pytest.mark.slow)])
def test_a_plain_csv_row_with_other_fields_names_its_line(tmp_path, capsys, broken, fields, far):
    """pyarrow's "Expected 6 columns, got 4: <row>" named the row's text, not where it is; in
    a file of 10⁵ rows that is no help. ``far``: the row lies beyond the first 4 MB read block."""
    rows = _plain_csv(tmp_path, n_apps=1000 if far else 2)
    at = len(rows) - 50
    rows[at] = broken
    path = tmp_path / "rig.csv"
    path.write_text("\n".join(rows) + "\n")
    assert (path.stat().st_size > 4 * 2**20) == far
    line = one_line_refusal(capsys, ["data", "info", path])
    assert "rig.csv" in line and f"line {at + 1} has {fields} field(s), the header 6" in line


def test_a_profile_split_by_a_column_of_text_ids_reads_each_test(tmp_path):
    """A lab export names its tests (``T-01``, ``Probe 3``); the profile's ``split = "column"``
    (docs/data.md: a new application where the id column's value changes) refused them:
    "column 'Test' is not numeric: line 2 holds 'T-01'". A repeated name later in the file is
    another application (the value changed twice), as with numeric ids."""
    (tmp_path / "bycol.toml").write_text('[profile]\nname = "bycol"\n[applications]\nsplit = "column"\n'
                                         'column = "Test"\n[columns]\ntime = { column = "t" }\n'
                                         'mu = { column = "mu" }\n')
    names, sizes = ["T-01", "Probe 3", "T-01"], [150, 120, 130]
    rows, mus = ["Test,t,mu"], []
    for name, n in zip(names, sizes):
        mu = 0.3 + 0.1 * np.random.default_rng(n).random(n)
        mus.append(np.round(mu, 5))
        rows += [f"{name},{k * 0.01:.2f},{m:.5f}" for k, m in enumerate(mu)]
    (tmp_path / "tests.csv").write_text("\n".join(rows) + "\n")
    apps = list(open_profiled(tmp_path / "bycol.toml", tmp_path / "tests.csv").applications())
    assert [a.source for a in apps] == ["tests.csv Test T-01", "tests.csv Test Probe 3", "tests.csv Test T-01"]
    assert [a.status for a in apps] == ["ok"] * 3
    for app, mu in zip(apps, mus):
        assert np.array_equal(app.mu, mu)


def _records(path, factor):
    rows = ["time,application,mu,temperature,normal_force,velocity"]
    for app in (1, 2):
        rows += [f"{(app * 100 + k * 0.01) * factor:.6g},{app},{0.4 + 0.001 * (k % 5)},100,150,2" for k in range(150)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_a_time_column_in_milliseconds_is_said_not_read_as_seconds_in_silence(tmp_path, capsys):
    """Time in ms (a 100 Hz logger writes 0, 10, 20, ...) was read as seconds without a word:
    every application `ok` at 0.1 Hz, and a rate-and-state fit on velocity steps `ok` with
    D_c on its upper bound (100 m for 0.5) and b a fifth of the truth. The reader now notes
    every application sampled at 1 s or slower, in data info, parameters.csv and the fit's
    console; a record in seconds gets no note."""
    import json

    ms, s = _records(tmp_path / "ms.csv", 1000.0), _records(tmp_path / "s.csv", 1.0)
    assert main(["data", "info", "--json", str(ms)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert [a["rate_hz"] for a in info["applications"]] == pytest.approx([0.1, 0.1])
    assert all(a["reader_notes"].startswith("sampling step 10 s (0.1 Hz), the time column read in seconds")
               for a in info["applications"])
    assert main(["data", "info", "--json", str(s)]) == 0
    assert [a["reader_notes"] for a in json.loads(capsys.readouterr().out)["applications"]] == ["", ""]
    assert main(["fit", "--data", str(ms), "--model", "hoffmann_coulomb", "--out", str(tmp_path / "fit"),
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "reader: 2 applications: sampling step 10 s (0.1 Hz)" in out and 'time unit "ms"' in out


@pytest.mark.slow
def test_the_time_unit_note_is_on_the_console_of_run(tmp_path, capsys):
    ms = _records(tmp_path / "ms.csv", 1000.0)
    assert main(["run", "--data", str(ms), "--models", "hoffmann_coulomb", "--out", str(tmp_path / "run"),
                 "--bootstrap", "20", "--identification-draws", "0", "--no-sweeps"]) == 0
    assert "reader: 2 applications: sampling step 10 s (0.1 Hz)" in capsys.readouterr().out


def test_an_excel_unicode_text_export_is_read_with_its_encoding_and_named_without(tmp_path, capsys):
    """Excel's "Unicode text" is UTF-16 with a byte-order mark. Read through a profile saying
    another encoding, the message showed NUL-separated characters as the file's "first line"
    (``'ÿþP\\x00r\\x00ü\\x00...'``); it now says what the file is and which key reads it."""
    path, t, mu = _export(tmp_path / "run_001.txt")
    path.write_text(path.read_bytes().decode("cp1252"), encoding="utf-16")
    (tmp_path / "rig.toml").write_text(PROFILE)
    line = one_line_refusal(capsys, ["data", "info", "--profile", tmp_path / "rig.toml", path])
    assert "run_001.txt" in line and 'encoded as UTF-16 (byte-order mark), read as cp1252' in line
    assert '[file] encoding = "utf-16"' in line
    (tmp_path / "rig16.toml").write_text(PROFILE.replace('"cp1252"', '"utf-16"'))
    app = next(open_profiled(tmp_path / "rig16.toml", path).applications())
    assert app.status == "ok" and np.allclose(app.mu, np.round(mu, 6), rtol=0, atol=1e-12)
    assert np.allclose(app.time - app.time[0], t - t[0], rtol=0, atol=1e-12)


def test_a_csv_with_comma_space_separators_is_read_number_for_number(tmp_path):
    """``time, application, mu, ...`` (numpy.savetxt(delimiter=", "), many loggers): the
    values with their leading space were read, but the header's names were not found
    ("missing column 'application'; ... --columns application= application", a mapping no
    shell passes). A name the header holds only padded with spaces is now taken as it is."""
    from modelgen.data import open_procedure

    rng = np.random.default_rng(3)
    mu = np.round(0.4 + 0.01 * rng.standard_normal((2, 150)), 6)
    rows = ["time, application, mu, temperature, normal_force, velocity"]
    for app in (1, 2):
        rows += [f"{k * 0.01:.2f}, {app}, {m:.6f}, 100.5, 150.25, 2.5" for k, m in enumerate(mu[app - 1])]
    (tmp_path / "savetxt.csv").write_text("\n".join(rows) + "\n")
    apps = list(open_procedure(tmp_path / "savetxt.csv").applications())
    assert [(a.id, a.status) for a in apps] == [(1, "ok"), (2, "ok")]
    for app, m in zip(apps, mu):
        assert np.array_equal(app.mu, m) and np.all(app.normal_force == 150.25) and np.all(app.velocity == 2.5)


def test_a_channel_that_recorded_nothing_is_named_not_a_phase_of_0_samples(tmp_path, capsys):
    """A channel empty throughout one application (the thermocouple unplugged) failed it as
    "too short: loaded phase of 0 sample(s) (of 150 rows)", which names neither the cause nor
    the column. A phase cut short by missing values at its end says how many rows went."""
    import json

    rows = ["time,application,mu,temperature,normal_force,velocity"]
    for app in (1, 2, 3, 4):
        for k in range(150):
            mu = "" if app == 2 else "0.4"
            temperature = "nan" if app == 3 or (app == 4 and k >= 90) else "100"
            rows.append(f"{app * 100 + k * 0.01:.2f},{app},{mu},{temperature},150,2")
    (tmp_path / "rig.csv").write_text("\n".join(rows) + "\n")
    assert main(["data", "info", "--json", str(tmp_path / "rig.csv")]) == 0
    apps = json.loads(capsys.readouterr().out)["applications"]
    reasons = [a["reason"] for a in apps]
    # a temperature that recorded nothing is read as absent (the laws that read it fail on it)
    assert apps[2]["reader_notes"].startswith("no temperature value in the loaded phase")
    assert reasons == ["", "no mu value in the loaded phase: all 150 row(s) empty, NaN or inf in that column", "",
                       "too short: loaded phase of 90 sample(s) (of 150 rows; 60 row(s) at its ends with a missing "
                       "value trimmed), need at least 100"]


def test_parquet_ids_stored_as_integer_text_are_read_as_in_csv(tmp_path, capsys):
    """A pandas frame whose id column is ``str`` (read from text, or built by formatting)
    writes a Parquet string column. The CSV reader reads integer text ids exactly; the
    Parquet reader refused the same ids ("column 'application' is not numeric (type
    large_string)"). Text that is not an integer is still one line naming the row."""
    import pandas as pd

    from modelgen.data import open_procedure

    k = np.arange(300)
    frame = pd.DataFrame({"time": k * 0.01, "application": np.where(k < 150, "7", " 12 "),
                          "mu": 0.4 + 0.0001 * k, "temperature": 100.0, "normal_force": 150.0, "velocity": 2.0})
    frame.to_parquet(tmp_path / "ids.parquet")
    apps = list(open_procedure(tmp_path / "ids.parquet").applications())
    assert [(a.id, a.status, a.mu.size) for a in apps] == [(7, "ok", 150), (12, "ok", 150)]
    assert np.array_equal(np.concatenate([a.mu for a in apps]), frame.mu.to_numpy())
    frame.loc[200, "application"] = "A12"
    frame.to_parquet(tmp_path / "text.parquet")
    line = one_line_refusal(capsys, ["data", "info", tmp_path / "text.parquet"])
    assert "text.parquet" in line and "row 201" in line and "'A12'" in line


def test_brake_frequency_with_no_sweeps_is_one_line_not_ignored(guarded, capsys, tmp_path):
    """--brake-frequency places the law's physical time scale on the time-scale sweep and is
    used nowhere else: with --no-sweeps it was accepted and ignored without a word."""
    line = one_line_refusal(capsys, ["run", "--out", tmp_path / "out", "--models", "hoffmann_coulomb", "--no-sweeps",
                              "--brake-frequency", "2000"])
    assert line == ("modelgen: --brake-frequency takes effect only with --sweeps, which is not given (--no-sweeps "
                    "leaves out the time-scale sweep the frequency places the law on): add it or leave "
                    "--brake-frequency out")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("encoding", ["cp1252", "utf-16"])
def test_a_plain_csv_in_another_encoding_names_the_way_to_read_it_as_it_is(tmp_path, capsys, encoding):
    """A Latin-1 export (``°C`` in its header) or Excel's UTF-16 text was refused with "save
    the CSV as UTF-8" only; a reading profile reads it as it is ([file] encoding), and the
    message now says so."""
    rows = ["time;application;mu;temperature [°C];normal_force;velocity"]
    rows += [f"{k * 0.01:.2f};1;0,4;100;150;2".replace(".", ",") for k in range(150)]
    (tmp_path / "rig.csv").write_text("\r\n".join(rows) + "\r\n", encoding=encoding)
    line = one_line_refusal(capsys, ["data", "info", tmp_path / "rig.csv"])
    assert "rig.csv" in line and "save the CSV as UTF-8" in line
    assert line.endswith("or read it through a reading profile (--profile) with its [file] encoding (docs/data.md)")


def test_a_profiled_column_named_twice_in_the_header_is_refused_not_the_first_taken(tmp_path, capsys):
    """Two channels with one name (two thermocouples both 'Reibwert'/'T'): the plain reader
    refuses such a header, the profile reader took the first column without a word."""
    (tmp_path / "rig.toml").write_text(PROFILE)
    path, _, _ = _export(tmp_path / "run_001.txt")
    lines = path.read_bytes().decode("cp1252").split("\r\n")
    lines[3] += "\tReibwert"
    lines[4] += "\t-"
    lines[5:] = [line + "\t0,9" if line else line for line in lines[5:]]
    path.write_bytes("\r\n".join(lines).encode("cp1252"))
    line = one_line_refusal(capsys, ["data", "info", "--profile", tmp_path / "rig.toml", path])
    assert line.endswith("run_001.txt: column 'Reibwert' appears 2 times in the header at line 4 (columns 3, 4); "
                         "rename the duplicates in the export")


@pytest.mark.parametrize("stamp", ["10:00:{:06.3f}", "01.05.2024 10:00:{:06.3f}"])
def test_a_clock_time_column_says_which_time_formats_are_read(tmp_path, capsys, stamp):
    rows = ["time,application,mu,temperature,normal_force,velocity"]
    rows += [f"{stamp.format(k * 0.01)},1,0.4,100,150,2" for k in range(150)]
    (tmp_path / "rig.csv").write_text("\n".join(rows) + "\n")
    line = one_line_refusal(capsys, ["data", "info", tmp_path / "rig.csv"])
    assert f"column 'time' is not numeric: row 1 holds '{stamp.format(0)}' (a clock time: a time column is read " \
           "as seconds or as ISO 8601 date and time stamps, 2024-05-01 10:00:01.5)" in line


def test_a_cof_column_in_percent_fails_saying_so(tmp_path, capsys):
    """A COF exported in percent (40 for 0.4) failed every application "mu outside [0, 2]" and
    the whole file "no usable application (reasons: mu outside [N, N] ×2)": true, but not
    the cause. A COF whose median lies in (2, 200] now says that it looks like percent."""
    rows = ["time,application,mu,temperature,normal_force,velocity"]
    rows += [f"{app * 100 + k * 0.01:.2f},{app},{40 + 0.01 * k:.2f},100,150,2" for app in (1, 2) for k in range(150)]
    (tmp_path / "pct.csv").write_text("\n".join(rows) + "\n")
    line = one_line_refusal(capsys, ["fit", "--data", tmp_path / "pct.csv", "--model", "hoffmann_coulomb",
                              "--out", tmp_path / "fit"])
    assert "no usable application out of 2 (reasons: " in line and "the column looks like a COF in percent ×2" in line
    import pandas as pd

    reasons = pd.read_csv(tmp_path / "fit" / "parameters.csv").reason.tolist()
    assert len(reasons) == 2 and all(
        r.startswith("mu outside [0, 2]: 40 at row ") and "; the column looks like a COF in percent (median 40.7" in r
        and r.endswith("the mu column is the coefficient itself, divide a percentage by 100 (or read the file "
                       "through a reading profile with scale = 0.01), a friction force by the normal force")
        for r in reasons), reasons     # a constant 150 N: 40 may as well be a friction force (mu 0.27)


def test_a_decimal_comma_file_whose_first_row_holds_integers_only_is_read(tmp_path):
    """A rig's first row before contact may hold integers only (``0;1;0;25;0;0``). The decimal
    was judged on that line alone: the file was read with a decimal point and refused at its
    second row ("column 'time' is not numeric: row 2 holds '0,01'"). The first data line with
    a decimal mark decides now."""
    from modelgen.data import open_procedure

    mu = np.round(0.4 + 0.001 * np.arange(150) % 0.01, 4)
    rows = ["time;application;mu;temperature;normal_force;velocity", "s;-;-;°C;N;m/s", "0;1;0;25;0;0"]
    rows += [f"{(k + 1) * 0.01:.2f};1;{m:.4f};100,5;150;2,5".replace(".", ",") for k, m in enumerate(mu)]
    (tmp_path / "rig.csv").write_text("\r\n".join(rows) + "\r\n")
    proc = open_procedure(tmp_path / "rig.csv")
    assert proc.info()["csv_dialect"]["decimal_point"] == ","
    app = next(proc.applications())
    assert app.status == "ok" and np.array_equal(app.mu, mu)
    assert np.all(app.temperature == 100.5) and np.all(app.velocity == 2.5)
