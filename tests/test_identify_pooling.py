"""Support scans and the selection pooled over applications (modelgen.identify.sparse,
modelgen.identify.pooling): exact against explicit fits; terms whose coefficient changes
sign between applications are left out; the result does not depend on the order in which
applications arrive."""

from __future__ import annotations

import numpy as np

from modelgen.identify.pooling import PooledSelection
from modelgen.identify.sparse import SubsetRegression, scan_supports, scan_targets


def test_scan_matches_explicit_block_fits():
    rng = np.random.default_rng(3)
    X = rng.standard_normal((240, 5)) + np.array([0.0, 1.0, 2.0, 0.5, -1.0])
    y = X @ np.array([0.7, 0.0, -1.2, 0.0, 0.3]) + 0.05 * rng.standard_normal(240)
    scan = scan_supports(X, y, max_terms=3, n_blocks=4)
    assert [S.shape for S in scan.supports] == [(5, 1), (10, 2), (10, 3)]
    edges = np.linspace(0, 240, 5).astype(int)
    for size, S in enumerate(scan.supports):
        for row in (0, len(S) // 2, len(S) - 1):
            cols = S[row]
            errors = []
            for a, b in zip(edges[:-1], edges[1:]):
                keep = np.r_[0:a, b:240]
                xi = np.linalg.lstsq(X[keep][:, cols], y[keep], rcond=None)[0]
                errors.append(np.sum((y[a:b] - X[a:b, cols] @ xi) ** 2) / np.sum(y[a:b] ** 2))
            np.testing.assert_allclose(scan.holdout[size][row], np.mean(errors), rtol=1e-8)
            np.testing.assert_allclose(scan.coef[size][row], np.linalg.lstsq(X[:, cols], y, rcond=None)[0],
                                       rtol=1e-7, atol=1e-8)


def _applications(n_apps=24, n=400, seed=0):
    """Per application: y = a x0 - b x1 + c x2 with a, b scattering by 10 % around 1.0 and
    0.5, and c = +-0.3 with a random sign (a term no common law has)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n_apps):
        X = rng.standard_normal((n, 6))
        c = 0.3 * rng.choice([-1.0, 1.0])
        y = X @ np.array([1.0 * (1 + 0.1 * rng.standard_normal()), -0.5 * (1 + 0.1 * rng.standard_normal()),
                          c, 0.0, 0.0, 0.0]) + 0.05 * rng.standard_normal(n)
        out.append((i + 1, X, y))
    return out


def test_pooling_leaves_out_terms_whose_sign_changes():
    apps = _applications()
    own = [set(np.flatnonzero(SubsetRegression().fit(X, y).support_)) for _, X, y in apps]
    assert all(s == {0, 1, 2} for s in own)                    # every application alone needs x2
    pool = PooledSelection(6, max_terms=4, n_bootstrap=20)
    for key, X, y in apps:
        pool.add(scan_supports(X, y), key)
    chosen = pool.select()
    assert chosen.support == (0, 1) and chosen.n_applications == 24
    assert np.all(chosen.consistency > 5) and np.all(chosen.cv < 0.2)
    np.testing.assert_allclose(chosen.mean, [1.0, -0.5], rtol=0.1)
    assert chosen.inclusion[0] == chosen.inclusion[1] == 1.0 and chosen.inclusion[2] == 0.0
    assert chosen.frequency == 1.0


def test_pooling_does_not_depend_on_arrival_order():
    apps = _applications(n_apps=12, seed=1)
    scans = [(key, scan_supports(X, y)) for key, X, y in apps]
    whole = PooledSelection(6, n_bootstrap=10)
    for key, scan in scans:
        whole.add(scan, key)
    first, second = PooledSelection(6, n_bootstrap=10), PooledSelection(6, n_bootstrap=10)
    for key, scan in reversed(scans[:5]):
        first.add(scan, key)
    for key, scan in scans[5:]:
        second.add(scan, key)
    a, b = whole.select(), second.merge(first).select()
    assert a.support == b.support
    np.testing.assert_allclose(a.inclusion, b.inclusion)
    np.testing.assert_allclose(a.consistency, b.consistency, rtol=1e-10)


def test_scans_of_several_targets_are_each_targets_scan_bit_for_bit():
    """scan_targets forms the Gram blocks and factors once for all targets: every number
    is the one scan_supports gives for that target alone (a target that is zero on one
    block skips that block, as alone)."""
    rng = np.random.default_rng(5)
    X = rng.standard_normal((300, 6)) + np.linspace(-1.0, 2.0, 6)
    y1 = X @ np.array([0.4, 0.0, -0.9, 0.0, 0.0, 0.2]) + 0.05 * rng.standard_normal(300)
    y2 = X @ np.array([0.0, 1.3, 0.0, 0.0, -0.5, 0.0]) + 0.05 * rng.standard_normal(300)
    y2[:60] = 0.0                                           # the first of five blocks has no energy
    for y, joint in zip((y1, y2), scan_targets(X, [y1, y2], max_terms=3, n_blocks=5)):
        alone = scan_supports(X, y, max_terms=3, n_blocks=5)
        assert all(np.array_equal(a, b) for a, b in zip(alone.holdout, joint.holdout))
        assert all(np.array_equal(a, b) for a, b in zip(alone.coef, joint.coef))
        assert all(np.array_equal(a, b) for a, b in zip(alone.supports, joint.supports))
        for name in ("gram", "moment", "scale"):
            assert np.array_equal(getattr(alone, name), getattr(joint, name))
        assert (alone.energy, alone.target_scale, alone.n) == (joint.energy, joint.target_scale, joint.n)
    assert not np.array_equal(scan_targets(X, [y1, y2])[0].holdout[1], scan_targets(X, [y1, y2])[1].holdout[1])
