"""Invariants over every fit the test suite made (this module runs last: file order).

No application is ``ok`` with a NaN parameter, or with a parameter outside the bounds its
shipped law file declares admissible, whatever the strategy or law. It first fits every
shipped law to a small procedure that excites it, where most fits must be ``ok``.
"""

from __future__ import annotations

import math

import numpy as np

from conftest import FITS
from lawdata import law_procedure
from modelgen import load_model
from modelgen.identify.fit import fit_application, prepare
from modelgen.model import shipped_models


def _fit_every_shipped_law() -> list[str]:
    """Every shipped law fitted to a small procedure that excites it; the statuses."""
    statuses = []
    for name in shipped_models():
        law = prepare(load_model(name).law)
        kind, speeds = ("steps", (0.5, 1.0, 2.0)) if law.states and law.inputs == ("v_r",) else ("stop", (3.0, 6.0))
        apps, _ = law_procedure(name, kind, n_apps=2, seed=5, duration=8.0, speeds=speeds)
        statuses += [fit_application(app, law).status for app in apps]
    return statuses


def test_no_ok_fit_has_a_nan_parameter():
    # the share of ok fits is judged on procedures made to excite each law, not on whatever
    # the files that ran before in this process fitted (hostile inputs fail on purpose)
    statuses = _fit_every_shipped_law()
    assert np.mean([status == "ok" for status in statuses]) > 0.5, statuses
    assert FITS, "no fit recorded"
    bad = [(law, params) for law, status, params, _ in FITS
           if status == "ok" and not all(math.isfinite(v) for v in params.values())]
    assert not bad, bad[:5]
    # and the statuses are the documented ones
    assert {status for _, status, _, _ in FITS} <= {"ok", "non-identifiable", "inadmissible", "failed"}
    bounds = {}
    for name in shipped_models():
        law = load_model(name).law
        bounds[law.name] = law.admissible.get("bounds", {})
    outside = [(law, params) for law, status, params, _ in FITS if status == "ok" and law in bounds
               and any(not lo <= params.get(p, lo) <= hi for p, (lo, hi) in bounds[law].items())]
    assert not outside, outside[:5]
