"""NumPy counterpart of the C kernel's Routh-Hurwitz stability test."""

from __future__ import annotations

import numpy as np


def shifted(c: np.ndarray, sigma: float) -> np.ndarray:
    """Coefficients (N, n+1), descending, of ``p(s - sigma)`` for the polynomials ``c``: every
    root moved right by ``sigma`` (repeated synthetic division, a Taylor shift)."""
    q = np.array(c, dtype=np.float64)
    n = q.shape[1] - 1
    for i in range(n):
        for j in range(1, n + 1 - i):
            q[:, j] -= sigma * q[:, j - 1]
    return q


def hurwitz_stable(c: np.ndarray) -> np.ndarray:
    """Sign-only stability of polynomials ``c`` (N, n+1), descending powers, vectorised.

    True where every root has negative real part: all coefficients share the sign of
    ``c[:, 0]`` (Lienard-Chipart necessary condition) and the first column of the
    Routh array stays positive. NaN rows give False.
    """
    c = np.asarray(c, dtype=np.float64)
    n = c.shape[1] - 1
    with np.errstate(all="ignore"):
        c = c * np.sign(c[:, :1])
        ok = np.all(c[:, 1:] > 0, axis=1) & (c[:, 0] > 0)
        width = n // 2 + 2
        row0 = np.zeros((c.shape[0], width))
        row1 = np.zeros((c.shape[0], width))
        row0[:, : len(c[0, 0::2])] = c[:, 0::2]
        row1[:, : len(c[0, 1::2])] = c[:, 1::2]
        for _ in range(2, n + 1):
            pivot = row1[:, :1]
            ok &= pivot[:, 0] > 0
            nxt = np.zeros_like(row0)
            nxt[:, :-1] = row0[:, 1:] - row0[:, :1] * row1[:, 1:] / pivot
            row0, row1 = row1, nxt
        ok &= row1[:, 0] > 0
    return ok

