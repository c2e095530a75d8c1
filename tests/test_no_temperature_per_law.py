"""An application whose temperature channel recorded nothing (every loaded sample empty or
NaN) failed in the reader, 'no temperature value in the loaded phase', for every law: the
Coulomb study, which reads only the COF, lost it too. The temperature is a signal only some
laws read: such an application is read without it (noted), each law that reads it fails
naming it, the others are fitted."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from modelgen.cli import main

N = 300


def _write(path, temperature=True):
    t = np.arange(N) * 0.01
    head = "time,application,mu,temperature,normal_force,velocity" if temperature else \
        "time,application,mu,normal_force,velocity"
    lines = [head]
    for app in (1, 2):
        for i in range(N):
            mu = 0.4 + 0.01 * app + 0.002 * np.sin(7 * t[i])
            temp = ("nan," if app == 1 else f"{100 + 0.1 * i:.3f},") if temperature else ""
            lines.append(f"{t[i]:.2f},{app},{mu:.6f},{temp}150,2")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_the_reader_keeps_the_application_and_notes_it(tmp_path, capsys):
    assert main(["data", "info", str(_write(tmp_path / "r.csv")), "--json"]) == 0
    apps = json.loads(capsys.readouterr().out)["applications"]
    assert [a["status"] for a in apps] == ["ok", "ok"]
    assert apps[0]["reader_notes"].startswith("no temperature value in the loaded phase")
    assert apps[1]["reader_notes"] == ""


def test_coulomb_is_fitted_and_a_temperature_law_fails_naming_it(tmp_path, capsys):
    path = _write(tmp_path / "r.csv")
    for model in ("hoffmann_coulomb", "hoffmann_ostermeyer"):
        main(["fit", "--data", str(path), "--model", model, "--out", str(tmp_path / model), "-q"])
    capsys.readouterr()
    coulomb = list(csv.DictReader((tmp_path / "hoffmann_coulomb" / "parameters.csv").open()))
    assert [r["status"] for r in coulomb] == ["ok", "ok"]
    # the mean COF of application 1 as written: 0.41 + 0.002 sin(7 t) over its 300 samples
    t = np.arange(N) * 0.01
    assert float(coulomb[0]["mu"]) == pytest.approx(np.mean(0.41 + 0.002 * np.sin(7 * t)), abs=1e-6)
    oster = list(csv.DictReader((tmp_path / "hoffmann_ostermeyer" / "parameters.csv").open()))
    assert oster[0]["status"] == "failed"
    assert oster[0]["reason"].startswith("the law reads temperature, which the data do not hold for this application")
    assert oster[1]["status"] != "failed" or "temperature" not in oster[1]["reason"]


def test_a_file_without_the_column_is_read_without_it(tmp_path, capsys):
    """Refused before ('missing column temperature'); read without it now, every application
    noted (tests/test_no_temperature_column.py)."""
    assert main(["data", "info", str(_write(tmp_path / "r.csv", temperature=False)), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["absent_columns"] == ["temperature"] and info["n_ok"] == 2
    assert all(a["reader_notes"].startswith("no temperature column in the file") for a in info["applications"])
