"""Units rig exports write that pint does not read as meant.

* A column name ending in a **square-bracketed** text pint does not read (``Normalkraft [kp]``,
  ``v [km/std]``) was taken as part of the name and the values read in the reader's unit: a
  force in kilopond read 9.81 times too small, a speed in km/h 3.6 times too large, with no
  word (a units row with the same text was refused). Square brackets hold a unit (DIN 1313):
  refused now, in one line; in round brackets such a text is still part of the name.
* German spellings are read as the unit they name: ``Sek.`` (s), ``kp`` (kilopond),
  ``km/std``, ``grd C``, ``U/min`` (pint read ``U`` as an enzyme unit).
* A profile's rotational speed in a unit that names no angle (``1/min``, as DIN writes a
  Drehzahl, ``Hz``) times a radius was converted as ``n r``: a sliding speed 2 pi times too
  small. Refused in one line asking for ``rpm`` or ``rad/s``.
"""

from __future__ import annotations

import numpy as np
import pytest

from modelgen.cli import main
from modelgen.data import open_profiled

N = 300


def _plain(path, names):
    t = np.arange(N) * 0.01
    cols = {"time": t, "application": np.ones(N, dtype=int), "mu": 0.4 + 0.01 * np.sin(t),
            "temperature": 50 + t, "normal_force": np.full(N, 10.0), "velocity": np.full(N, 2.0)}
    header = ",".join(names.get(k, k) for k in cols)
    rows = "\n".join(",".join(repr(float(cols[k][i])) if k != "application" else "1" for k in cols) for i in range(N))
    path.write_text(header + "\n" + rows + "\n", encoding="utf-8")


@pytest.mark.parametrize("name, column, refused", [
    ("normal_force", "Normalkraft [kp]", True),      # kilopond: 9.80665 N
    ("velocity", "v [km/std]", True),
    ("normal_force", "Fn [Kanal 1]", True),          # not a unit at all, in square brackets
    ("time", "Zeit [Sek.]", False),
    ("temperature", "T [grd C]", False),
    ("temperature", "T (Scheibe)", False),           # round brackets: part of the name
])
def test_a_square_bracketed_unit_is_never_read_as_the_readers(tmp_path, capsys, name, column, refused):
    path = tmp_path / "rig.csv"
    _plain(path, {name: column})
    code = main(["data", "info", str(path), "--columns", f"{name}={column}"])
    err = capsys.readouterr().err.strip().splitlines()
    if refused:
        assert code == 2 and len(err) == 1 and repr(column) in err[0] and "by its name" in err[0], err
    else:
        assert code == 0 and not err, err


PROFILE = """
[file]
separator = ","
[applications]
split = "file"
[columns]
time = {{ column = "t", unit = "Sek." }}
mu = {{ column = "f" }}
normal_force = {{ column = "F", unit = "kp" }}
velocity = {{ column = "n", unit = "{unit}", scale = "0.15 m" }}
"""


def _export(path):
    t = np.arange(N) * 0.01
    rows = "\n".join(f"{float(t[i])!r},0.4,{10.0 + i % 3},{600.0 + i % 5}" for i in range(N))
    path.write_text("t,f,F,n\n" + rows + "\n")
    return t


@pytest.mark.parametrize("unit", ["rpm", "U/min"])
def test_german_spellings_in_a_profile_are_converted(tmp_path, unit):
    _export(tmp_path / "a.csv")
    (tmp_path / "p.toml").write_text(PROFILE.format(unit=unit))
    app = next(open_profiled(str(tmp_path / "p.toml"), str(tmp_path / "a.csv")).applications(analysed=False))
    i = np.arange(N)
    assert np.allclose(app.normal_force, (10.0 + i % 3) * 9.80665, rtol=1e-15)
    assert np.allclose(app.velocity, 2 * np.pi * 0.15 * (600.0 + i % 5) / 60, rtol=1e-14)
    assert np.allclose(app.time, np.arange(N) * 0.01, rtol=1e-15)


@pytest.mark.parametrize("unit", ["1/min", "min-1", "Hz"])
def test_a_frequency_times_a_radius_is_refused(tmp_path, capsys, unit):
    _export(tmp_path / "a.csv")
    (tmp_path / "p.toml").write_text(PROFILE.format(unit=unit))
    code = main(["data", "info", "--profile", str(tmp_path / "p.toml"), str(tmp_path / "a.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and repr(unit) in err[0] and "'rpm'" in err[0], err
