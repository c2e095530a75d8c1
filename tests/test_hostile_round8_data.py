"""Eighth hostile round, the measurement side: exports written by other people's tools, from
docs/data.md alone (a time column in minutes under brakings long enough to pass as seconds,
an application joined across two exports, and the kinds of file a lab's software writes).
Each test asserts the numbers read against the numbers written, or a one-line refusal
naming the file, field or row (exit status 2), or the note that says what the file does not.
"""

import json

import numpy as np
import pytest

from cli_checks import one_line_refusal
from link_export import LINK, write_link

from modelgen.cli import main

HEADER = "time,application,mu,temperature,normal_force,velocity"


def _procedure(n_app=3, rate=100.0, seconds=4.0, seed=0, lead_s=0.3):
    """(rows (n, 6), mean COF per application): stop brakings with a COF that relaxes to a
    level of its own, a force ramp-in and unloaded rows before and after each (noise only)."""
    rng = np.random.default_rng(seed)
    rows, means, t0 = [], [], 0.0
    for k in range(1, n_app + 1):
        lead, n = int(lead_s * rate), int(seconds * rate)
        t = t0 + np.arange(n + 2 * lead) / rate
        tau = np.arange(n) / rate
        fn = rng.normal(0.0, 0.2, t.size)
        fn[lead:lead + n] = 200.0 * np.minimum(1.0, 0.1 + tau / 2.0) + rng.normal(0.0, 0.5, n)
        v = np.full(t.size, 3.0)
        v[lead:lead + n] = 3.0 * (1 - 0.8 * tau / seconds)
        mu = rng.normal(0.0, 3.0, t.size)
        level = 0.35 + 0.03 * (k % 5)
        mu[lead:lead + n] = level + (0.3 - level) * np.exp(-tau / 1.5) + rng.normal(0.0, 0.003, n)
        means.append(float(np.mean(mu[lead:lead + n])))
        temp = 60.0 + 10.0 * k + np.concatenate([np.zeros(lead), 20 * (1 - np.exp(-tau / 5)),
                                                 np.full(lead, 20 * (1 - np.exp(-seconds / 5)))])
        temp += rng.normal(0.0, 0.05, t.size)
        rows.append(np.column_stack([t, np.full(t.size, k), mu, temp, fn, v]))
        t0 = t[-1] + 5.0
    return np.vstack(rows), means


def _lines(rows, time_factor=1.0, sep=","):
    return [sep.join([f"{r[0] * time_factor:.12g}", str(int(r[1]))] + [f"{x:.9g}" for x in r[2:]]) for r in rows]


def _csv(path, rows, header=HEADER, time_factor=1.0, sep=","):
    path.write_text("\n".join([header.replace(",", sep)] + _lines(rows, time_factor, sep)) + "\n", encoding="utf-8")
    return path


def _info(capsys, path, *extra):
    assert main(["data", "info", "--json", *map(str, extra), str(path)]) == 0
    return json.loads(capsys.readouterr().out)


# --- a time column in minutes under brakings of 60 s and more --------------------------------------

@pytest.mark.parametrize("rate", [100.0, 50.0, pytest.param(1000.0, marks=pytest.mark.slow)])
def test_minutes_under_long_brakings_are_noted_from_the_sampling_step(tmp_path, capsys, rate):
    """Brakings of 70 s at 100 Hz (50 Hz, 1 kHz) with the time in minutes read as 1.17 s at
    6 kHz (3 kHz, 60 kHz): long enough for the note on phases under 1 s to stay silent, so
    every law was fitted with its time constants 60 times too short and nothing said so. The
    step, 1/6000 s, is no logger's step, and 60 times it is: each application says so now;
    the same record in seconds gets no note."""
    rows, _ = _procedure(n_app=2, rate=rate, seconds=70.0)
    info = _info(capsys, _csv(tmp_path / "m.csv", rows, time_factor=1 / 60))
    apps = info["applications"]
    assert [a["status"] for a in apps] == ["ok", "ok"]
    expected = (f"sampling step {1 / (60 * rate):.4g} s ({60 * rate:.4g} Hz), 1/60 of a logger's step of "
                f"{1 / rate:g} s ({rate:.4g} Hz)")
    for a in apps:
        assert expected in a["reader_notes"] and 'time unit "min"' in a["reader_notes"], a["reader_notes"]
        assert "loaded phase shorter" not in a["reader_notes"]
    plain = _info(capsys, _csv(tmp_path / "s.csv", rows))
    assert [a["reader_notes"] for a in plain["applications"]] == ["", ""]


def test_the_minutes_note_is_on_the_console_of_fit_once_for_all_applications(tmp_path, capsys):
    rows, _ = _procedure(n_app=2, seconds=70.0)
    path = _csv(tmp_path / "m.csv", rows, time_factor=1 / 60)
    assert main(["fit", "--data", str(path), "--model", "hoffmann_coulomb", "--out", str(tmp_path / "f"), "-q"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("reader:")]
    assert lines == ["reader: 2 applications: sampling step 0.0001667 s (6000 Hz), 1/60 of a logger's step of "
                     "0.01 s (100 Hz), the time column read in seconds: a column in minutes is read through a "
                     "reading profile with the time unit \"min\" (docs/data.md)"]


@pytest.mark.parametrize("rate", [100.0, 200.0, 250.0, 500.0, 1000.0, 1024.0, 60.0, 50.0, 10.0, 20.0, 25.0, 400.0])
def test_honest_logger_rates_get_no_time_unit_note(tmp_path, capsys, rate):
    """A record in seconds at a logger's rate (1-2-2.5-4-5 steps, powers of two, the frame and
    mains rates 50/60 Hz): no note."""
    rows, _ = _procedure(n_app=1, rate=rate, seconds=max(4.0, 200.0 / rate))
    info = _info(capsys, _csv(tmp_path / "s.csv", rows))
    assert info["applications"][0]["status"] == "ok"
    assert info["applications"][0]["reader_notes"] == ""


# --- an application joined across two exports: messages name each file's own line ---------------

#: the file line of the first data row of a LINK-like export (4 metadata lines, header, units)
LINK_FIRST = 7


def test_a_problem_in_the_second_file_of_a_joined_application_names_that_file_and_its_line(tmp_path):
    """Braking 2 cut into a.csv and b.csv: a negative normal force 50 rows into b.csv was
    named 'row 717', a line counted on from a.csv's first line of braking 2, in neither
    file what the message said. Now 'row 57 of b.csv', its own line; a problem in the first
    part names a.csv's line."""
    from modelgen.data import open_profiled

    rows, _ = _procedure()
    second = np.flatnonzero(rows[:, 1] == 2)
    cut = int(second[200])
    rows[cut + 50:cut + 60, 4] = -5.0
    (tmp_path / "link.toml").write_text(LINK)
    a, b = write_link(tmp_path / "a.csv", rows[:cut]), write_link(tmp_path / "b.csv", rows[cut:])
    proc = open_profiled(tmp_path / "link.toml", [a, b])
    app = proc.index[1]
    assert app.status == "failed" and app.source == "a.csv Nr 2 + b.csv Nr 2 (one application across two files)"
    t = rows[cut + 50, 0]
    assert app.reason.startswith(f"negative normal force: -5 at row {LINK_FIRST + 50} of b.csv (t={t:.6g} s)"), \
        app.reason
    assert b.read_text().splitlines()[LINK_FIRST + 50 - 1].split(";")[4] == "-5"
    rows[cut + 50:cut + 60, 4] = 200.0
    k = int(second[150])
    rows[k:k + 10, 4] = -5.0
    proc = open_profiled(tmp_path / "link.toml", [write_link(tmp_path / "a.csv", rows[:cut]),
                                                  write_link(tmp_path / "b.csv", rows[cut:])])
    assert proc.index[1].reason.startswith(f"negative normal force: -5 at row {LINK_FIRST + k} of a.csv "
                                           f"(t={rows[k, 0]:.6g} s)"), proc.index[1].reason
    assert proc.index[1].first_row == LINK_FIRST + int(second[0])


def test_rows_of_a_profiled_export_are_the_lines_of_the_file_past_blank_lines(tmp_path):
    """A blank line inside the data moved every later row by one from the line the message
    named (the first row's line plus the index); now the row's own line."""
    from modelgen.data import open_profiled

    rows, _ = _procedure(n_app=1)
    rows[200:210, 4] = -5.0
    (tmp_path / "link.toml").write_text(LINK)
    path = write_link(tmp_path / "a.csv", rows, blank_after=(10, 20, 30))
    reason = open_profiled(tmp_path / "link.toml", path).index[0].reason
    line = LINK_FIRST + 200 + 3
    assert reason.startswith(f"negative normal force: -5 at row {line} (t="), reason
    assert path.read_text().splitlines()[line - 1].split(";")[4] == "-5"


# --- the options of run are documented where the study is --------------------------------------

def test_every_option_of_run_is_in_the_options_table_of_the_study_docs():
    """docs/study.md's table of the options of `modelgen run` lacked --average-step (and
    --profile), which docs/identification.md and `run --help` name."""
    import re
    from pathlib import Path

    import click

    from modelgen.cli import cli

    command = cli.get_command(click.Context(cli), "run")
    text = (Path(__file__).parents[1] / "docs" / "study.md").read_text(encoding="utf-8")
    table = text.split("\n## Options\n", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"`(--[a-z][a-z-]*)", table)) | set(re.findall(r"/(--[a-z][a-z-]*)`", table))
    options = {o for p in command.params for o in (*p.opts, *p.secondary_opts) if o.startswith("--")}
    assert options - {"--help"} <= named, sorted(options - named)


# --- Parquet as pandas writes a channel that recorded nothing -------------------------------------

def test_a_parquet_channel_of_the_null_type_is_missing_as_an_empty_csv_column(tmp_path, capsys):
    """pandas writes a column of None only as Parquet's null type: the file was refused as
    'column temperature is not numeric (type null)', while the same empty column in CSV is
    read as missing. Now the same reading."""
    import pandas as pd

    rows, _ = _procedure()
    frame = pd.DataFrame(rows, columns=HEADER.split(","))
    frame["application"] = frame["application"].astype(int)
    frame["temperature"] = None
    frame.to_parquet(tmp_path / "n.parquet")
    lines = [ln.split(",") for ln in _lines(rows)]
    for fields in lines:
        fields[3] = ""
    (tmp_path / "n.csv").write_text("\n".join([HEADER] + [",".join(f) for f in lines]) + "\n")
    parquet, csv = _info(capsys, tmp_path / "n.parquet"), _info(capsys, tmp_path / "n.csv")
    reasons = [a["reason"] for a in parquet["applications"]]
    assert reasons == [a["reason"] for a in csv["applications"]]
    assert reasons == [""] * 3          # read without the temperature: only a law that reads it fails
    notes = [a["reader_notes"] for a in parquet["applications"]]
    assert notes == [a["reader_notes"] for a in csv["applications"]]
    assert all(n.startswith("no temperature value in the loaded phase") for n in notes)
    frame["mu"] = None                                   # the id and time columns stay required numbers
    frame["application"] = None
    frame.to_parquet(tmp_path / "i.parquet")
    err = one_line_refusal(capsys, ["data", "info", tmp_path / "i.parquet"])
    assert "column 'application' is not numeric (type null)" in err


@pytest.mark.parametrize("marker", ["NA", "N/A", "#N/A", "NULL", "null", "n/a", "NaN", ""])
def test_missing_value_markers_read_the_same_plain_and_through_a_profile(tmp_path, capsys, marker):
    """A temperature cell written `NA` (R, a database) or `#N/A` (a spreadsheet) is a missing
    value in a plain CSV; through a reading profile the same export was refused as 'column
    Temp is not numeric: line 57 holds NA'. Now both read it as missing and bridge it: the
    same samples, the same analysed means."""
    from modelgen.data import open_procedure, open_profiled

    rows, _ = _procedure()
    lines = [ln.split(",") for ln in _lines(rows)]
    for i in range(50, len(lines), 97):
        lines[i][3] = marker
    plain = tmp_path / "p.csv"
    plain.write_text("\n".join([HEADER] + [",".join(f) for f in lines]) + "\n")
    (tmp_path / "plain.toml").write_text(
        '[file]\nseparator = ","\n[applications]\nsplit = "column"\ncolumn = "application"\n[columns]\n'
        'time = { column = "time" }\nmu = { column = "mu" }\ntemperature = { column = "temperature" }\n'
        'normal_force = { column = "normal_force" }\nvelocity = { column = "velocity" }\n')
    a = list(open_procedure(plain).applications())
    b = list(open_profiled(tmp_path / "plain.toml", plain).applications())
    assert [x.status for x in a] == [x.status for x in b] == ["ok"] * 3
    for x, y in zip(a, b):
        assert np.count_nonzero(np.isnan(x.temperature)) == np.count_nonzero(np.isnan(y.temperature)) > 0
        assert np.nanmean(x.temperature) == pytest.approx(np.nanmean(y.temperature), rel=1e-12)


# --- one long application: the spike test's memory does not grow with it -------------------------

def test_the_spike_test_of_a_long_noise_free_ramp_stays_in_bounded_memory(monkeypatch):
    """A speed channel written as its set-point (a noise-free ramp of a stop) makes every
    sample a spike candidate: the windows of all of them were copied at once, (n, 11)
    float64 three times — 380 MB for one application of 1.2 million samples (data info of
    a 2 min record at 10 kHz peaked at 668 MB, 358 MB now). Now in chunks; the mask is
    the same as taken at once, spikes across chunk borders included."""
    import tracemalloc

    from modelgen.data import spikes as module

    n = 1_200_000
    ramp = 3.0 * (1.0 - 0.8 * np.arange(n) / n)
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        assert not module.spikes(ramp, 5, 8.0).any()
        extra = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert extra < 100e6, extra          # 60 MB: the signal's own copies (spans, masks), not 380 MB
    rng = np.random.default_rng(3)
    x = 3.0 * (1.0 - 0.8 * np.arange(20_000) / 20_000)
    hits = rng.choice(np.arange(20, 19_980), 40, replace=False)
    x[hits] *= 1.5
    x[1000:1003] = np.nan
    whole = module.spikes(x, 5, 8.0)
    monkeypatch.setattr(module, "CANDIDATE_CHUNK", 997)
    assert np.array_equal(module.spikes(x, 5, 8.0), whole)
    assert set(np.flatnonzero(whole)) == set(hits.tolist())


# --- a header that names its unit: the advice is the one that reads it ---------------------------

@pytest.mark.parametrize("column,unit,expects", [("temperature [K]", "K", "°C"), ("temperature (°F)", "°F", "°C"),
                                                 ("normal_force [kN]", "kN", "N"), ("time (min)", "min", "s")])
def test_a_header_in_other_units_is_not_advised_a_mapping_that_is_refused(tmp_path, capsys, column, unit, expects):
    """`temperature [K]` in the header: the message advised `--columns temperature=temperature
    [K]`, and that mapping is refused for its unit. Now the first message names the unit and
    the reading profile; a header in the reader's own unit (`time [s]`) keeps the mapping."""
    rows, _ = _procedure(n_app=1)
    name = column.split()[0]
    path = _csv(tmp_path / "u.csv", rows, header=HEADER.replace(name, column, 1))
    err = one_line_refusal(capsys, ["data", "info", path])
    assert f"'{column}' is that column in '{unit}', the reader expects {expects}" in err, err
    assert "reading profile" in err and "--columns" not in err
    seconds = _csv(tmp_path / "s.csv", rows, header=HEADER.replace("time", "time [s]", 1))
    err = one_line_refusal(capsys, ["data", "info", seconds])
    assert "--columns time=time [s]" in err
    assert main(["data", "info", "--columns", "time=time [s]", str(tmp_path / "s.csv")]) == 0


# --- exports concatenated into one plain file ----------------------------------------------------

@pytest.mark.parametrize("sep", [",", ";"])
def test_a_header_repeated_inside_a_plain_file_is_named_as_such(tmp_path, capsys, sep):
    """Two exports concatenated (`cat a.csv b.csv`): refused as 'column time is not numeric:
    row 691 holds time', which does not say what the line is. Now it names the repeated
    header and the reading profile that reads such a file; the row is the data row (line
    row + 1) that holds it."""
    rows, _ = _procedure()
    body = _lines(rows, sep=sep)
    header = HEADER.replace(",", sep)
    path = tmp_path / "cat.csv"
    path.write_text("\n".join([header] + body[:690] + [header] + body[690:]) + "\n")
    err = one_line_refusal(capsys, ["data", "info", path])
    assert "column 'time' is not numeric: row 691 holds 'time' (the header line again" in err, err
    assert "reading profile" in err
    assert path.read_text().splitlines()[691] == header


# --- a profiled export with an id cell left empty --------------------------------------------------

@pytest.mark.parametrize("ids", ["numbers", "text"])
def test_an_empty_id_cell_of_a_profiled_export_is_refused_not_a_new_application(tmp_path, capsys, ids):
    """One empty `Nr` cell 240 rows into braking 2 cut it into three applications: 'Nr 2'
    of 240 rows and 'Nr 2' of 219, both `ok` on their halves, and a failed 'Nr nan' of one
    row (5 applications for 3). A plain file refuses a missing id; now the export too, in one
    line naming the file, the column and the line."""
    rows, _ = _procedure()
    path = write_link(tmp_path / "e.csv", rows)
    lines = path.read_text(encoding="utf-8").splitlines()
    k = LINK_FIRST - 1 + 700
    for i in range(LINK_FIRST - 1, len(lines)):
        fields = lines[i].split(";")
        fields[1] = ("" if i == k else fields[1]) if ids == "numbers" else ("" if i == k else f"T-{fields[1]}")
        lines[i] = ";".join(fields)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    (tmp_path / "link.toml").write_text(LINK)
    err = one_line_refusal(capsys, ["data", "info", "--profile", tmp_path / "link.toml", path])
    assert f"e.csv: column 'Nr' holds no application id at line {k + 1} (1 row(s) without one)" in err, err
    assert lines[k].split(";")[1] == ""


# --- rows a profiled export holds outside its blocks are not dropped ------------------------------

BLOCKS = """
[file]
separator = ";"
[applications]
split = "file"
[columns]
time = { column = "Zeit" }
mu = { column = "Reibwert" }
temperature = { column = "Temp", optional = true }
normal_force = { column = "Fn" }
velocity = { column = "v" }
"""


def _block_lines(rows, temperature=True):
    cols = (0, 2, 3, 4, 5) if temperature else (0, 2, 4, 5)
    return [";".join(f"{r[c]:.6g}" for c in cols) for r in rows]


def test_a_second_header_of_other_columns_is_refused_not_its_rows_dropped(tmp_path, capsys):
    """A braking logged on under a header without the optional temperature (the channel
    switched off half-way): its 230 rows did not have the first header's shape, were kept as
    'metadata after the last block', and the application was analysed `ok` on the 230 rows
    before them ('230 rows in the file' of 460). Now one line naming the other header."""
    rows, _ = _procedure(n_app=1)
    half = len(rows) // 2
    lines = (["Zeit;Reibwert;Temp;Fn;v"] + _block_lines(rows[:half]) + ["", "Zeit;Reibwert;Fn;v"]
             + _block_lines(rows[half:], temperature=False))
    path = tmp_path / "b.csv"
    path.write_text("\n".join(lines) + "\n")
    (tmp_path / "b.toml").write_text(BLOCKS)
    err = one_line_refusal(capsys, ["data", "info", "--profile", tmp_path / "b.toml", path])
    assert f"b.csv: line {half + 3} is another header with the profile's columns (4 fields; the header at line 1 " \
           "has 5)" in err, err


def test_rows_cut_short_after_the_data_of_a_profiled_export_are_refused(tmp_path, capsys):
    """The last rows cut short (a logger stopped mid-write, a column lost) were metadata of
    the file, dropped without a word; a plain file refuses such a row. Now one line naming
    the first of them and how many; a summary row of text stays metadata."""
    rows, _ = _procedure(n_app=1)
    lines = ["Zeit;Reibwert;Temp;Fn;v"] + _block_lines(rows[:-3]) + [";".join(x.split(";")[:3])
                                                                     for x in _block_lines(rows[-3:])]
    path = tmp_path / "c.csv"
    path.write_text("\n".join(lines) + "\n")
    (tmp_path / "b.toml").write_text(BLOCKS)
    err = one_line_refusal(capsys, ["data", "info", "--profile", tmp_path / "b.toml", path])
    assert f"c.csv: line {len(rows) - 1} holds 3 numbers but is no data row of the header at line 1 (5 fields; " \
           "3 such line(s) from there)" in err, err
    path.write_text("\n".join(lines[:-3] + ["Mittelwert;0.41;80"]) + "\n")
    from modelgen.data import open_profiled

    proc = open_profiled(tmp_path / "b.toml", path)
    assert proc.index[0].n_samples == len(rows) - 3
    assert proc.file_metadata["c.csv"]["after the last block"] == {"text": ["Mittelwert;0.41;80"]}


def test_a_dos_end_of_file_mark_is_named_as_such(tmp_path, capsys):
    """An old logger ends its file with Ctrl-Z (0x1a): refused as 'line 1382 has 1 field(s)',
    which does not say what is on it (pyarrow shows it as '?'). Now the line and the mark."""
    rows, _ = _procedure()
    path = tmp_path / "z.csv"
    path.write_bytes(("\r\n".join([HEADER] + _lines(rows)) + "\r\n").encode() + b"\x1a")
    err = one_line_refusal(capsys, ["data", "info", path])
    assert f"line {len(rows) + 2} is a DOS end-of-file mark (Ctrl-Z, byte 0x1a)" in err, err


def test_ids_out_of_test_order_are_not_advised_a_sort_that_reorders_the_procedure(tmp_path, capsys):
    """Tests numbered 1, 3, 2 in the order they were run: the advice was 'sort the file by
    application, then time', which puts test 2 before test 3 and changes what each
    application carries over from the one before (the temperature, the law's states).
    Now it says to renumber; a split application keeps the sort advice."""
    rows, _ = _procedure()
    ids = rows[:, 1].copy()
    rows[ids == 2, 1], rows[ids == 3, 1] = 3, 2
    err = one_line_refusal(capsys, ["data", "info", _csv(tmp_path / "o.csv", rows)])
    assert "applications out of order: 2 at row 921 after application 3" in err, err
    assert "renumber them in that order" in err
    rows[:, 1] = np.where(ids == 3, 1, ids)
    err = one_line_refusal(capsys, ["data", "info", _csv(tmp_path / "s.csv", rows)])
    assert "rows of application 1 are not contiguous" in err and "(sort the file by application, then time)" in err
