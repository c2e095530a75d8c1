"""A reduced model answers only in the region its snapshot solves searched.

The 300-DOF chain of ``test_fe_accuracy_bounds`` (friction coupling eight times as strong)
reduced from snapshots at mu = 0.2, 0.5, 0.8 in 0-800 rad/s: asked for 1500-2500 rad/s it gave
23 eigenvalues where the full solve finds 36 and a max Re of -6.05 1/s where the full one is
-11.73, without a word; a flutter mode of that band would have been missing, the set 'stable'.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from test_fe_accuracy_bounds import COMPOSED, MECHANICS, chain

import modelgen
from modelgen.errors import UserError


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    folder = tmp_path_factory.mktemp("chain")
    M, D, K0, KR = chain()
    for name, matrix in zip(("M", "D", "K0", "KR"), (M, (1e-5 * K0 + 0.5 * M).tocsr(), K0, 8 * KR)):
        sp.save_npz(folder / f"{name}.npz", matrix.tocsr())
    (folder / "chain.toml").write_text(MECHANICS.replace("[-100.0, 100.0, 0.0, 2500.0]", "[-100.0, 100.0, 0.0, 800.0]"))
    (folder / "chain_coulomb.toml").write_text(COMPOSED)
    model = modelgen.load_model(folder / "chain_coulomb.toml")
    return model, model.reduced(snapshots={"mu": [0.2, 0.5, 0.8]})


@pytest.mark.slow          # three sparse snapshot solves and two full solves of 600 states: 8-12 s
def test_a_band_the_snapshots_never_searched_is_refused(reduced):
    model, red = reduced
    inside = red.eigenvalues({"mu": 0.6})[0]
    full = model.evaluator().eigenvalues({"mu": 0.6})[0]
    assert inside.size == full.size == 136 and abs(inside[0] - full[0]) < 1e-6 * abs(full[0])
    assert inside[0].real == pytest.approx(115.469, rel=1e-5)                # a flutter mode of the band
    mirrored = red.eigenvalues({"mu": 0.6}, region=(-100.0, 100.0, -800.0, 0.0))[0]
    assert mirrored.size == 136                                                # conjugates: the same band
    for region, words in (((-100.0, 100.0, 1500.0, 2500.0), "(-100, 100, 1500, 2500) reaches beyond"),
                          ((-100.0, 100.0, 0.0, 900.0), "snapshots searched (-100, 100, 0, 800)"),
                          ((-200.0, 100.0, 0.0, 800.0), "holds no eigenvector from there")):
        with pytest.raises(UserError, match=words.replace("(", r"\(").replace(")", r"\)")):
            red.eigenvalues({"mu": 0.6}, region=region)
        with pytest.raises(UserError):
            red.max_real({"mu": 0.6}, region=region)
    # the truncated model keeps what the snapshots searched
    assert red.basis.region == (-100.0, 100.0, 0.0, 800.0)
    assert red.with_dimension(red.d - 1).basis.region == red.basis.region
    assert np.isfinite(red.with_dimension(red.d - 1).max_real({"mu": 0.3}, region=(-50.0, 100.0, 100.0, 700.0))[0])
