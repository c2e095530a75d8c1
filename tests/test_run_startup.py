"""Work started early for the study: fit workers warmed, the built-in procedure made in a
worker while the models are prepared, figure workers started after the fits."""

import concurrent.futures

import pytest

from modelgen.data import synth
from modelgen.uq.tasks import warm_worker
from modelgen.report import figures as F
from modelgen.report.pool import FigurePool, _Drawing
from modelgen.runtime.executor import Executor, ProcessExecutor
from modelgen.runtime.progress import Stages


def test_in_process_executor_has_no_worker_to_spare():
    ex = Executor()
    assert ex.submit(lambda: 1) is None
    ex.warm(lambda: 1 / 0)  # nothing runs, nothing raises


def test_process_executor_runs_submitted_work_and_warm_up_before_its_first_map():
    with ProcessExecutor(2) as ex:
        ex.warm(warm_worker)
        future = ex.submit(warm_worker)
        assert future.result(timeout=120) is True
        assert ex.map(abs, [-3, 4, -5]) == [3, 4, 5]


def _fake_synthesize(calls):
    def fake(final, **kwargs):
        calls.append(final)
        final.write_bytes(b"measured")
        synth.truth_path(final).write_bytes(b"truth")
    return fake


def _isolated(monkeypatch, tmp_path, calls):
    """synthesize writes placeholder files, into a folder of this test (the session's cached
    procedure is left alone)."""
    final = tmp_path / "synthetic-test.parquet"
    monkeypatch.setattr(synth, "synthesize", _fake_synthesize(calls))
    monkeypatch.setattr(synth, "_PENDING", [])
    monkeypatch.setattr(synth, "_default_path", lambda: final)
    return final


def test_a_prefetched_default_procedure_is_waited_for_not_made_twice(monkeypatch, tmp_path):
    calls = []
    final = _isolated(monkeypatch, tmp_path, calls)
    with concurrent.futures.ThreadPoolExecutor(1) as other:
        synth.prefetch_default_procedure(other.submit)
        assert synth.default_procedure() == final
    assert calls == [final] and final.read_bytes() == b"measured"
    synth.prefetch_default_procedure(lambda fn: pytest.fail("the cache holds it: nothing to prefetch"))
    assert synth.default_procedure() == final and calls == [final]


def test_a_failed_prefetch_is_made_here(monkeypatch, tmp_path):
    calls = []
    final = _isolated(monkeypatch, tmp_path, calls)
    failed = concurrent.futures.Future()
    failed.set_exception(RuntimeError("worker died"))
    synth.prefetch_default_procedure(lambda fn: failed)
    assert synth.default_procedure() == final
    assert calls == [final] and synth._PENDING == []


def test_without_a_worker_to_spare_the_procedure_is_made_in_a_process_of_its_own(monkeypatch, tmp_path):
    calls = []
    final = _isolated(monkeypatch, tmp_path, calls)
    started = []
    with concurrent.futures.ThreadPoolExecutor(1) as other:
        monkeypatch.setattr(synth, "_own_worker", lambda fn: started.append(fn) or other.submit(fn))
        synth.prefetch_default_procedure(lambda fn: None)      # the in-process executor's answer
        assert len(started) == 1
        assert synth.default_procedure() == final
    assert calls == [final]        # made once, by the prefetch (a future left pending is done)
    assert all(f.done() for f in synth._PENDING)


def test_the_own_worker_is_another_process_that_returns_the_result():
    import os

    future = synth._own_worker(os.getpid)
    assert future is not None
    pid = future.result(timeout=120)
    assert isinstance(pid, int) and pid != os.getpid()


def test_stage_callbacks_run_once_after_the_stage_and_not_after_an_error():
    stages = Stages(quiet=True)
    seen = []
    stages.after("fit", lambda: seen.append("fit"))
    stages.after("boom", lambda: seen.append("boom"))
    with stages.stage("fit"):
        assert seen == []
    with stages.stage("fit"):
        pass
    assert seen == ["fit"]
    with pytest.raises(ValueError), stages.stage("boom"):
        raise ValueError
    assert seen == ["fit"] and "boom" in stages.timings


def test_a_deferred_figure_pool_starts_at_its_first_figure():
    with FigurePool(workers=1, start=False) as pool:
        assert pool._pool is None
        (png,) = pool.submit([_Drawing(F.mean_cof_histogram, [0.4, 0.5])]).result()
        assert pool._pool is not None
    assert png == F.mean_cof_histogram([0.4, 0.5])
