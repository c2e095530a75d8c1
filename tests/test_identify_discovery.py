"""Discovery (the paper's DDM, eq. 21): full-library sparse regression recovers the
Ostermeyer structure on stop brakings; `modelgen fit --discover` reports it per application."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from lawdata import law_procedure, write_procedure
from modelgen import registry
from modelgen.cli import main
from modelgen.identify.discovery import discover, features_of

TRIBOMETER = {"alpha": 1e-4, "beta": 3000.0, "gamma": 10.7, "delta": 0.08, "epsilon": 0.04, "T0": 110.0}


@pytest.fixture(scope="module")
def stops():
    apps, _ = law_procedure("hoffmann_ostermeyer", "stop", n_apps=10, seed=2, duration=40.0, speeds=(5.0, 15.0),
                            nominal=TRIBOMETER, start_scale=0.2)
    return apps


def test_library_is_built_from_the_law(stops):
    law = registry.model("hoffmann_ostermeyer").law
    names, exprs = features_of(law)
    assert names == ["r"] and str(exprs[0]) == "F_n*v_r"
    found = discover(stops[0], law)
    assert found.n_candidates == 20
    assert found.expected == {"mu": sorted(["mu", "T_p", "mu*r"]), "T_p": sorted(["1", "T_p", "r"])}


def test_stop_brakings_reveal_the_ostermeyer_structure(stops):
    law = registry.model("hoffmann_ostermeyer").law
    found = [discover(a, law) for a in stops]
    share = np.mean([d.matches_law for d in found])
    assert share >= 0.7, [d.terms for d in found]            # measured 0.8-0.9 on these procedures
    good = next(d for d in found if d.matches_law)
    c = good.coefficients["T_p"]
    assert c["T_p"] < 0 and c["r"] > 0 and c["1"] > 0       # -delta, delta*epsilon, delta*T0


def test_fit_discover_writes_terms_per_application(stops, tmp_path):
    data = tmp_path / "stops.parquet"
    write_procedure(stops[:3], data)
    assert main(["fit", "--data", str(data), "--model", "hoffmann_ostermeyer", "--out", str(tmp_path),
                 "--discover"]) == 0
    with open(tmp_path / "discovery.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["application"]) for r in rows] == [1, 2, 3]
    assert {"terms_mu", "terms_T_p", "expected_mu", "matches_law", "n_candidates"} <= set(rows[0])
    assert all(r["n_candidates"] == "20" for r in rows)
