"""``modelgen fit``: parameters.csv with one row per application, failures kept."""

import csv

import numpy as np
import pytest

from modelgen.cli import main
from modelgen.data import synthesize


@pytest.fixture(scope="module")
def data_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("fit") / "procedure.parquet"
    synthesize(path, n_applications=4, seed=1, duration=20.0)
    return path


def read(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_fit_writes_one_row_per_application(data_file, tmp_path):
    assert main(["fit", "--data", str(data_file), "--model", "hoffmann_ostermeyer", "--out", str(tmp_path)]) == 0
    rows = read(tmp_path / "parameters.csv")
    assert [int(r["application"]) for r in rows] == [1, 2, 3, 4]
    for r in rows:
        assert r["status"] in ("ok", "non-identifiable")
        assert {"alpha", "beta", "gamma", "delta", "epsilon", "T0", "mu_mean", "condition_number",
                "reason", "strategy", "mu_bias_min", "T_p_bias_max", "se_alpha"} <= set(r)
        assert r["strategy"] == "equation-error"
        if r["status"] == "ok":
            assert float(r["alpha"]) > 0 and 50 < float(r["T0"]) < 200
            assert float(r["mu_bias_min"]) < 0 < float(r["mu_bias_max"])


def test_coulomb_rows_carry_mean_min_max(data_file, tmp_path):
    assert main(["fit", "--data", str(data_file), "--model", "hoffmann_coulomb", "--out", str(tmp_path)]) == 0
    rows = read(tmp_path / "parameters.csv")
    assert len(rows) == 4
    for r in rows:
        lo, mean, hi = float(r["mu_min"]), float(r["mu"]), float(r["mu_max"])
        assert lo < mean < hi and np.isclose(mean, float(r["mu_mean"]))


def test_failed_application_is_kept(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    n = 500
    t = np.arange(n) * 0.01
    good = {"time": t, "application": np.ones(n, dtype=np.int64), "mu": 0.4 + 0.01 * np.sin(t),
            "temperature": 100 + t, "normal_force": 300 * (1 + 0.5 * np.minimum(t, 1)), "velocity": np.full(n, 2.0)}
    bad = dict(good, application=np.full(n, 2, dtype=np.int64), time=t[::-1].copy())
    table = pa.table({k: np.concatenate([good[k], bad[k]]) for k in good})
    path = tmp_path / "two.parquet"
    pq.write_table(table, path)
    assert main(["fit", "--data", str(path), "--out", str(tmp_path / "out")]) == 0
    rows = read(tmp_path / "out" / "parameters.csv")
    assert [r["status"] for r in rows][1] == "failed"
    assert rows[1]["reason"] != ""


def test_bad_arguments_are_one_line_errors(data_file, tmp_path, capsys):
    assert main(["fit", "--data", str(tmp_path / "missing.parquet"), "--out", str(tmp_path)]) == 2
    assert main(["fit", "--data", str(data_file), "--out", str(tmp_path), "--alpha-mu", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("modelgen:") for line in err)
