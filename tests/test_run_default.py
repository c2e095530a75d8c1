"""The default study (no --data): the built-in 461-application synthetic procedure."""

import json

import pytest

from modelgen.cli import main


@pytest.mark.slow
def test_default_study_reproduces_the_central_finding(tmp_path):
    out = tmp_path / "study"
    assert main(["run", "--out", str(out), "--quiet", "--workers", "2"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    res = summary["results"]
    assert summary["data"]["n_applications"] == 461
    assert summary["data"]["synthetic"] is True
    assert "Demonstration data" in (out / "report.html").read_text()
    widths = {}
    for name, r in res.items():
        p = r["p_stable"]
        assert p["min"] <= p["nominal"] <= p["max"]
        assert r["n_applications"] + r["n_failed"] == 461
        assert r["n_applications"] >= 400
        # 400+ applications carry at least the binomial standard error (~2 %); the procedure's
        # serial correlation (patch memory, power blocks) widens the block-bootstrap one
        b = r["bootstrap"]
        binomial = (p["nominal"] * (1 - p["nominal"]) / r["n_applications"]) ** 0.5
        assert b["method"] == "moving-block" and b["block_length"] >= 2
        assert 1.1 * binomial < b["nominal"]["std"] < 0.1
        widths[name] = p["max"] - p["min"]
    # the paper's central finding: the Ostermeyer law's model-error band is much narrower
    assert widths["hoffmann_ostermeyer"] < 0.25 * widths["hoffmann_coulomb"]
    assert widths["hoffmann_coulomb"] > 0.3
    # the numbers the docs quote from the default study are this run's
    from modelgen import docnumbers

    stale = docnumbers.stale(summary, docnumbers.default_files())
    assert not stale, "docs numbers differ from the default study (run python -m modelgen.docnumbers):\n" + \
        "\n".join(stale)
