"""Application ids as text (``B001``, as rig software names its tests) in a plain file were
refused with "column 'application' is not numeric: row 1 holds 'B001'" and no way on. The
message names the reader that takes such ids (a reading profile with ``split = "column"``),
and that profile reads the file: every braking, the same samples as integer ids give."""

from __future__ import annotations

import numpy as np
import pandas as pd

from modelgen.cli import main
from modelgen.data import open_procedure, open_profiled

PROFILE = """
[file]
separator = ","
[applications]
split = "column"
column = "application"
[columns]
time = { column = "time" }
mu = { column = "mu" }
temperature = { column = "temperature" }
normal_force = { column = "normal_force" }
velocity = { column = "velocity" }
"""


def _table(n_apps=3, n=150):
    t = np.arange(n) * 0.01
    parts = [pd.DataFrame({"time": t + 10 * k, "application": k, "mu": 0.4 + 0.01 * k + 0.001 * np.sin(t * 7),
                           "temperature": 40 + t, "normal_force": 100.0 + k, "velocity": 2.0})
             for k in range(1, n_apps + 1)]
    return pd.concat(parts, ignore_index=True)


def test_text_ids_in_a_plain_file_name_the_profile_that_reads_them(tmp_path, capsys):
    table = _table()
    text = table.assign(application="B" + table.application.astype(str).str.zfill(3))
    text.to_csv(tmp_path / "b.csv", index=False)
    code = main(["data", "info", str(tmp_path / "b.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "'B001'" in err[0] and 'split = "column"' in err[0], err
    (tmp_path / "ids.toml").write_text(PROFILE)
    proc = open_profiled(str(tmp_path / "ids.toml"), str(tmp_path / "b.csv"))
    table.to_csv(tmp_path / "n.csv", index=False)
    plain = list(open_procedure(tmp_path / "n.csv").applications())
    read = list(proc.applications())
    assert len(read) == len(plain) == 3 and all(a.status == "ok" for a in read)
    for a, b in zip(read, plain):
        assert np.array_equal(a.mu, b.mu) and np.array_equal(a.normal_force, b.normal_force)


def test_text_ids_in_parquet_ask_for_numbers(tmp_path, capsys):
    table = _table()
    table.assign(application="B" + table.application.astype(str)).to_parquet(tmp_path / "b.parquet")
    code = main(["data", "info", str(tmp_path / "b.parquet")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "'B1'" in err[0] and "number the applications 1, 2" in err[0], err
