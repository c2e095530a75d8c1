"""The default number of local workers of ``modelgen run`` / ``modelgen fit``: two for large
work on an idle machine, else the fits stay in this process."""

from modelgen.commands.run import _large
from modelgen.runtime.executor import AUTO_MIN_APPLICATIONS, AUTO_MIN_BYTES, auto_workers


def test_two_workers_only_where_the_other_programs_leave_a_cpu_free():
    assert auto_workers(True, cpus=2, busy=0.1) == 2
    assert auto_workers(True, cpus=2, busy=0.6) == 1      # another CPU-bound program: two lose there
    assert auto_workers(True, cpus=2, busy=1.0, load=0.0) == 1
    assert auto_workers(True, cpus=4, busy=2.0) == 2


def test_the_cpus_other_programs_keep_busy_exclude_this_process():
    import os
    import time

    from modelgen.runtime import executor

    start = executor._cpu_sample()
    if start is None:                                    # no /proc/stat: the load average decides
        assert executor.others_busy(start) is None
        return
    assert executor.others_busy(executor._cpu_sample()) is None       # a window under 0.1 s
    t = time.process_time()
    while time.process_time() - t < 0.3:                 # this process busy: not counted
        pass                                             # (its own CPU time, whatever the load)
    busy = executor.others_busy(start)
    own = executor._cpu_sample()[2] - start[2]
    assert own > 0.2                                     # the loop above, in this process's counter
    assert busy is not None and 0.0 <= busy <= os.cpu_count() + 0.1


def test_without_a_cpu_measurement_the_load_average_decides():
    assert auto_workers(True, cpus=2, load=0.2) == 2
    assert auto_workers(True, cpus=2, load=0.49) == 2
    assert auto_workers(True, cpus=2, load=0.5) == 1      # another program about: they lose there
    assert auto_workers(True, cpus=2, load=1.3) == 1
    assert auto_workers(True, cpus=2, load=3.0) == 1
    assert auto_workers(True, cpus=4, load=2.0) == 2
    assert auto_workers(False, cpus=2, load=0.0) == 1     # small work: start-up would dominate
    assert auto_workers(True, cpus=1, load=0.0) == 1
    assert auto_workers(True, cpus=16, load=4.0) == 2     # never more than two by default


def test_the_study_decides_large_before_reading_the_data(tmp_path):
    assert _large(None)                                   # the built-in procedure
    small = tmp_path / "small.csv"
    small.write_text("time,mu\n0,0.4\n")
    assert not _large(str(small))
    big = tmp_path / "big.parquet"
    with open(big, "wb") as fh:
        fh.truncate(AUTO_MIN_BYTES)
    assert _large(str(big))
    assert not _large(str(tmp_path / "missing.csv"))      # the reader reports it, not this
    assert _large(list(range(AUTO_MIN_APPLICATIONS)))     # an opened procedure: its applications
    assert not _large(list(range(AUTO_MIN_APPLICATIONS - 1)))


def test_where_worker_processes_cannot_be_made_the_default_runs_here(monkeypatch):
    from modelgen.runtime import executor

    def no_semaphores(workers):
        raise OSError(38, "Function not implemented")

    monkeypatch.setattr(executor, "auto_workers", lambda large: 2)
    monkeypatch.setattr(executor, "ProcessExecutor", no_semaphores)
    with executor.auto_executor(True) as ex:
        assert ex.kind == "in-process" and ex.map(abs, [-2]) == [2]
    monkeypatch.setattr(executor, "auto_workers", lambda large: 1)
    assert executor.auto_executor(True).kind == "in-process"
