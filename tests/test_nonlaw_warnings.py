"""No numpy RuntimeWarning leaks from a fit of data the law does not describe (issue 16): the
rate-and-state law fitted to the non-law rig export of ``benchmarks/nonlaw_rig.py`` (stop
brakings whose friction relaxes towards a speed- and temperature-dependent level) printed
``least_squares.py: RuntimeWarning: overflow encountered in divide`` on stderr for
applications 3 and 20: their output-error fit runs ``a`` onto its bound 0 (``a = exp(theta)``
at theta far below zero), and the relative standard error se/|a| overflows. The fit already
says why in its reason; now it is the reason alone, rel_se_a = inf."""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import pytest

import modelgen
from modelgen.data import open_procedure
from modelgen.identify.fit import fit_application, prepare

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def nonlaw(tmp_path_factory):
    spec = importlib.util.spec_from_file_location("nonlaw_rig", ROOT / "benchmarks" / "nonlaw_rig.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    path = tmp_path_factory.mktemp("nonlaw") / "nonlaw.csv"
    module.write(path, module.stop_brakings(20, seed=0))
    return {a.id: a for a in open_procedure(path).applications()}


@pytest.mark.slow
@pytest.mark.parametrize("application", [3, 20])
def test_a_parameter_on_its_bound_is_a_reason_not_a_warning(nonlaw, application):
    law = prepare(modelgen.load_model("hoffmann_ratestate").law)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        fit = fit_application(nonlaw[application], law)
    assert fit.status == "non-identifiable" and fit.strategy == "output-error"
    # started on the data's scale (docs/identification.md, *The data's units*) the fit no longer
    # runs a onto its bound on these applications; either way a is named, NaN, and no warning
    assert ("the fit ran onto the bound of a (stepped to 0)" in fit.reason
            or "a, " in fit.reason and "not determined by the data" in fit.reason), fit.reason
    assert not fit.diagnostics["rel_se_a"] <= 1.0 and np.isnan(fit.params["a"])
