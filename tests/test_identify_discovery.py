"""Discovery (the paper's DDM, eq. 21): full-library sparse regression recovers the
Ostermeyer structure on stop brakings, per application on clean data and pooled over the
applications where a modulation the law does not contain defeats single applications;
`modelgen fit --discover` reports it per application and per term."""

from __future__ import annotations

import csv
import dataclasses

import numpy as np
import pytest

from lawdata import law_procedure, write_procedure
from modelgen import load_model
from modelgen.cli import main
from modelgen.errors import UserError
from modelgen.identify.discovery import DiscoveryOptions, discover, discover_procedure, features_of, structure_rows

TRIBOMETER = {"alpha": 1e-4, "beta": 3000.0, "gamma": 10.7, "delta": 0.08, "epsilon": 0.04, "T0": 110.0}


@pytest.fixture(scope="module")
def stops():
    apps, _ = law_procedure("hoffmann_ostermeyer", "stop", n_apps=10, seed=2, duration=40.0, speeds=(5.0, 15.0),
                            nominal=TRIBOMETER, start_scale=0.2)
    return apps


def test_library_is_built_from_the_law(stops):
    law = load_model("hoffmann_ostermeyer").law
    names, exprs = features_of(law)
    assert names == ["r"] and str(exprs[0]) == "F_n*v_r"
    found = discover(stops[0], law)
    assert found.n_candidates == 20
    assert found.expected == {"mu": sorted(["mu", "T_p", "mu*r"]), "T_p": sorted(["1", "T_p", "r"])}


@pytest.mark.slow
def test_stop_brakings_reveal_the_ostermeyer_structure(stops):
    law = load_model("hoffmann_ostermeyer").law
    found = [discover(a, law) for a in stops]
    share = np.mean([d.matches_law for d in found])
    assert share >= 0.7, [d.terms for d in found]            # measured 0.8-0.9 on these procedures
    good = next(d for d in found if d.matches_law)
    c = good.coefficients["T_p"]
    assert c["T_p"] < 0 and c["r"] > 0 and c["1"] > 0       # -delta, delta*epsilon, delta*T0


@pytest.fixture(scope="module")
def modulated(stops):
    """The stop brakings with the coefficient modulated by a slow cycle of 0.5 % (periods
    15-40 s, random phase per application) that the law does not contain."""
    rng = np.random.default_rng(0)
    out = []
    for a in stops:
        t = a.time - a.time[0]
        cycle = 0.005 * rng.uniform(0.5, 1.5) * np.sin(2 * np.pi * t / rng.uniform(15, 40) + rng.uniform(0, 2 * np.pi))
        out.append(dataclasses.replace(a, mu=a.mu * (1.0 + cycle)))
    return out


@pytest.mark.slow
def test_pooling_recovers_the_law_where_single_applications_cannot(modulated):
    law = load_model("hoffmann_ostermeyer").law
    found = discover_procedure(modulated, law)
    assert np.mean([d.own_matches_law for d in found]) <= 0.5      # measured 0.2: the cycle defeats one record
    assert found.matches_law and all(d.matches_law and d.in_pool for d in found)
    assert found.found("mu") == ["mu", "T_p", "mu*r"] and found.found("T_p") == ["1", "T_p", "r"]
    rows = {(r["state"], r["term"]): r for r in structure_rows(found)}
    # the law's coefficients agree across applications (measured |mean|/sd 7.7-9.5); in bootstrap
    # resamples of only ten applications higher-degree look-alikes (mu^2, mu*T_p) compete,
    # but the swap of mu*r for r that defeats single records is gone
    law_terms = [rows[("mu", t)] for t in ("mu", "T_p", "mu*r")]
    assert all(r["consistency"] >= 5 and r["inclusion"] >= 0.3 for r in law_terms)
    assert rows[("mu", "r")]["inclusion"] <= 0.2 and rows[("mu", "1")]["inclusion"] <= 0.2
    assert all(rows[("T_p", t)]["inclusion"] == 1.0 for t in ("1", "T_p", "r"))
    d = found.applications[0]
    assert d.source == {"mu": "pooled", "T_p": "pooled"}
    assert d.coefficients["mu"]["mu*r"] < 0 < d.coefficients["mu"]["T_p"] and min(d.z["mu"].values()) > 2


def test_discovery_options_are_checked():
    with pytest.raises(UserError, match="pool must be one of"):
        DiscoveryOptions(pool="blocks")
    with pytest.raises(UserError, match="unknown discovery option 'poool'"):
        DiscoveryOptions.coerce({"poool": "all"})
    with pytest.raises(UserError, match="consistency must be a finite number"):
        DiscoveryOptions(consistency=float("nan"))


@pytest.mark.slow
def test_fit_discover_writes_terms_per_application(stops, tmp_path):
    held, _ = law_procedure("hoffmann_ostermeyer", "steps", n_apps=1, seed=5, duration=40.0, speeds=(6.0,),
                            nominal=TRIBOMETER)
    apps = stops[:6] + [dataclasses.replace(held[0], id=7, time=held[0].time + 1000.0)]
    data = tmp_path / "stops.parquet"
    write_procedure(apps, data)
    assert main(["fit", "--data", str(data), "--model", "hoffmann_ostermeyer", "--out", str(tmp_path / "out"),
                 "--discover"]) == 0
    with open(tmp_path / "out" / "discovery.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["application"]) for r in rows] == list(range(1, 8))
    assert {"terms_mu", "terms_T_p", "own_terms_mu", "expected_mu", "matches_law", "n_candidates", "source_mu",
            "coef_mu[mu*r]", "z_T_p[r]"} <= set(rows[0])
    assert all(r["n_candidates"] == "20" and r["terms_mu"] == "mu + T_p + mu*r" for r in rows)
    assert [r["in_pool"] for r in rows] == ["True"] * 6 + ["False"]       # the held speed is not pooled
    assert rows[-1]["excited"] == "False" and float(rows[-1]["variation"]) < 0.2 < float(rows[0]["variation"])
    with open(tmp_path / "out" / "discovery_terms.csv") as fh:
        terms = list(csv.DictReader(fh))
    assert len(terms) == 40
    assert {r["term"] for r in terms if r["in_structure"] == "True"} == {"mu", "T_p", "mu*r", "1", "r"}
    assert main(["fit", "--out", str(tmp_path), "--discover", "--discover-pool", "blocks"]) == 2
    alone = discover_procedure(stops[:3], load_model("hoffmann_ostermeyer").law, settings={"pool": "none"})
    assert alone.structure == {} and all(d.source == {"mu": "application", "T_p": "application"} for d in alone)


@pytest.mark.slow
def test_a_stribeck_truth_is_outside_the_rate_library_and_found_as_a_law_of_the_speed(tmp_path):
    """Stop brakings whose coefficient is a Stribeck curve of the speed: no polynomial rate
    of (mu, T_p, r) has coefficients that agree across them, and discovery says so instead
    of returning the Ostermeyer (or any) structure for mu'; the coefficient library then
    finds the Stribeck form (tests/test_discovery_coefficient.py for the other truths)."""
    from pathlib import Path

    import modelgen
    from modelgen.data import open_procedure, synthesize

    law = str(Path(modelgen.__file__).parent / "models" / "stribeck.toml")
    path = tmp_path / "stribeck.parquet"
    synthesize(path, n_applications=16, seed=1, law=law, scatter=0.1, schedule="stops", duration=12.0)
    found = discover_procedure(open_procedure(path), load_model("hoffmann_ostermeyer").law)
    assert found.structure["mu"].n_applications == 16
    assert found.found("mu") is None and found.matches_law is None
    assert "outside the library" in found.notes["mu"]
    assert not any(d.matches_law for d in found.applications)
    assert found.discovered() == ("coefficient", ["1", "exp(-(v_r/v_c))"])
    assert found.law_matches is False                         # not the model's (Ostermeyer) law
    assert abs(found.coefficient.parameter[1] / 0.5 - 1) < 0.25


def test_discovery_holds_blas_at_one_thread_with_the_same_results(stops, monkeypatch):
    """The scans run with BLAS at one thread (n x 20 Gram matrices: a threaded BLAS costs many
    times the work on a busy machine), and give what they gave with the library's threads."""
    from threadpoolctl import threadpool_info, threadpool_limits

    import modelgen.identify.discovery as discovery
    from modelgen.identify import sparse

    law = load_model("hoffmann_ostermeyer").law
    settings = {"n_bootstrap": 5, "min_pool": 3, "pool": "all"}
    seen, factor = [], sparse._cholesky

    def recording(*args, **kwargs):
        seen.append(max(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"))
        return factor(*args, **kwargs)

    monkeypatch.setattr(sparse, "_cholesky", recording)
    with threadpool_limits(2, user_api="blas"):
        found = discover_procedure(stops[:4], law, settings=settings)
        assert seen and set(seen) == {1}
        monkeypatch.setattr(discovery, "blas_threads", lambda limit: threadpool_limits(None))
        seen.clear()
        before = discover_procedure(stops[:4], law, settings=settings)
        assert set(seen) == {2}
    assert [dataclasses.asdict(d) for d in found] == [dataclasses.asdict(d) for d in before]
    assert found.structure.keys() == before.structure.keys()
    for state in found.structure:
        a, b = found.structure[state], before.structure[state]
        assert a.support == b.support and np.array_equal(a.inclusion, b.inclusion) and np.array_equal(a.mean, b.mean)


def test_the_rates_scanned_together_give_the_scans_one_by_one(stops, monkeypatch):
    """Both rates share the library: scan_application scans them together (one set of Gram
    blocks and factors); the results and the scans are those of one scan per rate."""
    import modelgen.identify.discovery as discovery

    setup = discovery.prepare_discovery(load_model("hoffmann_ostermeyer").law)
    joint, made = discovery._joint_scans, []
    monkeypatch.setattr(discovery, "_joint_scans", lambda *args: made.append(joint(*args)) or made[-1])
    together, scans = discovery.scan_application(stops[1], setup)
    assert list(made[0]) == ["mu", "T_p"]                         # the joint path was taken
    monkeypatch.setattr(discovery, "_joint_scans", lambda *args: {})
    alone, before = discovery.scan_application(stops[1], setup)
    assert dataclasses.asdict(together) == dataclasses.asdict(alone) and list(scans) == ["mu", "T_p"]
    for state in scans:
        a, b = scans[state].scan, before[state].scan
        assert scans[state].correlation_time == before[state].correlation_time
        assert all(np.array_equal(x, y) for x, y in zip(a.holdout, b.holdout))
        assert all(np.array_equal(x, y) for x, y in zip(a.coef, b.coef))
        assert np.array_equal(a.moment, b.moment) and a.energy == b.energy and a.target_scale == b.target_scale
