"""Test-suite settings.

* Every test session uses its own empty cache folder (``MODELGEN_CACHE_DIR``), so no test
  reads what an earlier run or the user's own cache left behind, and the suite never
  writes into the user's cache. Subprocesses started by tests inherit it.
* Property-based tests are derandomised on CI (reproducible runs).
"""

import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture(scope="session", autouse=True)
def _session_cache(tmp_path_factory):
    previous = os.environ.get("MODELGEN_CACHE_DIR")
    os.environ["MODELGEN_CACHE_DIR"] = str(tmp_path_factory.mktemp("modelgen-cache"))
    yield
    if previous is None:
        os.environ.pop("MODELGEN_CACHE_DIR", None)
    else:
        os.environ["MODELGEN_CACHE_DIR"] = previous
