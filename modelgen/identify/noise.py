"""The covariance of equation-error scores from the sensor noise, propagated through the
smoothers (the meat of the equation-error sandwich).

Equation error regresses TVR derivatives of the measured states on a library of smoothed
states and inputs. Its residuals are mostly *derivatives* of the smoothing error, whose
spectral density vanishes at frequency zero: their autocorrelation has long negative
lobes that cancel the positive ones, so a Newey–West estimate from the residuals
(:func:`.covariance.long_run`) overstates the scores' covariance severalfold. Instead
the white noise of each measured column is propagated to first order:

* the smoothers' linear response at their solution, ``δu_s = H_s⁻¹ W_s n_s``
  (:func:`.tvr.response`: the Hessian of the TVR functional, the quadratic smoother's
  matrix), and the derivative ``δu̇_s = G δu_s`` (:func:`.tvr.gradient_matrix`);
* rate j's score ``Θ_jᵀ e_j`` (e_j = u̇_j − Θ_j ξ_j over the regression rows) then changes
  by ``B_jsᵀ δu_s`` with ``B_js = [s = j] Gᵀ Θ_j − (∂Θ_j/∂s · ξ_j) ⊙ Θ_j + (∂Θ_j/∂s) ⊙ e_j``;
* with ``n_s`` white of variance ``σ_s²`` (the RMS of raw minus smoothed),
  ``meat = Σ_s σ_s² P_sᵀ P_s``, ``P_s = W_s H_s⁻¹ B_s``; noise coloured by the rig's
  anti-aliasing filter as AR(1) of lag-1 correlation φ_s: ``P_sᵀ Σ_s P_s`` (:func:`coloured`).

One banded solve per coefficient and column (O(n) each).

Errors in variables. The library is evaluated on *smoothed* states and inputs, whose noise
``δu_s`` enters the regressors too; at second order it biases the coefficients by
``(ΘᵀΘ)⁻¹ (E[ΔΘᵀ Δu̇_j] − E[ΔΘᵀ ΔΘ] ξ_j)`` (attenuation), with ``ΔΘ = Σ_s ∂Θ/∂s ⊙ δu_s``.
:func:`regressor_noise_bias` computes it with the smoothed noise's variance per sample and
its covariance with its own derivative taken exactly from the band of ``H_s⁻¹ W_s² H_s⁻¹``
(:func:`.tvr.noise_band`, O(n) per column, no draws). Evaluated
at the attenuated estimate, it is a lower bound of the bias's size. It is negligible when the states move far more than
their smoothing noise in every direction the regression uses, and dominant when a
parameter lives in a nearly collinear direction (a fast relaxation that keeps a state
within a fraction of its noise of its quasi-steady value).

What it covers: the scatter from
the sensor noise of states and inputs; not a model error or a sensor offset (as every
standard error, docs/identification.md *Standard errors*).
"""

from __future__ import annotations

import numpy as np

from .dense import column_norms, eigh
from .library import monomials
from .tvr import gradient_matrix, noise_band, solve_banded

__all__ = ["equation_error_meat", "library_slopes", "regressor_noise_bias", "regressor_noise_bias_sampled",
           "smoothed_noise_moments"]


def coloured(P: np.ndarray, phi: float) -> np.ndarray:
    """``Lᵀ P`` for the AR(1) noise of lag-1 correlation ``phi`` and unit variance, ``n =
    L w`` (w white): then ``Pᵀ Σ P = (Lᵀ P)ᵀ (Lᵀ P)`` with ``Σ_ts = phi^|t-s|``. One
    backward recursion, O(n) per column."""
    from scipy.signal import lfilter

    Q = lfilter([1.0], [1.0, -phi], P[::-1], axis=0)[::-1]
    Q[1:] *= np.sqrt(1.0 - phi * phi)
    return Q


def library_slopes(lib, values: dict, smoothers: dict, noise: dict) -> dict:
    """``(variable, rate j) -> ∂Θ_j/∂variable`` (n, k_j) by a central difference, for every
    smoothed variable with noise (the columns whose noise enters the scores and the bias):
    computed once per fit for :func:`equation_error_meat` and :func:`regressor_noise_bias`."""
    slopes = {}
    shortcut = _bounded(lib, values)
    for name in smoothers:
        if not noise.get(name, 0.0) > 0 or name not in values:
            continue
        x = values[name]
        h = 1e-6 * max(float(np.max(np.abs(x))), 1e-300)
        plus, minus = dict(values), dict(values)
        plus[name], minus[name] = x + h, x - h
        for j in range(len(lib.states)):
            if not shortcut:
                slopes[name, j] = (lib.evaluate(plus, j) - lib.evaluate(minus, j)) / (2.0 * h)
                continue
            # the terms without the variable are equal in plus and minus: their slope is 0.0
            # exactly, so only the terms with it are evaluated (the same numbers)
            exponents = lib.rates[j].exponents
            v = lib.variables.index(name) if name in lib.variables else -1
            uses = [k for k, e in enumerate(exponents) if v >= 0 and e[v]]
            out = np.zeros((x.size, len(exponents)))
            if uses:
                terms = [exponents[k] for k in uses]
                up, down = monomials(plus, lib.variables, terms), monomials(minus, lib.variables, terms)
                out[:, uses] = (up - down) / (2.0 * h)
            slopes[name, j] = out
    return slopes


def _bounded(lib, values: dict) -> bool:
    """Every library term is finite on ``values`` and on their ±h shifts without evaluating
    it: every variable finite and below 1e60 in size, every term of degree at most 4 (so no
    product overflows and an unused term's difference is 0.0, not NaN)."""
    if any(sum(e) > 4 for rate in lib.rates for e in rate.exponents):
        return False
    for name in lib.variables:
        x = values.get(name)
        if x is None or not np.all(np.abs(x) < 1e60):
            return False
    return True


def equation_error_meat(lib, values: dict, coefs: list, derivs: dict, rows: np.ndarray, smoothers: dict,
                        noise: dict, dt: float, colour: dict | None = None, slopes: dict | None = None,
                        process: dict | None = None, thetas: list | None = None) -> np.ndarray:
    """Covariance (K, K) of the stacked scores of every rate from the columns' white noise.

    ``lib``: the known-structure library; ``values``: variable -> smoothed (n,); ``coefs``:
    ξ_j per rate; ``derivs``: state -> smoothed derivative (n,); ``rows`` bool (n,) the
    regression rows; ``smoothers``: variable -> (H banded (3, n), weights (n,) or None);
    ``noise``: variable -> σ (per sample, the column's units); ``colour``: variable -> lag-1
    correlation φ of its noise taken as AR(1) (missing or 0: white); ``slopes``:
    :func:`library_slopes` (None: computed here); ``process``: variable -> (columns (n, q),
    variances (q,)) of a known error in that measured column besides its white noise, ``columns @
    c`` with independent ``c`` of those variances (the generator's within-application model
    error, :func:`.calibration.within_error_process`): it adds ``(P_sᵀ E) V (P_sᵀ E)ᵀ`` with
    ``P_s = W_s H_s⁻¹ B_s`` before the white noise's colouring; ``thetas``: the library
    matrices Θ_j (n, k_j) on ``values`` where already evaluated (None: evaluated here).
    """
    if slopes is None:
        slopes = library_slopes(lib, values, smoothers, noise)
    n = rows.size
    every = bool(rows.all())              # no row left out (no missing sample, no trim): no masking
    R = rows.astype(np.float64)
    if thetas is None:
        thetas = [lib.evaluate(values, j) for j in range(len(lib.states))]
    resid = [derivs[state] - thetas[j] @ coefs[j] for j, state in enumerate(lib.states)]
    if not every:
        resid = [R * e for e in resid]
    sizes = [c.size for c in coefs]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    K = int(offsets[-1])
    meat = np.zeros((K, K))
    process = process or {}
    for name in _propagated(smoothers, values, noise, process):
        H, weights = smoothers[name]
        sigma = noise.get(name, 0.0)
        B = np.zeros((n, K))
        for j, state in enumerate(lib.states):
            block = B[:, offsets[j]:offsets[j + 1]]
            if state == name:
                block += gradient_transpose(thetas[j] if every else R[:, None] * thetas[j], dt)
            dTheta = slopes[name, j]
            if not np.any(dTheta):
                continue
            add_score_block(B, int(offsets[j]), dTheta, resid[j], dTheta @ coefs[j], thetas[j],
                            None if every else R)
        if not np.any(B):
            continue
        P = solve_banded(H, B)
        if weights is not None:
            P = weights[:, None] * P
        meat += _process_meat(P, process.get(name))
        phi = (colour or {}).get(name, 0.0)
        P = coloured(P, phi) if phi > 0 else P
        meat += sigma * sigma * (P.T @ P)
    return meat


def add_score_block(B: np.ndarray, offset: int, dTheta: np.ndarray, resid: np.ndarray, s: np.ndarray,
                    theta: np.ndarray, R: np.ndarray | None) -> None:
    """``B[:, offset:offset + k] += R (dTheta ⊙ e − (dTheta ξ) ⊙ Θ)`` in place: one rate's part of
    a column's score sensitivity in :func:`equation_error_meat` (``B`` (n, K) C-ordered float64,
    ``dTheta``, ``theta`` (n, k), ``resid`` e and ``s = dTheta @ ξ`` (n,), ``R`` the rows' 0/1
    mask or None). One compiled pass (``csrc/mg_band.c``, the NumPy expressions' operations in
    their order: the same numbers as :func:`add_score_block_reference`, which runs without a C
    compiler); the five NumPy passes over each block were the meat's largest cost after its
    banded solves."""
    fn = _score_kernel()
    k = theta.shape[1]
    if fn is None or not (B.flags.c_contiguous and B.dtype == np.float64):
        add_score_block_reference(B, offset, dTheta, resid, s, theta, R)
        return
    arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (dTheta, resid, s, theta)]
    mask = None if R is None else np.ascontiguousarray(R, dtype=np.float64)
    d, e, sv, th = arrays
    fn(B.shape[0], B.shape[1], offset, k, d.ctypes.data, e.ctypes.data, sv.ctypes.data, th.ctypes.data,
       None if mask is None else mask.ctypes.data, B.ctypes.data)


def add_score_block_reference(B, offset, dTheta, resid, s, theta, R) -> None:
    """:func:`add_score_block` by NumPy expressions (the implementation before the compiled pass)."""
    block = B[:, offset:offset + theta.shape[1]]
    term = dTheta * resid[:, None]
    term -= s[:, None] * theta
    block += term if R is None else R[:, None] * term


def _score_kernel():
    from .tvr import _band_library

    return _band_library().get("mg_score_block")


def _propagated(smoothers: dict, values: dict, noise: dict, process: dict) -> list:
    """The smoothed variables whose column's error reaches the scores: white noise
    (``noise`` > 0) or a known error process."""
    return [name for name in smoothers if name in values and (noise.get(name, 0.0) > 0 or name in process)]


def _process_meat(P: np.ndarray, process) -> np.ndarray | float:
    """The scores' covariance from a known error ``columns @ c`` (``process`` = (columns (n,
    q), variances (q,)) of c, or None: 0) in a column whose noise reaches the scores as
    ``Pᵀ n``."""
    if process is None:
        return 0.0
    columns, variances = process
    PE = P.T @ np.asarray(columns, dtype=np.float64)
    return (PE * np.asarray(variances, dtype=np.float64)[None, :]) @ PE.T


def gradient_transpose(X: np.ndarray, dt: float) -> np.ndarray:
    """``Gᵀ X`` for the derivative operator ``G`` of :func:`.tvr.gradient_matrix` (central
    inside, second-order one-sided at the ends) and ``X`` (n, k), n >= 4, without a sparse
    product (the score covariance's largest cost after its banded solves). The same
    coefficients, products and order of summation as the sparse product (row by row of
    ``G``), so the same numbers to the last bit."""
    two = 2.0 * dt
    inner = 1.0 / two
    out = np.zeros(X.shape, dtype=np.float64)
    out[:3] += (np.array([-3.0, 4.0, -1.0]) / two)[:, None] * X[0]      # row 0
    out[2:] += inner * X[1:-1]                                          # rows 1 .. n-2: +1/2dt on t+1,
    out[:-2] += (-inner) * X[1:-1]                                      # -1/2dt on t-1
    out[-3:] += (np.array([1.0, -4.0, 3.0]) / two)[:, None] * X[-1]     # row n-1
    return out


def smoothed_noise_moments(H: np.ndarray, weights: np.ndarray | None, sigma: float, dt: float):
    """Exact second moments of one column's smoothed noise ``d = H⁻¹ W f`` (f white, σ per
    sample): its variance ``E[d_t²]`` and its covariance ``E[d_t (G d)_t]`` with its own
    derivative (:func:`.tvr.gradient_matrix`), each (n,). Both are entries of ``M = H⁻¹ W²
    H⁻¹`` near the diagonal (:func:`.tvr.noise_band`): ``E[d_t²] = σ² M_tt`` and
    ``E[d_t (G d)_t] = σ² Σ_k G_tk M_kt`` (central differences: ``(M_t,t+1 − M_t-1,t) / 2dt``,
    one-sided with ``M_00, M_01, M_02`` at the ends)."""
    m0, m1, m2 = noise_band(H, None if weights is None else weights * weights)
    n = m0.size
    g = np.empty(n)
    g[1:-1] = m1[1:-1] - m1[:-2]
    g[0] = -3.0 * m0[0] + 4.0 * m1[0] - m2[0]
    g[-1] = 3.0 * m0[-1] - 4.0 * m1[-2] + m2[-3]
    s2 = sigma * sigma
    return s2 * m0, (s2 / (2.0 * dt)) * g


def regressor_noise_bias(lib, values: dict, coefs: list, rows: np.ndarray, smoothers: dict, noise: dict,
                         dt: float, rcond: float, slopes: dict | None = None, jacobian: bool = False,
                         thetas: list | None = None):
    """Per rate: the coefficients' bias (k_j,) from the smoothed regressors' noise (errors in
    variables, module doc). Each column's noise (level ``noise``) is independent, so only
    its smoothed variance ``v_s(t)`` and the covariance ``c_s(t)`` with its own smoothed
    derivative enter; both are computed exactly from the column's smoother ``smoothers`` (as
    :func:`equation_error_meat`) by :func:`smoothed_noise_moments`.
    :func:`regressor_noise_bias_sampled` is the same expectation by Monte Carlo (the
    reference it is tested against).

    ``jacobian``: also return, per rate, ``∂(ξ − b(ξ))/∂ξ = I + (ΘᵀΘ)⁻¹ E[ΔΘᵀΔΘ]`` (k_j, k_j):
    the bias is linear in the coefficients it is evaluated at (its attenuation term), so the
    corrected coefficients carry their noise amplified by this (de-attenuation), exactly.
    Returns ``(biases, jacobians)`` then. ``thetas``: the library matrices on ``values`` where
    already evaluated (None: evaluated here)."""
    moments = {name: smoothed_noise_moments(H, weights, noise[name], dt)
               for name, (H, weights) in smoothers.items() if noise.get(name, 0.0) > 0 and name in values}
    return _bias_from_moments(lib, values, coefs, rows, moments, rcond, slopes, smoothers, noise, jacobian, thetas)


def regressor_noise_bias_sampled(lib, values: dict, coefs: list, rows: np.ndarray, smoothers: dict, noise: dict,
                                 dt: float, rcond: float, draws: int = 4, slopes: dict | None = None,
                                 seed: int = 0, thetas: list | None = None) -> list:
    """:func:`regressor_noise_bias` with the moments estimated from ``draws`` noise vectors
    (fixed ``seed``) propagated through each column's smoother: the previous implementation,
    kept as the reference (tests, ``benchmarks/bench_eiv_bias.py``); it converges to the exact
    one as ``1/sqrt(draws)``."""
    n = rows.size
    rng = np.random.default_rng(seed)
    G = gradient_matrix(n, dt)
    moments = {}
    for name, (H, weights) in smoothers.items():
        sigma = noise.get(name, 0.0)
        if not sigma > 0 or name not in values:
            continue
        f = sigma * rng.standard_normal((n, draws))
        d = solve_banded(H, f if weights is None else weights[:, None] * f)
        moments[name] = (np.mean(d * d, axis=1), np.mean(d * (G @ d), axis=1))
    return _bias_from_moments(lib, values, coefs, rows, moments, rcond, slopes, smoothers, noise, thetas=thetas)


def _bias_from_moments(lib, values, coefs, rows, moments, rcond, slopes, smoothers, noise, jacobian=False,
                       thetas=None):
    """``(ΘᵀΘ)⁻¹ (E[ΔΘᵀ Δu̇_j] − E[ΔΘᵀ ΔΘ] ξ_j)`` per rate over the regression ``rows`` from
    each noisy column's ``moments`` (variance (n,), covariance with its derivative (n,));
    with ``jacobian`` also ``I + (ΘᵀΘ)⁻¹ E[ΔΘᵀ ΔΘ]`` per rate."""
    if slopes is None:
        slopes = library_slopes(lib, values, smoothers, noise)
    rows = slice(None) if rows.all() else rows         # every row: views, no copies
    moments = {name: (var[rows], cov[rows]) for name, (var, cov) in moments.items()}
    biases, jacobians = [], []
    for j, state in enumerate(lib.states):
        theta = lib.evaluate(values, j) if thetas is None else thetas[j]
        k = theta.shape[1]
        score = np.zeros(k)
        attenuation = np.zeros((k, k))                 # E[ΔΘᵀ ΔΘ]
        for name, (var, cov) in moments.items():
            slope = slopes[name, j][rows]
            for m in range(k):             # k products with a vector: a (k, n) @ (n, k) product costs 4x more
                attenuation[:, m] += slope.T @ (var * slope[:, m])
            if name == state:
                score += slope.T @ cov
        score -= attenuation @ coefs[j]
        solve = normal_pseudo_solver(theta[rows], rcond)
        biases.append(solve(score))
        if jacobian:
            jacobians.append(np.eye(k) + solve(attenuation))
    return (biases, jacobians) if jacobian else biases


def normal_pseudo_solver(T: np.ndarray, rcond: float):
    """``b -> pinv(TᵀT) b`` for the regressors ``T`` (n, k), on the Gram matrix of their
    columns scaled to unit norm (cut at ``max(rcond², 1e-15)``) and scaled back; ``b`` (k,)
    or (k, m)."""
    norms = column_norms(T)
    norms = np.where(norms > 0, norms, 1.0)
    gram = (T / norms).T @ (T / norms)
    tol = max(rcond**2, 1e-15)

    def solve(b: np.ndarray) -> np.ndarray:
        scale = norms if b.ndim == 1 else norms[:, None]
        return _pseudo_solve(gram, b / scale, tol) / scale

    return solve


def _pseudo_solve(gram: np.ndarray, b: np.ndarray, rcond: float) -> np.ndarray:
    """``pinv(gram, rcond, hermitian=True) @ b`` for a small symmetric ``gram`` from its
    eigendecomposition (what ``pinv`` does, without its generic wrapping, which cost more than
    the decomposition at k = 3: cProfile of a warm study)."""
    w, V = eigh(gram)
    large = np.abs(w) > rcond * np.max(np.abs(w))
    inv = np.where(large, 1.0 / np.where(large, w, 1.0), 0.0)
    return V @ ((inv if b.ndim == 1 else inv[:, None]) * (V.T @ b))
