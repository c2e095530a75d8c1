"""A time column the export rounded coarser than the sampling (0.1 s at 100 Hz: nine of
ten stamps repeat) failed every application "time stamp repeated at row 2 (578 time(s))"
and the file "no usable application (reasons: time stamp repeated at row N ×6)": true, but
not the cause. A repeated stamp in more than 10 % of the steps now says that the column's
resolution is coarser than the sampling; an isolated repeated stamp says what it said."""

from __future__ import annotations

import json

import numpy as np
import pytest

from modelgen.cli import main

N = 300


def _write(path, decimals, repeat_at=None):
    t = np.round(np.arange(N) * 0.01, decimals)
    if repeat_at is not None:
        t[repeat_at] = t[repeat_at - 1]
    lines = ["time,application,mu,temperature,normal_force,velocity"]
    lines += [f"{float(t[i])!r},1,{0.4 + 0.002 * np.sin(i / 9):.6f},50,150,2" for i in range(N)]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("decimals, repeat_at, coarse", [(1, None, True), (2, 100, False)])
def test_a_rounded_time_column_is_named_as_the_cause(tmp_path, capsys, decimals, repeat_at, coarse):
    path = tmp_path / "rig.csv"
    _write(path, decimals, repeat_at)
    assert main(["data", "info", str(path), "--json"]) == 0
    app = json.loads(capsys.readouterr().out)["applications"][0]
    assert app["status"] == "failed" and app["reason"].startswith("time stamp repeated at row "), app["reason"]
    hint = "the time column is coarser than the sampling (269 of 299 steps 0, resolution 0.1 s"
    assert (hint in app["reason"]) == coarse, app["reason"]
    if coarse:
        code = main(["fit", "--data", str(path), "--model", "hoffmann_coulomb", "--out", str(tmp_path / "f")])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and "the time column is coarser than the sampling ×1" in err[-1], err
