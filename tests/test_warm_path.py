"""The warm path does no work it does not need: heavy packages a warm study does not use
are not imported, the known-structure library is read back from the cache, and the
replacements of library functions give the same numbers."""

import json
import subprocess
import sys

import numpy as np
import pytest
import scipy.stats

from modelgen.model import load_model
from modelgen.identify import library as L
from modelgen.uq.longrun import average_ranks, normal_scores
from modelgen.uq.tasks import law_of


@pytest.mark.parametrize("seed", range(6))
def test_average_ranks_are_scipys_rankdata(seed):
    rng = np.random.default_rng(seed)
    for n in (1, 2, 7, 461):
        for x in (rng.normal(size=n), rng.integers(0, 4, n).astype(float), np.round(rng.normal(size=n), 1)):
            assert np.array_equal(average_ranks(x), scipy.stats.rankdata(x))
    x = rng.normal(size=20)
    x[3] = np.nan
    assert np.isnan(average_ranks(x)).all() and np.isnan(scipy.stats.rankdata(x)).all()
    assert np.array_equal(average_ranks(np.array([2.0, -0.0, 0.0, 2.0, 5.0])), [3.5, 1.5, 1.5, 3.5, 5.0])


def test_normal_scores_of_ties_are_symmetric():
    z = normal_scores(np.array([1.0, 1.0, 2.0, 3.0, 3.0]))
    assert z[0] == z[1] and z[3] == z[4] and z[2] == 0.0
    assert z[0] == pytest.approx(-z[3], rel=1e-14) and z[0] == pytest.approx(scipy.stats.norm.ppf(0.2), rel=1e-14)


def test_the_study_modules_do_not_import_what_a_warm_study_does_not_use():
    code = ("import sys; import modelgen.uq.study as s, modelgen.report.write, modelgen.data.read; "
            "v = s._versions(); print(sorted(m for m in ('scipy.stats', 'matplotlib', 'dask', 'distributed', "
            "'pyarrow.compute') if m in sys.modules)); print(v['matplotlib'], v['dask'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "[]"
    import importlib.metadata

    assert out[1] == f"{importlib.metadata.version('matplotlib')} {importlib.metadata.version('dask')}"


def test_known_structure_is_cached_and_a_bad_entry_is_derived_again():
    law = law_of(load_model("hoffmann_ostermeyer"))
    derived = L._derive_known_structure(law)
    assert L.known_structure(law) == derived
    path = L._library_cache_path(law)
    assert path.is_file() and L._read_library(path) == derived
    assert derived.parameter_map["beta"] == "c_0_1/c_0_2"
    path.write_text(json.dumps({"name": "x"}))
    assert L._read_library(path) is None
    assert L.known_structure(law) == derived and L._read_library(path) == derived
    other = law_of(load_model("hoffmann_coulomb"))
    assert not other.states or L._library_cache_path(other) != path


def test_the_binomial_floor_is_clopper_pearson_without_importing_scipy_stats():
    code = ("import sys; from modelgen.uq.sampling import binomial_interval; "
            "print(binomial_interval(0.25, 40.0, 0.95), 'scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().endswith("False")
    from modelgen.uq.sampling import binomial_interval

    beta = scipy.stats.beta

    def same(got, want):
        assert got == pytest.approx(want, rel=1e-13, abs=0.0)

    same(binomial_interval(0.25, 40.0, 0.95), (beta.ppf(0.025, 10, 31), beta.ppf(0.975, 11, 30)))
    same(binomial_interval(1.0, 6.0, 0.95), (beta.ppf(0.025, 6, 1), 1.0))
    same(binomial_interval(0.0, 6.0, 0.95), (0.0, beta.ppf(0.975, 1, 6)))
    same(binomial_interval(0.3, 17.5, 0.9), (beta.ppf(0.05, 5.25, 13.25), beta.ppf(0.95, 6.25, 12.25)))  # non-integer
