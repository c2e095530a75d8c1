"""The nominal P(stable) and P(stable | data) side by side: when they disagree, the tool says so.

With a linear user law a study printed ``P(stable) = 0.21 [0.18, 0.24]`` beside ``P(stable |
data) = 0.35 [0.31, 0.39]`` without a word. :func:`modelgen.uq.agreement.compare` says when
the nominal's identification interval and P(stable | data)'s interval do not overlap, what it
means and which number to design with; the console, summary.json and the report carry it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from tiny_models import speed_law

from modelgen.uq.agreement import compare


def _entry(nominal, ident, given, determined=True):
    return {"p_stable": {"nominal": nominal, "min": nominal - 0.03, "max": nominal + 0.03, "determined": determined},
            "identification": {"available": True, "p_stable": {"lo": ident[0], "hi": ident[1], "nominal": nominal}},
            "pooling": {"available": True, "p_stable": {"expected": given[0], "lo": given[1], "hi": given[2]}}}


def test_disjoint_intervals_are_a_disagreement_in_words_with_the_number_to_design_with():
    shares = np.r_[np.full(30, 0.5), np.full(60, 0.99), np.full(10, 0.01), np.nan]
    out = compare(_entry(0.21, (0.18, 0.24), (0.35, 0.31, 0.39)), shares)
    assert out["available"] and out["agree"] is False
    assert out["nominal_interval"] == [0.18, 0.24] and out["given_data_interval"] == [0.31, 0.39]
    assert out["design_with"] == "p_stable_given_data"
    assert out["n_near_boundary"] == 30 and out["n_applications"] == 100
    text = out["sentence"]
    assert text.startswith("P(stable) = 0.21 (identification interval 0.18 … 0.24) and P(stable | data) = 0.35 "
                           "(0.31 … 0.39) disagree beyond their intervals")
    assert "counts each application's verdict at its point estimate" in text
    assert "weighs each application's identification uncertainty" in text
    assert "near the stability boundary with uncertain parameters (30 of 100 applications" in text
    assert "point estimates are biased" in text and "Design with P(stable | data) = 0.35" in text
    assert "\n" not in text


def test_overlapping_intervals_agree_and_say_nothing():
    # the default study's Ostermeyer numbers: 0.3189 (identification 0.2907 ... 0.3557) and 0.3247 (0.3132 ... 0.3361)
    out = compare(_entry(0.3189, (0.2907, 0.3557), (0.3247, 0.3132, 0.3361)))
    assert out["available"] and out["agree"] is True and out["sentence"] == ""
    # touching is overlapping; the nominal itself widens an interval that misses it
    assert compare(_entry(0.24, (0.18, 0.24), (0.30, 0.24, 0.36)))["agree"] is True
    assert compare(_entry(0.30, (0.18, 0.24), (0.33, 0.30, 0.36)))["nominal_interval"] == [0.18, 0.30]


def test_nothing_to_compare_is_said_so():
    assert compare(_entry(0.21, (0.18, 0.24), (0.35, 0.31, 0.39), determined=False)) == {
        "available": False, "reason": "P(stable) is not determined"}
    no_pool = _entry(0.21, (0.18, 0.24), (float("nan"), float("nan"), float("nan")))
    assert compare(no_pool)["reason"] == "no P(stable | data)"
    no_ident = _entry(0.21, (0.18, 0.24), (0.35, 0.31, 0.39))
    no_ident["identification"] = {"available": False}
    assert compare(no_ident)["reason"] == "no identification interval of P(stable)"


LAW = speed_law(0.37)


@pytest.mark.slow
def test_the_console_summary_and_report_carry_a_disagreement(tmp_path, monkeypatch, capsys):
    """A real study of the linear law (its own synthetic data), where the two agree: the field
    says so and nothing is printed. Then the same study with P(stable | data) moved by +0.3 (a
    stand-in for a procedure where they disagree; the plumbing, not the statistics, is under
    test here): the console line, summary.json and the report say it in words."""
    from modelgen.cli import main
    from modelgen.uq import pooled

    (tmp_path / "speedlaw.toml").write_text(LAW)
    model = tmp_path / "m.toml"
    model.write_text('[model]\nname = "hoffmann_speedlaw"\nmechanics = "hoffmann.toml"\nfriction = "speedlaw.toml"\n')
    data = tmp_path / "data.parquet"
    assert main(["data", "synth", "--law", str(tmp_path / "speedlaw.toml"), "--scatter", "0.1", "--applications",
                 "40", "--schedule", "stops", "--duration", "20", "--artefacts", "none", "--out", str(data)]) == 0
    run = ["-q", "run", "--models", str(model), "--data", str(data), "--bootstrap", "200", "--workers", "1"]
    assert main([*run, "--out", str(tmp_path / "agree")]) == 0
    entry = json.loads((tmp_path / "agree" / "summary.json").read_text())["results"]["hoffmann_speedlaw"]
    assert entry["p_stable_agreement"]["available"] and entry["p_stable_agreement"]["agree"] is True
    assert "disagree" not in capsys.readouterr().out

    real = pooled.stability_probabilities

    def shifted(*args, **kwargs):
        entry, columns = real(*args, **kwargs)
        p = entry["p_stable"]
        p["expected"], p["lo"], p["hi"] = (min(1.0, v + 0.3) if v < 0.7 else v - 0.6 for v in
                                           (p["expected"], p["lo"], p["hi"]))
        return entry, columns

    monkeypatch.setattr(pooled, "stability_probabilities", shifted)
    assert main([*run, "--out", str(tmp_path / "disagree")]) == 0
    out = capsys.readouterr().out
    line = [x for x in out.splitlines() if "disagree beyond their intervals" in x]
    assert len(line) == 1 and line[0].startswith("hoffmann_speedlaw: P(stable) = ") and "Design with P(stable | data)" \
        in line[0]
    entry = json.loads((tmp_path / "disagree" / "summary.json").read_text())["results"]["hoffmann_speedlaw"]
    record = entry["p_stable_agreement"]
    assert record["agree"] is False and record["design_with"] == "p_stable_given_data"
    assert record["sentence"] in line[0]
    report = (tmp_path / "disagree" / "report.html").read_text()
    assert "The two probabilities disagree." in report and "Design with P(stable | data)" in report
