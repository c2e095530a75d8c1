"""Fourth hostile round: inputs written from the docs alone (README.md, docs/*.md), answers
checked against what the docs promise and against values computed here the plain way.

* A friction law without an ``[admissible]`` table (docs/model-files.md: "optional") still
  gets what every friction law must meet: its fitted coefficient of friction finite and
  within the reader's range [0, 2] (docs/data.md) along the application and at its steady
  state at the inputs the application visited. A fit outside is never ``ok``.
"""

import numpy as np
import pytest

import modelgen
from modelgen.data import open_procedure
from modelgen.identify import admissible
from modelgen.identify.fit import estimate, prepare

RELAX_LAW = """
[law]
name = "slip_relax"
inputs = ["v_r"]
coefficient = "mu"

[parameters]
kr = { default = 1.0, unit = "1/m", description = "relaxation per slip distance" }
mu_inf = { default = 0.4, unit = "-", description = "steady coefficient" }

[states.mu]
rate = "-kr*v_r*(mu - mu_inf)"

[measured]
mu = "mu"
v_r = "velocity"
"""


def _composed(folder, law_text: str, name: str = "slip_relax"):
    (folder / f"{name}.toml").write_text(law_text)
    (folder / "model.toml").write_text(f'[model]\nname = "hoffmann_{name}"\nmechanics = "hoffmann.toml"\n'
                                       f'friction = "{name}.toml"\n')
    return folder / "model.toml"


def _relaxing_records(path, cases, seed=0):
    """One application per (k, mu_inf): the coefficient relaxing from 0.3 towards mu_inf over
    20 s of slip at 1 m/s (100 Hz, noise 0.002); every measured value inside [0, 2]."""
    rng = np.random.default_rng(seed)
    rows = ["application,time,mu,temperature,normal_force,velocity"]
    for app, (k, level) in enumerate(cases, 1):
        t = np.arange(0, 20, 0.01)
        mu = level - (level - 0.3) * np.exp(-k * t) + rng.normal(0, 0.002, t.size)
        assert np.all((mu > 0) & (mu < 2))
        rows += [f"{app},{ti:.2f},{m:.5f},50,100,1" for ti, m in zip(t, mu)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_a_law_without_admissible_table_is_not_ok_with_a_steady_coefficient_outside_0_2(tmp_path):
    """The data never reach the law's steady level: a fit extrapolates it to 2.5, 4 and -1
    (the truths; k = 0.02 1/m, so 20 m of slip cover a third of the way). Before, each was
    ``ok`` (a law file without ``[admissible]`` had nothing checked); the physical one beside
    them (mu_inf = 0.45) stays ``ok``."""
    law = prepare(modelgen.load_model(_composed(tmp_path, RELAX_LAW)).law)
    data = _relaxing_records(tmp_path / "relax.csv", [(0.02, 2.5), (0.02, 4.0), (0.3, 0.45), (0.01, -1.0)])
    fits = [estimate(a, law) for a in open_procedure(data).applications()]
    levels = [f.params_["mu_inf"] for f in fits]
    assert [round(v, 1) for v in levels] == pytest.approx([2.5, 4.0, 0.45, -0.9], abs=0.11)
    assert [f.status_ for f in fits] == ["inadmissible", "inadmissible", "ok", "inadmissible"]
    for f, level in zip([fits[0], fits[1], fits[3]], [levels[0], levels[1], levels[3]]):
        assert "declares no [admissible] region" in f.reason_
        assert "steady coefficient of friction at the mean inputs (v_r = 1)" in f.reason_
        assert f"{level:.4g}" in f.reason_ and "outside [0, 2]" in f.reason_


def test_the_steady_coefficient_is_the_laws_own_closed_form():
    """``admissible.steady_coefficients`` against Ostermeyer's closed form
    gamma*(T0 + epsilon*|r|)/(beta + |r|) and rate-and-state's mu_0 + (a - b) ln(v/v_0), at
    input points spanning two decades."""
    ost = modelgen.load_model("hoffmann_ostermeyer").law
    p = dict(ost.defaults)
    F, v = np.full(9, 300.0), np.geomspace(1e-3, 0.2, 9)
    r = F * v
    want = p["gamma"] * (p["T0"] + p["epsilon"] * r) / (p["beta"] + r)
    got = admissible.steady_coefficients(ost, p, {"F_n": F, "v_r": v}, {"mu": 0.4, "T_p": 90.0})
    np.testing.assert_allclose(got, want, rtol=1e-10)
    rs = modelgen.load_model("hoffmann_ratestate").law
    q = dict(rs.defaults)
    v = np.geomspace(1e-4, 1e-1, 7)
    want = q["mu_0"] + (q["a"] - q["b"]) * np.log(v / q["v_0"])
    np.testing.assert_allclose(admissible.steady_coefficients(rs, q, {"v_r": v}), want, rtol=1e-9)


def test_the_coefficient_along_the_application_outside_the_range_is_named():
    rs = modelgen.load_model("hoffmann_ratestate").law
    along = np.array([0.3, 0.5, 2.4, np.nan])
    why = admissible.unphysical(rs, dict(rs.defaults), None, along=along)
    assert why == ["the fitted coefficient of friction leaves [0, 2] along the application "
                   "(from 0.3 to 2.4; 2 of 4 trace samples outside)"]


def test_a_steady_coefficient_outside_the_range_at_a_visited_input_is_named_and_undefined_ones_pass():
    """At the mean inputs (the first point) the steady coefficient must exist; at other
    visited points an undefined one (the ageing law at rest) passes, a finite one outside
    [0, 2] does not: rate-and-state with a - b = -0.5 is 0.4 at v_0 and 2.7 at v_0/100."""
    rs = modelgen.load_model("hoffmann_ratestate").law
    p = {**rs.defaults, "a": 0.01, "b": 0.51}
    v0 = p["v_0"]
    assert admissible.unphysical(rs, p, {"v_r": np.array([v0, 0.0, v0])}) == []
    why = admissible.unphysical(rs, p, {"v_r": np.array([v0, 0.0, v0 / 100])})
    assert len(why) == 1 and "inputs the application visited (v_r = 0.01) is 2.703, outside [0, 2]" in why[0]
    why = admissible.unphysical(rs, p, {"v_r": np.array([0.0, v0])})
    assert why and "at the mean inputs (v_r = 0) is not finite" in why[0]
