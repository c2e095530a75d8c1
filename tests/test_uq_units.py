"""CDFs, triangular fuzzy numbers, the transformation-method grid, bootstrap, executors."""

import numpy as np
import pytest

from modelgen.runtime import executor
from modelgen.uq import bootstrap, cdf, fuzzy


def test_ecdf_and_p_stable_skip_nan():
    values = np.array([0.3, -0.1, np.nan, -0.2, 0.0, 0.5])
    x, F = cdf.ecdf(values)
    assert x.tolist() == [-0.2, -0.1, 0.0, 0.3, 0.5]
    assert F.tolist() == [0.2, 0.4, 0.6, 0.8, 1.0]
    # 0.0 is not stable (stable <=> max Re < 0); NaN is neither
    assert cdf.p_stable(values) == pytest.approx(2 / 5)
    m = cdf.moments(values)
    assert m["mean"] == pytest.approx(0.1)
    assert m["variance"] == pytest.approx(np.var([0.3, -0.1, -0.2, 0.0, 0.5], ddof=1))
    assert np.isnan(cdf.p_stable([np.nan]))


def test_triangular_membership_eq28():
    x = np.array([0.0, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0])
    mu = fuzzy.triangular(x, 1.0, 2.0, 4.0)
    assert mu.tolist() == [0.0, 0.0, 0.5, 1.0, 0.5, 0.0, 0.0]
    # degenerate left side: peak at the support bound still has membership 1
    assert fuzzy.triangular(1.0, 1.0, 1.0, 2.0) == 1.0
    lo, hi = fuzzy.alpha_cut(1.0, 2.0, 4.0, 0.5)
    assert (lo, hi) == (1.5, 3.0)
    assert fuzzy.triangular(lo, 1.0, 2.0, 4.0) == pytest.approx(0.5)
    assert fuzzy.triangular(hi, 1.0, 2.0, 4.0) == pytest.approx(0.5)


def test_grid_is_nested_and_holds_corners_and_interior():
    g = fuzzy.Grid(2, (0.0, 0.25, 0.5, 0.75, 1.0))
    assert len(g) == 81                            # 9 offsets per dimension
    assert g.inside.sum(axis=1).tolist() == [81, 49, 25, 9, 1]
    assert g.corner.sum(axis=1).tolist() == [4, 4, 4, 4, 1]
    assert np.all(g.inside[1:] <= g.inside[:-1])   # nested cuts
    assert g.points[g.peak].tolist() == [0.0, 0.0]
    shifts = g.shifts([-0.02, -4.0], [0.01, 6.0])
    corners0 = shifts[g.corner[0]]
    assert sorted(map(tuple, corners0)) == [(-0.02, -4.0), (-0.02, 6.0), (0.01, -4.0), (0.01, 6.0)]
    # alpha = 0.5 corners are the half-way points of the band
    assert sorted(map(tuple, shifts[g.corner[2]])) == [(-0.01, -2.0), (-0.01, 3.0), (0.005, -2.0), (0.005, 3.0)]


def test_envelope_finds_interior_extreme_and_counts_it():
    g = fuzzy.Grid(2, (0.0, 0.5, 1.0))
    u = g.points
    linear = u[:, 0] + 2 * u[:, 1]                 # extremes at corners
    bump = 1.0 - (u[:, 0] ** 2 + u[:, 1] ** 2)      # maximum at the interior peak
    values = np.vstack([linear, bump])             # (2 applications, P)
    lo, hi = g.envelope(values)
    assert lo[:, 0].tolist() == [-3.0, -1.5, 0.0]
    assert lo[0].tolist() == [-3.0, -1.0]
    assert hi[:, 1].tolist() == [1.0, 1.0, 1.0]
    counts = fuzzy.interior_more_extreme(g, values)
    assert counts.tolist() == [1, 1, 0]            # only the bump, and not at alpha = 1
    p_lo, p_hi = fuzzy.p_stable_cuts(lo - 0.9, hi - 0.9)
    assert p_lo.tolist() == [0.0, 0.0, 0.5] and p_hi.tolist() == [1.0, 1.0, 0.5]


def test_bootstrap_is_seeded_and_brackets_estimate():
    rng = np.random.default_rng(1)
    nominal = rng.normal(0.0, 1.0, 461)
    curves = {"nominal": nominal, "min": nominal - 0.5}
    a = bootstrap.bootstrap_p_stable(curves, n_boot=1000, seed=7)
    b = bootstrap.bootstrap_p_stable(curves, n_boot=1000, seed=7)
    assert a == b
    est = float(np.mean(nominal < 0))
    assert a["nominal"]["estimate"] == est
    assert a["nominal"]["lo"] < est < a["nominal"]["hi"]
    # binomial standard error sqrt(p(1-p)/n) ~ 0.023 for n = 461
    assert a["nominal"]["std"] == pytest.approx(np.sqrt(est * (1 - est) / 461), rel=0.15)
    assert a["_meta"]["n"] == 461


def _square(x):
    return x * x


def test_executors_agree_and_keep_order():
    items = list(range(23))
    expected = [x * x for x in items]
    assert executor.chunks(items, 10) == [items[:10], items[10:20], items[20:]]
    with executor.make_executor() as ex:
        assert ex.map(_square, items) == expected
    with executor.make_executor(workers=2) as ex:
        assert ex.describe() == {"kind": "processes", "workers": 2}
        assert ex.map(_square, items) == expected


def test_executor_rejects_both_options():
    from modelgen.errors import UserError

    with pytest.raises(UserError):
        executor.make_executor(workers=2, scheduler="tcp://127.0.0.1:1")
