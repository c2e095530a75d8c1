"""A plain file without a temperature column was refused ('missing column temperature'), though
Coulomb, Stribeck and rate-and-state laws do not read the temperature. It is read without it
(every application noted, ``absent_columns`` in ``data info``); a law that reads the
temperature fails on every application naming the missing column (exit status 2 when no
law can run), the others are fitted: the same fits as on the file with the column, bit for
bit. A column named by ``--columns`` must be there, and a misnamed one is named, not read as
absent."""

from __future__ import annotations

import csv
import json

import pytest

from modelgen.cli import main
from modelgen.data import open_procedure, synthesize

NOTE = "no temperature column in the file: analysed without it"


def _without(src, dst, column="temperature", rename=None):
    """``src`` (a CSV file) without ``column``, or with it renamed to ``rename``."""
    rows = list(csv.reader(src.open()))
    k = rows[0].index(column)
    with dst.open("w", newline="") as fh:
        writer = csv.writer(fh)
        for i, row in enumerate(rows):
            if rename is not None:
                writer.writerow([rename if (i == 0 and j == k) else x for j, x in enumerate(row)])
            else:
                writer.writerow([x for j, x in enumerate(row) if j != k])
    return dst


@pytest.fixture(scope="module")
def steps(tmp_path_factory):
    """Velocity steps of the rate-and-state law, with and without the temperature column."""
    folder = tmp_path_factory.mktemp("notemp")
    full = folder / "steps.csv"
    synthesize(str(full), n_applications=2, seed=2, duration=20.0, law="modelgen/models/ratestate.toml",
               schedule="velocity_steps")
    return full, _without(full, folder / "steps_nt.csv")


def test_the_reader_accepts_it_and_notes_it(steps, capsys, tmp_path):
    full, bare = steps
    assert main(["data", "info", str(bare), "--json", "--per-application"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["absent_columns"] == ["temperature"] and info["n_ok"] == 2 == info["n_applications"]
    assert all(a["reader_notes"].startswith(NOTE) for a in info["applications"])
    assert info["ranges"]["temperature"] is None
    assert "absent_columns" not in json.loads(_info(capsys, full))
    assert main(["data", "info", str(bare)]) == 0
    assert "temperature   – (no temperature column in the file: analysed without it)" in capsys.readouterr().out
    # the other signals read as with the column
    for a, b in zip(open_procedure(full).applications(), open_procedure(bare).applications()):
        assert b.absent == ("temperature",) and a.absent == ()
        for name in ("time", "mu", "normal_force", "velocity"):
            assert (getattr(a, name) == getattr(b, name)).all(), name
    # a Parquet file likewise
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    pq.write_table(pcsv.read_csv(bare), tmp_path / "bare.parquet")
    proc = open_procedure(tmp_path / "bare.parquet")
    assert proc.absent == ("temperature",) and proc.n_ok == 2


def _info(capsys, path) -> str:
    assert main(["data", "info", str(path), "--json"]) == 0
    return capsys.readouterr().out


def test_laws_without_temperature_fit_as_with_the_column(steps, tmp_path, capsys):
    full, bare = steps
    for model in ("hoffmann_coulomb", "hoffmann_ratestate"):
        rows = {}
        for name, path in (("full", full), ("bare", bare)):
            out = tmp_path / f"{model}_{name}"
            assert main(["fit", "--data", str(path), "--model", model, "--out", str(out), "--jobs", "1", "-q"]) == 0
            rows[name] = list(csv.DictReader((out / "parameters.csv").open()))
        for a, b in zip(rows["full"], rows["bare"]):
            assert {k for k in a if a[k] != b[k]} == {"reader_notes"}, model
            assert b["status"] == "ok" and b["reader_notes"].startswith(NOTE)
    capsys.readouterr()


def test_a_temperature_law_fails_every_application_naming_the_column(steps, tmp_path, capsys):
    _, bare = steps
    out = tmp_path / "oster"
    assert main(["fit", "--data", str(bare), "--model", "hoffmann_ostermeyer", "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no usable application out of 2" in err
    assert "the law reads temperature, which the file does not hold" in err
    rows = list(csv.DictReader((out / "parameters.csv").open()))
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert all("it has no temperature column (map the file's temperature column with --columns temperature=NAME"
               in r["reason"] for r in rows)


@pytest.mark.slow
def test_a_study_of_only_temperature_laws_stops_in_one_line(steps, tmp_path, capsys):
    """Nothing to run: the study stops in one line, exit status 2, nothing written."""
    _, bare = steps
    assert main(["run", "--data", str(bare), "--models", "hoffmann_ostermeyer", "--out", str(tmp_path / "r"),
                 "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "hoffmann_ostermeyer: no usable application out of 2" in err
    assert not (tmp_path / "r").exists()


def test_a_named_or_misnamed_column_is_still_refused(steps, tmp_path, capsys):
    _, bare = steps
    assert main(["data", "info", str(bare), "--columns", "temperature=T_disc"]) == 2
    err = capsys.readouterr().err.strip()
    assert "missing column 'T_disc' (mapped to temperature)" in err and "\n" not in err
    full, _ = steps
    renamed = _without(full, tmp_path / "renamed.csv", rename="Temperature")
    assert main(["data", "info", str(renamed)]) == 2
    err = capsys.readouterr().err.strip()
    assert "missing column 'temperature'" in err and "--columns temperature=Temperature" in err


@pytest.mark.slow
def test_the_default_study_runs_coulomb_and_says_why_ostermeyer_does_not(steps, tmp_path, capsys):
    """The default models on such a file: Coulomb's P(stable), Ostermeyer's not determined
    with the reason (exit status 0: a law runs), its adequacy 'not fitted', not 'not adequate'."""
    _, bare = steps
    out = tmp_path / "run"
    assert main(["run", "--data", str(bare), "--out", str(out), "--no-sweeps"]) == 0
    console = capsys.readouterr().out
    assert "hoffmann_coulomb: P(stable) = " in console
    assert "The Ostermeyer law was fitted to no application" in console
    assert "the law reads temperature, which the file does not hold ×2" in console
    summary = json.loads((out / "summary.json").read_text())
    assert summary["results"]["hoffmann_ostermeyer"]["adequacy"]["verdict"] == "not fitted"
    rows = list(csv.DictReader((out / "applications.csv").open()))
    oster = [r for r in rows if r["model"] == "hoffmann_ostermeyer"]
    assert [r["status"] for r in oster] == ["failed", "failed"]
    assert all(NOTE in r["reader_notes"] for r in rows)
    assert "the law reads temperature, which the file does not hold" in (out / "report.html").read_text()


def test_a_law_fitted_to_no_application_is_not_fitted_not_inadequate():
    """The adequacy verdict of a law that every application failed before its fit: nothing
    speaks against the law (it read 'does not describe these data ... (0 of 0: none fitted)')."""
    from types import SimpleNamespace

    import numpy as np

    from modelgen.uq.adequacy import verdict

    reason = "the law reads temperature, which the file does not hold: it has no temperature column"
    records = [SimpleNamespace(status="failed", strategy="", reason=reason, adequacy={}) for _ in range(3)]
    out = verdict(records, np.zeros(3, dtype=bool), "Ostermeyer", dynamic=True)
    assert out["verdict"] == "not fitted" and out["reasons"] == [] and not out["p_stable_determined"]
    assert out["sentence"].startswith("The Ostermeyer law was fitted to no application, so whether it describes "
                                      "these data is not known. Its P(stable) is not determined: 0 of the "
                                      "procedure's 3 brakings enter it and 3 of 3 failed before")
