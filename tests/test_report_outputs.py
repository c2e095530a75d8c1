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
    on every sample: each model's bias figure and the comparison use its own time axis.
    Of the study's figures (what :func:`write.build_figures` draws) the three that take the
    example's time axes are drawn here; the study's other figures do not read the example."""
    from dataclasses import replace as dc_replace

    t_long, t_short = np.arange(200) * 0.1, np.arange(50) * 0.4
    example = {"application": 1, "time": t_long, "times": {"m_coulomb": t_long, "m_ostermeyer": t_short},
               "biases": {"m_coulomb": {"mu": 0.02 * np.sin(t_long)},
                          "m_ostermeyer": {"mu": 0.005 * np.sin(t_short), "T_p": np.cos(t_short)}}}
    wanted = {"bias_m_coulomb.png", "bias_m_ostermeyer.png", "comparison_bias.png"}
    items = [it for it in write._figure_items(dc_replace(result, example=example)) if it.name in wanted]
    figs = write.draw(items)
    assert {f.name for f in figs} == wanted
    assert all(f.png.startswith(b"\x89PNG") for f in figs)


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


def _text(html: str) -> str:
    import html as htmllib

    body = re.sub(r"<(script|style)[^>]*>.*?</\1>|<img[^>]*>", "", html, flags=re.S)
    return htmllib.unescape(re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", body)))


def test_the_report_says_each_model_has_its_own_block_length(result):
    """The report's note on the sampling interval said "the block length is the procedure's,
    one for every model", beside a key-numbers table with 36 (Coulomb) and 35 (Ostermeyer) in
    the default study: each model's length comes from its own series since the per-model rule."""
    import copy

    from modelgen.report.html import render

    summary = copy.deepcopy(result.summary)
    text = _text(render(summary, [], {}, {n: n for n in summary["results"]}))
    assert "one for every model" not in text
    assert "each model has its own block length" in text and "whichever other models run beside it" in text
    for r in summary["results"].values():
        r["bootstrap"]["block_length"], r["bootstrap"]["block_length_from"] = 12.0, "--block-length"
    text = _text(render(summary, [], {}, {n: n for n in summary["results"]}))
    assert "the block length is fixed by --block-length (12 applications)" in text
    assert "each model has its own" not in text


@pytest.mark.parametrize("wa, wb, words", [
    (0.7549, 0.1041, "narrows the model-error interval of P(stable) from 75.5 to 10.4 percentage points "
                     "(a factor 7.3)"),
    (0.1041, 0.7549, "widens the model-error interval of P(stable) from 10.4 to 75.5 percentage points "
                     "(a factor 7.3)"),
    (0.3333, 0.0, "narrows the model-error interval of P(stable) from 33.3 to 0.0 percentage points;"),
    (0.0, 0.2, "widens the model-error interval of P(stable) from 0.0 to 20.0 percentage points;"),
    (0.25, 0.2501, "leaves the model-error interval of P(stable) at 25.0 percentage points;"),
])
def test_the_comparison_says_whether_the_band_narrows_and_writes_the_widths_as_the_cards(result, wa, wb, words):
    """The comparison said "narrows ... from 10.4 to 75.55" also when the dynamic law's
    interval was the wider one, and wrote that width with two decimals where the model's card
    above it writes one (default study: "from 75.5 to 10.41" beside "width 10.4 percentage points")."""
    import copy

    summaries = copy.deepcopy(result.summary["results"])
    for name, width in zip(("m_coulomb", "m_ostermeyer"), (wa, wb)):
        p = summaries[name]["p_stable"]
        p["min"], p["max"], p["nominal"] = 0.3, 0.3 + width, 0.3
    sentence = study._comparison(summaries)["sentence"]
    assert words in sentence
    from modelgen.report.html import _pp

    for width in (wa, wb):   # the card's own width, the same digits
        assert _pp(width).replace(" percentage points", "") in sentence


@pytest.mark.parametrize("draws, p, lo_below, n_valid", [
    (np.full(200, -0.1), 1.0, 0.99, 200),                                # every draw stable
    (np.r_[np.full(150, -0.1), np.full(50, np.nan)], 1.0, 0.98, 150),     # a quarter without a steady state
])
def test_monte_carlo_gives_an_exact_interval_and_its_valid_draws(result, monkeypatch, draws, p, lo_below, n_valid):
    """--mc with every draw stable printed "1 ± 0 (N = 200)": a binomial standard error of 0,
    as if 200 draws proved P = 1, and N the draws asked for, not those evaluated (a draw
    without a steady state is left out). Now the exact (Clopper-Pearson) 95 % interval over the
    valid draws: 200 stable of 200 give 0.9817 ... 1 (1 - 0.025^(1/200)), and the report says
    how many draws were valid."""
    import copy

    from modelgen.report.html import render
    from modelgen.runtime.executor import Executor
    from modelgen.runtime.progress import Stages

    assert draws.size <= study.MC_CHUNK      # one task
    monkeypatch.setattr(study, "mc_chunk", lambda task: draws)
    ms = copy.copy(result.models["m_coulomb"])
    mc = study._monte_carlo(ms, study.StudyOptions(mc=draws.size, seed=1), Executor(), Stages(quiet=True), None)
    assert mc["p_stable"] == p and mc["n_valid"] == n_valid
    assert mc["lo"] == pytest.approx(0.025 ** (1 / n_valid), rel=1e-12) and mc["lo"] < lo_below and mc["hi"] == 1.0
    summary = copy.deepcopy(result.summary)
    summary["results"]["m_coulomb"]["monte_carlo"] = mc
    text = _text(render(summary, [], {}, {n: n for n in summary["results"]}))
    row = text[text.index("Monte Carlo P(stable)"):][:200]
    valid = f"{n_valid} draws" if n_valid == draws.size else f"{n_valid} valid of {draws.size} draws"
    assert f"1 (95 % {mc['lo']:.3g} … 1; {valid})" in row and "± 0" not in row


def test_applications_csv_names_what_each_application_borrowed_also_without_draws(monkeypatch):
    """With --identification-draws 0 the ``borrowed`` column (written beside P(stable | data))
    was missing from applications.csv while ``pooling.n_borrowing`` counted the borrowing
    applications (5 of 20 on a 20-application procedure): which applications took which
    parameters from the population was left to the reason text. The column is there whenever
    the population was fitted."""
    from modelgen.runtime.progress import Stages
    from modelgen.uq import addons

    monkeypatch.setattr(addons, "_frozen_limits", lambda studies: {})
    monkeypatch.setattr(addons, "_decomposition", lambda *args: None)
    ms = _model_study("m_ostermeyer", "Ostermeyer", 2, seed=1)
    ms.summary["pooling"] = {"available": True, "n_borrowing": 1}
    ms.records[5].status, ms.records[5].borrowed = "non-identifiable", ("alpha", "beta")
    addons.run_addons({"m_ostermeyer": ms}, {}, study.StudyOptions(identification_draws=0, extremes_check=False,
                                                                   sweeps=False), Stages(quiet=True))
    assert "p_stable_given_data" not in ms.columns
    assert list(ms.columns["borrowed"]) == [""] * 5 + ["alpha,beta"] + [""] * 54
    summary = {"results": {"m_ostermeyer": ms.summary}}
    header, rows = write.application_rows(study.StudyResult(summary, {"m_ostermeyer": ms}, np.zeros(60), {},
                                                            np.arange(1, 61), {}))
    assert "borrowed" in header and [r["borrowed"] for r in rows if r["borrowed"]] == ["alpha,beta"]


def test_the_reading_table_counts_the_applications_whose_samples_it_sums(result):
    """The reader's totals are those of the applications it passed (a failed application is
    not analysed), but the row "analysed" gave the count of every application: "7767 |
    20" on a file of 20 applications of which the reader failed 4 (data info: "7,767 analysed
    in 16 ok applications"). And its NaN/inf values (per signal) stood under the bridged
    samples as "of which", 1202 of 499."""
    import copy

    from modelgen.report.html import render

    summary = copy.deepcopy(result.summary)
    summary["data"]["info"].update(n_applications=60, n_ok=56)
    text = _text(render(summary, [], {}, {n: n for n in summary["results"]}))
    text = re.sub(r"\s+", " ", text.replace("\xa0", " ")).replace(" )", ")")
    assert ("analysed (the 56 applications the reader passed; the 4 it failed are not analysed, their own counts "
            "are in applications.csv) 300000 56") in text
    assert "of which NaN/inf" not in text and "NaN/inf values in them (per signal: one sample can miss several) 80" \
        in text
    summary["data"]["info"]["n_ok"] = 60
    text = _text(render(summary, [], {}, {n: n for n in summary["results"]}))
    assert "analysed 300000 60" in text


@pytest.mark.parametrize("k, n", [(3970, 4000), (637, 2000), (1, 8), (461, 461), (0, 461), (147, 461)])
def test_the_headlines_two_shares_add_up_to_100(result, k, n):
    """The headline printed P(stable) and its complement each rounded on its own: 3970 stable
    applications of 4000 read "99.2 % ... give a stable brake model (0.7 % a self-excited
    ...)" (700 of the possible counts of 400 to 4000 applications did so)."""
    import copy

    summaries = copy.deepcopy(result.summary["results"])
    summaries["m_ostermeyer"]["p_stable"]["nominal"] = k / n
    text = study._headline(summaries)
    stable, unstable = re.search(r"([\d.]+) % of the procedure's .*?\(([\d.]+) % a self-excited", text).groups()
    assert stable == f"{100 * k / n:.1f}" and float(stable) + float(unstable) == pytest.approx(100.0, abs=1e-9)


def _sweeps(n: int, lost: int) -> dict:
    """The two sweep entries of a model of ``n`` applications, ``lost`` of them without a
    steady state at the last reference value and the largest time-scale factor."""
    k = 5
    ref = {"available": True, "quantity": "abs(r)", "q_ref": [100.0 * (i + 1) for i in range(k)],
           "p_stable": [0.3, 0.31, 0.32, 0.33, 0.5], "n_valid": [n] * (k - 1) + [n - lost], "q_median": 300.0,
           "choices": {c: {"p_stable": 0.32, "n_valid": n} for c in ("median", "per-application", "model")}}
    ts = {"available": True, "exponents": {"alpha": -1.0}, "frozen_limit": None, "frozen_limit_reason": "none",
          "largest_departure": {"pp": 1.0, "factor": 10.0}, "factors": [0.1, 1.0, 10.0],
          "p_stable": [0.32, 0.32, 0.5], "max_real": {"median": [0.01, 0.01, 0.02]}, "n_valid": [n, n, n - lost]}
    return {"reference_sensitivity": ref, "time_scale_sweep": ts}


@pytest.mark.parametrize("lost", [0, 7])
def test_the_sweeps_say_where_applications_have_no_steady_state(result, lost):
    """A sweep point where some applications have no valid steady state gave P(stable) over
    the others, with nothing in the report to say the share was of fewer applications
    (summary.json's n_valid alone counted them)."""
    import copy

    from modelgen.report.html import render

    summary = copy.deepcopy(result.summary)
    r = summary["results"]["m_ostermeyer"]
    r.update(_sweeps(r["n_applications"], lost))
    text = re.sub(r"\s+", " ", _text(render(summary, [], {}, {n: n for n in summary["results"]})))
    n = r["n_applications"]
    note = f"at some, only {n - lost} of the {n} are evaluated, and P(stable) there is the share of those"
    row = f"applications evaluated (of {n}; P(stable) is the share of these) {n} {n} {n - lost}"
    assert (note in text and row in text) if lost else (note not in text and "applications evaluated" not in text)


def test_the_extremes_check_sentence_gives_the_tolerance_it_used(result):
    """The report said "no extreme moved beyond 1e-7 relative" where the check counts a move
    only above 1e-4 (1 + |max Re|) (``moved_tolerance``; gains below it are the optimiser's
    last digits): a threshold a thousand times smaller than the one applied."""
    import copy

    from modelgen.report.html import render

    summary = copy.deepcopy(result.summary)
    alphas = summary["results"]["m_ostermeyer"]["fuzzy"]["alpha"]
    summary["results"]["m_ostermeyer"]["fuzzy"]["extremes_check"] = {
        "run": True, "alpha": alphas, "moved": [0] * len(alphas), "moved_tolerance": 1e-4,
        "largest_gain": [2.5e-6] + [0.0] * (len(alphas) - 1), "verdicts_changed": [0] * len(alphas),
        "any_verdict_changed": False, "lower": [0.1] * len(alphas), "upper": [0.2] * len(alphas), "evaluations": 99}
    text = re.sub(r"\s+", " ", _text(render(summary, [], {}, {n: n for n in summary["results"]})))
    assert "1e-7" not in text
    assert ("no extreme moved by more than 0.0001 × (1 + |max Re|) 1/s (largest relative gain 2.5e-06): the grid "
            "held them") in text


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


def test_the_report_warns_of_an_unconverged_population_and_of_left_out_applications(result):
    """A population whose EM stopped unconverged (2001 iterations on a 20-application
    procedure) was used for P(stable | data) and the borrowed parameters with only
    ``converged: false`` in summary.json; non-identifiable applications left out of
    P(stable) were not mentioned."""
    import copy

    from modelgen.report.html import render

    summary = copy.deepcopy(result.summary)
    pool = {"available": True, "n_borrowing": 3, "n_left_out": 2, "converged": False, "iterations": 2001,
            "convergence": "its direct maximisation failed", "p_stable": {"expected": 0.9, "sd": 0.05}}
    summary["results"]["m_ostermeyer"]["pooling"] = pool
    text = _text(render(summary, [], {}, {n: n for n in summary["results"]}))
    assert "2 non-identifiable applications left out of P(stable)" in text
    assert ("The population's fit did not converge (2001 EM iterations; its direct maximisation failed): the pooled "
            "numbers (P(stable | data), the borrowed parameters) rest on an unconverged population") in text
    pool.update(converged=True, n_left_out=0)
    text = _text(render(summary, [], {}, {n: n for n in summary["results"]}))
    assert "did not converge" not in text and "left out of P(stable)" not in text


def test_the_report_and_the_console_say_that_inadmissible_applications_enter_at_their_posterior(result):
    """Applications fitted outside the law's admissible region that enter P(stable) at their
    posterior under the population (``pooling.n_inadmissible_borrowing``), and any left
    out, are said in words on the report and the console, not only counted in summary.json."""
    import copy

    from modelgen.commands.run import _pooling_warnings
    from modelgen.report.html import render

    summary = copy.deepcopy(result.summary)
    pool = {"available": True, "converged": True, "n_borrowing": 1, "n_inadmissible": 3,
            "n_inadmissible_borrowing": 2, "n_inadmissible_left_out": 1, "p_stable": {"expected": 0.4, "sd": 0.03}}
    summary["results"]["m_ostermeyer"]["pooling"] = pool
    text = _text(render(summary, [], {}, {n: n for n in summary["results"]}))
    assert "2 applications fitted outside the law's admissible region (status inadmissible, flagged) enter " \
           "P(stable) at their posterior" in text
    assert "1 inadmissible applications left out of P(stable)" in text
    lines = _pooling_warnings(pool)
    assert lines[0].startswith("2 applications fitted outside the law's admissible region (status inadmissible")
    assert lines[1].startswith("warning: 1 inadmissible application left out of P(stable)")
