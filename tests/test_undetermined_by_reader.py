"""P(stable) over a minority of the procedure's applications is not determined, whatever left
the others out (issue 16, item 2).

A 2 Hz export of 30 applications of about 50 s: 28 fail the reader's checks (fewer than 100
samples, gaps longer than --max-gap) and the study printed "P(stable) = 0.0000 [0.0000,
0.0000]" for the Ostermeyer law from the one application left, with ``determined: true``,
because the adequacy's usable share counted only the applications the law was fitted to
(1 of 2). The verdict stays the law's; P(stable) is not determined and says why.
"""

import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from modelgen.cli import main
from modelgen.uq import adequacy


def _records(n_ok: int, n_reader: int, n_rejected: int = 0):
    ok = [SimpleNamespace(status="ok", strategy="output-error", reason="", adequacy={}) for _ in range(n_ok)]
    bad = [SimpleNamespace(status="failed", strategy="", reason=f"too short: {40 + i} sample(s), need at least 100",
                           adequacy={}) for i in range(n_reader)]
    rejected = [SimpleNamespace(status="non-identifiable", strategy="output-error", reason="epsilon, T0", adequacy={})
                for _ in range(n_rejected)]
    records = ok + bad + rejected
    return records, np.array([r.status == "ok" for r in records])


@pytest.mark.parametrize("n_ok, n_reader, determined", [(2, 28, False), (14, 16, False), (15, 15, True),
                                                        (30, 0, True)])
def test_the_share_that_decides_is_over_the_whole_procedure(n_ok, n_reader, determined):
    records, usable = _records(n_ok, n_reader)
    fit = adequacy.verdict(records, usable, "Ostermeyer", dynamic=False)
    assert fit["verdict"] == "adequate"                 # the reader's failures say nothing of the law
    assert fit["p_stable_determined"] is determined
    assert (fit["n_procedure"], fit["n_entering"], fit["n_fitted"]) == (n_ok + n_reader, n_ok, n_ok)
    if determined:
        assert fit["sentence"] == ""
    else:
        assert fit["sentence"] == (
            f"Its P(stable) is not determined: {n_ok} of the procedure's {n_ok + n_reader} brakings enter it "
            f"and {n_reader} of {n_ok + n_reader} failed before the Ostermeyer law could be fitted (too short "
            f"×{n_reader}; each application's reason in applications.csv); a minority cannot stand for the "
            "procedure.")


def test_the_laws_own_rejections_still_give_their_sentence():
    records, usable = _records(2, 20, n_rejected=8)
    fit = adequacy.verdict(records, usable, "Ostermeyer", dynamic=False)
    assert fit["verdict"] == "not identified" and not fit["p_stable_determined"]
    assert fit["sentence"].startswith("The data do not determine the Ostermeyer law: most applications are "
                                      "rejected (8 of 10: 8 non-identifiable)")
    assert fit["sentence"].count("Its P(stable) is not determined") == 1
    assert "2 of the procedure's 30 brakings enter it and 20 of 30 failed before" in fit["sentence"]


def test_unloaded_blocks_are_not_brakings_and_do_not_count():
    plateaus = [800.0, 1200.0, 950.0, 1.1, None, float("nan"), 0.6, 60.0, 150.0]
    # the 90th percentile of the finite |plateaus| is 1050 N: below 105 N an application was not loaded
    assert adequacy.brakings(plateaus).tolist() == [True, True, True, False, True, True, False, False, True]
    assert adequacy.brakings([None, None]).tolist() == [True, True]
    # 14 brakings fitted, 16 unloaded blocks the reader failed: determined (14 of 14 brakings)
    records, usable = _records(14, 16)
    braking = np.array([True] * 14 + [False] * 16)
    fit = adequacy.verdict(records, usable, "Ostermeyer", dynamic=False, braking=braking)
    assert fit["p_stable_determined"] and fit["n_procedure"] == 14 and fit["sentence"] == ""
    # 4 brakings fitted, 10 failed by the reader, 16 unloaded blocks: 4 of 14 is a minority
    records, usable = _records(4, 26)
    braking = np.array([True] * 14 + [False] * 16)
    fit = adequacy.verdict(records, usable, "Ostermeyer", dynamic=False, braking=braking)
    assert not fit["p_stable_determined"]
    assert fit["sentence"].startswith("Its P(stable) is not determined: 4 of the procedure's 14 brakings (besides "
                                      "16 unloaded block(s)) enter it and 10 of 14 failed before")


@pytest.mark.slow
def test_a_slow_export_with_most_applications_too_short_prints_no_p_stable(tmp_path, capsys):
    from modelgen.data import synthesize

    full = tmp_path / "full.parquet"
    synthesize(full, n_applications=10, seed=5, duration=10.0)
    d = pd.read_parquet(full)
    k = d.groupby("application").cumcount()
    keep = (d.application <= 3) | (k % 20 == 0)       # 7 of 10 at 5 Hz: about 60 samples each
    path = tmp_path / "slow.csv"
    d[keep].to_csv(path, index=False)
    out = tmp_path / "out"
    assert main(["run", "--data", str(path), "--out", str(out), "--bootstrap", "20", "--identification-draws", "20",
                 "--no-extremes-check"]) == 0
    console = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    for name, r in summary["results"].items():
        assert r["p_stable"]["determined"] is False and r["adequacy"]["n_procedure"] == 10
        assert r["adequacy"]["n_entering"] <= 3
        assert f"{name}: P(stable) not determined" in console
        assert f"{name}: P(stable) =" not in console and f"{name}: P(stable | data) =" not in console
        assert "failed before the" in r["adequacy"]["sentence"] and "too short ×7" in r["adequacy"]["sentence"]
