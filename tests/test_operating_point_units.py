"""The study's operating point does not depend on the units of the measurement file's columns.

A procedure whose normal force is in kN instead of N (or whose speed is in km/h) is fitted to
the same law with parameters scaled by the law's ``[similarity]`` exponents; the operating
point must then be the same, so every application's max Re and P(stable) are too. It used to
be computed with the law file's defaults taken as if in the data's units: with the force in kN
the scale factor moved by 9.6 % and an application changed its verdict.
"""

from types import SimpleNamespace

import numpy as np
import pytest

import modelgen
from modelgen.data import scaling
from modelgen.uq import operating

NAMES = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")
#: fitted laws of three applications (tribometer units: N, m/s), near the default procedure's
FITTED = [dict(alpha=9.6e-5, beta=2990.0, gamma=10.8, delta=0.08, epsilon=0.040, T0=110.9),
          dict(alpha=1.1e-4, beta=2500.0, gamma=9.7, delta=0.07, epsilon=0.045, T0=105.0),
          dict(alpha=8.0e-5, beta=3300.0, gamma=11.5, delta=0.09, epsilon=0.036, T0=116.0)]


def _procedure(force_factor: float, speed_factor: float):
    rng = np.random.default_rng(3)
    apps = [SimpleNamespace(status="ok", normal_force=force_factor * rng.uniform(300.0, 500.0, 200),
                            velocity=speed_factor * rng.uniform(1.0, 3.0, 200)) for _ in FITTED]
    c = force_factor * speed_factor                   # the matched quantity |F_n v| in the new units
    exps = modelgen.load_model("hoffmann_ostermeyer").symbolic.friction_law.similarity["exponents"]
    records = [SimpleNamespace(status="ok", params={k: p[k] * c ** exps[k]["quantity"] for k in NAMES})
               for p in FITTED]
    return apps, records


@pytest.mark.parametrize("choice", ["median", "per-application"])
def test_operating_point_is_the_same_in_kn_and_km_per_h(choice):
    model = modelgen.load_model("hoffmann_ostermeyer")
    ev = model.evaluator("numpy")
    law = model.symbolic.friction_law
    mapped, q_model = [], []
    for force, speed in ((1.0, 1.0), (1e-3, 1.0), (1.0, 3.6), (1e-3, 3.6)):
        apps, records = _procedure(force, speed)
        sim = operating.similarity(apps, model, ev, choice, records)
        assert sim.entry["law"]["source"] == "fitted median" and sim.entry["law"]["n_applications"] == 3
        mapped.append(scaling.to_model_units({k: np.array([r.params[k] for r in records]) for k in NAMES},
                                             sim.s, law))
        q_model.append(sim.q_model)
    assert np.ptp(q_model) <= 1e-10 * q_model[0]       # the model's own |F_n v_r| whatever the data's units
    for other in mapped[1:]:
        for k in NAMES:                               # the same law in the model: the same max Re
            np.testing.assert_allclose(other[k], mapped[0][k], rtol=1e-10)
    assert ev.max_real(mapped[1]) == pytest.approx(ev.max_real(mapped[0]), rel=1e-10, abs=1e-12)


def test_representative_law_is_the_median_of_the_applications_fitted_ok():
    records = [SimpleNamespace(status="ok", params=p) for p in FITTED]
    records.append(SimpleNamespace(status="inadmissible", params=dict(FITTED[0], beta=-5.0)))
    records.append(SimpleNamespace(status="ok", params=dict(FITTED[0], gamma=float("nan"))))
    law, n = scaling.representative_law(records, NAMES)
    assert n == 3
    assert law == {k: float(np.median([p[k] for p in FITTED])) for k in NAMES}
    assert scaling.representative_law([records[3]], NAMES) == (None, 0)


def test_without_a_fitted_application_the_defaults_are_used_and_said():
    model = modelgen.load_model("hoffmann_ostermeyer")
    ev = model.evaluator("numpy")
    apps, _ = _procedure(1.0, 1.0)
    sim = operating.similarity(apps, model, ev, "median", [SimpleNamespace(status="failed", params={})] * 3)
    assert sim.entry["law"]["source"] == "defaults" and "law's defaults" in sim.entry["description"]
    q_median = float(np.median([np.mean(a.normal_force * a.velocity) for a in apps]))
    assert sim.s_median == pytest.approx(scaling.mapped_operating_point(model, ev, q_median)["s"], rel=1e-12)
