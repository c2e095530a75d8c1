"""End-to-end ``modelgen run`` on a reduced synthetic procedure (40 applications x 20 s)."""

import csv
import json
import re

import numpy as np
import pyarrow.parquet as pq
import pytest

from modelgen.cli import main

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
        failed = [row for row in rows if row["model"] == name and row["status"] != "ok"]
        assert r["n_failed"] == len(failed) >= 1
        ok = [row for row in rows if row["model"] == name and row["status"] == "ok"]
        assert r["n_applications"] == len(ok)
        stable = np.mean([float(row["max_re_nominal"]) < 0 for row in ok])
        assert r["p_stable"]["nominal"] == pytest.approx(stable)
    assert summary["data"]["n_failed_upstream"] == 1


def test_report_contains_every_figure(baseline):
    out, summary, _ = baseline
    html = (out / "report.html").read_text()
    pngs = [n for n in summary["outputs"] if n.endswith(".png")]
    assert len(pngs) == 10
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
    rows = [r for r in csv.DictReader(text.splitlines()) if r["status"] == "ok"]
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
