"""The frozen-friction limit and the comparison do not depend on the order of ``--models``
(issue 16).

The frozen-friction limit of a law with states (``time_scale_sweep.frozen_limit``, the
``mu0``/``max_re_frozen`` columns, the decomposition) was taken from the *first*
constant-coefficient model of ``--models`` that shares the law's mechanics, and the
comparison's pair from the first law without states: ``--models hoffmann3_coulomb,
hoffmann_coulomb,hoffmann_ostermeyer`` compared the 3-DOF Coulomb model (other mechanics:
no decomposition) where ``hoffmann_coulomb,hoffmann3_coulomb,hoffmann_ostermeyer`` gave
one, and of two Coulomb models on the same mechanics the first named the source. The rule
is now declared (:func:`modelgen.uq.addons.comparison_pair`, the frozen limit from the
constant-coefficient models in the order of their names).
"""

from __future__ import annotations

import csv
import itertools
import json
import shutil
from pathlib import Path

import pytest

import modelgen
from modelgen.cli import main
from modelgen.data import synthesize
from modelgen.uq.addons import comparison_pair


def test_the_pair_follows_a_rule_not_the_order():
    states = {"hoffmann3_coulomb": 0, "zz_coulomb": 0, "hoffmann_coulomb": 0, "stribeck": 0,
              "ratestate": 1, "ostermeyer_b": 2, "ostermeyer_a": 2}

    def allows(plain, rich):                 # the constant coefficients on the rich law's mechanics
        return plain in ("zz_coulomb", "hoffmann_coulomb") and rich == "ostermeyer_a"

    pairs = {comparison_pair(dict(order), allows) for order in itertools.permutations(states.items())}
    assert pairs == {("hoffmann_coulomb", "ostermeyer_a")}
    # nothing allows the decomposition: the law without states whose name sorts first
    assert comparison_pair(states) == ("hoffmann3_coulomb", "ostermeyer_a")
    assert comparison_pair({"b": 0, "a": 0}) == ("a", None)
    assert comparison_pair({}) == (None, None)


def _numbers(folder: Path) -> tuple[dict, list]:
    summary = json.loads((folder / "summary.json").read_text())
    kept = {k: v for k, v in summary.items() if k not in ("provenance", "outputs")}
    with open(folder / "applications.csv", newline="") as f:
        rows = sorted(tuple(sorted(r.items())) for r in csv.DictReader(f))
    return kept, rows


def _differences(a, b, prefix=""):
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _differences(a.get(k), b.get(k), f"{prefix}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{prefix}[{i}]")]
    return [] if a == b else [f"{prefix}: {a!r} != {b!r}"]


@pytest.mark.slow
def test_permuting_the_models_changes_no_number(tmp_path):
    """Two Coulomb models on the Hoffmann mechanics (the shipped one and a copy named
    ``zz_coulomb``), the 3-DOF Coulomb model and the Ostermeyer law, in two orders: every
    entry of summary.json and every row of applications.csv is the same."""
    data = tmp_path / "procedure.csv"
    synthesize(data, n_applications=8, seed=3, duration=10.0)
    shipped = Path(modelgen.__file__).parent / "models"
    for name in ("hoffmann.toml", "coulomb.toml"):
        shutil.copy(shipped / name, tmp_path / name)
    copy = tmp_path / "zz_coulomb.toml"
    copy.write_text((shipped / "hoffmann_coulomb.toml").read_text().replace('name = "hoffmann_coulomb"',
                                                                           'name = "zz_coulomb"'))
    orders = {"a": f"{copy},hoffmann3_coulomb,hoffmann_ostermeyer,hoffmann_coulomb",
              "b": f"hoffmann_ostermeyer,hoffmann_coulomb,hoffmann3_coulomb,{copy}"}
    out = {}
    for key, models in orders.items():
        folder = tmp_path / key
        assert main(["run", "--data", str(data), "--models", models, "--out", str(folder), "--quiet",
                     "--bootstrap", "100", "--identification-draws", "50"]) == 0
        out[key] = _numbers(folder)
    (sa, ra), (sb, rb) = out["a"], out["b"]
    assert _differences(sa, sb) == []
    assert ra == rb
    frozen = sa["results"]["hoffmann_ostermeyer"]["time_scale_sweep"]["frozen_limit"]
    assert "(hoffmann_coulomb)" in frozen["source"]
    assert sa["comparison"]["models"] == ["hoffmann_coulomb", "hoffmann_ostermeyer"]
    assert sa["comparison"]["decomposition"]["available"]
