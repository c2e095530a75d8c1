"""Does a union of discs cover a rectangle?  Exact test and area fraction.

Shift-invert Arnoldi at a shift σ finds every eigenvalue in the disc ``|λ - σ| < ρ`` (ρ:
distance of the farthest of the k eigenvalues it returned). The complex eigenvalue
analysis is complete in a region when the discs of all its shifts cover the region.

:func:`uncovered_point` decides that exactly: if the discs leave any part of the
rectangle uncovered, a corner of that uncovered part is one of the *candidate points* --
a rectangle corner, an intersection of a circle with an edge, or an intersection of two
circles -- that lies in no open disc (a hole bounded only by arcs has arc intersections
as corners; an uncovered piece at the border has edge intersections or rectangle corners).
Each candidate is tested against every disc except those whose boundary it lies on, with
a relative margin that errs towards "uncovered" (which only costs one more shift).
"""

from __future__ import annotations

import numpy as np

MARGIN = 1e-9


def _edge_points(rect, centre: complex, radius: float) -> list[complex]:
    x0, x1, y0, y1 = rect
    out = []
    for x in (x0, x1):
        dx = x - centre.real
        if abs(dx) <= radius:
            dy = np.sqrt(max(radius * radius - dx * dx, 0.0))
            out += [complex(x, centre.imag - dy), complex(x, centre.imag + dy)]
    for y in (y0, y1):
        dy = y - centre.imag
        if abs(dy) <= radius:
            dx = np.sqrt(max(radius * radius - dy * dy, 0.0))
            out += [complex(centre.real - dx, y), complex(centre.real + dx, y)]
    return out


def _circle_points(c0: complex, r0: float, c1: complex, r1: float) -> list[complex]:
    d = abs(c1 - c0)
    if d == 0 or d > r0 + r1 or d < abs(r0 - r1):
        return []
    a = (r0 * r0 - r1 * r1 + d * d) / (2 * d)
    h = np.sqrt(max(r0 * r0 - a * a, 0.0))
    base = c0 + a * (c1 - c0) / d
    normal = 1j * (c1 - c0) / d
    return [base + h * normal, base - h * normal]


def _inside(rect, point: complex, scale: float) -> bool:
    x0, x1, y0, y1 = rect
    tol = MARGIN * scale
    return x0 - tol <= point.real <= x1 + tol and y0 - tol <= point.imag <= y1 + tol


def uncovered_points(rect, centres, radii) -> list[complex]:
    """Candidate points of ``rect = (x0, x1, y0, y1)`` covered by no open disc (empty: covered).

    ``centres`` complex (m,), ``radii`` (m,) (a radius <= 0 is an empty disc).
    """
    centres = np.asarray(centres, dtype=complex).reshape(-1)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    x0, x1, y0, y1 = rect
    scale = max(x1 - x0, y1 - y0, float(np.max(np.abs(centres), initial=0.0)), float(np.max(radii, initial=0.0)))
    candidates: list[tuple[complex, tuple]] = [(complex(x, y), ()) for x in (x0, x1) for y in (y0, y1)]
    live = [j for j in range(len(radii)) if radii[j] > 0]
    for j in live:
        candidates += [(p, (j,)) for p in _edge_points(rect, centres[j], radii[j])]
    for a_index, i in enumerate(live):
        for j in live[a_index + 1:]:
            candidates += [(p, (i, j)) for p in _circle_points(centres[i], radii[i], centres[j], radii[j])]
    out = []
    for point, own in candidates:
        if not _inside(rect, point, scale):
            continue
        distance = np.abs(point - centres)
        inside = distance < radii * (1.0 - MARGIN) - MARGIN * scale
        if own:
            inside[list(own)] = False
        covered = bool(live) and bool(inside[live].any())
        if not covered:
            out.append(complex(min(max(point.real, x0), x1), min(max(point.imag, y0), y1)))
    return out


def covered_fraction(rect, centres, radii, samples: int = 200) -> float:
    """Fraction of the rectangle's area inside the union of discs (midpoint grid, ``samples``^2 points)."""
    x0, x1, y0, y1 = rect
    centres = np.asarray(centres, dtype=complex).reshape(-1)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    if centres.size == 0:
        return 0.0
    xs = x0 + (np.arange(samples) + 0.5) * (x1 - x0) / samples
    ys = y0 + (np.arange(samples) + 0.5) * (y1 - y0) / samples
    grid = (xs[None, :] + 1j * ys[:, None]).reshape(-1)
    covered = np.zeros(grid.size, dtype=bool)
    for centre, radius in zip(centres, radii):
        if radius > 0:
            covered |= np.abs(grid - centre) < radius
    return float(covered.mean())
