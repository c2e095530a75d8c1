"""Bounded Gauss–Newton (Levenberg–Marquardt) on residuals with exact Jacobians, and the
covariance and identifiability of its solution.

``fun(theta) -> (r (m,), J (m, k))`` comes from a casadi graph (exact derivatives). Steps
solve ``(JᵀJ + λ diag(JᵀJ)) δ = −Jᵀr`` (Marquardt's scaling, so the damping does not
depend on the parameters' units); a step that lowers the cost is taken and λ shrinks,
otherwise λ grows. Bounds are enforced by projecting each trial point into the box.

The covariance of ``theta`` is the sandwich ``H⁺ S H⁺`` with a Newey–West estimate of the
scores' long-run covariance, or for output error the score's covariance from the noise of
each output (:mod:`.covariance`; residuals of smoothed or densely sampled signals are
neither independent nor of one level). Identifiability is read off the
column-normalised Jacobian: a singular value below ``rcond`` times the largest marks an
exactly degenerate direction and the parameters that load on it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .covariance import sandwich

__all__ = ["Solution", "solve", "marquardt_step", "covariance", "correlation_time"]


@dataclass
class Solution:
    """theta (k,); r (m,) and J (m, k) at theta; cost = ½ r·r; iterations; converged; message."""

    theta: np.ndarray
    r: np.ndarray
    J: np.ndarray
    cost: float
    iterations: int
    converged: bool
    message: str


def _finite(r, J) -> bool:
    finite_J = J.finite() if hasattr(J, "finite") else np.all(np.isfinite(J))
    return bool(np.all(np.isfinite(r)) and finite_J)


def _usable_cost(r, J) -> float:
    """The cost ½ r·r of a point, or inf where the point cannot be iterated from: r or J not
    finite, ½ r·r overflowing, or (dense J) the normal equations ``JᵀJ``, ``Jᵀr`` overflowing
    (their entries are bounded by ‖J‖²_F and ‖J‖_F‖r‖, computed here in O(m k))."""
    if not _finite(r, J):
        return float("inf")
    with np.errstate(over="ignore", invalid="ignore"):   # a point far out: inf, rejected
        cost = 0.5 * float(r @ r)
        if isinstance(J, np.ndarray) and J.size and not np.isfinite(float(np.sum(J * J)) * max(2.0 * cost, 1.0)):
            return float("inf")
    return cost


def marquardt_step(r: np.ndarray, J: np.ndarray, lam: float) -> np.ndarray:
    """The damped Gauss–Newton step (k,): ``(JᵀJ + λ diag(JᵀJ)) δ = −Jᵀr`` (dense)."""
    g = J.T @ r
    H = J.T @ J
    d = np.maximum(np.diag(H), 1e-12 * max(np.max(np.diag(H)), 1e-300))
    return np.linalg.solve(H + lam * np.diag(d), -g)


def solve(fun, theta0, lower=None, upper=None, max_iter: int = 50, tol: float = 1e-10,
          lam0: float = 1e-3, step=marquardt_step) -> Solution:
    """Minimise ½‖r(θ)‖² from ``theta0`` (k,) inside [lower, upper] (each (k,) or None).

    ``step(r, J, lam) -> δ`` solves the damped normal equations at the current point (dense
    Marquardt by default; a structured problem passes its own, e.g. the Schur complement
    of the shared-parameter fit, whose ``J`` is then any object with a ``finite()``
    method); it raises :class:`numpy.linalg.LinAlgError` where the system is singular."""
    theta = np.asarray(theta0, dtype=np.float64).copy()
    k = theta.size
    lo = np.full(k, -np.inf) if lower is None else np.asarray(lower, dtype=np.float64)
    hi = np.full(k, np.inf) if upper is None else np.asarray(upper, dtype=np.float64)
    theta = np.clip(theta, lo, hi)
    r, J = fun(theta)
    if not _finite(r, J):
        return Solution(theta, r, J, float("inf"), 0, False, "the residual is not finite at the start")
    cost = _usable_cost(r, J)
    if not np.isfinite(cost):
        return Solution(theta, r, J, float("inf"), 0, False, "the residual's sum of squares or its normal equations "
                                                             "overflow in double precision at the start")
    lam = lam0
    for it in range(1, max_iter + 1):
        accepted, lam, diverged = _damped_step(fun, step, theta, r, J, cost, lam, lo, hi)
        if accepted is None:
            if diverged:
                return Solution(theta, r, J, cost, it, True, "no further decrease: every trial step diverged "
                                                             "(residuals or normal equations not finite there)")
            return Solution(theta, r, J, cost, it, True, "no further decrease (local minimum)")
        trial, r_t, J_t, cost_t = accepted
        change = np.max(np.abs(trial - theta) / (np.abs(theta) + 1e-8))
        reduction = (cost - cost_t) / max(cost, 1e-300)
        theta, r, J, cost = trial, r_t, J_t, cost_t
        if reduction < tol or change < 1e-9:
            return Solution(theta, r, J, cost, it, True, "converged")
    return Solution(theta, r, J, cost, max_iter, False, f"stopped after {max_iter} iterations")


def _damped_step(fun, step, theta, r, J, cost, lam, lo, hi):
    """One Levenberg–Marquardt iteration: up to 12 damped trials from ``theta``; a trial is
    taken when its cost is finite and lower (λ shrinks), else rejected (λ grows), a trial
    whose step or point is not finite like any other. Returns ``((trial, r, J, cost) or
    None, λ, whether every trial diverged)``."""
    diverged = 0
    for _ in range(12):
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                delta = step(r, J, lam)
        except np.linalg.LinAlgError:
            lam *= 10.0
            continue
        if not np.all(np.isfinite(delta)):
            diverged += 1
            lam *= 10.0
            continue
        trial = np.clip(theta + delta, lo, hi)
        r_t, J_t = fun(trial)
        cost_t = _usable_cost(r_t, J_t)
        if cost_t < cost:
            return (trial, r_t, J_t, cost_t), max(lam / 3.0, 1e-12), False
        diverged += not np.isfinite(cost_t)
        lam *= 10.0
    return None, lam, diverged == 12


@functools.lru_cache(maxsize=256)
def fast_length(n: int) -> int:
    """The smallest ``2^a 3^b 5^c >= n`` (n >= 1): ``scipy.fft.next_fast_len(n, real=True)``
    (pocketfft's good size of a real transform; equal for every n up to 300 000 and beyond,
    tested), without importing scipy, whose array-API layer costs a fit worker 0.2-0.3 s
    to import."""
    if n <= 6:
        return max(int(n), 1)
    best = 1 << (n - 1).bit_length()
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            x = p35
            while x < n:
                x *= 2
            best = min(best, x)
            p35 *= 3
        p5 *= 5
    return best


def correlation_time(e: np.ndarray) -> float:
    """Integrated autocorrelation time of residuals ``e`` (samples, >= 1): a diagnostic (the
    covariance is :func:`modelgen.identify.covariance.sandwich`)."""
    e = np.asarray(e, dtype=np.float64)
    e = e - e.mean()
    n = e.size
    if n < 3:
        return 1.0
    m = fast_length(2 * n)   # any length >= 2n - 1 gives the same (linear) autocorrelation
    spec = np.fft.rfft(e, m)
    acf = np.fft.irfft(spec * np.conj(spec), m)[:n]
    if acf[0] <= 0:
        return 1.0
    rho = acf / acf[0]
    neg = np.nonzero(rho <= 0)[0]
    stop = int(neg[0]) if neg.size else n
    return float(max(1.0, 1.0 + 2.0 * np.sum(rho[1:stop])))


def covariance(J: np.ndarray, r: np.ndarray, rcond: float = 1e-9, time_index=None, noise=None):
    """Covariance of θ at a least-squares solution and its degenerate directions: the
    sandwich with a Newey–West meat (:func:`modelgen.identify.covariance.sandwich`).

    ``time_index`` (m,): the sample of each residual row (rows of one sample form one score);
    None: every row its own sample. ``noise``: the residual rows' noise layout for the meat
    from the noise's autocovariance (output error, :func:`~.covariance.noise_meat`).
    Returns ``(cov (k, k), condition, degenerate: set of
    column indices loading on directions with singular value < rcond * largest)``.
    """
    cov, condition, degenerate, _ = sandwich(J, r, time_index, rcond, noise=noise)
    return cov, condition, degenerate
