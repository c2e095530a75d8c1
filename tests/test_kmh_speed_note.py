"""A speed column in km/h in a plain file (no units row, no unit in the name): an AK-master
dynamometer writes vehicle speeds of 40-200 km/h, and read as m/s a speed of 100 km/h is
100 m/s, faster than any brake disc slides (a 400 km/h train's disc: about 60 m/s). Only
speeds above 200 m/s were noted; an application whose sliding speed (95th percentile of the
loaded phase) reads above 60 m/s carries a note now (``reader_notes``, ``data info``, the
console of ``fit``), and one of 40 "m/s" (40 km/h) still gets none: it is a plausible speed."""

from __future__ import annotations

import json

import numpy as np

from modelgen.cli import main

N = 300
#: one application per speed as written (km/h): 40 reads as a plausible 40 m/s
SPEEDS = (40.0, 100.0, 200.0, 250.0)


def _write(path, speeds=SPEEDS):
    t = np.arange(N) * 0.01
    lines = ["time,application,mu,temperature,normal_force,velocity"]
    for app, v0 in enumerate(speeds, start=1):
        v = v0 * (1.0 - 0.9 * t / t[-1])            # a stop braking to a tenth of its start speed
        lines += [f"{t[i]:.2f},{app},{0.4 + 0.002 * np.sin(7 * t[i]):.6f},{100 + 0.1 * i:.4f},150,{v[i]:.6f}"
                  for i in range(N)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _notes(capsys, path):
    assert main(["data", "info", str(path), "--json"]) == 0
    return [a["reader_notes"] for a in json.loads(capsys.readouterr().out)["applications"]]


def test_a_speed_above_60_m_s_names_km_h_and_the_way_to_read_it(tmp_path, capsys):
    notes = _notes(capsys, _write(tmp_path / "ak.csv"))
    assert notes[0] == ""                                     # 40 km/h: 95th percentile 38 "m/s"
    for note in notes[1:3]:                                   # 100 and 200 km/h: 95 and 190 "m/s"
        assert note.startswith("sliding speed above 60 m/s") and 'unit = "km/h"' in note, note
    assert notes[3].startswith("sliding speed above 200 m/s")   # the note beyond any brake, as before


def test_the_fit_console_and_table_say_it(tmp_path, capsys):
    path = _write(tmp_path / "ak.csv", (100.0, 120.0))
    out_dir = tmp_path / "fit"
    main(["fit", "--data", str(path), "--model", "hoffmann_coulomb", "--out", str(out_dir), "-q"])
    out = capsys.readouterr().out
    assert "reader: 2 applications: sliding speed above 60 m/s" in out, out
    table = (out_dir / "parameters.csv").read_text()
    assert table.count("sliding speed above 60 m/s") == 2


def test_plausible_speeds_get_no_note(tmp_path, capsys):
    assert _notes(capsys, _write(tmp_path / "ms.csv", (2.0, 15.0, 55.0))) == ["", "", ""]


def test_the_note_names_the_column_as_mapped(tmp_path, capsys):
    """Read through ``--columns velocity=Speed_kmh`` the note said "the velocity column", a
    name the file does not have; it names the file's column, in the reading profile's line too."""
    path = _write(tmp_path / "ak.csv", (100.0,))
    path.write_text(path.read_text().replace("normal_force,velocity", "normal_force,Speed_kmh", 1))
    assert main(["data", "info", str(path), "--columns", "velocity=Speed_kmh", "--json"]) == 0
    (note,) = [a["reader_notes"] for a in json.loads(capsys.readouterr().out)["applications"]]
    assert note.startswith("sliding speed above 60 m/s"), note
    assert "the velocity column 'Speed_kmh' read in m/s" in note
    assert 'velocity = { column = "Speed_kmh", unit = "km/h" }' in note
    assert "the velocity column read" not in note
    # the documented name: the note as it was
    assert _notes(capsys, _write(tmp_path / "plain.csv", (100.0,)))[0].count("the velocity column read in m/s") == 1


def test_the_time_and_temperature_notes_name_the_column_as_mapped(tmp_path, capsys):
    """The other unit notes likewise: a time column in milliseconds, a temperature in kelvin."""
    t = np.arange(N) * 10.0                               # a 100 Hz logger in ms, read as seconds
    lines = ["t_ms,application,mu,T_K,normal_force,velocity"]
    lines += [f"{t[i]:.1f},1,{0.4 + 0.002 * np.sin(7 * i):.6f},{373.15 + 0.01 * i:.3f},150,2" for i in range(N)]
    path = tmp_path / "rig.csv"
    path.write_text("\n".join(lines) + "\n")
    assert main(["data", "info", str(path), "--columns", "time=t_ms,temperature=T_K", "--json"]) == 0
    (note,) = [a["reader_notes"] for a in json.loads(capsys.readouterr().out)["applications"]]
    assert "sampling step 10 s (0.1 Hz), the time column 't_ms' read in seconds" in note, note
    assert "°C at every loaded sample, the temperature column 'T_K' read in °C" in note, note
