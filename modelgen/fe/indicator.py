"""Error indicators of a reduced model's eigenvalues, measured on the full model.

A reduced eigenvalue ``λ`` with right and left eigenvectors ``y``, ``z`` of the projected QEP
``P_r(λ) = W^T P(λ) W`` (``W`` the basis, with the law's rows unreduced) is lifted to the full
model, ``x = W y``, ``w = W z``; its residual there is ``r = P(λ) x`` (one sparse mat-vec per
affine term). To first order the full eigenvalue nearest ``λ`` is ``λ - ŵ^H r / ŵ^H P'(λ) x``
(``ŵ`` the full left eigenvector); with ``ŵ ≈ w`` its error is at most about
``‖S r‖ ‖S⁻¹ w‖ / |z^H P_r'(λ) y|`` (1/s; S the basis' equilibration of the DOFs): the residual
weighted by the eigenvalue's condition.
The residual alone is no bound: on a 300-DOF chain at a near-defective cluster between snapshots
it was 0.013 1/s for an eigenvalue 7.6 1/s off, and the weighted one 1.25e4 (it never fell below
the error of one of the 136 eigenvalues there). It is an indicator, not a proof.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

#: relative move of λ when the projected P_r(λ) is exactly singular in floating point
NUDGE = 1e-13


def _vectors(Mr: np.ndarray, Dr: np.ndarray, Kr: np.ndarray, lam: complex) -> tuple[np.ndarray, np.ndarray]:
    """Right and left null vectors of ``P_r(λ)`` by two steps of inverse iteration each."""
    rng = np.random.default_rng(3)
    m = Mr.shape[0]
    for shift in (lam, lam * (1 + NUDGE * (1 + 1j)) + NUDGE * (1 + 1j)):
        with np.errstate(all="ignore"):
            lu = scipy.linalg.lu_factor(shift * shift * Mr + shift * Dr + Kr, check_finite=False)
            y = rng.standard_normal(m) + 1j * rng.standard_normal(m)
            z = y.copy()
            for _ in range(2):
                y = scipy.linalg.lu_solve(lu, y, check_finite=False)
                y = y / np.linalg.norm(y)
                z = scipy.linalg.lu_solve(lu, z, trans=2, check_finite=False)
                z = z / np.linalg.norm(z)
        if np.all(np.isfinite(y)) and np.all(np.isfinite(z)):
            return y, z
    return np.full(m, np.nan), np.full(m, np.nan)


def indicator(reduced_qep, residual, lift, lam: complex, scale=None) -> float:
    """``‖S P(λ) W y‖ ‖S⁻¹ W z‖ / |z^H P_r'(λ) y|`` (module doc); ``reduced_qep`` ``(M_r, D_r,
    K_r)`` dense, ``residual(λ, x)`` the full ``P(λ) x``, ``lift(y)`` ``W y``; ``scale`` the
    diagonal ``S`` of the equilibrated coordinates (None: 1), in which the norms are taken, so
    that the indicator does not depend on the units of the DOFs (``|ŵ^H r| <= ‖S⁻¹ŵ‖ ‖S r‖``
    for any diagonal S)."""
    Mr, Dr, Kr = reduced_qep
    y, z = _vectors(Mr, Dr, Kr, lam)
    if not np.all(np.isfinite(y)):
        return float("inf")
    denominator = abs(np.vdot(z, (2 * lam) * (Mr @ y) + Dr @ y))
    s = 1.0 if scale is None else scale
    with np.errstate(all="ignore"):
        value = np.linalg.norm(s * residual(lam, lift(y))) * np.linalg.norm(lift(z) / s) / denominator
    return float(value) if np.isfinite(value) else float("inf")
