"""Figures, applications.csv, summary.json and report.html from a hand-built study result."""

import base64
import csv
import io
import json
import re

import numpy as np
import pytest

from modelgen.report import write
from modelgen.uq import fuzzy, study


def _model_study(name, label, dim, n=60, seed=0):
    rng = np.random.default_rng(seed)
    grid = fuzzy.Grid(dim, fuzzy.DEFAULT_ALPHAS)
    base = rng.normal(0.05, 0.2, n)
    spread = 0.15 if dim == 1 else 0.01
    # max Re linear in the band offsets: corners are the extremes
    values = base[:, None] + spread * grid.points.sum(axis=1)[None, :]
    names = ("mu",) if dim == 1 else ("alpha", "beta")
    records = []
    for i in range(n):
        rec = study.AppRecord(name, i + 1, "ok", "", params={k: 0.4 + 0.01 * i for k in names},
                              coulomb={"mu_mean": 0.4, "mu_min": 0.35, "mu_max": 0.47},
                              bands={"mu": (-0.05, 0.07)} if dim == 1 else {"mu": (-0.01, 0.01), "T_p": (-2.0, 3.0)})
        records.append(rec)
    records[3].status, records[3].reason = "failed", "identification did not converge"
    values[3] = np.nan
    nominal = values[:, grid.peak].copy()
    lo, hi = grid.corner_envelope(values)
    ms = study.ModelStudy(name, label, label.lower(), names, {k: "1/s" for k in names}, records, grid, values,
                          nominal, np.fmin(lo[0], nominal), np.fmax(hi[0], nominal),
                          {k: np.where(np.isfinite(nominal), 1.0 + 0.01 * np.arange(n), np.nan) for k in names})
    ms.summary = study._summarise(ms, study.StudyOptions(n_boot=200, seed=3))
    return ms


PREPARATION = {"options": {"contact": 0.05, "plateau_quantile": 0.95, "contact_hold": 5, "max_gap": 0.5,
                           "spike_sigmas": 8.0, "spike_half_width": 5, "max_excursion": 3, "force_offset": "none"},
               "trimmed_before": 1234, "trimmed_after": 567, "n_analysed": 300000, "applications_trimmed": 60,
               "n_bridged": 89, "applications_bridged": 7, "n_nonfinite": 80, "n_spikes": 9, "n_excursions": 0,
               "n_rows_inserted": 0, "n_time_filled": 0,
               "force_offset_n": {"min": -0.9, "median": -0.8, "max": -0.7, "n_estimated": 60},
               "force_offset_policy": "none", "force_offset_applied": {"n_applications": 0}, "notes": {}}


@pytest.fixture(scope="module")
def result():
    models = {"m_coulomb": _model_study("m_coulomb", "Coulomb", 1),
              "m_ostermeyer": _model_study("m_ostermeyer", "Ostermeyer", 2, seed=1)}
    t = np.arange(200) * 0.1
    example = {"application": 1, "time": t,
               "biases": {"m_coulomb": {"mu": 0.02 * np.sin(t)},
                          "m_ostermeyer": {"mu": 0.005 * np.sin(t), "T_p": np.cos(t)}}}
    summary = {"results": {k: m.summary for k, m in models.items()},
               "headline": study._headline({k: m.summary for k, m in models.items()}),
               "comparison": study._comparison({k: m.summary for k, m in models.items()}),
               "data": {"path": "/x/proc.parquet", "name": "proc.parquet", "sha256": "ab" * 32,
                        "n_applications": 60, "n_failed_upstream": 0,
                        "info": {"n_applications": 60, "preparation": PREPARATION}},
               "scaling": None,
               "provenance": {"models": {k: {"files": [f"{k}.toml"], "sha256": "cd" * 32} for k in models},
                              "versions": {"modelgen": "0.1.0"}, "seed": 3,
                              "executor": {"kind": "in-process", "workers": 1}, "timings": {"fit": 1.0}}}
    reader = {i: {"n_rows": 5100, "n_analysed": 5000, "trimmed_before": 70, "trimmed_after": 30,
                  "n_bridged": i % 3, "force_offset_n": -0.8, "force_offset_applied_n": 0.0, "reader_notes": ""}
              for i in range(1, 61)}
    return study.StudyResult(summary, models, np.linspace(0.3, 0.5, 60), example, np.arange(1, 61), reader)


def test_summary_numbers(result):
    c = result.summary["results"]["m_coulomb"]
    o = result.summary["results"]["m_ostermeyer"]
    for r in (c, o):
        p = r["p_stable"]
        assert p["min"] <= p["nominal"] <= p["max"]
        assert r["n_applications"] == 59 and r["n_failed"] == 1
        assert r["failure_reasons"] == {"identification did not converge": 1}
        # the linear test function has its extremes at the corners
        assert r["fuzzy"]["corners_are_extremes"]
        assert r["fuzzy"]["lower"][0] == pytest.approx(p["min"])
        assert r["fuzzy"]["upper"][0] == pytest.approx(p["max"])
        assert r["fuzzy"]["lower"][-1] == r["fuzzy"]["upper"][-1] == p["nominal"]
        assert r["bootstrap"]["nominal"]["lo"] <= p["nominal"] <= r["bootstrap"]["nominal"]["hi"]
    assert (c["p_stable"]["max"] - c["p_stable"]["min"]) > 3 * (o["p_stable"]["max"] - o["p_stable"]["min"])
    assert c["fuzzy"]["points_per_application"] == 9 and o["fuzzy"]["points_per_application"] == 81
    assert "narrows the model-error interval" in result.summary["comparison"]["sentence"]


def test_write_outputs(result, tmp_path):
    eq = {"m_coulomb": [("Friction law", "F_r = μ F_n")]}
    paths = write.write_outputs(result, tmp_path, eq)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["results"]["m_coulomb"]["n_failed"] == 1
    pngs = [p for p in summary["outputs"] if p.endswith(".png")]
    assert pngs == ["mean_cof_histogram.png", "cdf_m_coulomb.png", "cdf_m_ostermeyer.png",
                    "parameters_m_ostermeyer.png", "bias_m_coulomb.png", "bias_m_ostermeyer.png",
                    "comparison_nominal.png", "comparison_bias.png", "comparison_bands.png",
                    "fuzzy_p_stable.png", "sampling_se.png"]
    html = (tmp_path / "report.html").read_text()
    # every figure is embedded (base64 PNG, no external references)
    embedded = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    assert len(embedded) == len(pngs)
    for name, b64 in zip(pngs, embedded):
        assert base64.b64decode(b64) == (tmp_path / name).read_bytes()
        assert f'id="{name}"' in html
    assert "F_r = μ F_n" in html
    assert "With the Ostermeyer friction law" in html
    assert "identification did not converge" in html
    assert not list(tmp_path.glob(".*.tmp"))
    rows = list(csv.DictReader(io.StringIO((tmp_path / "applications.csv").read_text())))
    assert len(rows) == 120
    failed = [r for r in rows if r["status"] == "failed"]
    assert [(r["model"], r["application"], r["max_re_nominal"]) for r in failed] == \
        [("m_coulomb", "4", ""), ("m_ostermeyer", "4", "")]
    ok = rows[0]
    assert float(ok["max_re_min"]) <= float(ok["max_re_nominal"]) <= float(ok["max_re_max"])
    assert ok["stable_nominal"] in ("true", "false")
    # the reader's decisions are carried per application and summarised in the report
    assert (ok["trimmed_before"], ok["trimmed_after"], ok["force_offset_n"]) == ("70", "30", "-0.8")
    assert [r["n_bridged"] for r in rows[:3]] == ["1", "2", "0"]
    assert "How the measurement was read" in html and "1234" in html and "not subtracted" in html
    assert set(paths) >= {"summary.json", "applications.csv", "report.html"}


def test_bias_figures_take_each_models_own_time_axis(result):
    """A law fitted on averaged windows (output error) keeps a shorter trace than one fitted
    on every sample: each model's bias figure and the comparison use its own time axis."""
    from dataclasses import replace as dc_replace

    t_long, t_short = np.arange(200) * 0.1, np.arange(50) * 0.4
    example = {"application": 1, "time": t_long, "times": {"m_coulomb": t_long, "m_ostermeyer": t_short},
               "biases": {"m_coulomb": {"mu": 0.02 * np.sin(t_long)},
                          "m_ostermeyer": {"mu": 0.005 * np.sin(t_short), "T_p": np.cos(t_short)}}}
    figs = write.build_figures(dc_replace(result, example=example))
    names = [f.name for f in figs]
    assert {"bias_m_coulomb.png", "bias_m_ostermeyer.png", "comparison_bias.png"} <= set(names)


def test_report_gives_p_stable_given_data_where_it_was_computed(result, tmp_path):
    import copy

    from modelgen.report.html import render

    summary = copy.deepcopy(result.summary)
    summary["results"]["m_ostermeyer"]["pooling"] = {"p_stable": {"expected": 0.3263, "lo": 0.3147, "hi": 0.3378}}
    html = render(summary, [], {}, {n: n for n in summary["results"]})
    row = html[html.index("P(stable | data): each"):]
    row = row[:row.index("</tr>")]
    assert row.count("<td>") == 2 and "<td>–</td>" in row and "0.326 (0.315 … 0.338)" in row
    assert "model error not in it" in row        # the interval is the identification's alone
    assert "misfit" not in row
    summary["results"]["m_ostermeyer"]["pooling"]["p_stable"]["misfit_note"] = "the fitted law leaves a misfit"
    html = render(summary, [], {}, {n: n for n in summary["results"]})
    row = html[html.index("P(stable | data): each"):]
    assert "0.326 (0.315 … 0.338); the fitted law leaves a misfit" in row[:row.index("</tr>")]


def test_the_report_template_is_compiled_once_per_cache(tmp_path, monkeypatch):
    """A new environment (every report, every process) loads the compiled report template
    from the cache instead of compiling it again (127 ms of CPU each time); the loaded code
    is the compiled code; a damaged or truncated entry is compiled again, not an error."""
    import jinja2

    from modelgen.report import html

    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    first = html.environment().get_template("report.html.j2")
    entries = list((tmp_path / "cache" / "templates").glob("*.cache"))
    assert len(entries) == 1
    compiled = jinja2.Environment.compile

    def no_compile(*args, **kwargs):
        raise AssertionError("compiled again")

    monkeypatch.setattr(jinja2.Environment, "compile", no_compile)
    again = html.environment().get_template("report.html.j2")
    assert again.root_render_func.__code__.co_code == first.root_render_func.__code__.co_code
    monkeypatch.setattr(jinja2.Environment, "compile", compiled)
    good = entries[0].read_bytes()
    for damaged in (b"not a jinja2 entry", good[:len(good) // 3]):
        entries[0].write_bytes(damaged)
        fresh = html.environment().get_template("report.html.j2")
        assert fresh.root_render_func.__code__.co_code == first.root_render_func.__code__.co_code
        assert entries[0].read_bytes() == good          # written again
