"""A reference value of the operating-point sweep where the similarity's fixed point is not
found says why, in summary.json, the report and on the console (issue 16).

The sweep (``results.MODEL.reference_sensitivity``) maps every application's law with one
``s`` per ``q_ref``; where the fixed point ``s = q_model(s) / q_ref`` failed it gave
P(stable) NaN (null in summary.json) with no reason anywhere, and the report's
"P(stable) ranges from min to max" then failed on the null (a traceback, no report).
The law below is the Ostermeyer law with one more validity condition: its steady contact
temperature must lie outside a narrow gap, so the steady state at one reference value of
the sweep is not valid while the applications' own levels and the median are.
"""

from __future__ import annotations

import json
import re
import types

import numpy as np
import pytest

import modelgen
from modelgen import paths
from modelgen.cli import main
from modelgen.data import scaling
from modelgen.uq import operating

#: Hoffmann mechanics defaults (modelgen/models/hoffmann.toml) and the Ostermeyer law's
M, K1, K2, K, G, V = 1.0, 17.5, 18.0, 10.0, 9.81, 1.0
BETA, GAMMA, EPSILON, T0 = 10.0, 0.0736, 10.0, 20.0


def _gap_model(folder, centre: float, half: float):
    """Hoffmann + Ostermeyer whose steady state is not valid where |T_p - centre| <= half."""
    (folder / "hoffmann.toml").write_text((paths.models_dir() / "hoffmann.toml").read_text())
    law = (paths.models_dir() / "ostermeyer.toml").read_text().replace('name = "ostermeyer"',
                                                                       'name = "ostermeyer_gap"', 1)
    law += (f'\n[[validity]]\ncondition = "abs(T_p - {centre!r}) > {half!r}"\n'
            f'reason = "contact temperature in the gap {centre - half:g}-{centre + half:g} C"\n')
    (folder / "gap.toml").write_text(law)
    (folder / "m_gap.toml").write_text('[model]\nname = "m_gap"\nmechanics = "hoffmann.toml"\n'
                                       'friction = "gap.toml"\n')
    return folder / "m_gap.toml"


def _fixed_point(q_ref: float) -> float:
    """s by hand: at the fixed point the model's coefficient is the law's steady value at
    q_ref; Hoffmann statics K11 x1 + (K12 + mu k2) x2 = 0, K21 x1 + K22 x2 = -m g; s = |F_n v| / q_ref."""
    mu = GAMMA * (T0 + EPSILON * q_ref) / (BETA + q_ref)
    x2 = np.linalg.solve([[K1 + K / 2, -K / 2 + mu * K2], [-K / 2, K2 + K / 2]], [0.0, -M * G])[1]
    return -K2 * x2 * V / q_ref


def test_a_sweep_point_without_fixed_point_keeps_its_reason(tmp_path):
    model = modelgen.load_model(_gap_model(tmp_path, 193.0, 2.0))
    ev = model.evaluator("reference")
    levels = np.array([10.0, 13.0, 17.0, 22.0, 30.0])      # T_p0 = T0 + epsilon q: 120 ... 320 C, median 190 C
    apps = [types.SimpleNamespace(status="ok", normal_force=np.array([q, q]), velocity=np.array([1.0, 1.0]))
            for q in levels]
    sim = operating.similarity(apps, model, ev, "median")
    law = model.law
    names = tuple(law.parameter_names)
    rng = np.random.default_rng(1)
    raw = {k: float(model.parameters[k]) * np.exp(0.05 * rng.standard_normal(levels.size)) for k in names}
    records = [types.SimpleNamespace(params={k: raw[k][i] for k in names}) for i in range(levels.size)]
    nominal = ev.max_real(scaling.to_model_units(raw, sim.s, law))
    ms = types.SimpleNamespace(model=model, evaluator=ev, nominal=nominal, records=records, parameter_names=names)
    sweep = operating.reference_sweep(ms, sim)

    grid = np.asarray(sweep["q_ref"])
    np.testing.assert_allclose(grid, np.unique(np.concatenate([np.geomspace(10, 30, 13), [17.0]])), rtol=1e-12)
    inside = np.abs(T0 + EPSILON * grid - 193.0) <= 2.0        # the steady temperature at the fixed point
    assert inside.sum() == 1 and grid[inside][0] == pytest.approx(10 * 3 ** 0.5)
    k = int(np.flatnonzero(inside)[0])
    assert sweep["n_without_operating_point"] == 1
    assert [bool(r) for r in sweep["reasons"]] == list(inside)
    assert "contact temperature in the gap 191-195 C" in sweep["reasons"][k]
    assert np.isnan(sweep["p_stable"][k]) and sweep["n_valid"][k] is None and np.isnan(sweep["s"][k])
    # every other point: the fixed point by hand and P(stable) counted here
    for j in np.flatnonzero(~inside):
        s = _fixed_point(grid[j])
        assert sweep["s"][j] == pytest.approx(s, rel=1e-10)
        x = ev.max_real(scaling.to_model_units(raw, np.full(levels.size, s), law))
        assert sweep["p_stable"][j] == pytest.approx(np.mean(x < 0), abs=1e-12) and sweep["n_valid"][j] == 5
    assert sweep["note"] == (f"no operating point under the similarity map at 1 of {grid.size} reference values of "
                             f"abs(r) (q_ref = 17.32: {sweep['reasons'][k]}); P(stable) is not given there")


def test_a_sweep_of_only_found_points_has_no_note():
    assert operating.failed_points_note([1.0, 2.0], ["", ""]) == ""
    note = operating.failed_points_note(np.arange(6.0), ["", "a", "b", "c", "d", ""], "v_r")
    assert note == ("no operating point under the similarity map at 4 of 6 reference values of v_r (q_ref = 1: a; "
                    "q_ref = 2: b; q_ref = 3: c; and 1 more (summary.json reasons)); P(stable) is not given there")


@pytest.mark.slow
def test_the_study_says_where_the_sweep_has_no_operating_point(tmp_path, capsys):
    """End to end: summary.json, the report (which failed before on the null P(stable)) and
    the console. Eight applications of ``modelgen data synth --seed 3 --duration 10``: their
    levels 170 ... 696 W put the sweep's third reference value at 214.9 W. The gap is placed
    at the steady contact temperature there of the law the operating point is computed with
    (the procedure's identified law, read from a first study whose gap no state reaches)."""
    from modelgen.data import synthesize

    data = tmp_path / "procedure.csv"
    synthesize(data, n_applications=8, seed=3, duration=10.0)
    first = tmp_path / "first"
    assert main(["run", "--data", str(data), "--models", str(_gap_model(tmp_path, -1e4, 10.0)), "--out", str(first),
                 "--bootstrap", "20", "--identification-draws", "0", "--quiet"]) == 0
    result = json.loads((first / "summary.json").read_text())["results"]["m_gap"]
    law = result["similarity"]["law"]["parameters"]
    q3 = result["reference_sensitivity"]["q_ref"][2]
    centre = round(law["T0"] + law["epsilon"] * q3, 2)           # T_p0 at the fixed point, law's steady state
    half = 0.25 * law["epsilon"] * (q3 - result["reference_sensitivity"]["q_ref"][1])   # the neighbours outside
    model = _gap_model(tmp_path, centre, half)
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["run", "--data", str(data), "--models", str(model), "--out", str(out),
                 "--bootstrap", "100", "--identification-draws", "50"]) == 0
    console = capsys.readouterr().out
    ref = json.loads((out / "summary.json").read_text())["results"]["m_gap"]["reference_sensitivity"]
    assert ref["n_without_operating_point"] == 1 and ref["p_stable"][2] is None and ref["n_valid"][2] is None
    assert ref["q_ref"][2] == pytest.approx(214.888, rel=1e-4)
    assert f"contact temperature in the gap {centre - half:g}-{centre + half:g} C" in ref["reasons"][2]
    assert all(r == "" for i, r in enumerate(ref["reasons"]) if i != 2)
    assert all(p is not None for i, p in enumerate(ref["p_stable"]) if i != 2)
    assert f"m_gap: warning: reference sweep: {ref['note']}" in console
    text = re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", (out / "report.html").read_text()))
    assert "Not every reference value has an operating point" in text
    assert ref["note"] in text
