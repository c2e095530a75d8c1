"""The one matrix exponential of the project's friction-law integration.

``expm_affine(X, y)`` gives ``(e^X, phi1(X) y)`` for a batch of small matrices held
component-major (an n x n nested list of arrays, ``None`` for a structural zero), by
scaling and squaring with a Taylor polynomial whose degree is chosen so that its
truncation is below 1e-16 (:data:`TAYLOR_TOL`). ``phi_step(J, f, h) = h phi1(h J) f`` is the
exponential Rosenbrock-Euler increment (closed form for one state). Used by the integrator
(:mod:`.exponential`) for the exact steps of laws linear in their states, the
Rosenbrock sub-steps of the others, the pauses and the steady-state relaxation.
"""

from __future__ import annotations

import math

import numpy as np

#: truncation of the Taylor polynomial (relative to the scaled matrix's norm)
TAYLOR_TOL = 1e-16
_TAYLOR_TOL = TAYLOR_TOL

def _mul(a, b):
    if a is None or b is None:
        return None
    return a * b


def _add(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return a + b


def _plus_one(a):
    if isinstance(a, np.ndarray) and a.flags.writeable:
        a += 1.0
        return a
    return a + 1.0


def _matmul(X, Y):
    n = len(X)
    return [[_sum(_mul(X[i][k], Y[k][j]) for k in range(n)) for j in range(n)] for i in range(n)]


def _matvec(X, v):
    n = len(X)
    return [_sum(_mul(X[i][k], v[k]) for k in range(n)) for i in range(n)]


def _sum(terms):
    out = None
    for t in terms:
        out = _add(out, t)
    return out


def _scale(X, c):
    return [[None if e is None else e * c for e in row] for row in X]


def _theta(X) -> float:
    """max over the batch of the infinity norm of X."""
    rows = [_sum(None if e is None else np.abs(e) for e in row) for row in X]
    values = [float(np.max(r)) for r in rows if r is not None]
    return max(values) if values else 0.0


def _taylor_exp(X, degree):
    """Horner for e^X: E <- I + X E / k; the products are fresh arrays, scaled in place."""
    n = len(X)
    E = [[1.0 if i == j else None for j in range(n)] for i in range(n)]
    for k in range(degree, 0, -1):
        E = _matmul(X, E)
        for i in range(n):
            for j in range(n):
                if E[i][j] is not None:
                    E[i][j] *= 1.0 / k
            E[i][i] = 1.0 if E[i][i] is None else _plus_one(E[i][i])
    return E


def _taylor_phi1(X, y, degree):
    """Horner for phi1(X) y = y + X/2 (y + X/3 (y + ...)), to the same degree."""
    w = list(y)
    for k in range(degree + 1, 1, -1):
        Xw = _matvec(X, w)
        for i in range(len(X)):
            if Xw[i] is None:
                Xw[i] = y[i]
                continue
            Xw[i] *= 1.0 / k
            if y[i] is not None:
                Xw[i] += y[i]
        w = Xw
    return w


def expm_affine(X, y):
    """``(e^X, phi1(X) y)`` for a batch: X an n x n nested list of arrays (None = 0),
    y a list of n arrays (or None). phi1(X) = (e^X - I) X^-1, taken as its series."""
    n = len(X)
    theta = _theta(X)
    if not math.isfinite(theta):
        nan = np.full(np.shape(next(e for row in X for e in row if e is not None)), np.nan)
        return [[nan] * n for _ in range(n)], [nan] * n
    squarings = max(0, math.ceil(math.log2(theta / 0.5))) if theta > 0.5 else 0
    if squarings:
        X = _scale(X, 0.5**squarings)
        y = [None if e is None else e * 0.5**squarings for e in y]
    t = theta * 0.5**squarings
    degree, term = 1, t
    while degree < 20 and term * t / (degree + 1) > _TAYLOR_TOL:
        degree += 1
        term *= t / degree
    E, w = _taylor_exp(X, degree), _taylor_phi1(X, y, degree)
    for _ in range(squarings):
        w = [_add(a, b) for a, b in zip(_matvec(E, w), w)]
        E = _matmul(E, E)
    return E, w


def phi_step(J, f, h):
    """``h phi1(h J) f`` for a batch (J n x n nested list, f n arrays, h array or float):
    the exponential Rosenbrock-Euler increment. Closed form for one state."""
    n = len(f)
    if n == 1:
        if f[0] is None:
            return [None]
        x = np.asarray((0.0 if J[0][0] is None else J[0][0]) * h, dtype=float)
        phi = np.array(1.0 + x * (0.5 + x / 6.0))       # series where |x| is small
        np.divide(np.expm1(x), x, out=phi, where=np.abs(x) >= 1e-5)
        return [f[0] * h * phi]
    shape = np.broadcast_shapes(*[np.shape(e) for e in f if e is not None], *[np.shape(e) for row in J for e in row
                                                                                 if e is not None], np.shape(h))
    X = [[None if e is None else np.broadcast_to(e, shape) * h for e in row] for row in J]
    Y = [None if e is None else np.broadcast_to(e, shape) * h for e in f]
    return expm_affine(X, Y)[1]

