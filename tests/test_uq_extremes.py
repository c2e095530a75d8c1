"""Local optimisation of the alpha-cut extremes from the best transformation-method grid point."""

import numpy as np
import pytest

from modelgen.uq import extremes, fuzzy


def _grid_values(objective, grid, lo, hi):
    pts = grid.points
    shifts = np.where(pts[None] >= 0, pts[None] * hi[:, None], -pts[None] * lo[:, None])
    n = lo.shape[0]
    return objective(np.repeat(np.arange(n), len(grid)), shifts.reshape(-1, grid.dim)).reshape(n, len(grid))


@pytest.fixture(scope="module")
def bump():
    """Concave bumps with their peaks inside the alpha = 0 box, off every grid point."""
    rng = np.random.default_rng(0)
    n = 60
    lo = -rng.uniform(0.5, 2.0, (n, 2))
    hi = rng.uniform(0.5, 2.0, (n, 2))
    c = rng.uniform(0.3, 0.85, (n, 2)) * np.where(rng.random((n, 2)) < 0.5, lo, hi)
    a = rng.uniform(0.2, 5.0, (n, 2))
    height = np.where(np.arange(n) < 10, 0.02, -0.3)     # ten peaks just above zero

    def objective(apps, d):
        return height[apps] - np.sum(a[apps] * (d - c[apps]) ** 2, axis=1)

    grid = fuzzy.Grid(2)
    check = extremes.refine_extremes(objective, lo, hi, grid, _grid_values(objective, grid, lo, hi))
    return objective, lo, hi, height, check


def test_interior_maximum_is_found_and_corner_minimum_confirmed(bump):
    objective, lo, hi, height, check = bump
    # alpha = 0: the box holds every peak, so the maximum is the peak height itself
    assert np.allclose(check.upper[0], height, atol=1e-9)
    assert check.moved_max[0] == 60                      # no peak sits on a grid point
    assert np.all(check.upper >= check.grid_upper) and np.all(check.lower <= check.grid_lower)
    # a concave function has its minimum in a corner: confirmed, nothing moved
    assert check.moved_min.tolist() == [0, 0, 0, 0, 0]
    assert np.array_equal(check.lower, check.grid_lower)
    # alpha = 1 is the fitted point: untouched
    assert check.moved[-1] == 0 and np.array_equal(check.upper[-1], check.grid_upper[-1])
    # higher levels: the max over the shrunken box, checked against a dense 401 x 401 scan
    u = np.linspace(-1.0, 1.0, 401)
    U = np.array(np.meshgrid(u, u)).reshape(2, -1).T
    for j in (1, 2, 3):
        w = 1.0 - check.alphas[j]
        for k in (0, 17, 42):
            centre, half = 0.5 * w * (lo[k] + hi[k]), 0.5 * w * (hi[k] - lo[k])
            dense = objective(np.full(len(U), k), centre + U * half).max()
            assert check.upper[j, k] >= dense - 1e-12
            assert check.upper[j, k] <= dense + 1e-4 * np.abs(dense).max() + 1e-5


def test_verdict_changes_are_counted_and_p_stable_cut_follows(bump):
    check = bump[-1]
    grid_max = check.grid_upper[0]
    crossed = int(np.sum((grid_max < 0) & (check.upper[0] >= 0)))
    assert crossed >= 1                                  # a peak above 0 that the grid missed
    assert check.verdicts_changed[0] == crossed
    assert check.summary()["any_verdict_changed"] is True
    # the lower P(stable) (stable over the whole cut) loses exactly those applications
    p_lo_grid, _ = fuzzy.p_stable_cuts(check.grid_lower, check.grid_upper)
    assert check.p_lo[0] == pytest.approx(p_lo_grid[0] - crossed / 60)


def test_linear_objective_stops_at_the_corners_without_iterating():
    """Monotone in each shift: every grid extreme is a first-order point, no L-BFGS-B run."""
    n = 30
    rng = np.random.default_rng(1)
    lo, hi = -rng.uniform(0.1, 1.0, (n, 2)), rng.uniform(0.1, 1.0, (n, 2))
    slope = rng.normal(0.0, 1.0, (n, 2))

    def objective(apps, d):
        return np.sum(slope[apps] * d, axis=1) - 0.1

    grid = fuzzy.Grid(2)
    check = extremes.refine_extremes(objective, lo, hi, grid, _grid_values(objective, grid, lo, hi))
    assert check.moved.tolist() == [0] * 5 and check.verdicts_changed.tolist() == [0] * 5
    # one gradient stencil (5 points) per application, level (4 below alpha = 1) and sense (2)
    assert check.evaluations == n * 5 * 4 * 2


def test_one_dimensional_band_interior_minimum_and_invalid_points():
    """1-D band (Coulomb-like) with a minimum between grid points; NaN outside d > 0.8 is a wall."""
    lo, hi = np.array([[-1.0], [-1.0]]), np.array([[1.0], [1.0]])
    centre = np.array([0.137, -0.61])

    def objective(apps, d):
        v = (d[:, 0] - centre[apps]) ** 2 - 0.01
        return np.where(d[:, 0] > 0.8, np.nan, v)

    grid = fuzzy.Grid(1)
    values = _grid_values(objective, grid, lo, hi)
    check = extremes.refine_extremes(objective, lo, hi, grid, values)
    assert check.lower[0] == pytest.approx([-0.01, -0.01], abs=1e-10)
    assert check.moved_min[0] == 2
    assert np.all(np.isfinite(check.upper)) and np.all(check.upper >= check.grid_upper)


def test_unusable_applications_are_skipped():
    lo, hi = np.array([[-1.0, -1.0], [-1.0, -1.0]]), np.array([[1.0, 1.0], [1.0, 1.0]])
    grid = fuzzy.Grid(2, (0.0, 1.0))
    values = np.vstack([np.full(len(grid), np.nan), -np.sum(grid.points ** 2, axis=1) + 0.5])
    calls = []

    def objective(apps, d):
        calls.append(np.unique(apps))
        return 0.5 - np.sum(d ** 2, axis=1)

    check = extremes.refine_extremes(objective, lo, hi, grid, values)
    assert all(set(c) <= {1} for c in calls)
    assert np.all(np.isnan(check.lower[:, 0])) and check.upper[0, 1] == pytest.approx(0.5)
