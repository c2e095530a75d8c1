"""A file of one-row applications: nothing in it can be identified, and the tools say so.

Written by this test's own numpy/pyarrow code (CSV and Parquet): every application one row.
Before, ``modelgen data info`` printed one problem line per application (200 015 lines for
200 000 applications, 73 s and 1 GB) and the index passed each application through the full
per-application preparation; now the short applications are summarised in bulk with the same
numbers, the problems are one line per kind and the file says in one line that no application
can be identified; ``modelgen run`` refuses it in one line with exit status 2.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest
from cli_checks import one_line_refusal

from modelgen.cli import main
from modelgen.data import open_procedure, read, validate
from modelgen.data.options import ReadOptions

N = 3000


def _columns(n: int, rows_each: int = 1, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    m = n * rows_each
    return {"time": np.arange(m) * 0.01, "application": np.repeat(np.arange(1, n + 1), rows_each),
            "mu": 0.4 + 0.01 * rng.standard_normal(m), "temperature": 80.0 + rng.standard_normal(m),
            "normal_force": 1000.0 + rng.standard_normal(m), "velocity": 5.0 + 0.1 * rng.standard_normal(m)}


@pytest.fixture(params=["csv", "parquet"])
def one_row_file(request, tmp_path):
    path = tmp_path / f"one_row.{request.param}"
    table = pa.table(_columns(N))
    (pacsv.write_csv if request.param == "csv" else pq.write_table)(table, path)
    return path


def test_the_index_of_one_row_applications_is_built_in_bulk(one_row_file, monkeypatch):
    """No application passes through the per-application preparation; each one's statistics
    are its own values (computed here with numpy from the columns written)."""
    calls = []
    real = validate.prepare_application
    monkeypatch.setattr(read, "prepare_application", lambda *a, **k: calls.append(1) or real(*a, **k))
    proc = open_procedure(one_row_file)
    assert not calls
    cols = _columns(N)
    assert len(proc.index) == N and proc.n_ok == 0
    a = proc.index[1234]
    assert a.id == 1235 and a.first_row == 1235 and a.n_samples == 1 and a.status == "failed"
    assert a.reason == "too short: 1 sample(s), need at least 100"
    assert a.mean["mu"] == pytest.approx(cols["mu"][1234], rel=1e-12)
    assert a.t_start == a.t_end == pytest.approx(cols["time"][1234], rel=1e-12)
    assert a.mean_power == pytest.approx(abs(cols["normal_force"][1234] * cols["velocity"][1234]), rel=1e-12)
    info = proc.info()
    assert info["problem_kinds"] == [{"kind": "too short", "count": N,
                                      "first": "application 1 (row 1): too short: 1 sample(s), need at least 100"}]


def test_the_bulk_summary_is_the_general_one():
    """Runs of 1-7 rows (some with a NaN or inf) summarised in bulk equal the per-application
    summary to the last bit: statistics, decisions, reason."""
    rng = np.random.default_rng(1)
    runs = []
    for i in range(600):
        n = int(rng.integers(1, 8)) if i % 50 else 150
        arrays = {k: rng.standard_normal(n) * 3 + 5 for k in read.SIGNALS}
        arrays["time"] = np.sort(rng.uniform(0, 10, n))
        if i % 97 == 0:
            arrays["mu"][0] = np.nan
        if i % 89 == 0:
            arrays["velocity"][0] = np.inf
        runs.append((i + 1, arrays, 3 * i + 1))
    bulk = read._index(iter(runs), ReadOptions())
    one_by_one = [read._summarise(i, a, r, ReadOptions()) for i, a, r in runs]
    for b, s in zip(bulk, one_by_one):
        for mine, theirs in ((b.as_dict(), s.as_dict()), (b.decisions(), s.decisions())):
            assert mine.keys() == theirs.keys()
            for k in mine:
                x, y = mine[k], theirs[k]
                assert x == y or (isinstance(x, float) and np.isnan(x) and np.isnan(y)), (b.id, k, x, y)


def test_data_info_says_so_in_one_line_per_kind(one_row_file, capsys):
    assert main(["data", "info", str(one_row_file)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) < 25
    problems = [line for line in out if "too short" in line]
    assert problems[0] == (f"  too short: {N} application(s), the first application 1 (row 1): "
                           "too short: 1 sample(s), need at least 100")
    assert out[-1] == (f"usable        none: no application of the {N} can be identified (reasons: too short ×{N}); "
                       "`modelgen fit` and `modelgen run` refuse the file")


def test_a_few_failed_applications_are_still_listed_one_by_one(tmp_path, capsys):
    """Up to 20 failed applications keep their own lines (one long, usable application beside them)."""
    cols = _columns(3, rows_each=1)
    long = _columns(1, rows_each=400, seed=2)
    long["application"][:] = 4
    long["time"] = long["time"] + 1.0
    table = pa.table({k: np.concatenate([cols[k], long[k]]) for k in cols})
    path = tmp_path / "mixed.parquet"
    pq.write_table(table, path)
    assert main(["data", "info", str(path)]) == 0
    out = capsys.readouterr().out
    for app in (1, 2, 3):
        assert f"  application {app} (row {app}): too short: 1 sample(s), need at least 100" in out
    assert "usable        none" not in out


@pytest.mark.slow
def test_run_refuses_the_file_in_one_line(one_row_file, capsys, tmp_path):
    err = one_line_refusal(capsys, ["run", "--data", one_row_file, "--out", tmp_path / "study", "-q"])
    assert f"no usable application out of {N} (reasons: too short ×{N})" in err
    assert not (tmp_path / "study").exists()
