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
"""

import math
import os
import sys

import pytest
from hypothesis import settings

os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False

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
