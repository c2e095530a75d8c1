"""``summary.json`` counted the failure reasons (``failure_reasons``: reason -> count) without
naming the applications, which ``applications.csv`` and the report do. Beside each count the
ids now stand in ``failure_applications`` (reason -> {"ids": the first 20, "n_more": the
rest}), in ``results.MODEL`` and in the reader's ``data.info``; the counts are unchanged."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from modelgen.cli import main
from modelgen.data import reasons

N = 150


def _write(path, n_apps, empty_mu=(), no_temperature=()):
    t = np.arange(N) * 0.01
    lines = ["time,application,mu,temperature,normal_force,velocity"]
    for app in range(1, n_apps + 1):
        for i in range(N):
            mu = "" if app in empty_mu else f"{0.4 + 0.002 * np.sin(7 * t[i] + app):.6f}"
            temp = "nan" if app in no_temperature else f"{100 + 0.1 * i:.3f}"
            lines.append(f"{app * 10 + t[i]:.2f},{app},{mu},{temp},150,{2 + 0.1 * (app % 3)}")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_the_reader_names_the_failed_applications_bounded(tmp_path, capsys):
    failed = list(range(3, 28))                       # 25 applications without a COF
    path = _write(tmp_path / "r.csv", 30, empty_mu=failed)
    assert main(["data", "info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    kind = "no mu value in the loaded phase"
    assert info["failure_reasons"] == {kind: 25}
    assert info["failure_applications"] == {kind: {"ids": failed[:reasons.NAMED_IDS], "n_more": 5}}


@pytest.mark.slow
def test_the_study_names_them_as_applications_csv_does(tmp_path, capsys):
    path = _write(tmp_path / "r.csv", 6, no_temperature=(2, 5))
    out = tmp_path / "run"
    assert main(["run", "--data", str(path), "--out", str(out), "-q"]) == 0
    capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader((out / "applications.csv").open()))
    for model, result in summary["results"].items():
        named = result["failure_applications"]
        assert {k: len(v["ids"]) + v["n_more"] for k, v in named.items()} == result["failure_reasons"]
        from_csv: dict = {}
        for row in rows:
            if row["model"] == model and row["status"] not in ("ok",) and row["reason"] in named:
                from_csv.setdefault(row["reason"], []).append(int(row["application"]))
        assert {k: v["ids"] for k, v in named.items()} == from_csv
    oster = summary["results"]["hoffmann_ostermeyer"]["failure_applications"]
    reason = next(k for k in oster if k.startswith("the law reads temperature"))
    assert oster[reason] == {"ids": [2, 5], "n_more": 0}
    assert summary["results"]["hoffmann_coulomb"]["failure_applications"] == {}


def test_kinds_are_counted_once_per_application():
    pairs = [("negative normal force: -5 at row 3; negative normal force: -4 at row 9", 4),
             ("too short: 50 sample(s), need at least 100", 7), ("negative normal force: -1 at row 2", 9)]
    assert reasons.reason_applications(pairs) == {"negative normal force": {"ids": [4, 9], "n_more": 0},
                                          "too short": {"ids": [7], "n_more": 0}}
