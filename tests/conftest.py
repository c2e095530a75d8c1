"""Test-suite settings.

* Every test session uses its own empty cache folder (``MODELGEN_CACHE_DIR``), so no test
  reads what an earlier run or the user's own cache left behind, and the suite never
  writes into the user's cache. Subprocesses started by tests inherit it. With
  pytest-xdist the workers of one session share it (cache entries are written
  atomically), so each model is derived and compiled once per session, not per worker.
* Property-based tests are derandomised on CI (reproducible runs).
* Every per-application fit the suite makes in this process is recorded
  (:data:`FITS`), so ``test_zz_fit_invariants.py`` can check them all (no ``ok`` fit with
  a NaN parameter). The same check runs again when the process's session ends, since
  with pytest-xdist that test sees only the fits of the worker it runs in.
* Bytecode caches are written (Python's default) even where the environment sets
  ``PYTHONDONTWRITEBYTECODE``, in this process and in the commands the tests start: without them every
  ``python -m modelgen`` process a test starts compiles the package from source, and every
  pytest-xdist worker of every session rewrites the asserts of every test module again
  (5-6 s of CPU per worker at collection, against 1-2 s reading the cached ones).
* On a fresh clone (no bytecode caches yet) the pytest-xdist workers share that work
  (:func:`pytest_configure`): each rewrites its half of the test modules and compiles its
  half of the package and the test helpers, before collecting, instead of both doing all of
  it at the same moment. Measured: one process collecting the suite, 11.4 s of CPU with no
  caches against 5.5 s with them.
* Under pytest-xdist each worker process (and every command it starts) lets BLAS and OpenMP
  use its share of the CPUs, ``cpu_count // workers`` threads (at least 1), not every CPU:
  two workers on two cores each ran OpenBLAS and the C kernels' OpenMP with two threads,
  four busy threads on two cores (the FE tests: 23-25 s of CPU against 15-18 s with one
  thread each, measured on test_fe_cover.py and test_fe_example.py). A setting given in the
  environment is kept; ``-n 0`` keeps the libraries' defaults.
"""

import math
import os
import sys
from pathlib import Path

import pytest
from hypothesis import settings

os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False


def _share_of_the_cpus() -> None:
    """BLAS and OpenMP threads of an xdist worker: its share of the CPUs (module docstring).
    Set before NumPy loads OpenBLAS and before a C kernel loads libgomp (both read these
    variables once, when they load); a library loaded already is limited at run time."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0") or 0)
    if workers < 2:
        return
    share = str(max(1, (os.cpu_count() or 1) // workers))
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, share)
    if "numpy" in sys.modules:
        from threadpoolctl import threadpool_limits

        threadpool_limits(int(os.environ["OPENBLAS_NUM_THREADS"]))


_share_of_the_cpus()

def _share(files: list[Path], index: int, count: int) -> list[Path]:
    """Worker ``index``'s part of ``files``: dealt out largest first, so the parts are of one size."""
    return sorted(files, key=lambda f: (-f.stat().st_size, f.name))[index::count]


def _rewrite_test_modules(config, files: list[Path]) -> None:
    """Write pytest's assertion-rewritten bytecode of the test modules ``files`` that have
    none (what collection would write; it then reads these). A pytest without these
    internals, or a file that does not rewrite, is left to collection."""
    try:
        from _pytest.assertion import assertstate_key
        from _pytest.assertion import rewrite
    except ImportError:
        return
    state = config.stash.get(assertstate_key, None)
    for source in files:
        pyc = rewrite.get_cache_dir(source) / (source.name[:-3] + rewrite.PYC_TAIL)
        try:
            if rewrite._read_pyc(source, pyc) is not None or not rewrite.try_makedirs(pyc.parent):
                continue
            source_hash, code = rewrite._rewrite_test(source, config)
            rewrite._write_pyc(state, code, source_hash, pyc)
        except Exception:  # noqa: BLE001 - collection rewrites it (and reports its errors)
            continue


def pytest_configure(config):
    """Under pytest-xdist, this worker's share of the bytecode caches (module docstring)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    count = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0") or 0)
    if not worker.startswith("gw") or count < 2 or sys.dont_write_bytecode:
        return
    import compileall

    index = int(worker[2:]) % count
    tests = Path(__file__).resolve().parent
    _rewrite_test_modules(config, _share(list(tests.glob("test_*.py")), index, count))
    package = Path(modelgen_path()).parent
    others = [f for f in tests.glob("*.py") if not f.name.startswith("test_")] + list(package.rglob("*.py"))
    for source in _share(others, index, count):
        compileall.compile_file(str(source), quiet=2)


def modelgen_path() -> str:
    """The package's ``__init__.py`` (found without importing it: nothing of it is loaded yet)."""
    import importlib.util

    return importlib.util.find_spec("modelgen").origin


settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


#: (law, status, params, fixed parameters) of every fit result made by the suite in-process
FITS: list = []


@pytest.fixture(scope="session", autouse=True)
def _record_fits():
    from modelgen.identify import base

    original = base.Estimator.result

    def result(self):
        fit = original(self)
        FITS.append((fit.law, fit.status, dict(fit.params), tuple(self.law.fixed)))
        return fit

    base.Estimator.result = result
    yield
    base.Estimator.result = original
    bad = [(law, params) for law, status, params, _ in FITS
           if status == "ok" and not all(math.isfinite(v) for v in params.values())]
    assert not bad, f"ok fits with a non-finite parameter: {bad[:5]}"


@pytest.fixture(scope="session", autouse=True)
def _session_cache(tmp_path_factory):
    previous = os.environ.get("MODELGEN_CACHE_DIR")
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # the workers' base folders share one parent, made new for each session
        folder = tmp_path_factory.getbasetemp().parent / "modelgen-cache"
        folder.mkdir(exist_ok=True)
    else:
        folder = tmp_path_factory.mktemp("modelgen-cache")
    os.environ["MODELGEN_CACHE_DIR"] = str(folder)
    yield
    if previous is None:
        os.environ.pop("MODELGEN_CACHE_DIR", None)
    else:
        os.environ["MODELGEN_CACHE_DIR"] = previous


class WorkStarted(AssertionError):
    """A command began its work before it had checked its arguments and output folder."""


def _no_work(*args, **kwargs):
    raise WorkStarted("work started before the arguments and the output folder were checked")


@pytest.fixture
def guarded(monkeypatch):
    """Every command's work (study, fits, docs, code generation) raises :class:`WorkStarted`:
    a refusal must come before any of it."""
    import modelgen.codegen
    import modelgen.identify.fit
    import modelgen.modeldocs
    import modelgen.uq.study

    monkeypatch.setattr(modelgen.uq.study, "run_study", _no_work)
    monkeypatch.setattr(modelgen.identify.fit, "fit_procedure", _no_work)
    monkeypatch.setattr(modelgen.modeldocs, "write_docs", _no_work)
    monkeypatch.setattr(modelgen.codegen, "generate_model", _no_work)
