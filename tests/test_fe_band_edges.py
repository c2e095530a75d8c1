"""A band edge placed exactly at an eigenvalue (its Im as printed, or within its accuracy)
holds it: the bounds are closed, and the last bit of a re-solve decided it before. Checked
against scipy's QZ of the companion pencil written here."""

import numpy as np
import pytest

from fe_reference import qz

import modelgen
from modelgen.fe.cea import CEAOptions
from modelgen.fe.example import write_example

FLUTTER = {"kappa_R": 1.5, "mu": 0.5}


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    return modelgen.load_model(write_example(tmp_path_factory.mktemp("fe_edges"))["coulomb"])


@pytest.mark.parametrize("dense_below", [0, 10**6])
def test_an_eigenvalue_on_a_band_edge_is_in_the_band(model, dense_below):
    ev = model.evaluator(options=CEAOptions(dense_below=dense_below))
    exact = qz(*(X[0] for X in model.evaluator().matrices(FLUTTER)))
    re_lo, re_hi, im_lo, im_hi = model.region
    exact = exact[(exact.real > re_lo) & (exact.imag >= im_lo) & (exact.imag <= im_hi)]
    whole = ev.solve(FLUTTER)[0]
    lam = whole.eigenvalues   # the band's eigenvalues as printed, each against QZ
    assert lam.size == exact.size and max(np.abs(exact - v).min() / abs(v) for v in lam) < 1e-9
    top = lam[np.argmax(lam.real)]
    assert top.real > 2.0  # flutter: the band's fastest-growing mode
    stable = lam[(lam.real < -1) & (lam.imag > 1000)]
    low = stable[np.argmin(stable.imag)]
    for region, wanted in (((re_lo, re_hi, im_lo, top.imag * (1 - 1e-13)), top),    # upper edge at the mode
                           ((re_lo, re_hi, low.imag * (1 + 1e-13), im_hi), low),    # lower edge at a stable one
                           ((re_lo, re_hi, top.imag * (1 + 1e-13), top.imag * (1 + 2e-13)), top)):  # a line
        result = ev.solve(FLUTTER, region=region)[0]
        assert result.complete
        found = result.eigenvalues
        assert found.size and np.abs(found - wanted).min() < 1e-9 * abs(wanted), (region, wanted)
        if wanted is top:
            assert found.real.max() == pytest.approx(top.real, rel=1e-8)
    assert np.all(lam.imag >= 0)  # a bound at Im = 0 takes one member of a pair, as before
