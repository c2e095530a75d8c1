"""A COF column that holds the friction force F_t in N instead of F_t / F_n.

Its median (tens of newtons) lies in (2, 200], and the failure said *the column looks like a
COF in percent: divide it by 100* -- followed, the file then read as a coefficient of
F_t / 100 (0.6 for a true 0.35 at 170 N), confidently wrong. The ratio to the normal force
tells the two apart: a friction force follows the normal force over the ramp (its ratio
scatters less than the column itself), a COF in percent does not; with a constant force
both readings are named."""

from __future__ import annotations

import json

import numpy as np
import pytest

from modelgen.cli import main

N = 400


def _write(path, kind):
    t = np.arange(N) * 0.01
    force = np.minimum(200.0, 20.0 + 900.0 * t) if kind != "constant" else np.full(N, 150.0)
    mu = 0.35 + 0.01 * np.sin(3 * t)
    column = mu * force if kind in ("force", "constant") else 100 * mu
    lines = ["time,application,mu,temperature,normal_force,velocity"]
    lines += [f"{t[i]:.2f},1,{float(column[i])!r},{float(40 + t[i])!r},{float(force[i])!r},2.0" for i in range(N)]
    path.write_text("\n".join(lines) + "\n")


def _reason(tmp_path, capsys, kind):
    path = tmp_path / f"{kind}.csv"
    _write(path, kind)
    assert main(["data", "info", str(path), "--json"]) == 0
    app = json.loads(capsys.readouterr().out)["applications"][0]
    assert app["status"] == "failed"
    return app["reason"]


def test_a_friction_force_column_is_not_called_a_percentage(tmp_path, capsys):
    reason = _reason(tmp_path, capsys, "force")
    assert "friction force in N" in reason and "percent" not in reason and "divide it by 100" not in reason, reason
    assert "median 0.35" in reason, reason          # the coefficient it holds, F_t / F_n


def test_a_percentage_stays_a_percentage(tmp_path, capsys):
    reason = _reason(tmp_path, capsys, "percent")
    assert "COF in percent (median 35" in reason and "friction force" not in reason, reason


@pytest.mark.parametrize("kind", ["constant"])
def test_a_constant_force_names_both_readings(tmp_path, capsys, kind):
    reason = _reason(tmp_path, capsys, kind)
    assert "COF in percent" in reason and "friction force in N" in reason and "median 0.35" in reason, reason
