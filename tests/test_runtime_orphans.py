"""Worker processes end with their parent, also when it is killed outright (SIGKILL)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

PARENT = textwrap.dedent("""
    import os, sys, time
    {setup}
    print(" ".join(str(p) for p in pids), flush=True)
    time.sleep(600)
""")

EXECUTOR = """
from modelgen.runtime.executor import ProcessExecutor
from tests.pid_task import pid_of
executor = ProcessExecutor(2)
pids = sorted(set(executor.map(pid_of, [0, 1, 2, 3])))
"""

FIGURES = """
from modelgen.report.pool import FigurePool, _Drawing
from tests.pid_task import pid_png
pool = FigurePool(workers=2)
pids = sorted({int(b.decode()) for b in pool.submit([_Drawing(pid_png, i) for i in range(6)]).result()})
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:      # a zombie waiting for init to reap it is gone
        return f.read().split(")")[-1].split()[0] != "Z"


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
@pytest.mark.parametrize("setup", [EXECUTOR, FIGURES], ids=["executor", "figure-pool"])
def test_idle_workers_end_when_their_parent_is_killed(setup, tmp_path):
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    parent = subprocess.Popen([sys.executable, "-c", PARENT.format(setup=setup)], stdout=subprocess.PIPE, text=True,
                              cwd=root, env={**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": root})
    try:
        pids = [int(p) for p in parent.stdout.readline().split()]
        assert pids and parent.pid not in pids and all(_alive(p) for p in pids)
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=30)
        deadline = time.monotonic() + 30
        while any(_alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(p) for p in pids), "workers outlived their killed parent"
    finally:
        if parent.poll() is None:
            parent.kill()


INTERRUPTED = textwrap.dedent("""
    import os, signal, sys, time
    {setup}
    for pid in pids:
        os.kill(pid, signal.SIGINT)      # what a Ctrl-C at the terminal does to every process of the group
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            if all(os.waitpid(pid, os.WNOHANG)[0] == 0 for pid in pids):
                time.sleep(0.1)
                continue
        except ChildProcessError:
            pass
        break
    time.sleep(0.5)
    print("done", flush=True)
    os._exit(0)
""")


@pytest.mark.skipif(not hasattr(signal, "SIGINT") or os.name == "nt", reason="POSIX signals")
@pytest.mark.parametrize("setup", [EXECUTOR, FIGURES], ids=["executor", "figure-pool"])
def test_an_interrupted_worker_ends_without_a_traceback(setup):
    """Ctrl-C reaches the workers too: each printed the traceback of its KeyboardInterrupt
    (``Process SpawnProcess-1: Traceback ... KeyboardInterrupt``) under the parent's one line.
    Now a worker ends at once and prints nothing."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    run = subprocess.run([sys.executable, "-c", INTERRUPTED.format(setup=setup)], capture_output=True, text=True,
                         cwd=root, env={**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": root}, timeout=120)
    assert run.stdout.strip() == "done"
    assert "Traceback" not in run.stderr and "KeyboardInterrupt" not in run.stderr, run.stderr
