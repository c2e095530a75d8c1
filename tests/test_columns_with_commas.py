"""A column name that holds a comma (``Fn, gefiltert`` in a semicolon-separated export)
could not be mapped: ``--columns normal_force=Fn, gefiltert`` was split at every comma and
refused ("expected NAME=COLUMN, got 'gefiltert'"), quoting did not help. An item of
``--columns`` ends at the comma before the next ``NAME=`` now, and quotes around a column
name are dropped."""

from __future__ import annotations

import numpy as np
import pytest

from modelgen.cli import main
from modelgen.data.read import parse_column_mapping


@pytest.mark.parametrize("text, expected", [
    ("mu=COF,normal_force=Fn, gefiltert", {"mu": "COF", "normal_force": "Fn, gefiltert"}),
    ('normal_force="Fn, gefiltert", mu = COF', {"normal_force": "Fn, gefiltert", "mu": "COF"}),
    ("mu=Ft/Fn=mu,", {"mu": "Ft/Fn=mu"}),
    ("mu=COF,temperature=T_disc", {"mu": "COF", "temperature": "T_disc"}),
])
def test_items_end_at_the_next_name(text, expected):
    assert parse_column_mapping(text) == expected


@pytest.mark.parametrize("text, message", [
    ("mu=COF,foo=bar", "unknown name 'foo'"), ("x", "expected NAME=COLUMN"), ("mu=a,mu=b", "given twice"),
])
def test_mistakes_are_still_named(text, message):
    from modelgen.errors import UserError

    with pytest.raises(UserError, match=message):
        parse_column_mapping(text)


def test_a_column_name_with_a_comma_is_read(tmp_path, capsys):
    t = np.arange(200) * 0.01
    lines = ["time;application;mu;temperature;Fn, gefiltert;velocity"]
    lines += [f"{t[i]:.2f};1;{0.4 + 0.001 * np.sin(i):.6f};40;{100 + i % 3};2" for i in range(200)]
    (tmp_path / "rig.csv").write_text("\n".join(lines) + "\n")
    code = main(["data", "info", str(tmp_path / "rig.csv"), "--columns", "normal_force=Fn, gefiltert", "--json"])
    out, err = capsys.readouterr()
    assert code == 0 and not err.strip(), err
    assert '"n_ok": 1' in out
