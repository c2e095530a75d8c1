"""A COF channel that holds one value at every loaded sample is noted, not read silently.

Before, a file whose ``mu`` was exactly 0.41 in every row fitted Coulomb ``ok`` with a
model-error band of zero width and no word in any output; the study printed P(stable)
0 % [0, 0]. No measured channel resolves a sliding contact without a change in its last
digit, so the reader now notes it (``reader_notes`` of every output table, ``data info``);
the application is kept (the value may be the coefficient). Files written here with numpy.
"""

from __future__ import annotations

import csv

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from modelgen.cli import main
from modelgen.data import open_procedure

NOTE = "mu holds the one value 0.41 at every one of the"


def _procedure(path, mu_of, n_app=3, n=400):
    """``n_app`` applications of ``n`` rows at 100 Hz (force plateau 200 N, speed 5 m/s,
    temperature rising); ``mu_of(k, n)``: application k's COF column."""
    cols = {k: [] for k in ("time", "application", "mu", "temperature", "normal_force", "velocity")}
    for k in range(n_app):
        t = 10.0 * k + np.arange(n) * 0.01
        cols["time"].append(t)
        cols["application"].append(np.full(n, k + 1))
        cols["mu"].append(mu_of(k, n))
        cols["temperature"].append(80.0 + 5.0 * (t - t[0]))
        cols["normal_force"].append(np.full(n, 200.0))
        cols["velocity"].append(np.full(n, 5.0))
    pq.write_table(pa.table({k: np.concatenate(v) for k, v in cols.items()}), path)
    return path


def test_a_constant_cof_is_noted_in_the_reader_and_parameters_csv(tmp_path, capsys):
    path = _procedure(tmp_path / "constant.parquet", lambda k, n: np.full(n, 0.41))
    apps = list(open_procedure(path).applications())
    assert [a.status for a in apps] == ["ok"] * 3
    assert all(NOTE in a.decisions["reader_notes"] for a in apps)
    assert "at every one of the 400 loaded sample(s)" in apps[0].decisions["reader_notes"]
    assert main(["fit", "--data", str(path), "--model", "hoffmann_coulomb", "--out", str(tmp_path / "fit"),
                 "-q"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "fit" / "parameters.csv")))
    assert [r["status"] for r in rows] == ["ok"] * 3
    assert all(NOTE in r["reader_notes"] for r in rows)
    assert float(rows[0]["mu"]) == 0.41 and float(rows[0]["mu_bias_min"]) == float(rows[0]["mu_bias_max"]) == 0.0
    capsys.readouterr()
    assert main(["data", "info", str(path)]) == 0
    assert f"3 × {NOTE}" in capsys.readouterr().out


def test_a_cof_that_changes_in_one_sample_or_in_one_application_is_not_noted(tmp_path):
    """One sample 1e-9 off in the first application, the second exactly constant: only the
    second is noted (the check is per application and exact)."""
    def mu_of(k, n):
        mu = np.full(n, 0.41)
        if k == 0:
            mu[200] += 1e-9
        if k == 2:
            mu = 0.41 + 0.002 * np.sin(np.arange(n) / 30.0)
        return mu

    path = _procedure(tmp_path / "mixed.parquet", mu_of)
    notes = [a.decisions["reader_notes"] for a in open_procedure(path).applications()]
    assert [NOTE in s for s in notes] == [False, True, False]
