"""The unit notes (a speed above 60 m/s, a temperature in kelvin, a time column in
milliseconds) name the file's column where a plain file maps it (``--columns``); read through
a reading profile they named the standard signal ("the velocity column", ``velocity = {
column = ..., unit = "km/h" }``), a name the export does not have. They name the export's
column as the profile maps it now."""

from __future__ import annotations

import json

import numpy as np

from modelgen.cli import main
from modelgen.data import open_profiled

N = 300

PROFILE = """
[profile]
name = "dyno_export"
description = "an export whose columns have the rig's names"

[file]
separator = ";"
pattern = "*.csv"

[applications]
split = "file"

[columns]
time = { column = "Zeit", unit = "s" }
mu = { column = "Reibwert" }
normal_force = { column = "Kraft", unit = "N" }
velocity = { column = "Geschw" }
temperature = { column = "Scheibe" }
"""


def _export(path, step=0.01, speed=100.0, temperature=100.0):
    """One braking: a stop from ``speed`` (km/h written, read as m/s), at ``temperature``."""
    t = np.arange(N) * step
    v = speed * (1.0 - 0.9 * np.arange(N) / (N - 1))
    lines = ["Zeit;Reibwert;Kraft;Geschw;Scheibe"]
    lines += [f"{t[i]:.3f};{0.4 + 0.002 * np.sin(0.07 * i):.6f};150;{v[i]:.6f};{temperature + 0.01 * i:.3f}"
              for i in range(N)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _notes(tmp_path, profile_text=PROFILE, **kw) -> str:
    tmp_path.mkdir(parents=True, exist_ok=True)
    profile = tmp_path / "dyno.toml"
    profile.write_text(profile_text)
    folder = tmp_path / "exports"
    folder.mkdir()
    _export(folder / "run1.csv", **kw)
    (summary,) = open_profiled(profile, folder).index
    return summary.decisions()["reader_notes"]


def test_the_km_h_note_names_the_exports_column(tmp_path):
    note = _notes(tmp_path)
    assert note.startswith("sliding speed above 60 m/s"), note
    assert "the velocity column 'Geschw' read in m/s" in note
    assert 'velocity = { column = "Geschw", unit = "km/h" }' in note
    assert "the velocity column read" not in note and "column = ..." not in note


def test_the_kelvin_and_time_notes_name_the_exports_columns(tmp_path):
    note = _notes(tmp_path, step=10.0, speed=2.0, temperature=373.15)      # ms read as s, K as °C
    assert "sampling step 10 s (0.1 Hz), the time column 'Zeit' read in seconds" in note, note
    assert "°C at every loaded sample, the temperature column 'Scheibe' read in °C" in note, note
    assert "the time column read" not in note and "the temperature column read" not in note


def test_data_info_with_the_profile_says_it(tmp_path, capsys):
    profile = tmp_path / "dyno.toml"
    profile.write_text(PROFILE)
    _export(tmp_path / "run1.csv")
    assert main(["data", "info", str(tmp_path / "run1.csv"), "--profile", str(profile), "--json"]) == 0
    (app,) = json.loads(capsys.readouterr().out)["applications"]
    assert "the velocity column 'Geschw' read in m/s" in app["reader_notes"]


def test_a_unit_the_profile_declares_is_named_not_advised_again(tmp_path):
    """A column the profile already declares in km/h that still reads above 60 m/s (300 km/h
    written: 83 m/s) was told it is 'read in m/s' and advised the very profile line it has. The
    note says the unit declared and asks to check it; a declared unit that is the reader's own
    (m/s) keeps the advice."""
    declared = PROFILE.replace('velocity = { column = "Geschw" }', 'velocity = { column = "Geschw", unit = "km/h" }')
    note = _notes(tmp_path / "kmh", declared, speed=300.0)
    assert note.startswith("sliding speed above 60 m/s"), note
    assert ("the velocity column 'Geschw' read in 'km/h' as the reading profile declares and converted to m/s: "
            "check the unit it declares") in note, note
    assert "read in m/s" not in note and 'unit = "km/h" }' not in note
    same = PROFILE.replace('velocity = { column = "Geschw" }', 'velocity = { column = "Geschw", unit = "m/s" }')
    note = _notes(tmp_path / "ms", same)
    assert "the velocity column 'Geschw' read in m/s" in note and 'unit = "km/h" }' in note, note
    kelvin = PROFILE.replace('temperature = { column = "Scheibe" }', 'temperature = { column = "Scheibe", unit = "K" }')
    note = _notes(tmp_path / "k", kelvin, step=10.0, speed=2.0, temperature=700.0)   # 700 K: 427 °C
    assert "the temperature column 'Scheibe' read in 'K' as the reading profile declares" in note, note
    assert "the time column 'Zeit' read in seconds: a column in milliseconds" in note, note
