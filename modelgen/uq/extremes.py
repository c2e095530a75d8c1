"""Global check of the alpha-cut extremes: local optimisation from the best grid point.

The transformation-method grid (:mod:`.fuzzy`) evaluates max Re at 9 points per band
dimension; the true minimum or maximum over an alpha-cut may lie between them. This
module starts, per application and alpha-level, a bounded gradient-based optimisation
from the best grid point of that cut and keeps whatever is better: the grid value is
confirmed or improved, never made worse. The optimisation is over the cut's box of band
shifts

    [(1 - alpha) lo_k, (1 - alpha) hi_k]     (per dimension; lo_k <= 0 <= hi_k)

(the alpha-cut of the triangular band with its peak at zero shift), in coordinates
scaled to [-1, 1] per dimension; a dimension of zero width stays fixed.

**Method.** A projected quasi-Newton method (BFGS on the free coordinates, projection
onto the box, Armijo backtracking; Bertsekas' projected Newton) with central
finite-difference gradients, run for all applications of one level and sense at once:
every application keeps its own iterate, curvature matrix (dim x dim), step length and
stopping test, and each iteration is one batched call of the caller's ``objective`` with
every active application's point and gradient stencil. An application stops at a
first-order (KKT) point of its box: the gain the projected gradient still promises over
the distance to the box is below ``5e-8 (1 + |max Re|)``. The summary counts an extreme as
"moved" when it improved by more than ``1e-4 (1 + |max Re|)`` and gives the largest
relative gain per level (``largest_gain``).
A grid extreme that is already one (typically a corner whose slopes point outwards) is
confirmed with a single gradient evaluation.

Why not :func:`scipy.optimize.minimize` per application or on the stacked problem: scipy
solves one problem at a time, so per application it costs a Python-level loop of
thousands of small solves; on the stacked, separable problem one quasi-Newton memory
has to describe hundreds of unrelated curvatures (TNC left errors of 0.09 after 240
evaluations on the test set of ``tests/test_uq_extremes.py``; L-BFGS-B converged but its
dense linear algebra ran ~100x slower in a multi-threaded BLAS on a loaded 2-core
machine). Per-application curvature converges as each problem would alone.

Integration hook (what the study calls)::

    check = refine_extremes(objective, band_lo, band_hi, grid, values)
    summary["fuzzy"]["extremes_check"] = check.summary()

* ``objective(apps, shifts) -> max Re``: ``apps`` (K,) int application indices into the
  study's arrays, ``shifts`` (K, dim) band shifts (same units as the band), returns (K,)
  float max Re in 1/s, NaN where the point is invalid. For a law with states the study
  builds it from the batched refits (:func:`refit_objective`); for Coulomb it is
  ``max_real(mu = mean_k + shift)``.
* ``band_lo``, ``band_hi`` (n, dim): the alpha = 0 band relative to the fitted law.
* ``grid``: the :class:`~.fuzzy.Grid`; ``values`` (n, P): max Re on its points, NaN rows
  for unusable applications (they are skipped).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import fuzzy

_STEP = 1e-4          # finite-difference step in the scaled coordinates (box half-width = 1):
                      # central differences, truncation ~ h^2 |f'''| and rounding ~ 1e-12 / h
                      # (refits are ill-conditioned solves) balance near 1e-8
_MAXITER = 50         # quasi-Newton iterations per application
_BACKTRACK = 20       # step halvings per iteration
_ARMIJO = 1e-4        # sufficient-decrease constant of the backtracking
_GAIN_RTOL = 5e-8     # first-order gain below which a point counts as stationary (times 1 + |max Re|)
# An extreme "moved" when improved by more than this times 1 + |max Re| (1/s). Gains below it
# are far from anything a verdict depends on and come from the optimiser's path, which
# differs between CPUs in the last digits (gains of 1e-6 appear on one machine, 0 on another).
_MOVED_RTOL = 1e-4


@dataclass
class ExtremesCheck:
    """Result of :func:`refine_extremes`; arrays over alpha-levels (m,) and applications (n,).

    ``grid_lower``/``grid_upper`` (m, n): min/max of max Re over each cut on the grid;
    ``lower``/``upper`` (m, n): after the local optimisation (never worse); ``moved_min``,
    ``moved_max`` (m,): applications whose min (max) improved by more than the tolerance;
    ``verdicts_changed`` (m,): applications whose verdict at that level changed (the cut's
    max crossed 0, so "stable over the whole cut" flips, or its min did, so "stable
    somewhere in the cut" flips); ``p_lo``/``p_hi`` (m,): alpha-cuts of P(stable) from the
    refined envelopes; ``evaluations``: objective rows evaluated.
    """

    alphas: np.ndarray
    grid_lower: np.ndarray
    grid_upper: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    moved_min: np.ndarray
    moved_max: np.ndarray
    verdicts_changed: np.ndarray
    p_lo: np.ndarray
    p_hi: np.ndarray
    evaluations: int

    @property
    def moved(self) -> np.ndarray:
        """Applications (m,) whose min or max moved at each level."""
        return np.sum((self._moved_lo() | self._moved_hi()), axis=1)

    @property
    def largest_gain(self) -> np.ndarray:
        """Largest improvement (m,) of a min or max over the grid's, relative to 1 + |grid value|."""
        with np.errstate(invalid="ignore"):
            lo = (self.grid_lower - self.lower) / (1.0 + np.abs(self.grid_lower))
            hi = (self.upper - self.grid_upper) / (1.0 + np.abs(self.grid_upper))
        both = np.where(np.isfinite(lo), lo, 0.0), np.where(np.isfinite(hi), hi, 0.0)
        return np.maximum(both[0].max(axis=1, initial=0.0), both[1].max(axis=1, initial=0.0))

    def _moved_lo(self) -> np.ndarray:
        return _improved(self.lower, self.grid_lower, -1.0)

    def _moved_hi(self) -> np.ndarray:
        return _improved(self.upper, self.grid_upper, +1.0)

    def summary(self) -> dict:
        """The summary.json entry (lists over alpha-levels)."""
        return {
            "alpha": [float(a) for a in self.alphas],
            "moved": [int(c) for c in self.moved],
            "moved_min": [int(c) for c in self.moved_min],
            "moved_max": [int(c) for c in self.moved_max],
            "moved_tolerance": _MOVED_RTOL,
            "largest_gain": [float(g) for g in self.largest_gain],
            "verdicts_changed": [int(c) for c in self.verdicts_changed],
            "any_verdict_changed": bool(np.any(self.verdicts_changed > 0)),
            "lower": [float(x) for x in self.p_lo],
            "upper": [float(x) for x in self.p_hi],
            "evaluations": int(self.evaluations),
            "method": "per application and alpha-level: projected BFGS over the cut's box of band "
                      "shifts from the best grid point (central finite-difference gradients) to a "
                      "first-order point; the better of grid and optimised value is kept",
        }


def _improved(new, old, sign: float, rtol: float = _MOVED_RTOL) -> np.ndarray:
    """True where ``new`` beats ``old`` (sign -1: smaller, +1: larger) beyond the tolerance."""
    tol = rtol * (1.0 + np.abs(old))
    with np.errstate(invalid="ignore"):
        return np.isfinite(new) & np.isfinite(old) & (sign * (new - old) > tol)


def _stencil(z: np.ndarray, free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradient stencil in scaled coordinates: points (K, 1 + 2 dim, dim) and step signs.

    Central differences where both neighbours lie in [-1, 1]; at a bound the step goes
    inward only (forward or backward difference). ``free`` (K, dim) False keeps a
    coordinate fixed (no step).
    """
    K, dim = z.shape
    pts = np.repeat(z[:, None, :], 1 + 2 * dim, axis=1)
    plus = np.where(z + _STEP <= 1.0, _STEP, 0.0) * free
    minus = np.where(z - _STEP >= -1.0, _STEP, 0.0) * free
    for j in range(dim):
        pts[:, 1 + 2 * j, j] += plus[:, j]
        pts[:, 2 + 2 * j, j] -= minus[:, j]
    return pts, plus + minus


def _evaluate(objective, apps, center, half, z) -> tuple[np.ndarray, np.ndarray]:
    """Objective (K,) and its gradient (K, dim) w.r.t. the scaled coordinates at ``z`` (K, dim).

    One batched objective call of K * (1 + 2 dim) rows; the gradient is 0 where a stencil
    point is invalid (NaN) or the coordinate is fixed.
    """
    K, dim = z.shape
    pts, steps = _stencil(z, half > 0)
    flat = (center[:, None, :] + pts * half[:, None, :]).reshape(-1, dim)
    vals = np.asarray(objective(np.repeat(apps, 1 + 2 * dim), flat), dtype=np.float64).reshape(K, 1 + 2 * dim)
    grad = np.zeros((K, dim))
    for j in range(dim):
        with np.errstate(invalid="ignore", divide="ignore"):
            g = (vals[:, 1 + 2 * j] - vals[:, 2 + 2 * j]) / steps[:, j]
        grad[:, j] = np.where(np.isfinite(g) & (steps[:, j] > 0), g, 0.0)
    return vals[:, 0], grad


def _stationary(z, grad, f, sense: float, free) -> np.ndarray:
    """True (K,) where ``z`` is a first-order point of pushing f by ``sense`` in the box.

    The first-order gain still available, ``sum_i |pg_i| * room_i`` (projected gradient of
    ``-sense * f`` times the distance to the bound it points at), is below
    ``_GAIN_RTOL * (1 + |f|)``, so no step inside the box can move the extreme by the
    "moved" tolerance to first order. A coordinate on the bound its slope pushes against,
    or fixed, contributes nothing.
    """
    g = -sense * grad
    room = np.where(g > 0, z + 1.0, 1.0 - z)                 # distance along -g to the box
    gain = np.sum(np.where(free, np.abs(g) * np.maximum(room, 0.0), 0.0), axis=1)
    return np.isfinite(f) & (gain <= _GAIN_RTOL * (1.0 + np.abs(f)))


def _solve(objective, apps, center, half, z0, sense: float) -> tuple[np.ndarray, int]:
    """Push ``objective`` down (``sense`` -1) or up (+1) for every application from ``z0`` (K, dim).

    Projected BFGS per application, vectorised (see the module docstring). Returns the
    best objective values (K,) reached and the number of objective rows evaluated.
    """
    K, dim = z0.shape
    free = half > 0
    z = z0.copy()
    f, g = _evaluate(objective, apps, center, half, z)
    count = K * (1 + 2 * dim)
    phi, grad = -sense * f, -sense * g                       # minimise phi
    H = np.zeros((K, dim, dim))                              # inverse curvature on the free set
    fresh = np.ones(K, dtype=bool)                           # no curvature information yet
    active = np.flatnonzero(np.isfinite(phi) & ~_stationary(z, g, f, sense, free))
    for _ in range(_MAXITER):
        if active.size == 0:
            break
        za, ga, Ha = z[active], grad[active], H[active]
        blocked = ((za <= -1.0) & (ga > 0)) | ((za >= 1.0) & (ga < 0)) | ~free[active]
        m = (~blocked).astype(np.float64)
        gm = ga * m
        p = -np.einsum("kij,kj->ki", Ha * m[:, :, None] * m[:, None, :], gm)
        # without curvature (first step, or not a descent direction): a step of half the
        # box along the projected steepest descent
        reset = fresh[active] | (np.einsum("ki,ki->k", p, ga) >= 0.0)
        scale = 0.5 / np.maximum(np.abs(gm).max(axis=1), 1e-300)
        p[reset] = -gm[reset] * scale[reset, None]
        Ha[reset] = scale[reset, None, None] * np.eye(dim)[None]
        t = np.ones(active.size)
        accepted = np.zeros(active.size, dtype=bool)
        trial = za.copy()
        for _ in range(_BACKTRACK):
            todo = np.flatnonzero(~accepted)
            if todo.size == 0:
                break
            cand = np.clip(za[todo] + t[todo, None] * p[todo], -1.0, 1.0)
            x = center[active[todo]] + cand * half[active[todo]]
            val = -sense * np.asarray(objective(apps[active[todo]], x), dtype=np.float64)
            count += todo.size
            decrease = np.einsum("ki,ki->k", ga[todo], cand - za[todo])
            ok = np.isfinite(val) & (val <= phi[active[todo]] + _ARMIJO * decrease) & (decrease < 0)
            accepted[todo[ok]] = True
            trial[todo[ok]] = cand[ok]
            t[todo[~ok]] *= 0.5
        moved = active[accepted]
        if moved.size:
            f_new, g_new = _evaluate(objective, apps[moved], center[moved], half[moved], trial[accepted])
            count += moved.size * (1 + 2 * dim)
            # curvature pairs on the coordinates free at the old iterate only: a coordinate
            # held on its bound must not bend the quasi-Newton matrix of the others
            mm = m[accepted]
            s_ = (trial[accepted] - z[moved]) * mm
            y_ = (-sense * g_new - grad[moved]) * mm
            sy = np.einsum("ki,ki->k", s_, y_)
            Hm = Ha[accepted]
            good = sy > 1e-12 * np.linalg.norm(s_, axis=1) * np.linalg.norm(y_, axis=1)
            if good.any():                                   # BFGS update of the inverse
                rho = 1.0 / sy[good]
                V = np.eye(dim)[None] - rho[:, None, None] * s_[good][:, :, None] * y_[good][:, None, :]
                Hm[good] = V @ Hm[good] @ V.transpose(0, 2, 1) + rho[:, None, None] * (
                    s_[good][:, :, None] * s_[good][:, None, :])
            H[moved] = Hm
            fresh[moved] = False
            z[moved], f[moved], g[moved] = trial[accepted], f_new, g_new
            phi[moved], grad[moved] = -sense * f_new, -sense * g_new
        # stop: at a first-order point, or no step along the direction lowered the objective
        done = ~accepted
        done[accepted] = _stationary(z[moved], g[moved], f[moved], sense, free[moved]) | ~np.isfinite(f[moved])
        active = active[~done]
    return f, count


def refine_extremes(objective, band_lo, band_hi, grid: fuzzy.Grid, values) -> ExtremesCheck:
    """Confirm or improve the per-level min and max of max Re over every application's band.

    See the module docstring for the arguments. Levels with alpha = 1 (a single point)
    are left as they are.
    """
    values = np.asarray(values, dtype=np.float64)
    lo_band = np.minimum(np.asarray(band_lo, dtype=np.float64).reshape(-1, grid.dim), 0.0)
    hi_band = np.maximum(np.asarray(band_hi, dtype=np.float64).reshape(-1, grid.dim), 0.0)
    grid_lo, grid_hi = grid.envelope(values)
    lower, upper = grid_lo.copy(), grid_hi.copy()
    points = grid.points                                                   # (P, dim)
    shifts = np.where(points[None] >= 0.0, points[None] * hi_band[:, None], -points[None] * lo_band[:, None])
    usable = np.isfinite(values).any(axis=1)
    evaluations = 0
    for j, alpha in enumerate(grid.alphas):
        width = 1.0 - alpha
        if width <= 0.0:
            continue
        box_lo, box_hi = width * lo_band, width * hi_band                  # (n, dim)
        center, half = 0.5 * (box_lo + box_hi), 0.5 * (box_hi - box_lo)
        inside = grid.inside[j]
        sub = np.where(inside[None, :], values, np.nan)
        for sense, target in ((-1.0, lower), (+1.0, upper)):
            rows = np.flatnonzero(usable & np.isfinite(target[j]))
            if rows.size == 0:
                continue
            pick = np.nanargmin(sub[rows], axis=1) if sense < 0 else np.nanargmax(sub[rows], axis=1)
            start = shifts[rows, pick]                                      # (K, dim)
            with np.errstate(invalid="ignore", divide="ignore"):
                z0 = np.where(half[rows] > 0, (start - center[rows]) / half[rows], 0.0)
            z0 = np.where(np.abs(z0) > 1.0 - 1e-9, np.sign(z0), z0)   # grid corners exactly on the bounds
            val, cost = _solve(objective, rows, center[rows], half[rows], z0, sense)
            evaluations += cost
            better = _improved(val, target[j, rows], sense)
            target[j, rows[better]] = val[better]
    moved_min = np.sum(_improved(lower, grid_lo, -1.0), axis=1)
    moved_max = np.sum(_improved(upper, grid_hi, +1.0), axis=1)
    with np.errstate(invalid="ignore"):
        changed = ((grid_hi < 0.0) != (upper < 0.0)) | ((grid_lo < 0.0) != (lower < 0.0))
    changed &= np.isfinite(grid_lo) & np.isfinite(grid_hi)
    p_lo, p_hi = fuzzy.p_stable_cuts(lower, upper)
    return ExtremesCheck(grid.alphas.copy(), grid_lo, grid_hi, lower, upper, moved_min, moved_max,
                         np.sum(changed, axis=1), p_lo, p_hi, evaluations)


def refit_objective(refit, max_real):
    """Objective for :func:`refine_extremes` from refits of the law on shifted data.

    ``refit(apps (K,), shifts (K, dim)) -> law parameters (K, n_params)`` in one batched
    call (e.g. :class:`modelgen.identify.fit.BatchRefit` of the fits, tribometer
    units); ``max_real(parameters (N, n_params)) -> max Re (N,)`` in one batched call
    (the study maps to model units and calls its evaluator there). Returns
    ``objective(apps, shifts)``.
    """
    def objective(apps, shifts):
        apps = np.asarray(apps, dtype=np.int64).ravel()
        shifts = np.atleast_2d(np.asarray(shifts, dtype=np.float64))
        if apps.size == 0:
            return np.empty(0)
        params = np.asarray(refit(apps, shifts), dtype=np.float64)
        return np.asarray(max_real(params), dtype=np.float64).reshape(apps.size)

    return objective
