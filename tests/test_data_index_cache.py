"""A validated file's index is kept in the cache: the next open reads it instead of
validating again, for the same file (identity), columns, options and reader code only."""

from __future__ import annotations

import os

import numpy as np
import pytest

from modelgen.data import open_procedure, synthesize
from modelgen.data import read as R
from modelgen.errors import DataFileError


@pytest.fixture()
def cached(monkeypatch, tmp_path):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(R, "INDEX_CACHE_MIN_ROWS", 0)
    path = tmp_path / "proc.parquet"
    synthesize(path, n_applications=6, seed=5, duration=4.0, rate=100.0, schedule="drags", artefacts="realistic")
    return path


def _entries(path):
    return sorted((path.parent / "cache" / "data").glob("index-*.pickle"))


def _no_validation(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("validated again")

    monkeypatch.setattr(R, "_summarise", refuse)


def test_second_open_reads_the_index_and_gives_the_same_procedure(cached, monkeypatch):
    first = open_procedure(cached, max_gap=0.3)
    apps = list(first.applications())
    assert len(_entries(cached)) == 1
    _no_validation(monkeypatch)
    second = open_procedure(cached, max_gap=0.3)
    assert second.info() == first.info() and second.sha256 == first.sha256
    again = list(second.applications())
    for a, b in zip(apps, again):
        assert (a.id, a.status, a.reason, a.decisions) == (b.id, b.status, b.reason, b.decisions)
        for col in ("time", "mu", "temperature", "normal_force", "velocity"):
            np.testing.assert_array_equal(getattr(a, col), getattr(b, col))
    with pytest.raises(AssertionError, match="validated again"):   # other options: validated
        open_procedure(cached, max_gap=0.2)


def test_a_rewritten_file_is_validated_again(cached, monkeypatch):
    before = open_procedure(cached).info()
    synthesize(cached, n_applications=4, seed=6, duration=4.0, rate=100.0, schedule="drags")
    after = open_procedure(cached)
    assert after.info()["n_applications"] == 4 != before["n_applications"]
    assert len(_entries(cached)) == 1          # one entry per file and options, replaced


def test_a_corrupt_entry_is_validated_again_and_replaced(cached):
    expected = open_procedure(cached).info()
    (entry,) = _entries(cached)
    entry.write_bytes(entry.read_bytes()[:100])
    assert open_procedure(cached).info() == expected
    assert entry.stat().st_size > 100


def test_a_file_changed_after_opening_is_refused_while_streaming(cached):
    proc = open_procedure(cached)
    mtime = os.stat(cached).st_mtime_ns
    synthesize(cached, n_applications=6, seed=5, duration=3.0, rate=100.0, schedule="drags")
    os.utime(cached, ns=(mtime, mtime))
    with pytest.raises(DataFileError, match="changed since it was opened"):
        list(proc.applications())


def test_small_files_leave_no_entry(monkeypatch, tmp_path):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "proc.parquet"
    synthesize(path, n_applications=3, seed=5, duration=4.0, rate=100.0, schedule="drags")
    open_procedure(path)
    assert _entries(path) == []


@pytest.mark.parametrize("artefacts", ["none", "realistic"])
def test_analysed_applications_own_writable_copies_though_the_rows_are_read_as_they_lie(tmp_path, artefacts):
    """``applications()`` reads an application's rows as they lie in the file's batch
    (``iter_runs(owned=False)``: views of the Parquet buffers where a column has no nulls;
    the preparation copies the loaded phase, one copy of the samples instead of two),
    and still yields arrays of its own: writable, sharing no memory with the batch; every
    row (``analysed=False``) owned too and equal to the rows as read."""
    path = tmp_path / "proc.parquet"
    synthesize(path, n_applications=6, seed=5, duration=4.0, rate=100.0, schedule="drags", artefacts=artefacts)
    proc = open_procedure(path)
    views = list(R.iter_runs(proc.path, proc.format, proc.columns, owned=False))
    owned = list(R.iter_runs(proc.path, proc.format, proc.columns))
    assert len(views) == len(owned) == 6
    if artefacts == "none":       # numbers without nulls: views of the batch's buffers, not copies
        assert all(v[k].base is not None for _, v, _ in views for k in R.SIGNALS)
    for (i, v, r), (j, o, s) in zip(views, owned):
        assert (i, r) == (j, s) and all(np.array_equal(v[k], o[k], equal_nan=True) for k in R.SIGNALS)
        assert all(o[k].base is None and o[k].flags.writeable and not np.shares_memory(o[k], v[k])
                   for k in R.SIGNALS)
    for analysed in (True, False):
        apps = list(proc.applications(analysed=analysed))
        for app, (_, raw, _) in zip(apps, views):
            for k in R.SIGNALS:
                x = getattr(app, k)
                assert x.flags.writeable and not np.shares_memory(x, raw[k])
                if not analysed:
                    assert np.array_equal(x, raw[k], equal_nan=True)
