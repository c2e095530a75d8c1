"""A delimited export that numbers its brakings from 0 was refused with "application id 0 at
row 1 (ids are integers >= 1)" and no way on. The refusal names the reader that takes such a
file (a reading profile with ``split = "column"``, which numbers the applications 1, 2, … in
file order), and that profile reads it: every braking, the same samples as ids from 1 give."""

from __future__ import annotations

import numpy as np
import pandas as pd

from modelgen.cli import main
from modelgen.data import open_procedure, open_profiled
from test_text_application_ids import PROFILE   # the same reading profile: split = "column"


def _table(first: int, n_apps: int = 3, n: int = 150) -> pd.DataFrame:
    t = np.arange(n) * 0.01
    return pd.concat([pd.DataFrame({"time": t + 10 * k, "application": first + k,
                                    "mu": 0.4 + 0.01 * k + 0.001 * np.sin(7 * t), "temperature": 40 + t,
                                    "normal_force": 100.0 + k, "velocity": 2.0}) for k in range(n_apps)],
                     ignore_index=True)


def test_ids_from_zero_name_the_profile_that_reads_them(tmp_path, capsys):
    _table(0).to_csv(tmp_path / "zero.csv", index=False)
    code = main(["data", "info", str(tmp_path / "zero.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "application id 0 at row 1" in err[0] and 'split = "column"' in err[0] and "from 0" in err[0], err
    (tmp_path / "ids.toml").write_text(PROFILE)
    read = list(open_profiled(str(tmp_path / "ids.toml"), str(tmp_path / "zero.csv")).applications())
    _table(1).to_csv(tmp_path / "one.csv", index=False)
    plain = list(open_procedure(tmp_path / "one.csv").applications())
    assert len(read) == len(plain) == 3 and all(a.status == "ok" for a in read)
    for a, b in zip(read, plain):
        assert np.array_equal(a.mu, b.mu) and np.array_equal(a.time, b.time)


def test_ids_from_zero_in_parquet_ask_for_numbers_from_one(tmp_path, capsys):
    _table(0).to_parquet(tmp_path / "zero.parquet")
    code = main(["data", "info", str(tmp_path / "zero.parquet")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "number the applications 1, 2" in err[0], err
