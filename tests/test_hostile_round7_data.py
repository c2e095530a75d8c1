"""Seventh hostile round, the measurement side and the command line: lab exports written
from docs/data.md and the README alone (a time column in minutes or hours, a velocity in
mm/s, a COF signed with the direction or clipped at the end of its range, Parquet columns
as pandas and databases write them), and the block length of the fit as an option. Each
test asserts the numbers read against the numbers written, or a one-line refusal (exit
status 2), or the note that says what the file does not.
"""

import json

import numpy as np
import pytest

from cli_checks import one_line_refusal
from link_export import LINK, write_link

from modelgen.cli import main

HEADER = "time,application,mu,temperature,normal_force,velocity"


def _procedure(n_app=3, rate=100.0, seconds=4.0, seed=0):
    """(rows (n, 6), mean COF per application): stop brakings with a COF that relaxes to a
    level of its own, a force ramp-in and unloaded rows before and after each (noise only)."""
    rng = np.random.default_rng(seed)
    rows, means, t0 = [], [], 0.0
    for k in range(1, n_app + 1):
        lead, n = int(0.3 * rate), int(seconds * rate)
        t = t0 + np.arange(n + 2 * lead) / rate
        tau = np.arange(n) / rate
        fn = rng.normal(0.0, 0.2, t.size)
        fn[lead:lead + n] = 200.0 * np.minimum(1.0, 0.1 + tau / 2.0) + rng.normal(0.0, 0.5, n)
        v = np.full(t.size, 3.0)
        v[lead:lead + n] = 3.0 * (1 - 0.8 * tau / seconds)
        mu = rng.normal(0.0, 3.0, t.size)
        level = 0.35 + 0.03 * k
        mu[lead:lead + n] = level + (0.3 - level) * np.exp(-tau / 1.5) + rng.normal(0.0, 0.003, n)
        means.append(float(np.mean(mu[lead:lead + n])))
        temp = 60.0 + 10.0 * k + np.concatenate([np.zeros(lead), 20 * (1 - np.exp(-tau / 5)),
                                                 np.full(lead, 20 * (1 - np.exp(-seconds / 5)))])
        rows.append(np.column_stack([t, np.full(t.size, k), mu, temp, fn, v]))
        t0 = t[-1] + 5.0
    return np.vstack(rows), means


def _csv(path, rows, header=HEADER, time_factor=1.0, sep=",", units=None):
    lines = [header.replace(",", sep)] + ([units] if units else [])
    lines += [sep.join([f"{r[0] * time_factor:.10g}", str(int(r[1]))] + [f"{x:.9g}" for x in r[2:]]) for r in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _info(capsys, path):
    assert main(["data", "info", "--json", str(path)]) == 0
    return json.loads(capsys.readouterr().out)


# --- the block length of the fit is an option (--average-step, FitOptions.average_step) -------------

@pytest.mark.parametrize("value", ["0", "-0.01", "1", "0.2", "nan", "inf", "ten"])
@pytest.mark.parametrize("command", ["fit", "run"])
def test_an_average_step_out_of_range_isone_line_refusal(tmp_path, capsys, command, value):
    """Non-positive, absurd (longer than the fit's own 0.1 s grid) or non-numbers: one line,
    exit status 2, before any work (the output folder is not made)."""
    path = _csv(tmp_path / "p.csv", _procedure(n_app=1)[0])
    out = tmp_path / "out"
    err = one_line_refusal(capsys, [command, "--data", path, "--out", out, "--average-step", value])
    assert "--average-step" in err and "No such option" not in err and not out.exists()


def test_the_average_step_keyword_is_checked_in_python():
    from modelgen.errors import UserError
    from modelgen.identify.base import AVERAGE_STEP, MAX_AVERAGE_STEP, FitOptions

    assert FitOptions().average_step is None and AVERAGE_STEP == 0.01 and MAX_AVERAGE_STEP == 0.1
    for bad in (0.0, -1.0, float("nan"), 0.5):
        with pytest.raises(UserError, match="average_step"):
            FitOptions(average_step=bad)
    from modelgen.commands import options

    assert options.AVERAGE_STEP.max == MAX_AVERAGE_STEP   # the CLI's range is the API's


def test_the_average_step_sets_the_blocks_every_strategy_sees(tmp_path):
    """A 1 kHz record: the default fits 10-sample block means (10 ms), --average-step 0.005
    5-sample ones, a step below the sampling step every sample (the diagnostics say so),
    and the fitted Coulomb level is the mean of what was analysed in every case."""
    from modelgen.data import open_procedure
    from modelgen.identify.fit import FitOptions, estimate, prepare
    from modelgen.model import load_model

    rows, means = _procedure(n_app=1, rate=1000.0, seconds=2.0)
    app = next(open_procedure(_csv(tmp_path / "k.csv", rows)).applications())
    law = prepare(load_model("hoffmann_coulomb").symbolic.friction_law)
    seen = {}
    for step in (None, 0.005, 1e-4):
        est = estimate(app, law, FitOptions(average_step=step))
        assert est.status_ == "ok"
        seen[step] = est.diagnostics_.get("averaged_samples", 1)
        assert est.params_["mu"] == pytest.approx(means[0], abs=2e-4)
    assert seen == {None: 10, 0.005: 5, 1e-4: 1}


# --- a time column in minutes or hours is said, not read as seconds in silence ----------------------

@pytest.mark.parametrize("factor", [1 / 60, 1 / 3600, 1 / 86400])
def test_a_time_column_in_minutes_or_hours_is_noted_per_application(tmp_path, capsys, factor):
    """A 100 Hz record with its time in minutes read as 6 kHz (hours: 360 kHz), every braking
    0.07 s long (0.001 s): each application now carries a note naming the time unit and the
    way to read it; the same record in seconds gets none."""
    rows, _ = _procedure()
    info = _info(capsys, _csv(tmp_path / "m.csv", rows, time_factor=factor))
    assert [a["status"] for a in info["applications"]] == ["ok"] * 3
    assert all("loaded phase shorter than 1 s, the time column read in seconds" in a["reader_notes"]
               and '"min", "h" or "d"' in a["reader_notes"] for a in info["applications"])
    plain = _info(capsys, _csv(tmp_path / "s.csv", rows))
    assert [a["reader_notes"] for a in plain["applications"]] == ["", "", ""]


def test_a_fit_on_minutes_says_the_time_base_before_it_stops(tmp_path, capsys):
    """Fitted, each 8 s braking in minutes is 13 block means of 10 ms: every application was
    'only 13 samples (need >= 20)' of 800 samples, and the stop said nothing of the time.
    Now the console says the time base, and the reason names the block means and asks."""
    rows, _ = _procedure(seconds=8.0)
    path = _csv(tmp_path / "m.csv", rows, time_factor=1 / 60)
    out = tmp_path / "fit"
    assert main(["fit", "--data", str(path), "--model", "hoffmann_coulomb", "--out", str(out), "-q"]) == 2
    captured = capsys.readouterr()
    assert "reader: 3 applications: loaded phase shorter than 1 s" in captured.out
    assert "loaded phase of N s only" in captured.err and len(captured.err.strip().splitlines()) == 1
    import csv

    reasons = [r["reason"] for r in csv.DictReader(open(out / "parameters.csv"))]
    assert all(r.startswith("loaded phase of 0.13 s only") and "is the time column in seconds?" in r
               and "block means of 60 samples" in r for r in reasons), reasons


def test_a_units_row_in_minutes_is_refused_without_advice_that_reads_it_wrong(tmp_path, capsys):
    """A units row saying `min` is refused; the advice was 'remove the units row', which
    reads the minutes as seconds in silence. Now it names the reading profile."""
    rows, _ = _procedure(n_app=1)
    path = _csv(tmp_path / "u.csv", rows, time_factor=1 / 60, sep=";", units="min;-;-;°C;N;m/s")
    err = one_line_refusal(capsys, ["data", "info", path])
    assert "'min' by the units row" in err and "reading profile" in err and "remove the units row" not in err


def test_a_time_column_in_minutes_read_through_a_profile_is_seconds(tmp_path, capsys):
    rows, means = _procedure()
    path = _csv(tmp_path / "u.csv", rows, time_factor=1 / 60, sep=";", units="min;-;-;°C;N;m/s")
    profile = tmp_path / "min.toml"
    profile.write_text('[file]\nseparator = ";"\nunits_row = true\n[applications]\nsplit = "column"\n'
                       'column = "application"\n[columns]\ntime = { column = "time", unit = "min" }\n'
                       'mu = { column = "mu" }\ntemperature = { column = "temperature", unit = "°C" }\n'
                       'normal_force = { column = "normal_force" }\nvelocity = { column = "velocity" }\n')
    from modelgen.data import open_profiled

    apps = list(open_profiled(profile, path).applications())
    assert [a.rate_hz for a in apps] == pytest.approx([100.0] * 3, rel=1e-6)
    assert [float(np.mean(a.mu)) for a in apps] == pytest.approx(means, abs=1e-9)
    assert all("loaded phase shorter" not in " ".join(a.decisions.get("reader_notes", "")) for a in apps)


# --- other columns in other units, or signed ------------------------------------------------------

def test_a_velocity_in_mm_per_second_is_noted_on_the_console(tmp_path, capsys):
    """A speed column in mm/s (3000 for 3 m/s) was read as 3 km/s without a word and every
    fit was `ok`; now a note per application (one console line for all of them)."""
    rows, _ = _procedure()
    rows[:, 5] *= 1000.0
    path = _csv(tmp_path / "v.csv", rows)
    info = _info(capsys, path)
    assert all(a["reader_notes"].startswith("sliding speed above 200 m/s") for a in info["applications"])
    assert main(["fit", "--data", str(path), "--model", "hoffmann_coulomb", "--out", str(tmp_path / "f"), "-q"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("reader:")]
    assert lines == [lines[0]] and lines[0].startswith("reader: 3 applications: sliding speed above 200 m/s")
    assert _info(capsys, _csv(tmp_path / "s.csv", _procedure()[0]))["applications"][0]["reader_notes"] == ""


def test_a_cof_signed_with_the_direction_says_how_to_read_it(tmp_path, capsys):
    rows, _ = _procedure()
    rows[rows[:, 1] == 2, 2] *= -1.0
    info = _info(capsys, _csv(tmp_path / "n.csv", rows))
    assert [a["status"] for a in info["applications"]] == ["ok", "failed", "ok"]
    reason = info["applications"][1]["reason"]
    assert reason.startswith("mu outside [0, 2]") and "signed with the sliding direction" in reason
    assert "absolute = true" in reason


# --- a channel clipped at the end of its range ----------------------------------------------------

def test_a_cof_clipped_at_the_end_of_its_range_fails_naming_channel_and_row(tmp_path, capsys):
    """A COF channel clipped at 0.40 (the export's range) in application 3 was read as
    measured: `ok`, mean 0.399 for 0.41. Now it fails naming the channel, value and row; the
    others stay `ok` with their means as written."""
    rows, means = _procedure()
    loaded = (rows[:, 1] == 3) & (rows[:, 4] > 10)
    rows[loaded, 2] = np.minimum(rows[loaded, 2], 0.40)
    info = _info(capsys, _csv(tmp_path / "c.csv", rows))
    apps = info["applications"]
    assert [a["status"] for a in apps] == ["ok", "ok", "failed"]
    assert apps[2]["reason"].startswith("mu saturated: held at its maximum 0.4 for ")
    assert "row" in apps[2]["reason"]
    assert info["mean_mu"]["max"] == pytest.approx(means[1], abs=1e-6)


def test_a_cof_frozen_at_its_last_value_fails_naming_channel_and_row(tmp_path, capsys):
    """A logger that repeats the last COF for 0.5 s (a dropout written as a hold) was read as
    measured; now failed as frozen, naming value and row. A constant channel (a temperature
    written as 100 throughout) is not judged."""
    rows, _ = _procedure()
    i = int(np.flatnonzero(rows[:, 1] == 2)[200])
    rows[i:i + 50, 2] = rows[i - 1, 2]
    rows[:, 3] = np.where(rows[:, 1] == 3, 100.0, rows[:, 3])
    info = _info(capsys, _csv(tmp_path / "f.csv", rows))
    apps = info["applications"]
    assert [a["status"] for a in apps] == ["ok", "failed", "ok"], [a["reason"] for a in apps]
    assert apps[1]["reason"].startswith(f"mu frozen: held at {rows[i - 1, 2]:.6g} for 51 consecutive samples from row")


def test_quantised_or_set_point_channels_are_not_called_saturated(tmp_path, capsys):
    """What holds a value on purpose is not clipping: a COF written to 0.01 (every level held
    for a while), a temperature at 1 °C resolution that levels off, and a normal force and
    speed written as the controller's set-point, exactly constant on their plateau."""
    rows, _ = _procedure()
    rows[:, 2] = np.round(rows[:, 2], 2)
    rows[:, 3] = np.round(rows[:, 3])
    loaded = rows[:, 4] > 10
    rows[loaded, 4] = np.minimum(np.round(rows[loaded, 4]), 200.0)
    rows[loaded, 5] = np.maximum(np.round(rows[loaded, 5], 1), 1.0)
    info = _info(capsys, _csv(tmp_path / "q.csv", rows))
    assert [a["status"] for a in info["applications"]] == ["ok"] * 3, [a["reason"] for a in info["applications"]]


# --- Parquet as pandas and databases write it -------------------------------------------------------

def _parquet(path, rows, **columns):
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = HEADER.split(",")
    data = {n: pa.array(rows[:, i]) for i, n in enumerate(names)}
    data["application"] = pa.array(rows[:, 1].astype(np.int64))
    data.update(columns)
    pq.write_table(pa.table(data), path)
    return path


def test_a_categorical_id_column_is_read_by_its_values(tmp_path, capsys):
    """pandas writes a ``category`` column as a Parquet dictionary: ids as text ("1", "2")
    or numbers in one were refused as 'not numeric'."""
    import pyarrow as pa

    rows, means = _procedure()
    text = pa.array([str(int(i)) for i in rows[:, 1]]).dictionary_encode()
    for ids in (text, pa.array(rows[:, 1].astype(np.int32)).dictionary_encode()):
        info = _info(capsys, _parquet(tmp_path / "c.parquet", rows, application=ids))
        assert [a["id"] for a in info["applications"]] == [1, 2, 3]
        assert [a["status"] for a in info["applications"]] == ["ok"] * 3


def test_a_decimal_column_is_read_as_its_numbers(tmp_path, capsys):
    """A database export's ``decimal128`` COF was refused as 'not numeric'."""
    import decimal

    import pyarrow as pa

    rows, _ = _procedure()
    mu = pa.array([decimal.Decimal(f"{x:.5f}") for x in rows[:, 2]], pa.decimal128(12, 5))
    path = _parquet(tmp_path / "d.parquet", rows, mu=mu)
    from modelgen.data import open_procedure

    apps = list(open_procedure(path).applications())
    assert [a.status for a in apps] == ["ok"] * 3
    for app, k in zip(apps, (1, 2, 3)):
        sel = (rows[:, 1] == k) & np.isin(rows[:, 0], app.time)
        assert sel.sum() == app.mu.size
        assert np.allclose(app.mu, [float(f"{x:.5f}") for x in rows[sel, 2]], rtol=0, atol=1e-15)


# --- an application split across two export files ------------------------------------------------

def test_an_application_cut_across_two_export_files_is_one_application(tmp_path):
    """An export cut into files in the middle of braking 2 read as four applications (two
    halves of 2, each `ok`, the count and both means wrong). The same id running on in time
    from one file into the next is now one application, its source naming both files; an id
    whose time restarts in the next file stays two."""
    from modelgen.data import open_profiled

    rows, means = _procedure()
    cut = int(np.flatnonzero(rows[:, 1] == 2)[200])
    (tmp_path / "link.toml").write_text(LINK)
    a, b = write_link(tmp_path / "a.csv", rows[:cut]), write_link(tmp_path / "b.csv", rows[cut:])
    proc = open_profiled(tmp_path / "link.toml", [a, b])
    apps = list(proc.applications())
    assert [x.id for x in apps] == [1, 2, 3] and [x.status for x in apps] == ["ok"] * 3
    assert apps[1].source == "a.csv Nr 2 + b.csv Nr 2 (one application across two files)"
    assert [float(np.mean(x.mu)) for x in apps] == pytest.approx(means, abs=1e-6)
    assert [x["n_applications"] for x in proc.info()["files"]] == [2, 1]   # counted once, in its first file
    later = rows[cut:].copy()
    later[:, 0] -= later[0, 0]                    # the second file's clock starts again
    apps = list(open_profiled(tmp_path / "link.toml", [a, write_link(tmp_path / "c d.csv", later)]).applications())
    assert len(apps) == 4 and apps[1].source == "a.csv Nr 2"
    assert apps[2].source == ("c d.csv Nr 2 (the id that ends a.csv; its time does not run on from there: another "
                              "application)")


def test_parameters_csv_says_how_many_samples_each_block_mean_holds(tmp_path):
    """docs/identification.md: `averaged_samples` in parameters.csv says k; the column was
    never written. A 1 kHz record fitted at --average-step 0.002: k = 2 in every row."""
    import csv

    path = _csv(tmp_path / "k.csv", _procedure(n_app=2, rate=1000.0, seconds=2.0)[0])
    out = tmp_path / "fit"
    assert main(["fit", "--data", str(path), "--model", "hoffmann_coulomb", "--out", str(out), "-q",
                 "--average-step", "0.002", "--jobs", "1"]) == 0
    rows = list(csv.DictReader(open(out / "parameters.csv")))
    assert [r["averaged_samples"] for r in rows] == ["2", "2"] and [r["status"] for r in rows] == ["ok", "ok"]


def test_a_file_separated_by_spaces_names_the_separator_not_a_missing_column(tmp_path, capsys):
    """A header `time  application  mu ...` (runs of spaces) was 'missing column time;
    columns present: time  application  mu ...': the names were there."""
    rows, _ = _procedure(n_app=1)
    lines = ["  ".join(HEADER.split(","))] + ["  ".join(f"{x:.6g}" for x in r) for r in rows]
    (tmp_path / "w.csv").write_text("\n".join(lines) + "\n")
    err = one_line_refusal(capsys, ["data", "info", tmp_path / "w.csv"])
    assert "apart by spaces" in err and 'separator = "whitespace"' in err


def test_a_float32_time_column_too_coarse_for_its_clock_is_named(tmp_path, capsys):
    """A float32 time column of Unix seconds resolves 128 s: every application failed for a
    repeated time stamp and nothing named the type. Now one line naming the column, its type
    and its resolution; a float32 procedure clock (40 000 s + t, 4 ms resolution) is read."""
    import pyarrow as pa

    rows, means = _procedure()
    unix = pa.array((rows[:, 0] + 1.7e9).astype(np.float32))
    err = one_line_refusal(capsys, ["data", "info", _parquet(tmp_path / "u.parquet", rows, time=unix)])
    assert "column 'time' is float" in err and "resolves only 128 s" in err
    clock = pa.array((rows[:, 0] + 4.0e4).astype(np.float32))
    info = _info(capsys, _parquet(tmp_path / "c.parquet", rows, time=clock))
    assert [a["status"] for a in info["applications"]] == ["ok"] * 3


@pytest.mark.slow
def test_discovery_sees_the_block_means_the_fit_sees(tmp_path):
    """`fit --discover --average-step S`: the discovery regression ignored the option (its
    samples stayed 10 ms block means whatever was asked); its selection now works on the
    same block means as the fit, so another step gives other coefficients."""
    path = _csv(tmp_path / "k.csv", _procedure(n_app=2, rate=1000.0, seconds=2.0)[0])
    tables = []
    for step in ("0.01", "0.05"):
        out = tmp_path / f"fit{step}"
        assert main(["fit", "--data", str(path), "--out", str(out), "--discover", "--average-step", step, "-q",
                     "--jobs", "1"]) == 0
        tables.append((out / "discovery.csv").read_text())
    default = tmp_path / "default"
    assert main(["fit", "--data", str(path), "--out", str(default), "--discover", "-q", "--jobs", "1"]) == 0
    assert (default / "discovery.csv").read_text() == tables[0] != tables[1]


def test_header_names_in_another_unicode_form_are_found_or_named(tmp_path, capsys):
    """A header `Temperatür` written decomposed (a + combining diaeresis) was 'missing'
    under --columns temperature=Temperatür typed composed, and the hint proposed the same
    text; a COF column headed `µ` (micro sign) was 'missing column mu' without a hint."""
    import unicodedata

    rows, means = _procedure()
    header = HEADER.replace("temperature", unicodedata.normalize("NFD", "Temperatür"))
    path = _csv(tmp_path / "d.csv", rows, header=header)
    assert main(["data", "info", "--json", str(path), "--columns", "temperature=Temperatür"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert [a["status"] for a in info["applications"]] == ["ok"] * 3
    err = one_line_refusal(capsys, ["data", "info",
                                    _csv(tmp_path / "m.csv", rows, header=HEADER.replace(",mu,", ",\u00b5,"))])
    assert "--columns mu=\u00b5" in err


def test_the_reader_totals_count_what_was_analysed(tmp_path, capsys):
    """`data info` said '4,000 analysed in 5 ok applications' and, two lines below,
    '4,800 analysed' and 'NaN/inf 130' with 30 bridged: the failed application's loaded
    phase and its 100 NaN counted as analysed. The totals are now the ok applications'."""
    rows, _ = _procedure()
    i = int(np.flatnonzero(rows[:, 1] == 2)[100])
    rows[i:i + 100, 3] = np.nan                     # 1 s without temperature: application 2 fails
    j = int(np.flatnonzero(rows[:, 1] == 3)[100])
    rows[j:j + 10, 2] = np.nan                      # 0.1 s without COF: bridged
    info = _info(capsys, _csv(tmp_path / "g.csv", rows))
    prep = info["preparation"]
    ok = [a for a in info["applications"] if a["status"] == "ok"]
    assert len(ok) == 2 and prep["n_analysed"] == sum(a["n_analysed"] for a in ok) == 800
    assert prep["n_nonfinite"] == prep["n_bridged"] == 10 and prep["n_rows"] == rows.shape[0]


@pytest.mark.parametrize("argv", [["fit", "--data", "", "--out", "OUT"], ["run", "--data", " ", "--out", "OUT"],
                                  ["data", "info", ""], ["data", "info", "P", "--plot", ""]])
def test_an_empty_data_path_is_one_line_not_the_built_in_procedure(tmp_path, capsys, argv):
    """`fit --data ''` (an unset shell variable) fitted the built-in synthetic procedure,
    461 applications, exit 0, as if no --data had been given; `data info ''` read the current
    folder; `--plot ''` was ignored. Each is now one line naming the option."""
    path = _csv(tmp_path / "p.csv", _procedure(n_app=1)[0])
    argv = [str(path) if a == "P" else str(tmp_path / "out") if a == "OUT" else a for a in argv]
    err = one_line_refusal(capsys, argv)
    assert "empty file name" in err and not (tmp_path / "out").exists()


def test_iso_stamps_with_a_decimal_comma_are_read_as_their_seconds(tmp_path, capsys):
    """ISO 8601 allows a comma before the fraction of a second, and a German export writes
    `2024-05-01T10:00:00,25;…`: refused as 'not numeric' with advice about decimal points."""
    import datetime

    rows, means = _procedure()
    t0 = datetime.datetime(2024, 5, 1, 10, 0, 0)
    lines = [HEADER.replace(",", ";")]
    for r in rows:
        stamp = (t0 + datetime.timedelta(seconds=round(float(r[0]), 2))).strftime("%Y-%m-%dT%H:%M:%S,%f")[:-4]
        lines.append(";".join([stamp, str(int(r[1]))] + [f"{x:.9g}".replace(".", ",") for x in r[2:]]))
    path = tmp_path / "iso.csv"
    path.write_text("\n".join(lines) + "\n")
    from modelgen.data import open_procedure

    apps = list(open_procedure(path).applications())
    assert [a.status for a in apps] == ["ok"] * 3
    assert [float(np.mean(a.mu)) for a in apps] == pytest.approx(means, abs=1e-8)
    assert apps[0].time[0] == pytest.approx(round(float(rows[rows[:, 4] > 10][0, 0]), 2), abs=1e-9)
    assert [a.rate_hz for a in apps] == pytest.approx([100.0] * 3)
    lines[500] = "x" + lines[500]
    path.write_text("\n".join(lines) + "\n")
    err = one_line_refusal(capsys, ["data", "info", path])
    assert "ISO 8601 time stamps with a decimal comma" in err and "'x2024" in err


def test_parquet_text_columns_are_read_as_a_csv_would_be(tmp_path, capsys):
    """pandas writes a column it read as text (an object column: numbers with spaces, ISO
    stamps not parsed) as Parquet strings: refused as 'not numeric (type string)' or 'row 1
    holds 2024-05-01 10:00:00' where the same values in CSV are read. Text that is not a
    number still names its row."""
    import datetime

    import pyarrow as pa

    rows, means = _procedure()
    t0 = datetime.datetime(2024, 5, 1, 10)
    stamps = pa.array([(t0 + datetime.timedelta(seconds=round(float(t), 2))).isoformat(sep=" ") for t in rows[:, 0]])
    mu = [f" {x:.9g}" for x in rows[:, 2]]
    mu[5] = ""                                             # an empty field: a missing value (unloaded row)
    path = _parquet(tmp_path / "t.parquet", rows, time=stamps, mu=pa.array(mu))
    from modelgen.data import open_procedure

    apps = list(open_procedure(path).applications())
    assert [a.status for a in apps] == ["ok"] * 3
    assert [float(np.mean(a.mu)) for a in apps] == pytest.approx(means, abs=1e-8)
    assert [a.rate_hz for a in apps] == pytest.approx([100.0] * 3)
    mu[700] = "0.4o"
    err = one_line_refusal(capsys, ["data", "info", _parquet(tmp_path / "b.parquet", rows, mu=pa.array(mu))])
    assert "column 'mu' is not numeric: row 701 holds '0.4o'" in err


def test_a_profiled_export_with_iso_stamps_and_a_decimal_comma_is_read(tmp_path):
    import datetime

    from modelgen.data import open_profiled

    rows, means = _procedure()
    t0 = datetime.datetime(2024, 5, 1, 10)
    lines = ["Messung: 7", "", "Zeit;Nr;Reibwert;Temp;Fn;v"]
    for r in rows:
        stamp = (t0 + datetime.timedelta(seconds=round(float(r[0]), 2))).strftime("%Y-%m-%d %H:%M:%S,%f")[:-4]
        lines.append(";".join([stamp, str(int(r[1]))] + [f"{x:.9g}".replace(".", ",") for x in r[2:]]))
    (tmp_path / "x.csv").write_text("\n".join(lines) + "\n")
    (tmp_path / "p.toml").write_text('[file]\nseparator = ";"\ndecimal = ","\n[applications]\nsplit = "column"\n'
                                     'column = "Nr"\n[columns]\ntime = { column = "Zeit" }\n'
                                     'mu = { column = "Reibwert" }\ntemperature = { column = "Temp" }\n'
                                     'normal_force = { column = "Fn" }\nvelocity = { column = "v" }\n')
    apps = list(open_profiled(tmp_path / "p.toml", tmp_path / "x.csv").applications())
    assert [a.status for a in apps] == ["ok"] * 3 and [a.rate_hz for a in apps] == pytest.approx([100.0] * 3)
    assert [float(np.mean(a.mu)) for a in apps] == pytest.approx(means, abs=1e-8)
