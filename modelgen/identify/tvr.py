"""Total-Variation-Regularised differentiation of noisy signals (paper section 2.3.3).

The paper (after Chartrand 2011) finds the derivative ``w`` of noisy data ``f`` on
``[0, T]`` by minimising eq. (23)::

    F(w) = alpha * integral |w'| dt + 1/2 * integral (A w - f)^2 dt,

``A`` being integration from 0.  We solve the same problem in the *antiderivative*
domain.  Write ``u = c + A w`` (the smoothed signal; ``c`` a free integration
constant); then ``w = u'``, ``|w'| = |u''|`` and eq. (23) becomes::

    J(u) = alpha * integral |u''| dt + 1/2 * integral (u - f)^2 dt,

minimised over ``u``.  This is eq. (23) with the integration constant optimised instead
of pinned to the first (noisy) sample ``f(0)``, which is Chartrand's choice.

Discretisation (uniform grid ``t_i = i*dt``, ``i = 0..n-1``):

* ``(D2 u)_i = (u_i - 2 u_{i+1} + u_{i+2}) / dt^2`` for ``i = 0..n-3`` (second differences
  at the interior points only; no boundary rows, so both ends are *natural*: nothing is
  imposed on ``u`` or ``w`` there);
* ``|z|`` is replaced by ``sqrt(z^2 + eps)`` as in eq. (26);
* both integrals by the rectangle rule (weight ``dt`` per node), so that the discrete
  functional converges to the continuous one as ``dt -> 0`` and ``alpha`` does not depend
  on the number of samples.

The minimiser is found by lagged diffusivity (the fixed-point form of eq. (27)):
with ``Q_k = diag(1/sqrt((D2 u_k)^2 + eps))``, each iteration solves the symmetric
positive-definite *pentadiagonal* system ``(I + alpha D2^T Q_k D2) u_{k+1} = f`` by a
banded Cholesky factorisation (:func:`solve_banded`: compiled, LAPACK without a compiler), O(n) per iteration.
Each step minimises a quadratic majoriser of ``J``, so ``J`` decreases monotonically.
Iteration stops when the relative change of the derivative ``||w_{k+1} - w_k|| / ||w_{k+1}||``
falls below ``tol`` (not after a fixed count; ``max_iter`` only guards).

Normalisation (what ``alpha`` means).  The signal is centred and divided by its
standard deviation ``S`` before solving and the result is scaled back, so the
derivative is exactly equivariant in amplitude: ``differentiate(k*f) == k*differentiate(f)``.
With the signal in units of ``S`` and time in seconds, ``alpha`` has units of s^2 (the
TV term is ``alpha * integral |u''|``, the fidelity term ``integral (u - f)^2``); it does
not depend on the sampling rate, the number of samples or the amplitude.  ``eps`` is
``(eps_rel / alpha)^2`` in the same units: curvatures below ``eps_rel/alpha`` (signal
standard deviations per s^2) are penalised quadratically instead of absolutely.

The derivative at the nodes is the central difference of ``u`` (second-order one-sided
differences at the two end nodes).

Missing samples (fidelity weights).  ``weights`` (n,) >= 0 multiply the fidelity term per
node, ``1/2 * sum_i w_i (u_i - f_i)^2 dt``; each step solves ``(W + alpha D2^T Q_k D2) u = W g``
with the same banded Cholesky factorisation.  A sample with weight zero does not pull on
``u`` at all (its value may be NaN): there ``u`` is what the regulariser makes of its
neighbours — across a gap TVR continues with the least total variation of the slope, i.e.
it interpolates and does not invent structure.  The centre and scale of the normalisation
are the weighted mean and standard deviation, so the equivariance in amplitude and offset
holds with weights, and all weights one is the unweighted problem exactly.  At least three
samples need a positive weight (two fix the linear part the regulariser leaves free).
"""

from __future__ import annotations

import functools
import inspect
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["differentiate", "smooth", "smooth_many", "smooth_quadratic", "TVRInfo", "response", "gradient_matrix",
           "solve_banded", "noise_band"]


@functools.lru_cache(maxsize=1)
def _band_library() -> dict:
    """The compiled pentadiagonal routines (``csrc/mg_band.c``) by name, or {} without a C compiler."""
    import ctypes

    from modelgen.codegen.build import project_kernels

    long, ptr = ctypes.c_long, ctypes.c_void_p
    # {} without a usable compiler: LAPACK (the same solution, slower at this bandwidth)
    fns = project_kernels("mg_band", {"mg_pentadiag_solve": [long, long] + [ptr] * 3,
                                      "mg_pentadiag_noise_band": [long] + [ptr] * 4,
                                      "mg_tvr_steps": [long] + [ptr] * 10,
                                      "mg_pentadiag_factor": [long] + [ptr] * 2,
                                      "mg_pentadiag_substitute": [long, long] + [ptr] * 2,
                                      "mg_column_sumsq": [long, long] + [ptr] * 2,
                                      "mg_score_block": [long] * 4 + [ptr] * 6})
    for fn in fns.values():
        fn.restype = ctypes.c_long
    return fns


def _pentadiagonal():
    """The compiled pentadiagonal solver, or None without a C compiler."""
    return _band_library().get("mg_pentadiag_solve")


def _noise_band_routine():
    """The compiled band of ``A⁻¹ W A⁻¹`` (:func:`noise_band`), or None without a C compiler."""
    return _band_library().get("mg_pentadiag_noise_band")


def solveh_banded(ab: np.ndarray, b: np.ndarray, **options) -> np.ndarray:
    """``scipy.linalg.solveh_banded``, imported when first needed: only without a C compiler
    or for a matrix the compiled sweep finds not positive definite, so a warm study does not
    import ``scipy.linalg`` (0.1-0.3 s per process, with the array-API layer it pulls)."""
    from scipy.linalg import solveh_banded as lapack

    return lapack(ab, b, **options)


def solve_banded(ab: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``scipy.linalg.solveh_banded(ab, b, lower=True)`` for the smoothers' symmetric positive
    definite pentadiagonal systems (``ab`` (3, n) lower band form; ``b`` (n,) or (n, k)).

    One compiled Cholesky sweep: LAPACK's band Cholesky makes two BLAS calls per row at
    this bandwidth, which cost ten times the arithmetic (the identification's largest
    cost). Without a C compiler, and for a matrix that is not positive definite (the
    LinAlgError), LAPACK."""
    fn = _pentadiagonal() if ab.shape[0] == 3 else None
    if fn is None:
        return solveh_banded(ab, b, lower=True, check_finite=False)
    factor = _FACTORS.get(id(ab))
    if factor is not None and factor[0] is ab and np.shape(b)[0] == ab.shape[1] and np.ndim(b) <= 2:
        return _substitute(factor[1], b)
    a = np.ascontiguousarray(ab, dtype=np.float64)
    x = np.array(b, dtype=np.float64, order="C")
    n = a.shape[1]
    if x.shape[0] != n or x.ndim > 2:
        return solveh_banded(ab, b, lower=True, check_finite=False)
    work = np.empty(4 * n)
    if fn(n, 1 if x.ndim == 1 else x.shape[1], a.ctypes.data, x.ctypes.data, work.ctypes.data):
        return solveh_banded(ab, b, lower=True, check_finite=False)
    return x


#: factors of the quadratic smoothers' matrices in use (:func:`_quadratic_system` registers the
#: one it hands out): id -> (matrix, factor)
_FACTORS: dict = {}


@functools.lru_cache(maxsize=8)
def _shared_quadratic(n: int, scale: float) -> tuple[np.ndarray, np.ndarray | None]:
    """The quadratic smoother's matrix ``I + scale D2ᵀD2`` (lower band form (3, n),
    read-only), made and factorised once per length and scale: every application of one
    length and step, and each of the fit's solves with it (the smoothing, the bias
    correction, the score covariance), use the same. Its factor is the compiled sweep's, so
    a solve with it gives the numbers of :func:`solve_banded` on a fresh copy. ``(matrix,
    factor or None)``: the factor lives as long as the cached matrix."""
    ab = _system(np.ones(n - 2), n, scale)
    ab.flags.writeable = False
    fns = _band_library()
    if "mg_pentadiag_factor" in fns and "mg_pentadiag_substitute" in fns:
        work = np.empty(4 * n)         # the factor and the reciprocals of its diagonal
        if not fns["mg_pentadiag_factor"](n, ab.ctypes.data, work.ctypes.data):
            return ab, work
    return ab, None


def _quadratic_system(n: int, scale: float, w: np.ndarray | None) -> np.ndarray:
    """``_system(ones, n, scale, w)`` of a quadratic smoother; without weights the shared,
    factorised matrix (:func:`_shared_quadratic`)."""
    if w is None and n >= 3:
        ab, work = _shared_quadratic(int(n), float(scale))
        if work is not None and _FACTORS.get(id(ab), (None,))[0] is not ab:
            if len(_FACTORS) >= 8:           # only matrices handed out lately: the cache holds them
                _FACTORS.clear()
            _FACTORS[id(ab)] = (ab, work)
        return ab
    return _system(np.ones(n - 2), n, scale, w)


def _substitute(work: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The solution for ``b`` (n,) or (n, k) with a stored factor (``mg_pentadiag_substitute``)."""
    x = np.array(b, dtype=np.float64, order="C")
    n = work.size // 4
    _band_library()["mg_pentadiag_substitute"](n, 1 if x.ndim == 1 else x.shape[1], work.ctypes.data,
                                               x.ctypes.data)
    return x


def noise_band(ab: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """The band (3, n) of ``M = A⁻¹ W A⁻¹`` for a symmetric positive definite pentadiagonal
    ``A`` (``ab`` (3, n) lower band form, as :func:`solve_banded`) and ``W = diag(weights)``
    (None: the identity): ``M[i, i]``, ``M[i, i+1]`` and ``M[i, i+2]`` in rows 0, 1, 2 (zero
    past the end). ``M`` is the covariance of a smoother's response ``A⁻¹ W n`` to white
    noise ``n`` of unit variance (:func:`response`), so this is its exact variance and its
    lag-1 and lag-2 covariances per sample, without a draw and without forming ``A⁻¹``.

    ``M = -d/db (A + b W)⁻¹`` at b = 0, and the band of ``(A + b W)⁻¹`` is Takahashi's
    recursion on the factorisation ``L D Lᵀ``, which touches only the band; both are
    differentiated in b exactly (forward mode). O(n): compiled (``csrc/mg_band.c``), without
    a C compiler the same recursion in Python (about 70 times slower). A matrix that is not
    positive definite raises ``numpy.linalg.LinAlgError``."""
    a = np.ascontiguousarray(ab, dtype=np.float64)
    n = a.shape[1]
    w = None if weights is None else np.ascontiguousarray(weights, dtype=np.float64)
    fn = _noise_band_routine()
    if fn is None:
        return _noise_band_python(a, w)
    out = np.empty((3, n))
    work = np.empty(6 * n)
    if fn(n, a.ctypes.data, None if w is None else w.ctypes.data, out.ctypes.data, work.ctypes.data):
        raise np.linalg.LinAlgError("the smoother's matrix is not positive definite")
    return out


def _noise_band_python(a: np.ndarray, w: np.ndarray | None) -> np.ndarray:
    """:func:`noise_band` without a compiler: the recursion of ``mg_pentadiag_noise_band``."""
    n = a.shape[1]
    a0, a1, a2 = a[0].tolist(), a[1].tolist(), a[2].tolist()
    ws = [1.0] * n if w is None else w.tolist()
    D, l1, l2, dD, dl1, dl2 = ([0.0] * (n + 2) for _ in range(6))   # index j + 2: zeros before row 0
    for j in range(n):
        p1, dp1, q, dq, D1, dD1 = l1[j + 1], dl1[j + 1], l2[j + 1], dl2[j + 1], D[j + 1], dD[j + 1]
        p2, dp2, D2, dD2 = l2[j], dl2[j], D[j], dD[j]
        d = a0[j] - D1 * p1 * p1 - D2 * p2 * p2
        if not d > 0.0:
            raise np.linalg.LinAlgError("the smoother's matrix is not positive definite")
        dd = ws[j] - dD1 * p1 * p1 - 2.0 * D1 * p1 * dp1 - dD2 * p2 * p2 - 2.0 * D2 * p2 * dp2
        D[j + 2], dD[j + 2] = d, dd
        if j + 1 < n:
            c = (a1[j] - D1 * q * p1) / d
            l1[j + 2], dl1[j + 2] = c, (-(dD1 * q * p1 + D1 * dq * p1 + D1 * q * dp1) - c * dd) / d
        if j + 2 < n:
            c = a2[j] / d
            l2[j + 2], dl2[j + 2] = c, -c * dd / d
    out = np.zeros((3, n))
    m0, m1, m2 = out
    z0a = z1a = z0b = dz0a = dz1a = dz0b = 0.0
    for i in range(n - 1, -1, -1):
        c1, c2, dc1, dc2 = l1[i + 2], l2[i + 2], dl1[i + 2], dl2[i + 2]
        z2 = -(c1 * z1a + c2 * z0b)
        dz2 = -(dc1 * z1a + c1 * dz1a + dc2 * z0b + c2 * dz0b)
        z1 = -(c1 * z0a + c2 * z1a)
        dz1 = -(dc1 * z0a + c1 * dz0a + dc2 * z1a + c2 * dz1a)
        d = D[i + 2]
        z0 = 1.0 / d - (c1 * z1 + c2 * z2)
        dz0 = -dD[i + 2] / (d * d) - (dc1 * z1 + c1 * dz1 + dc2 * z2 + c2 * dz2)
        m0[i], m1[i], m2[i] = -dz0, -dz1, -dz2
        z0b, dz0b, z0a, dz0a, z1a, dz1a = z0a, dz0a, z0, dz0, z1, dz1
    return out


@dataclass(frozen=True)
class TVRInfo:
    """Convergence record of one :func:`smooth` call.

    iterations: lagged-diffusivity steps taken; converged: the tolerance was met;
    change: final relative change of the derivative; functional: final value of the
    normalised functional ``J`` (signal in units of its standard deviation, per second).
    scale: the standard deviation used to normalise the signal (signal units).
    """

    iterations: int
    converged: bool
    change: float
    functional: float
    scale: float


def _check(signal, dt, alpha, weights=None) -> tuple[np.ndarray, np.ndarray | None]:
    """Validated float64 signal (n,) and weights (n,) or None (all one); NaN where w = 0 -> 0."""
    f = _check_signal(signal)
    if weights is None:
        w = None
        _check_finite(f)
    else:
        f, w = _check_weights(f, weights)
    _check_steps(dt, alpha)
    return f, w


def _check_signal(signal) -> np.ndarray:
    """The signal as float64 (n,): 1-D with at least 3 samples."""
    from modelgen.errors import UserError

    f = np.asarray(signal, dtype=np.float64)
    if f.ndim != 1:
        raise UserError(f"signal must be 1-D, got shape {f.shape}")
    if f.size < 3:
        raise UserError(f"signal needs at least 3 samples, got {f.size}")
    return f


def _check_finite(f: np.ndarray) -> None:
    """Unweighted signal: every sample must be finite."""
    from modelgen.errors import UserError

    if not np.all(np.isfinite(f)):
        raise UserError("signal contains NaN or infinite values (give them weight zero)")


def _check_weights(f: np.ndarray, weights) -> tuple[np.ndarray, np.ndarray | None]:
    """(signal, weights) with weights validated; all-one weights -> None, zero-weight samples -> 0."""
    from modelgen.errors import UserError

    w = np.asarray(weights, dtype=np.float64)
    if w.shape != f.shape:
        raise UserError(f"weights must have the shape of the signal {f.shape}, got {w.shape}")
    if not np.all(np.isfinite(w) & (w >= 0)):
        raise UserError("weights must be finite and >= 0")
    if np.count_nonzero(w) < 3:
        raise UserError(f"signal needs at least 3 samples with a positive weight, got {np.count_nonzero(w)}")
    if not np.all(np.isfinite(f[w > 0])):
        raise UserError("signal contains NaN or infinite values where the weight is positive")
    if np.all(w == 1.0):
        return f, None
    return np.where(w > 0, f, 0.0), w


def _check_steps(dt, alpha) -> None:
    """The sample spacing dt and the regularisation weight alpha must be positive and finite."""
    from modelgen.errors import UserError

    if not (np.isfinite(dt) and dt > 0):
        raise UserError(f"dt must be a positive number of seconds, got {dt!r}")
    if not (np.isfinite(alpha) and alpha > 0):
        raise UserError(f"alpha must be positive (units s^2), got {alpha!r}")


def _normalisation(f: np.ndarray, w: np.ndarray | None) -> tuple[float, float]:
    """(centre, scale): the (weighted) mean and standard deviation of the signal."""
    if w is None:
        return float(np.mean(f)), float(np.std(f))
    total = float(np.sum(w))
    centre = float(np.sum(w * f) / total)
    return centre, float(np.sqrt(np.sum(w * (f - centre) ** 2) / total))


def _bridge(g: np.ndarray, w: np.ndarray | None) -> np.ndarray:
    """Start of the iteration: ``g`` with zero-weight samples linearly interpolated."""
    if w is None or np.all(w > 0):
        return g
    k = np.arange(g.size)
    known = w > 0
    return np.interp(k, k[known], g[known])


def _gradient(u: np.ndarray, dt: float) -> np.ndarray:
    """Derivative of ``u`` (n,) at the nodes: central inside, 2nd-order one-sided at the ends."""
    w = np.empty_like(u)
    w[1:-1] = (u[2:] - u[:-2]) / (2.0 * dt)
    w[0] = (-3.0 * u[0] + 4.0 * u[1] - u[2]) / (2.0 * dt)
    w[-1] = (3.0 * u[-1] - 4.0 * u[-2] + u[-3]) / (2.0 * dt)
    return w


def _norm(x: np.ndarray) -> float:
    """``numpy.linalg.norm`` of a vector as numpy computes it (``sqrt(x.dot(x))``, the same
    number), without its argument handling, which cost ten times the dot product per
    iteration (cProfile of a warm study: 12 000 calls)."""
    return math.sqrt(x.dot(x))


def _second_difference(u: np.ndarray, dt: float) -> np.ndarray:
    return (u[:-2] - 2.0 * u[1:-1] + u[2:]) / (dt * dt)


def _system(q: np.ndarray, n: int, scale: float, w: np.ndarray | None = None) -> np.ndarray:
    """Lower banded form (3, n) of ``W + scale * D2^T diag(q) D2`` with unit-stencil D2.

    ``q`` has n-2 entries (one per second-difference row); ``scale`` carries alpha/dt^4;
    ``w`` (n,) the fidelity weights (None: the identity).
    """
    qp = np.zeros(n + 2)
    qp[2:n] = q
    ab = np.zeros((3, n))
    ab[0] = (1.0 if w is None else w) + scale * (qp[2:] + 4.0 * qp[1:-1] + qp[:-2])
    ab[1, :-1] = -2.0 * scale * (qp[2:n + 1] + qp[1:n])
    ab[2, :-2] = scale * q
    return ab


def smooth(
    signal,
    dt: float,
    alpha: float,
    *,
    eps_rel: float = 1e-2,
    tol: float = 1e-4,
    max_iter: int = 200,
    return_info: bool = False,
    weights=None,
):
    """TV-regularised smoothing: the minimiser ``u`` of ``J`` and its derivative ``w = u'``.

    Parameters
    ----------
    signal: (n,) samples, uniformly spaced, any unit ``[f]``; n >= 3; may hold NaN where
        ``weights`` is zero.
    dt: sampling interval in s.
    alpha: regularisation weight in s^2 (signal normalised to unit standard deviation);
        larger is smoother. Independent of the rate, the length and the amplitude.
    eps_rel: the ``e`` of eq. (26) as ``(eps_rel/alpha)^2`` (dimensionless factor).
    tol: stop when the relative change of the derivative between iterations is below it.
    max_iter: guard on the number of iterations.
    return_info: also return a :class:`TVRInfo`.
    weights: optional (n,) fidelity weights >= 0 (dimensionless; None = all one). Weight
        zero marks a missing sample, bridged by the regulariser (module docstring).

    Returns
    -------
    (u, w) each (n,) float64 — smoothed signal in ``[f]`` and derivative in ``[f]/s``;
    with ``return_info`` a third item, the :class:`TVRInfo`.
    """
    run = _Smoothing(signal, dt, alpha, eps_rel, tol, max_iter, weights)
    _iterate([run])
    return run.result(return_info)


#: :func:`smooth`'s keyword defaults, which :func:`smooth_many` applies to each job
_SMOOTH_DEFAULTS = {k: v.default for k, v in inspect.signature(smooth).parameters.items()
                    if v.kind is inspect.Parameter.KEYWORD_ONLY}


def smooth_many(jobs) -> list:
    """:func:`smooth` of several independent signals at once, with the same results:
    ``jobs`` is a list of ``(signal, dt, alpha, options)`` (``options``: the keyword
    arguments of :func:`smooth`); returns, per job, its result or the exception
    :func:`smooth` raises for it (a bad argument, a system that is not positive definite).
    The signals iterate in lockstep, each until its own stopping rule holds, and each step
    of all of them is one compiled call whose Cholesky sweeps run interleaved (their
    latency chains overlap: the smoothing of an application's columns and of the
    applications of one fit task together)."""
    out, runs = [], []
    for signal, dt, alpha, options in jobs:
        options = {**_SMOOTH_DEFAULTS, **options}
        return_info = options.pop("return_info")
        try:
            run = _Smoothing(signal, dt, alpha, options.pop("eps_rel"), options.pop("tol"),
                             options.pop("max_iter"), options.pop("weights"), **options)
        except Exception as exc:  # noqa: BLE001  (returned for its job: smooth raises it)
            out.append(exc)
            continue
        run.return_info = return_info
        out.append(run)
        runs.append(run)
    _iterate(runs)
    return [o if isinstance(o, Exception) else (o.error or o.result(o.return_info)) for o in out]


class _Smoothing:
    """One signal's lagged-diffusivity iteration (:func:`smooth`): the normalised problem,
    the current iterate ``u`` and derivative ``w``, and the stopping rule."""

    def __init__(self, signal, dt, alpha, eps_rel, tol, max_iter, weights):
        f, fw = _check(signal, dt, alpha, weights)
        self.n = f.size
        self.dt, self.alpha, self.tol, self.max_iter, self.fw = dt, alpha, tol, max_iter, fw
        self.centre, self.scale = centre, scale = _normalisation(f, fw)
        self.error = None
        self.return_info = False
        self.change, self.converged, self.it = np.inf, False, 0
        if not scale > 1e-13 * max(abs(centre), np.finfo(float).tiny):  # constant up to rounding
            self.done, self.constant = True, True
            return
        self.done, self.constant = max_iter < 1, False
        g = (f - centre) / scale
        self.g = g
        self.rhs = g if fw is None else fw * g
        self.eps = (eps_rel / alpha) ** 2
        self.stencil = alpha / dt**4
        self.u = _bridge(g, fw)
        self.w = _gradient(self.u, dt)
        self.buffers = None

    def step_python(self) -> None:
        """One step without the compiled routine (the NumPy expressions it reproduces)."""
        dt = self.dt
        z = _second_difference(self.u, dt) * dt * dt  # unit-stencil second difference
        q = 1.0 / np.sqrt(z * z / dt**4 + self.eps)
        try:
            u = solve_banded(_system(q, self.n, self.stencil, self.fw), self.rhs)
        except np.linalg.LinAlgError as exc:
            self.error, self.done = exc, True
            return
        self.advance(u, _gradient(u, dt))

    def advance(self, u: np.ndarray, w_new: np.ndarray) -> None:
        """Take the step's iterate; stop on the tolerance or the guard."""
        self.it += 1
        norm = _norm(w_new)
        self.change = _norm(w_new - self.w) / norm if norm > 0 else 0.0
        self.u, self.w = u, w_new
        if self.change < self.tol:
            self.converged, self.done = True, True
        elif self.it >= self.max_iter:
            self.done = True

    def result(self, return_info: bool):
        if self.error is not None:
            raise self.error
        n = self.n
        if self.constant:
            u, w = np.full(n, self.centre), np.zeros(n)
            info = TVRInfo(0, True, 0.0, 0.0, 0.0)
            return (u, w, info) if return_info else (u, w)
        u, g, fw, dt, alpha = self.u, self.g, self.fw, self.dt, self.alpha
        d2 = _second_difference(u, dt)
        misfit = (u - g) ** 2 if fw is None else fw * (u - g) ** 2
        functional = alpha * np.sum(np.sqrt(d2 * d2 + self.eps)) * dt + 0.5 * np.sum(misfit) * dt
        info = TVRInfo(self.it, self.converged, float(self.change), float(functional), self.scale)
        u_out = self.centre + self.scale * u
        w_out = self.scale * self.w
        return (u_out, w_out, info) if return_info else (u_out, w_out)


def _iterate(runs: list) -> None:
    """Step every run until each is done (compiled and interleaved where a compiler exists)."""
    active = [r for r in runs if not r.done]
    fn = _band_library().get("mg_tvr_steps")
    while active:
        if fn is None:
            for r in active:
                r.step_python()
        else:
            _compiled_steps(fn, active)
        active = [r for r in active if not r.done]


def _compiled_steps(fn, runs: list) -> None:
    """One step of every run by one call of ``mg_tvr_steps`` (``csrc/mg_band.c``); a run
    whose system is not positive definite is solved by LAPACK, as :func:`solve_banded` does.
    Each run's buffers and their addresses are made at its first step; a step passes them
    as one (7, m) table (a profile of a warm study: the per-step lists of addresses, read
    through ``ndarray.ctypes`` each time, cost a third of the compiled work)."""
    m = len(runs)
    for r in runs:
        if r.buffers is None:
            _step_buffers(r)
    sizes = np.array([r.n for r in runs], dtype=np.int64)
    par = np.array([r.par for r in runs], dtype=np.float64)
    slot = [r.it % 2 for r in runs]
    table = np.array([(r.u_address, *r.static, *r.slots[k]) for r, k in zip(runs, slot)], dtype=np.uintp).T.copy()
    status = np.zeros(m, dtype=np.int64)
    u, rhs, fw, ab, work, x, grad = (row.ctypes.data for row in table)
    fn(m, sizes.ctypes.data, par.ctypes.data, u, rhs, fw, ab, x, grad, work, status.ctypes.data)
    for r, k, bad in zip(runs, slot, status.tolist()):
        if bad:
            try:
                u_new = solveh_banded(r.buffers[0], r.rhs, lower=True, check_finite=False)
            except np.linalg.LinAlgError as exc:
                r.error, r.done = exc, True
                continue
            r.advance(u_new, _gradient(u_new, r.dt))
            r.u_address = u_new.ctypes.data
        else:
            r.advance(r.buffers[2][k], r.buffers[3][k])
            r.u_address = r.slots[k][0]


def _step_buffers(r) -> None:
    """A run's buffers for ``mg_tvr_steps`` (system, work, two iterates and derivatives:
    one is written while the other is the input) and their addresses."""
    n = r.n
    ab, work = np.empty((3, n)), np.empty(4 * n + 2)
    xs, gs = (np.empty(n), np.empty(n)), (np.empty(n), np.empty(n))
    r.buffers = (ab, work, xs, gs)
    r.par = (r.dt, r.dt * r.dt, r.dt**4, r.eps, r.stencil, 2.0 * r.dt)
    r.fw_c = None if r.fw is None else np.ascontiguousarray(r.fw, dtype=np.float64)
    r.static = (r.rhs.ctypes.data, 0 if r.fw_c is None else r.fw_c.ctypes.data, ab.ctypes.data, work.ctypes.data)
    r.slots = tuple((x.ctypes.data, g.ctypes.data) for x, g in zip(xs, gs))
    r.u_address = r.u.ctypes.data


def differentiate(signal, dt: float, alpha: float, **options) -> np.ndarray:
    """TV-regularised derivative of ``signal`` (n,) sampled every ``dt`` s, in ``[signal]/s``.

    ``alpha`` (s^2) weighs total variation of the derivative against fidelity; ``options``
    are those of :func:`smooth` (``eps_rel``, ``tol``, ``max_iter``, ``weights``). Same
    length as the signal. See the module docstring for the functional, discretisation and boundaries.
    """
    options.pop("return_info", None)
    return smooth(signal, dt, alpha, **options)[1]


def smooth_quadratic(signal, dt: float, tau: float, weights=None) -> np.ndarray:
    """Quadratic (Whittaker) smoothing for slowly varying, controlled inputs.

    Minimises ``1/2 sum_i w_i (u_i - f_i)^2 dt + 1/2 tau^4 integral (u'')^2 dt`` with the
    same grid, second differences and natural ends as :func:`smooth`; one banded solve.
    ``tau`` (s) is the time scale below which variation is removed (the filter's
    half-power frequency is ``1/(2 pi tau)``). Linear in the signal, independent of the
    rate. ``weights`` (n,) >= 0 as in :func:`smooth` (zero: missing sample, bridged by a
    cubic-spline-like interpolation; None: all one). Returns ``u`` (n,) in the signal's units.
    """
    f, w = _check(signal, dt, tau, weights)
    n = f.size
    rhs = f if w is None else w * f
    return solve_banded(_quadratic_system(n, tau**4 / dt**4, w), rhs)


# --- non-uniform grids ------------------------------------------------------------------
#
# The same functional on time stamps t (n,), strictly increasing, with spacings h_i:
# divided second differences z_i = 2/(h_i + h_{i+1}) ((u_{i+2} - u_{i+1})/h_{i+1} -
# (u_{i+1} - u_i)/h_i) at the interior nodes, the TV integral by the midpoint weights
# (h_i + h_{i+1})/2 of those nodes and the fidelity integral by the trapezoid weights of
# every node, so each sample counts in proportion to the interval it represents (a rate
# switch from 10 Hz to 100 Hz does not let the fast part outweigh the slow one per second).
# On a uniform grid this is the functional above except for half weights at the two end
# nodes (the trapezoid rule).


def _stamps(time, n: int) -> np.ndarray:
    from modelgen.errors import UserError

    t = np.asarray(time, dtype=np.float64)
    if t.shape != (n,):
        raise UserError(f"time must have the shape of the signal ({n},), got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise UserError("time stamps must be finite")
    h = np.diff(t)
    if not np.all(h > 0):
        k = int(np.flatnonzero(h <= 0)[0]) + 1
        raise UserError(f"time stamps must increase strictly (sample {k}: {t[k - 1]:.9g} s -> {t[k]:.9g} s)")
    return t


def _stencil(t: np.ndarray) -> np.ndarray:
    """(n-2, 3) coefficients of the divided second difference on the stamps ``t``."""
    h0, h1 = np.diff(t)[:-1], np.diff(t)[1:]
    s = h0 + h1
    return np.column_stack([2.0 / (h0 * s), -2.0 / (h0 * h1), 2.0 / (h1 * s)])


def _apply_stencil(c: np.ndarray, u: np.ndarray) -> np.ndarray:
    return c[:, 0] * u[:-2] + c[:, 1] * u[1:-1] + c[:, 2] * u[2:]


def _gradient_on_stamps(u: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Second-order derivative of ``u`` at non-uniform nodes (three-point formulas)."""
    h = np.diff(t)
    w = np.empty_like(u)
    a, b = h[:-1], h[1:]
    w[1:-1] = (-b / (a * (a + b))) * u[:-2] + ((b - a) / (a * b)) * u[1:-1] + (a / (b * (a + b))) * u[2:]
    a, b = h[0], h[1]
    w[0] = -(2 * a + b) / (a * (a + b)) * u[0] + (a + b) / (a * b) * u[1] - a / (b * (a + b)) * u[2]
    a, b = h[-1], h[-2]
    w[-1] = (2 * a + b) / (a * (a + b)) * u[-1] - (a + b) / (a * b) * u[-2] + a / (b * (a + b)) * u[-3]
    return w


def _system_on_stamps(c: np.ndarray, m: np.ndarray, fid: np.ndarray) -> np.ndarray:
    """Lower banded form (3, n) of ``diag(fid) + D^T diag(m) D`` (D: rows of ``c``)."""
    n = fid.size
    ab = np.zeros((3, n))
    ab[0] = fid
    for j in range(3):
        np.add.at(ab[0], np.arange(j, j + n - 2), m * c[:, j] ** 2)
    for j in range(2):
        np.add.at(ab[1], np.arange(j, j + n - 2), m * c[:, j] * c[:, j + 1])
    ab[2, :n - 2] = m * c[:, 0] * c[:, 2]
    return ab


def smooth_on_stamps(signal, time, alpha: float, *, eps_rel: float = 1e-2, tol: float = 1e-4,
                     max_iter: int = 200, weights=None):
    """TV-regularised smoothing of samples taken at non-uniform ``time`` stamps.

    signal (n,) in ``[f]``; time (n,) s, strictly increasing (jitter, rate switches and
    gaps are data); alpha in s^2 as for :func:`smooth` (signal normalised by its
    time-weighted standard deviation); weights (n,) >= 0 multiply the trapezoid fidelity
    weight of each sample (zero: missing). Returns ``(u, w)`` (n,) each: the smoothed
    signal in ``[f]`` and its derivative in ``[f]/s`` at the stamps.
    """
    f, fw = _check(signal, 1.0, alpha, weights)
    n = f.size
    t = _stamps(time, n)
    h = np.diff(t)
    trapezoid = np.concatenate([[h[0] / 2], (h[:-1] + h[1:]) / 2, [h[-1] / 2]])
    fid = trapezoid if fw is None else trapezoid * fw
    total = float(fid.sum())
    centre = float(np.sum(fid * f) / total)
    scale = float(np.sqrt(np.sum(fid * (f - centre) ** 2) / total))
    if not scale > 1e-13 * max(abs(centre), np.finfo(float).tiny):
        return np.full(n, centre), np.zeros(n)
    g = (f - centre) / scale
    rhs = fid * g
    c = _stencil(t)
    mid = (h[:-1] + h[1:]) / 2
    eps = (eps_rel / alpha) ** 2
    u = _bridge(g, fw)
    w = _gradient_on_stamps(u, t)
    for _ in range(max_iter):
        z = _apply_stencil(c, u)
        q = alpha * mid / np.sqrt(z * z + eps)
        u = solve_banded(_system_on_stamps(c, q, fid), rhs)
        w_new = _gradient_on_stamps(u, t)
        norm = _norm(w_new)
        change = _norm(w_new - w) / norm if norm > 0 else 0.0
        w = w_new
        if change < tol:
            break
    return centre + scale * u, scale * w


def differentiate_on_stamps(signal, time, alpha: float, **options) -> np.ndarray:
    """TV-regularised derivative (n,) in ``[signal]/s`` of samples at non-uniform stamps
    (:func:`smooth_on_stamps`)."""
    return smooth_on_stamps(signal, time, alpha, **options)[1]


def response(u, dt: float, alpha: float | None, scale: float = 1.0, weights=None, eps_rel: float = 1e-2,
             tau: float | None = None) -> np.ndarray:
    """The linear response of a smoother at its solution: ``δu = H⁻¹ W δf`` for a small
    change ``δf`` of the data. Returns ``H`` in lower banded form (3, n) for
    ``scipy.linalg.solveh_banded``.

    TVR (:func:`smooth`, ``alpha``): ``H`` is the Hessian of the normalised functional at
    the smoothed signal ``u`` (n,) — ``W + α/dt⁴ D₂ᵀ diag(e/(c² + e)^{3/2}) D₂`` with ``c``
    the curvature of ``(u − mean)/scale`` (``scale``: :attr:`TVRInfo.scale`); exact to
    first order. Quadratic (:func:`smooth_quadratic`, ``tau``; ``alpha`` None): the
    smoother is linear, ``H = W + τ⁴/dt⁴ D₂ᵀD₂``.
    """
    u = np.asarray(u, dtype=np.float64)
    n = u.size
    w = None if weights is None else np.asarray(weights, dtype=np.float64)
    if tau is not None:
        return _quadratic_system(n, tau**4 / dt**4, w)
    if not scale > 0:
        return _system(np.zeros(n - 2), n, 0.0, w)
    eps = (eps_rel / alpha) ** 2
    c = _second_difference(u / scale, dt)
    return _system(eps / (c * c + eps) ** 1.5, n, alpha / dt**4, w)


@functools.lru_cache(maxsize=8)
def gradient_matrix(n: int, dt: float):
    """The derivative operator of :func:`smooth` as a sparse (n, n) matrix (central inside,
    second-order one-sided at the ends). Cached (applications of one procedure share it):
    do not modify the returned matrix."""
    from scipy.sparse import coo_matrix

    i = np.arange(1, n - 1)
    rows = np.concatenate([i, i, [0, 0, 0, n - 1, n - 1, n - 1]])
    cols = np.concatenate([i + 1, i - 1, [0, 1, 2, n - 1, n - 2, n - 3]])
    vals = np.concatenate([np.full(n - 2, 1.0), np.full(n - 2, -1.0), [-3.0, 4.0, -1.0, 3.0, -4.0, 1.0]])
    return coo_matrix((vals / (2.0 * dt), (rows, cols)), shape=(n, n)).tocsr()
