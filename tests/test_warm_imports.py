"""The warm path's entry points import neither sympy nor casadi, and the command line ends
without the interpreter's teardown (structural tests, not timed).

sympy costs 0.25-0.5 s to import and casadi 0.03 s, in every process that imports them.
Parsing ``modelgen run``'s options, importing the study and identification drivers and
loading and calling a shipped model's generated evaluators (NumPy and C) need neither:
the code printers (sympy) are imported only when code is generated, casadi only when an
output-error fit compiles a law. Each check runs in a fresh interpreter, so what another
test imported does not count.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

_HEAVY = ("sympy", "casadi")


def _imported_after(code: str, tmp_path) -> dict:
    """``{module: imported?}`` for :data:`_HEAVY` after running ``code`` in a fresh interpreter."""
    probe = code + f"\nimport json, sys\nprint(json.dumps({{m: m in sys.modules for m in {_HEAVY!r}}}))\n"
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, cwd=tmp_path,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_parsing_run_options_imports_no_symbolic_code(tmp_path):
    code = ("from modelgen.commands.run import command\n"
            "ctx = command.make_context('run', ['--out', 'study', '--backend', 'auto', '--fit-strategy', 'auto'])\n"
            "assert ctx.params['backend'] == 'auto' and ctx.params['fit_strategy'] == 'auto'\n")
    assert _imported_after(code, tmp_path) == {"sympy": False, "casadi": False}


def test_study_and_identification_drivers_import_no_symbolic_code(tmp_path):
    code = ("import modelgen.uq.study, modelgen.uq.tasks, modelgen.identify.fit, modelgen.report.write\n"
            "import modelgen.codegen.evaluators, modelgen.codegen.backend\n"
            "from modelgen.codegen.backend import evaluator_backends\n"
            "assert evaluator_backends() == ['numpy', 'c']\n")
    assert _imported_after(code, tmp_path) == {"sympy": False, "casadi": False}


@pytest.mark.parametrize("backend", ["numpy", "c"])
def test_generated_evaluators_load_and_run_without_sympy(tmp_path, backend):
    """A shipped model's generated code (current in generated/) is loaded and evaluated; the
    numbers are checked against the reference evaluator in the test process."""
    import shutil

    from modelgen.codegen.build import compiler
    from modelgen.model import load_model

    if backend == "c" and shutil.which(compiler()[0]) is None:
        pytest.skip("no C compiler on this machine")
    model = load_model("hoffmann_coulomb")
    expected = float(model.evaluator("reference").max_real(dict(model.parameters))[0])
    code = ("from modelgen.model import load_model\n"
            "m = load_model('hoffmann_coulomb')\n"
            f"value = float(m.evaluator({backend!r}).max_real(dict(m.parameters))[0])\n"
            f"assert abs(value - {expected!r}) <= 1e-9 * max(1.0, abs({expected!r})), value\n")
    assert _imported_after(code, tmp_path) == {"sympy": False, "casadi": False}


def test_generating_code_still_reaches_the_printers():
    """The lazy printer factories build the sympy printers when code is generated."""
    from modelgen.codegen.backend import get

    assert type(get("c").printer()).__name__ == "CPrinter"
    assert type(get("numpy").printer()).__name__ == "NumpyPrinter"


def test_exit_now_keeps_what_an_exit_does_first(tmp_path):
    """:func:`modelgen.cli.exit_now`: the status, buffered output, atexit functions and the
    join of a running non-daemon thread are kept (only the interpreter's teardown goes)."""
    code = (
        "import atexit, sys, threading, time\n"
        "from pathlib import Path\n"
        "from modelgen.cli import exit_now\n"
        f"out = Path({str(tmp_path)!r})\n"
        "atexit.register(lambda: (out / 'atexit').write_text('ran'))\n"
        "def late():\n"
        "    time.sleep(0.3)\n"
        "    (out / 'thread').write_text('joined')\n"
        "threading.Thread(target=late).start()\n"
        "sys.stdout.write('buffered, no newline')\n"
        "exit_now(3)\n"
        "print('not reached')\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 3, done.stderr
    assert done.stdout == "buffered, no newline"
    assert (tmp_path / "atexit").read_text() == "ran"
    assert (tmp_path / "thread").read_text() == "joined"


def test_python_m_modelgen_keeps_its_exit_status(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "modelgen", "--version"], capture_output=True, text=True, cwd=tmp_path)
    assert ok.returncode == 0 and ok.stdout.startswith("modelgen, version")
    bad = subprocess.run([sys.executable, "-m", "modelgen", "run", "--seed", "-1"], capture_output=True, text=True,
                         cwd=tmp_path)
    assert bad.returncode == 2 and "--seed" in bad.stderr and "Traceback" not in bad.stderr


def test_a_profiled_command_line_writes_its_profile(tmp_path):
    """``python -m cProfile -o FILE -m modelgen ...`` writes FILE after the command returns:
    under a profiler (or a tracer) the command line ends by the usual exit, not by
    :func:`modelgen.cli.exit_now`, whose skipped teardown would lose it."""
    import subprocess
    import sys

    out = tmp_path / "run.prof"
    done = subprocess.run([sys.executable, "-m", "cProfile", "-o", str(out), "-m", "modelgen", "--help"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert out.is_file() and out.stat().st_size > 0


#: the worker's task of :func:`test_a_warm_data_and_identification_imports_no_sympy_anywhere`
_WORKER_MODULE = '''
import sys


def fit_and_report(task):
    from modelgen.uq.tasks import fit_chunk

    records = fit_chunk(task)
    return [(r.model, r.application, r.status, r.params) for r in records], "sympy" in sys.modules, \
        sorted(m for m in sys.modules if m == "scipy" or m.startswith("scipy."))
'''

_WARM_UP = '''
from modelgen.data import open_procedure
from modelgen.data.synth import synthesize
from modelgen.model import load_model
from modelgen.uq.fuzzy import DEFAULT_ALPHAS
from modelgen.uq.tasks import _prepare, fit_chunk

synthesize({path!r}, n_applications=4, seed=3)
laws = {{name: _prepare(load_model(name)) for name in ("hoffmann_coulomb", "hoffmann_ostermeyer")}}
fit_chunk((laws, list(open_procedure({path!r}).applications()), DEFAULT_ALPHAS, None))
'''

_PROBE = '''
import json, multiprocessing, sys
from concurrent.futures import ProcessPoolExecutor

from modelgen.data import open_procedure
from modelgen.model import load_model
from modelgen.uq import operating
from modelgen.uq.fuzzy import DEFAULT_ALPHAS
from modelgen.uq.tasks import _prepare, fit_chunk

procedure = open_procedure({path!r})
apps = list(procedure.applications())
models = {{name: load_model(name) for name in ("hoffmann_coulomb", "hoffmann_ostermeyer")}}
ostermeyer = models["hoffmann_ostermeyer"]
sim = operating.similarity(apps, ostermeyer, ostermeyer.evaluator("numpy"), "median")
laws = {{name: _prepare(m) for name, m in models.items()}}
task = (laws, apps, DEFAULT_ALPHAS, None)
here = [(r.model, r.application, r.status, r.params) for r in fit_chunk(task)]
with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
    there, worker_sympy, worker_scipy = pool.submit(__import__("warm_probe").fit_and_report, task).result()
print(json.dumps({{"main": "sympy" in sys.modules, "worker": worker_sympy, "worker_scipy": worker_scipy,
                  "same": here == there,
                  "statuses": sorted({{r[2] for r in here}}), "n": len(here), "s": float(sim.s[0])}}))
'''


@pytest.mark.slow
def test_a_warm_data_and_identification_imports_no_sympy_anywhere(tmp_path):
    """The data and identification stages of a warm study (a small synthetic procedure, the
    default models, their similarity map and fits, in the process and in a spawned worker)
    import no sympy, and the worker's fits import no scipy: the laws' facts
    (:class:`modelgen.lawsim.facts.LawFacts`) cached when the models were derived serve
    them. The first process warms the session's cache (deriving the models and generating the
    laws' units where no test did so before it, which imports sympy); the second must import
    none, and its worker's fits are the process's own. (A cache of its own made the first
    process derive both shipped models again: 2.5 s of CPU against 1.1 s on the session's.)"""
    (tmp_path / "warm_probe.py").write_text(_WORKER_MODULE)
    path = str(tmp_path / "small.parquet")
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    for code in (_WARM_UP, _PROBE):
        done = subprocess.run([sys.executable, "-c", code.format(path=path)], capture_output=True, text=True,
                              env=env, cwd=tmp_path, timeout=600)
        assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["main"] is False and out["worker"] is False
    # nor scipy in the worker: its array-API layer alone costs a process 0.2-0.3 s to import
    assert out["worker_scipy"] == []
    assert out["same"] and out["n"] == 8 and "ok" in out["statuses"]
    assert out["s"] > 0


@pytest.mark.slow
def test_a_warm_default_study_imports_no_sympy_in_its_process(tmp_path):
    """The whole default study, run twice on one cache: the second (warm) run's process never
    imports sympy — through every stage, the stability step's checks of the fitted laws
    included (the operating-point coefficient check read the symbolic law, 0.6 s)."""
    env = dict(os.environ, MPLBACKEND="Agg", MODELGEN_CACHE_DIR=str(tmp_path / "cache"))
    first = subprocess.run([sys.executable, "-m", "modelgen", "-q", "run", "--workers", "1", "--out",
                            str(tmp_path / "cold")], capture_output=True, text=True, env=env, timeout=900)
    assert first.returncode == 0, first.stderr[-2000:]
    probe = ("import atexit, runpy, sys\n"      # the command line ends through exit_now: atexit runs
             "atexit.register(lambda: print('SYMPY' if 'sympy' in sys.modules else 'CLEAN'))\n"
             f"sys.argv = ['modelgen', '-q', 'run', '--workers', '1', '--out', {str(tmp_path / 'warm')!r}]\n"
             "runpy.run_module('modelgen', run_name='__main__')\n")
    warm = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=900)
    assert warm.returncode == 0, warm.stderr[-2000:]
    assert warm.stdout.strip().splitlines()[-1] == "CLEAN"
