"""The fits start while the file is read: the executor takes each task as it is produced,
and ``modelgen fit`` starts its workers before reading the applications."""

import csv
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from modelgen.cli import main
from modelgen.runtime import executor as ex
from modelgen.runtime.executor import Executor, ProcessExecutor, chunks, iter_chunks


def test_iter_chunks_are_the_chunks_of_the_whole_list():
    for n in (0, 1, 15, 16, 17, 461):
        for size in (1, 5, 16):
            items = list(range(n))
            assert list(iter_chunks(iter(items), size)) == chunks(items, size)


def _mark(path: str) -> str:
    Path(path).write_text("started")
    return path


def test_a_process_executor_starts_each_task_as_it_is_produced(tmp_path):
    """The generator yields the first task, then waits for the worker to have run it: a map
    that first lists its items would never run it while the generator waits."""
    first, seen = tmp_path / "first", []

    def tasks():
        yield str(first)
        for _ in range(1200):          # up to 2 minutes for a spawned worker to start
            if first.exists():
                break
            time.sleep(0.1)
        seen.append(first.exists())
        yield str(tmp_path / "second")

    with ProcessExecutor(1) as pool:
        assert pool.map(_mark, tasks()) == [str(first), str(tmp_path / "second")]
    assert seen == [True]


def test_in_this_process_map_soon_takes_the_items_now_and_works_at_result():
    calls, produced = [], []

    def items():
        for k in range(3):
            produced.append(k)
            yield k

    pending = Executor().map_soon(lambda k: calls.append(k) or -k, items())
    assert produced == [0, 1, 2] and calls == []
    steps = []
    assert pending.result(progress=steps.append) == [0, -1, -2]
    assert calls == [0, 1, 2] and steps == [1, 1, 1]


def _procedure(path: Path, n_apps: int = 3) -> Path:
    cols = {k: [] for k in ("time", "application", "mu", "temperature", "normal_force", "velocity")}
    for k in range(n_apps):
        n = 400
        t = 100.0 * k + np.arange(n) * 0.01
        cols["time"].append(t)
        cols["application"].append(np.full(n, k + 1))
        cols["mu"].append(0.4 + 0.02 * np.sin(t) + 0.001 * k)
        cols["temperature"].append(80.0 + 5.0 * (t - t[0]))
        cols["normal_force"].append(np.full(n, 200.0))
        cols["velocity"].append(np.full(n, 5.0))
    pq.write_table(pa.table({k: np.concatenate(v) for k, v in cols.items()}), path)
    return path


class _Recording(Executor):
    """In this process, recording what ``modelgen fit`` asks of its executor."""

    def __init__(self, log):
        self.log = log

    def warm(self, fn):
        self.log.append(("warm", fn.__name__))

    def map(self, fn, items, progress=None, on_error=None):
        self.log.append(("map", isinstance(items, list)))
        return super().map(fn, items, progress, on_error)


def test_fit_warms_its_workers_and_hands_them_the_chunks_as_they_are_read(tmp_path, monkeypatch):
    log = []
    monkeypatch.setattr(ex, "make_executor", lambda workers=None, **kw: _Recording(log))
    data = _procedure(tmp_path / "p.parquet")
    assert main(["fit", "--data", str(data), "--model", "hoffmann_coulomb", "--out", str(tmp_path / "out"),
                 "--jobs", "2", "-q"]) == 0
    # the workers warmed before any task; the tasks a generator over the file, not a list read first
    assert log[:2] == [("warm", "warm_worker"), ("map", False)]
    rows = list(csv.DictReader(open(tmp_path / "out" / "parameters.csv")))
    assert [r["application"] for r in rows] == ["1", "2", "3"]
    assert [r["status"] for r in rows] == ["ok"] * 3


class _Spreading(Executor):
    """Stands for worker processes: takes the tasks one by one, noting how far the
    applications had been read when each was produced."""

    spreads = True

    def __init__(self, pulled):
        self.pulled, self.tasks = pulled, []

    def map_soon(self, fn, items, on_error=None):
        for task in items:
            self.tasks.append(([a for a in task[1]], len(self.pulled)))
        return ex.Mapped(lambda progress: [])


def test_the_study_hands_each_chunk_to_the_workers_as_the_applications_are_read(tmp_path):
    from types import SimpleNamespace

    from modelgen.data import open_procedure
    from modelgen.runtime.progress import Stages
    from modelgen.uq.study import StudyOptions, _load_data

    procedure = open_procedure(_procedure(tmp_path / "p.parquet", n_apps=40))
    pulled, plain = [], procedure.applications

    def applications():
        for app in plain():
            pulled.append(app.id)
            yield app

    procedure.applications = applications
    options = StudyOptions(models=("a", "b"))
    laws = {"a": SimpleNamespace(shared=()), "b": SimpleNamespace(shared=())}
    pool = _Spreading(pulled)
    _, _, apps, pending = _load_data(procedure, None, options, Stages(quiet=True), (laws, pool))
    size = options.chunk_size
    assert [a.id for a in apps] == list(range(1, 41)) and pending.result() == []
    assert [[a.id for a in t[0]] for t in pool.tasks] == chunks(list(range(1, 41)), size)
    # each task made when its own chunk had been read, not after the whole file
    assert [t[1] for t in pool.tasks] == [min(size * (i + 1), 40) for i in range(len(pool.tasks))]
    # without the pair (the fits in this process, or a law of shared parameters): after the data
    procedure.applications = plain
    assert _load_data(procedure, None, options, Stages(quiet=True))[3] is None


def test_the_results_of_a_map_are_taken_once_and_the_items_let_go():
    import gc
    import weakref

    class Item:
        pass

    item = Item()
    ref = weakref.ref(item)
    pending = Executor().map_soon(lambda x: 1, [item])
    del item
    assert pending.result() == [1]
    gc.collect()
    assert ref() is None


def test_run_starts_its_local_workers_before_loading_the_models_and_closes_them_on_an_error(
        tmp_path, monkeypatch):
    from modelgen.errors import UserError
    from modelgen.uq import plan as plan_module

    log = []

    class Closing(_Recording):
        def close(self):
            log.append(("close",))

    def plan_study(options, workspace):
        log.append(("plan",))
        raise UserError("stopped after the plan")

    monkeypatch.setattr(ex, "make_executor", lambda workers=None, **kw: Closing(log))
    monkeypatch.setattr(plan_module, "plan_study", plan_study)
    assert main(["run", "--out", str(tmp_path / "out"), "--workers", "2", "-q"]) == 2
    assert log == [("warm", "warm_worker"), ("plan",), ("close",)]
    assert not (tmp_path / "out").exists()
