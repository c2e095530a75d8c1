"""Triangular fuzzy numbers (paper eq. 28), alpha-cuts and a transformation-method grid.

The epistemic band of one application is a triangular fuzzy number (q, r, s): support
[q, s], peak r (membership 1). Its alpha-cut is [q + alpha (r - q), s - alpha (s - r)].

The general transformation method discretises every input at the bounds of all alpha-cuts
inside the current one and evaluates the full factorial grid, so interior points are
checked, not only the corners. With alpha-levels a_1 < ... < a_m = 1 each input dimension
is sampled at the normalised offsets u = +-(1 - a_j) and 0; a point with offset u maps to
``r + u (s - r)`` for u >= 0 and ``r + |u| (q - r)`` for u < 0. The cut at level a contains
exactly the points with all |u| <= 1 - a, and its corners are the points with all
|u| = 1 - a. Grids for different levels are nested, so one evaluation serves all levels.
"""

from __future__ import annotations

import itertools

import numpy as np

DEFAULT_ALPHAS = (0.0, 0.25, 0.5, 0.75, 1.0)
_TOL = 1e-12


def triangular(x, q, r, s) -> np.ndarray:
    """Membership of eq. (28) at ``x`` for support [q, s] and peak r (broadcasting arrays).

    A degenerate side (q == r or r == s) gives membership 1 at the peak itself.
    """
    x, q, r, s = (np.asarray(v, dtype=np.float64) for v in (x, q, r, s))
    with np.errstate(divide="ignore", invalid="ignore"):
        rising = np.where(r > q, (x - q) / (r - q), 0.0)
        falling = np.where(s > r, (s - x) / (s - r), 0.0)
    out = np.where((x > q) & (x <= r), rising, 0.0)
    out = np.where((x > r) & (x <= s), falling, out)
    return np.where(x == r, 1.0, out)


def alpha_cut(q, r, s, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Interval [lo, hi] of the triangular number (q, r, s) at level ``alpha`` in [0, 1]."""
    q, r, s = (np.asarray(v, dtype=np.float64) for v in (q, r, s))
    return q + alpha * (r - q), s - alpha * (s - r)


def check_alphas(alphas) -> np.ndarray:
    """Sorted unique alpha-levels in [0, 1] that include 1 (the nominal core) and 0."""
    a = np.unique(np.asarray(list(alphas), dtype=np.float64))
    if a.size == 0 or a.min() < 0.0 or a.max() > 1.0:
        raise ValueError(f"alpha-levels must lie in [0, 1], got {list(alphas)}")
    return np.unique(np.concatenate([a, [0.0, 1.0]]))


def offsets(alphas=DEFAULT_ALPHAS) -> np.ndarray:
    """Normalised per-dimension sample offsets u in [-1, 1] (sorted, includes 0)."""
    widths = 1.0 - check_alphas(alphas)
    return np.unique(np.concatenate([-widths, widths]))


class Grid:
    """Transformation-method grid over a ``dim``-dimensional band for given alpha-levels.

    Attributes: ``alphas`` (m,), ``points`` (P, dim) normalised offsets, ``inside`` bool
    (m, P): point belongs to the cut at that level, ``corner`` bool (m, P): point is a
    corner of that cut, ``peak`` index of the all-zero point.
    """

    def __init__(self, dim: int, alphas=DEFAULT_ALPHAS):
        self.alphas = check_alphas(alphas)
        self.dim = int(dim)
        u = offsets(self.alphas)
        self.points = np.array(list(itertools.product(u, repeat=self.dim)), dtype=np.float64).reshape(-1, self.dim)
        width = (1.0 - self.alphas)[:, None, None]                      # (m, 1, 1)
        absu = np.abs(self.points)[None, :, :]                          # (1, P, dim)
        self.inside = np.all(absu <= width + _TOL, axis=2)
        self.corner = np.all(np.abs(absu - width) <= _TOL, axis=2)
        self.peak = int(np.flatnonzero(np.all(self.points == 0.0, axis=1))[0])

    def __len__(self) -> int:
        return self.points.shape[0]

    def shifts(self, lo, hi) -> np.ndarray:
        """Map the normalised points to band values around a zero-peak band.

        ``lo`` (dim,) <= 0 <= ``hi`` (dim,) are the band bounds relative to the peak;
        returns (P, dim) shifts: u * hi for u >= 0 and |u| * lo for u < 0.
        """
        lo = np.asarray(lo, dtype=np.float64).reshape(1, self.dim)
        hi = np.asarray(hi, dtype=np.float64).reshape(1, self.dim)
        u = self.points
        return np.where(u >= 0.0, u * hi, -u * lo)

    def envelope(self, values) -> tuple[np.ndarray, np.ndarray]:
        """Per-level min and max of ``values`` (n, P) over each cut: two arrays (m, n).

        NaN grid values (an invalid point) are ignored; a row with no finite value in a
        cut gives NaN there.
        """
        v = np.asarray(values, dtype=np.float64)
        return self._reduce(v, self.inside)

    def corner_envelope(self, values) -> tuple[np.ndarray, np.ndarray]:
        """Like :meth:`envelope` over the corners of each cut only (the paper's check)."""
        return self._reduce(np.asarray(values, dtype=np.float64), self.corner)

    @staticmethod
    def _reduce(v: np.ndarray, masks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo = np.full((masks.shape[0], v.shape[0]), np.nan)
        hi = np.full_like(lo, np.nan)
        for j, mask in enumerate(masks):
            sub = v[:, mask]
            ok = np.isfinite(sub).any(axis=1)
            if ok.any():
                lo[j, ok] = np.nanmin(sub[ok], axis=1)
                hi[j, ok] = np.nanmax(sub[ok], axis=1)
        return lo, hi


def interior_more_extreme(grid: Grid, values, rtol: float = 1e-9) -> np.ndarray:
    """Count, per alpha-level (m,), applications whose cut extremes lie off the corners.

    ``values`` (n, P). An application counts when the grid min is below the corner min or
    the grid max above the corner max by more than ``rtol * (1 + |value|)``.
    """
    lo, hi = grid.envelope(values)
    clo, chi = grid.corner_envelope(values)
    tol = rtol * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
    with np.errstate(invalid="ignore"):
        off = (lo < clo - tol) | (hi > chi + tol)
    return np.sum(off & np.isfinite(lo), axis=1)


def p_stable_cuts(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Alpha-cuts of the fuzzy P(stable) from per-level envelopes of max Re (m, n).

    The lower bound counts applications whose largest max Re in the cut is negative, the
    upper bound those whose smallest is negative. Applications with NaN are left out.
    Returns (p_lo (m,), p_hi (m,)).
    """
    ok = np.isfinite(lo) & np.isfinite(hi)
    n = ok.sum(axis=1).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        p_lo = np.sum((hi < 0.0) & ok, axis=1) / n
        p_hi = np.sum((lo < 0.0) & ok, axis=1) / n
    return p_lo, p_hi
