"""End-to-end ``modelgen run`` on a reduced synthetic procedure (40 applications x 20 s)."""

import csv
import json
import re

import numpy as np
import pyarrow.parquet as pq
import pytest

from modelgen.cli import main

pytestmark = pytest.mark.slow   # every test shares one whole-study fixture

FAILED_APP = 5
BRIDGED_APP = 7


@pytest.fixture(scope="module")
def procedure(tmp_path_factory):
    from modelgen.data import synthesize

    folder = tmp_path_factory.mktemp("proc")
    path = folder / "small.parquet"
    synthesize(path, n_applications=40, seed=1, duration=20.0)
    table = pq.read_table(path).to_pydict()
    # corrupt one application: a run of NaN in the COF longer than the bridged maximum
    # (0.5 s) makes it fail validation upstream; a short dropout in another is bridged
    rows = [i for i, a in enumerate(table["application"]) if a == FAILED_APP]
    for i in rows[100:160]:
        table["mu"][i] = float("nan")
    rows = [i for i, a in enumerate(table["application"]) if a == BRIDGED_APP]
    for i in rows[300:310]:
        table["temperature"][i] = float("nan")
    import pyarrow as pa

    pq.write_table(pa.table(table), path)
    return path


def _run(procedure, out, *extra):
    code = main(["run", "--data", str(procedure), "--out", str(out), "--quiet", "--seed", "3",
                 "--mc", "45000", *extra])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    return summary, (out / "applications.csv").read_text()


@pytest.fixture(scope="module")
def baseline(procedure, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    return (out, *_run(procedure, out))


def test_bounds_and_central_finding(baseline):
    out, summary, _ = baseline
    # a user's file is not flagged as demonstration data
    assert summary["data"]["synthetic"] is False
    assert "Demonstration data" not in (out / "report.html").read_text()
    res = summary["results"]
    assert set(res) == {"hoffmann_coulomb", "hoffmann_ostermeyer"}
    for r in res.values():
        p = r["p_stable"]
        assert 0.0 <= p["min"] <= p["nominal"] <= p["max"] <= 1.0
        f = r["fuzzy"]
        assert f["alpha"] == [0.0, 0.25, 0.5, 0.75, 1.0]
        # nested cuts, the core is the nominal value, alpha = 0 contains the corner interval
        assert all(a >= b for a, b in zip(f["lower"][1:], f["lower"][:-1]))
        assert all(a <= b for a, b in zip(f["upper"][1:], f["upper"][:-1]))
        assert f["lower"][-1] == f["upper"][-1] == p["nominal"]
        assert f["lower"][0] <= p["min"] and f["upper"][0] >= p["max"]
        ci = r["bootstrap"]["nominal"]
        assert ci["lo"] <= p["nominal"] <= ci["hi"]
        assert r["n_applications"] + r["n_failed"] == 40
        assert r["monte_carlo"]["n"] == 45000
    c, o = res["hoffmann_coulomb"]["p_stable"], res["hoffmann_ostermeyer"]["p_stable"]
    assert (o["max"] - o["min"]) < 0.5 * (c["max"] - c["min"])
    assert summary["comparison"]["ratio"] > 2.0
    assert summary["scaling"]["s"] == pytest.approx(
        summary["scaling"]["r_ref_model"] / summary["scaling"]["p_ref_tribometer_w"])


def test_failed_application_is_kept_and_excluded(baseline):
    _, summary, text = baseline
    rows = list(csv.DictReader(text.splitlines()))
    assert len(rows) == 80
    bad = [r for r in rows if r["application"] == str(FAILED_APP)]
    assert len(bad) == 2
    for r in bad:
        assert r["status"] == "failed" and "NaN/inf in mu" in r["reason"] and r["max_re_nominal"] == ""
    bridged = [r for r in rows if r["application"] == str(BRIDGED_APP)]
    assert [(r["status"], r["n_bridged"]) for r in bridged] == [("ok", "10"), ("ok", "10")]
    for name, r in summary["results"].items():
        # non-identifiable applications borrow from the population (partial pooling): used, still flagged
        borrowing = [row for row in rows if row["model"] == name and row["status"] == "non-identifiable"]
        for row in borrowing:
            assert row["borrowed"] and "partial pooling" in row["reason"] and row["max_re_nominal"] != ""
        # a borrowed value outside the law's admissible region: inadmissible, not evaluated, and says so
        rejected = [row for row in rows if row["model"] == name and row["status"] == "inadmissible"
                    and "borrowed from the population" in row["reason"]]
        assert all(row["max_re_nominal"] == "" for row in rejected)
        assert r.get("pooling", {}).get("n_borrowing", 0) == len(borrowing) + len(rejected)
        failed = [row for row in rows if row["model"] == name and row["status"] not in ("ok", "non-identifiable")]
        assert r["n_failed"] == len(failed) >= 1
        ok = [row for row in rows if row["model"] == name and row["status"] in ("ok", "non-identifiable")]
        assert r["n_applications"] == len(ok)
        stable = np.mean([float(row["max_re_nominal"]) < 0 for row in ok])
        assert r["p_stable"]["nominal"] == pytest.approx(stable)
    assert summary["data"]["n_failed_upstream"] == 1


def test_report_contains_every_figure(baseline):
    out, summary, _ = baseline
    html = (out / "report.html").read_text()
    pngs = [n for n in summary["outputs"] if n.endswith(".png")]
    assert len(pngs) == 13        # with the time-scale sweep, the reference sensitivity of the Ostermeyer law and
    assert "sampling_se.png" in pngs   # the sampling figure (bootstrap s.e. against the block length)
    assert {"time_scale_hoffmann_ostermeyer.png", "reference_sensitivity_hoffmann_ostermeyer.png"} <= set(pngs)
    for name in pngs:
        assert (out / name).stat().st_size > 5000
        assert f'<figure id="{name}">' in html
    assert len(re.findall(r'src="data:image/png;base64,', html)) == len(pngs)
    assert "http://" not in html and "https://" not in html   # self-contained
    # derived equations of both models
    assert "dmu/dt" in html and "dT_p/dt" in html and html.count("MAD form, matrix K") == 2
    assert set(summary["provenance"]["timings"]) >= {"identification", "stability", "report", "total"}


def _numbers(summary):
    return {k: summary[k] for k in ("results", "comparison", "data", "scaling")}


def test_same_seed_same_numbers(procedure, baseline, tmp_path):
    _, summary, text = baseline
    again, text2 = _run(procedure, tmp_path / "again")
    assert _numbers(again) == _numbers(summary)
    assert text2 == text


def test_local_processes_match_in_process(procedure, baseline, tmp_path):
    _, summary, text = baseline
    other, text2 = _run(procedure, tmp_path / "w2", "--workers", "2")
    assert other["provenance"]["executor"] == {"kind": "processes", "workers": 2}
    assert _numbers(other) == _numbers(summary)
    assert text2 == text


def test_dask_cluster_matches_in_process(procedure, baseline, tmp_path):
    from dask.distributed import LocalCluster

    _, summary, text = baseline
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        other, text2 = _run(procedure, tmp_path / "dask", "--scheduler", cluster.scheduler_address)
    assert other["provenance"]["executor"]["kind"] == "dask"
    assert other["provenance"]["executor"]["workers"] == 2
    assert _numbers(other) == _numbers(summary)
    assert text2 == text


def test_table_max_re_matches_the_evaluator(baseline):
    import modelgen

    _, summary, text = baseline
    # used: fitted, or borrowing undetermined parameters from the population (partial pooling)
    rows = [r for r in csv.DictReader(text.splitlines()) if r["max_re_nominal"] != ""]
    coul = [r for r in rows if r["model"] == "hoffmann_coulomb"]
    ev = modelgen.load_model("hoffmann_coulomb").evaluator("auto")
    for key, col in (("mu_mean", "max_re_nominal"), ("mu_min", "max_re_min"), ("mu_max", "max_re_max")):
        mu = np.array([float(r[key]) for r in coul])
        np.testing.assert_allclose(ev.max_real({"mu": mu}), [float(r[col]) for r in coul], rtol=1e-12)
    ost = [r for r in rows if r["model"] == "hoffmann_ostermeyer"]
    ev = modelgen.load_model("hoffmann_ostermeyer").evaluator("auto")
    names = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")
    params = {k: np.array([float(r[f"{k}_model"]) for r in ost]) for k in names}
    np.testing.assert_allclose(ev.max_real(params), [float(r["max_re_nominal"]) for r in ost], rtol=1e-9, atol=1e-12)
    s = summary["scaling"]["s"]
    np.testing.assert_allclose(params["beta"], s * np.array([float(r["beta"]) for r in ost]), rtol=1e-12)
    np.testing.assert_allclose(params["alpha"], np.array([float(r["alpha"]) for r in ost]) / s, rtol=1e-12)
    # P(stable) nominal of the summary is the fraction of negative nominal max Re in the table
    assert summary["results"]["hoffmann_ostermeyer"]["p_stable"]["nominal"] == pytest.approx(
        np.mean([float(r["max_re_nominal"]) < 0 for r in ost]))


def test_decomposition_adds_up_and_the_headline_says_which_part_is_which(baseline):
    _, summary, text = baseline
    d = summary["comparison"]["decomposition"]
    assert d["available"] and d["models"] == ["hoffmann_coulomb", "hoffmann_ostermeyer"]
    assert d["mu_definition"] + d["friction_dynamics"] == pytest.approx(d["total"], abs=1e-9)
    # per application on the common set: Coulomb at its mean COF, Coulomb at mu_0, the dynamic law
    rows = {(r["model"], r["application"]): r for r in csv.DictReader(text.splitlines())}
    apps = sorted({a for (m, a), r in rows.items() if r["max_re_nominal"] != ""
                   and all(rows[(k, a)]["max_re_nominal"] != "" for k in d["models"])}, key=int)
    assert len(apps) == d["n_common"]
    own = np.array([float(rows[("hoffmann_coulomb", a)]["max_re_nominal"]) < 0 for a in apps])
    frozen = np.array([float(rows[("hoffmann_ostermeyer", a)]["max_re_frozen"]) < 0 for a in apps])
    rich = np.array([float(rows[("hoffmann_ostermeyer", a)]["max_re_nominal"]) < 0 for a in apps])
    assert d["mu_definition"] == pytest.approx(100 * (frozen.mean() - own.mean()), abs=1e-9)
    assert d["friction_dynamics"] == pytest.approx(100 * (rich.mean() - frozen.mean()), abs=1e-9)
    # Coulomb at the law's mu_0 is the table's max_re_frozen
    import modelgen

    ev = modelgen.load_model("hoffmann_coulomb").evaluator("auto")
    mu0 = np.array([float(rows[("hoffmann_ostermeyer", a)]["mu0"]) for a in apps])
    np.testing.assert_allclose(ev.max_real({"mu": mu0}),
                               [float(rows[("hoffmann_ostermeyer", a)]["max_re_frozen"]) for a in apps], rtol=1e-12)
    assert "definition of μ" in summary["headline"] and "friction dynamics" in summary["headline"]
    assert f"{d['mu_definition']:+.1f} from the definition of μ" in summary["headline"]
    assert "definition of μ" in summary["comparison"]["sentence"]


def test_sweeps_identification_and_extremes_are_reported(baseline):
    out, summary, text = baseline
    res = summary["results"]["hoffmann_ostermeyer"]
    sweep = res["time_scale_sweep"]
    assert summary["time_scale_sweep"]["model"] == "hoffmann_ostermeyer"
    assert sweep["factors"][0] == 1e-3 and sweep["factors"][-1] == 1e3 and 1.0 in sweep["factors"]
    # f = 1 is the study itself; slow friction tends to the frozen limit (constant mu_0)
    assert sweep["p_stable"][sweep["factors"].index(1.0)] == res["p_stable"]["nominal"]
    assert sweep["frozen_limit"]["p_stable"] == pytest.approx(
        summary["comparison"]["decomposition"]["p_stable"]["plain_at_mu0"], abs=0.05)
    assert abs(sweep["p_stable"][0] - sweep["frozen_limit"]["p_stable"]) <= 1.0 / res["n_applications"] + 1e-12
    assert sweep["exponents"] == {"alpha": -1.0, "delta": -1.0}
    assert summary["results"]["hoffmann_coulomb"]["time_scale_sweep"]["available"] is False
    ref = res["reference_sensitivity"]
    assert ref["available"] and ref["q_median"] == pytest.approx(summary["scaling"]["p_ref_tribometer_w"])
    k = ref["q_ref"].index(ref["q_median"])
    assert ref["p_stable"][k] == pytest.approx(res["p_stable"]["nominal"])
    assert ref["choices"]["median"]["p_stable"] == res["p_stable"]["nominal"]
    assert summary["operating_point"]["choice"] == "median" and res["similarity"]["choice"] == "median"
    ident = res["identification"]
    assert ident["available"] and ident["n_applications"] >= 30
    assert ident["p_stable"]["lo"] <= res["p_stable"]["nominal"] <= ident["p_stable"]["hi"]
    comb = ident["combined_with_band"]
    assert comb["lower"][0] <= min(ident["p_stable"]["lo"], res["p_stable"]["min"])
    assert comb["upper"][0] >= max(ident["p_stable"]["hi"], res["p_stable"]["max"])
    assert summary["results"]["hoffmann_coulomb"]["identification"]["available"] is False
    for r in summary["results"].values():
        ex = r["fuzzy"]["extremes_check"]
        assert ex["run"] and len(ex["moved"]) == len(r["fuzzy"]["alpha"])
        # the check never makes an extreme worse: its cuts contain the grid's
        assert all(a <= b + 1e-12 for a, b in zip(ex["lower"], r["fuzzy"]["lower"]))
        assert all(a >= b - 1e-12 for a, b in zip(ex["upper"], r["fuzzy"]["upper"]))
    rows = [r for r in csv.DictReader(text.splitlines()) if r["model"] == "hoffmann_ostermeyer" and r["status"] == "ok"]
    lo = np.array([float(r["max_re_id_lo"]) for r in rows])
    hi = np.array([float(r["max_re_id_hi"]) for r in rows])
    nominal = np.array([float(r["max_re_nominal"]) for r in rows])
    assert np.all(lo < hi) and np.mean((lo <= nominal) & (nominal <= hi)) > 0.9
    np.testing.assert_allclose([float(r["scale_factor"]) for r in rows], summary["scaling"]["s"], rtol=1e-12)
    html = (out / "report.html").read_text()
    assert "Operating point and similarity" in html and "which part of the difference is which" in html
    assert "load–speed" in html and "at one operating point" in html.replace("<strong>", "").replace("</strong>", "")
