"""A temperature column in kelvin read as °C (no units row, no unit in the name: 20 °C
reads as 293). Nothing in the numbers tells it from a hot disc, so it is not refused; but
read so, Ostermeyer's ``gamma T_p`` is fitted on a temperature 273.15 too high (on 20 stop
brakings of ``modelgen data synth``: P(stable) 0.60 for 0.25, 7 of 20 verdicts flipped)
with no word. An application whose every loaded sample reads 250 °C or more carries a note
now (``reader_notes``, ``data info``, the console of ``fit`` and ``run``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from modelgen.cli import main

N = 300


def _write(path, offset):
    t = np.arange(N) * 0.01
    temp = 100.0 + 20.0 * t / t[-1] + offset
    lines = ["time,application,mu,temperature,normal_force,velocity"]
    lines += [f"{t[i]:.2f},1,{0.4 + 0.002 * np.sin(7 * t[i]):.6f},{temp[i]:.4f},150,2" for i in range(N)]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("offset, noted", [(273.15, True), (0.0, False), (130.0, False)])
def test_a_temperature_that_never_reads_below_250_is_noted(tmp_path, capsys, offset, noted):
    path = tmp_path / "rig.csv"
    _write(path, offset)
    assert main(["data", "info", str(path), "--json"]) == 0
    app = json.loads(capsys.readouterr().out)["applications"][0]
    assert app["status"] == "ok"
    assert ("a column in kelvin" in app["reader_notes"]) == noted, app["reader_notes"]


def test_the_fit_console_says_it(tmp_path, capsys):
    path = tmp_path / "rig.csv"
    _write(path, 273.15)
    main(["fit", "--data", str(path), "--model", "hoffmann_coulomb", "--out", str(tmp_path / "fit")])
    out = capsys.readouterr().out
    assert "reader: 1 application: temperature at or above 250 °C at every loaded sample" in out, out
