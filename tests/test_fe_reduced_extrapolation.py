"""A reduced FE model evaluated beyond the parameter sets of its snapshots says so (it
extrapolates there); its numbers are checked against scipy's QZ of the full matrices."""

import warnings

import pytest

from fe_reference import qz

import modelgen
from modelgen.fe.example import write_example
from modelgen.fe.reduce import ExtrapolationWarning, compare


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    return modelgen.load_model(write_example(tmp_path_factory.mktemp("fe_example"))["coulomb"])


def test_the_reduced_model_says_where_it_extrapolates(example):
    red = example.reduced({"Omega": [30.0, 90.0], "mu": [0.3, 0.6]})
    sets = {"Omega": [60.0, 60.0, 120.0, 30.0], "mu": [0.45, 0.9, 0.45, 0.3]}
    why = red.outside(sets)
    assert why[0] == "" and why[3] == ""
    assert "'KR'" in why[1] and "0.9" in why[1] and "0.3 .. 0.6" in why[1]
    assert "'DG'" in why[2] and "120" in why[2] and "30 .. 90" in why[2]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        red.eigenvalues({"Omega": 60.0, "mu": [0.35, 0.5]})
        assert not caught
        lam = red.eigenvalues(sets)
    assert len(caught) == 1 and caught[0].category is ExtrapolationWarning
    assert "2 of 4 parameter sets" in str(caught[0].message)
    # the numbers, inside and outside, against QZ of the full matrices
    for i, matrices in enumerate(zip(*example.evaluator().matrices(sets))):
        exact = qz(*matrices)
        exact = exact[(exact.imag >= 0) & (exact.imag <= example.region[3]) & (exact.real > example.region[0])]
        assert abs(lam[i].real.max() - exact.real.max()) < 1e-3
    with pytest.warns(ExtrapolationWarning, match="1 of 2"):
        rows = compare(red, example.evaluator(), {"Omega": [60.0, 60.0], "mu": [0.45, 1.5]})
    assert rows[0]["outside"] == "" and "1.5" in rows[1]["outside"]
