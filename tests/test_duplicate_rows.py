"""A logger that writes a row twice (the same time stamp and the same values) failed the
whole application, 'time stamp repeated'. Such a row holds nothing new: the reader drops rows
that repeat the row before them exactly, counts them per application (the preparation's
``duplicates``, the note in ``reader_notes``, ``data info``'s totals) and fits what is left,
the same fits as on the file without them. A repeated stamp with other values is still
refused, naming its row."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from modelgen.cli import main
from modelgen.data import open_procedure, synthesize

#: data rows (0-based, of the whole file) written twice; 250 and 251 both: a run of two
DUPLICATED = (40, 250, 251, 700)


def copy_with(src, dst, duplicated=DUPLICATED, change=None):
    """``src`` with the data rows ``duplicated`` written twice; ``change``: (row, column, delta)
    of a copy whose value differs (the same stamp, another value)."""
    lines = src.read_text().splitlines()
    out = [lines[0]]
    for i, line in enumerate(lines[1:]):
        out.append(line)
        if i in duplicated:
            out.append(line)
        if change is not None and i == change[0]:
            fields = line.split(",")
            fields[change[1]] = repr(float(fields[change[1]]) + change[2])
            out.append(",".join(fields))
    dst.write_text("\n".join(out) + "\n")
    return dst


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dup")
    clean = folder / "clean.csv"
    synthesize(str(clean), n_applications=3, seed=4, duration=6.0)
    return clean, copy_with(clean, folder / "dup.csv")


def test_exact_duplicates_are_dropped_counted_and_named(files, capsys):
    clean, dup = files
    assert main(["data", "info", str(dup), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    proc = open_procedure(clean)
    starts = [a.first_row for a in proc.index]            # file rows of the clean file
    assert info["n_ok"] == 3 == len(proc.index)
    # rows 40, 250, 251 lie in application 1 (600 rows at 100 Hz over 6 s), 700 in application 2
    counts = [sum(1 for r in DUPLICATED if starts[k] - 1 <= r < starts[k] - 1 + proc.index[k].n_samples)
              for k in range(3)]
    assert counts == [3, 1, 0]
    assert info["preparation"]["n_duplicates"] == 4 and info["preparation"]["applications_deduplicated"] == 2
    by_id = {a["id"]: a for a in json.loads(_per_application(capsys, dup))}
    assert [by_id[k]["n_duplicates"] for k in (1, 2, 3)] == counts
    # the note names the first dropped row as in the file: data row 40 was written again as row 42
    assert by_id[1]["reader_notes"].startswith("3 duplicated row(s) dropped, the first at row 42 ")
    # the file rows of application 2 are shifted by the three rows of application 1
    assert by_id[2]["reader_notes"].startswith(f"1 duplicated row(s) dropped, the first at row {700 + 3 + 2} ")
    assert by_id[3]["reader_notes"] == ""
    assert by_id[1]["n_rows"] == proc.index[0].n_samples + 3       # the rows of the file, dropped ones included
    assert by_id[1]["n_analysed"] == proc.index[0].decisions()["n_analysed"]


def _per_application(capsys, path) -> str:
    assert main(["data", "info", str(path), "--json", "--per-application"]) == 0
    return json.dumps(json.loads(capsys.readouterr().out)["applications"])


def test_the_analysed_samples_are_those_of_the_clean_file(files):
    clean, dup = files
    for a, b in zip(open_procedure(clean).applications(), open_procedure(dup).applications()):
        assert a.status == b.status == "ok"
        for name in ("time", "mu", "temperature", "normal_force", "velocity"):
            assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True)


@pytest.mark.slow
def test_the_fits_are_those_of_the_clean_file(files, tmp_path, capsys):
    clean, dup = files
    rows = {}
    for name, path in (("clean", clean), ("dup", dup)):
        assert main(["fit", "--data", str(path), "--out", str(tmp_path / name), "--jobs", "1", "-q"]) == 0
        rows[name] = list(csv.DictReader((tmp_path / name / "parameters.csv").open()))
    capsys.readouterr()
    for a, b in zip(rows["clean"], rows["dup"]):
        differ = {k for k in a if a[k] != b[k]}
        # the Ostermeyer fits (every parameter, standard error, status) bit for bit; only the
        # reader's row count and note say that rows were dropped
        assert differ <= {"n_rows", "reader_notes"}, differ
        assert a["status"] in ("ok", "non-identifiable")
    assert "duplicated row(s) dropped" in rows["dup"][0]["reader_notes"]


def test_a_repeated_stamp_with_other_values_is_refused_naming_the_row(files, tmp_path, capsys):
    clean, _ = files
    other = copy_with(clean, tmp_path / "other.csv", duplicated=(), change=(40, 2, 0.001))
    assert main(["data", "info", str(other), "--json", "--per-application"]) == 0
    apps = json.loads(capsys.readouterr().out)["applications"]
    assert apps[0]["status"] == "failed" and apps[0]["n_duplicates"] == 0
    assert apps[0]["reason"].startswith("time stamp repeated at row 42 ")
    assert [a["status"] for a in apps[1:]] == ["ok", "ok"]
    # an exact copy beside a row with other values at the same stamp is no row written twice
    # (a time column coarser than the sampling): nothing dropped, the stamp refused
    both = copy_with(clean, tmp_path / "both.csv", duplicated=(40,), change=(40, 2, 0.001))
    assert main(["data", "info", str(both), "--json", "--per-application"]) == 0
    first = json.loads(capsys.readouterr().out)["applications"][0]
    assert first["status"] == "failed" and first["n_duplicates"] == 0
    assert first["reason"].startswith("time stamp repeated at row 42 ") and "(2 time(s))" in first["reason"]


def test_a_later_problem_names_the_row_in_the_file(tmp_path, capsys):
    """After a dropped row every message names the row as in the file, not as counted
    without it: a negative normal force at data row 201 (file row 202 once row 11 is
    doubled)."""
    n = 300
    lines = ["time,application,mu,temperature,normal_force,velocity"]
    for i in range(n):
        force = -5 if 200 <= i < 210 else 150
        lines.append(f"{0.01 * i:.2f},1,{0.4 + 0.002 * np.sin(0.07 * i):.6f},{100 + 0.1 * i:.3f},{force},2")
        if i == 10:
            lines.append(lines[-1])
    path = tmp_path / "neg.csv"
    path.write_text("\n".join(lines) + "\n")
    assert main(["data", "info", str(path), "--json", "--per-application"]) == 0
    app = json.loads(capsys.readouterr().out)["applications"][0]
    assert app["status"] == "failed" and app["n_duplicates"] == 1
    assert "negative normal force: -5 at row 202 (t=2 s)" in app["reason"], app["reason"]
    assert app["reader_notes"].startswith("1 duplicated row(s) dropped, the first at row 12 ")


def test_a_reading_profile_drops_them_before_deriving_the_speed(tmp_path):
    """A profile that derives the speed from the displacement differentiated on the stamps as
    they were: a doubled row's repeated stamp made every speed NaN and failed the record ('no
    velocity value in the loaded phase'). The row is left out of the derivative and dropped:
    the record reads as without it, bit for bit."""
    from pathlib import Path

    from modelgen.data import open_profiled

    src = Path(__file__).parent / "data" / "real" / "velocity_steps" / "velstep4_BRAVA_expb819_basalt.txt"
    lines = src.read_text().splitlines()
    for folder, doubled in (("clean", ()), ("dup", (1000, 2925))):
        (tmp_path / folder).mkdir()
        out = []
        for k, line in enumerate(lines):
            out += [line, line] if k in doubled else [line]
        (tmp_path / folder / src.name).write_text("\n".join(out) + "\n")
    (a,) = list(open_profiled("velocity_step_rig", [str(tmp_path / "clean")]).applications())
    (b,) = list(open_profiled("velocity_step_rig", [str(tmp_path / "dup")]).applications())
    assert a.status == b.status == "ok", b.reason
    assert b.decisions["reader_notes"].startswith("2 duplicated row(s) dropped, the first at row 1002 ")
    for name in ("time", "mu", "velocity"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
