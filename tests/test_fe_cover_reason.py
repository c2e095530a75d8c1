"""Why a cover is incomplete, in `modelgen cea`'s own words.

The solver stops early when the band holds more eigenvalues than it will find (the inertia
count, after 4 shifts), and says why: "are the matrices in consistent units, or is the region
wider than meant?". M0 with its stiffness matrices in N/mm and its mass in kg (frequencies
divided by 31.6: thousands of modes below 6.4 kHz) stopped so after 4 shifts (189 s), and
`modelgen cea` printed only "raise --per-shift (now 24) or --max-shifts (now 40)", advice that
cannot help. The reason is now on stderr and in the JSON.
"""

from __future__ import annotations

import json

import numpy as np
from test_fe_accuracy_bounds import write

import modelgen.fe.cea as cea
from modelgen.cli import main


def test_a_cover_stopped_by_the_predicted_count_says_why(tmp_path, capsys, monkeypatch):
    path = write(tmp_path / "chain", 1.0)
    monkeypatch.setattr(cea, "predicted_count", lambda pencil, lo, hi: 5000)   # as if the units were mixed
    assert main(["cea", str(path), "--format", "json"]) == 1
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["verdict"] == "unknown (cover incomplete)" and out["factorizations"] == cea.PREDICT_AFTER
    assert out["reason"].startswith("the band holds about 5000 eigenvalues")
    err = captured.err.strip().splitlines()[-1]
    assert "the band holds about 5000 eigenvalues" in err and "are the matrices in consistent units" in err
    assert "check the matrices' units" in err and "--max-shifts" not in err


def test_a_cover_out_of_shifts_names_the_budget(tmp_path, capsys):
    path = write(tmp_path / "chain", 1.0)
    assert main(["cea", str(path), "--max-shifts", "2"]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "region not covered after 2 shifts" in err and "raise --per-shift (now 24) or --max-shifts (now 2)" in err
    assert np.isfinite(float(err.split("(")[1].split(" %")[0]))
