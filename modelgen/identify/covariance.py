"""The one covariance of every least-squares estimate: a sandwich with a HAC meat.

Every strategy (equation error, algebraic least squares, output error, the joint fit of
shared parameters) ends at a least-squares solution with residuals ``r`` (m,) and their
Jacobian ``J`` (m, k) with respect to the unknowns. The residuals are neither independent
(smoothed or densely sampled signals, a law that misses slow dynamics) nor of one level
(several outputs, each with its own noise), so ``σ² (JᵀJ)⁻¹`` with one pooled ``σ²`` is
wrong in both directions. Here

    cov = H⁺ S H⁺,   H = JᵀJ,   S = Γ₀ + Σ_{l=1..L} (1 − l/(L+1)) (Γ_l + Γ_lᵀ),
    Γ_l = Σ_t g_t g_{t+l}ᵀ,      g_t = Σ_{rows i at time t} J_iᵀ r_i   (k,)

(White's sandwich with the Newey–West (Bartlett) estimate of the long-run covariance of
the scores, prewhitened by a VAR(1) as Andrews and Monahan (1992) propose). Rows that
share a time index (the outputs of one sample) are summed into one
score first, so correlation between outputs at one time is kept and each output enters
with its own residual level — the weights of the fit decide its efficiency, not its
standard errors. The bandwidth ``L`` is data driven: Andrews' (1991) AR(1) plug-in for the
Bartlett kernel, ``L = 1.1447 (α̂ T)^{1/3}`` from AR(1) fits to the standardised
(prewhitened) score components, capped at T/2. Small-sample correction HC2 (MacKinnon
and White 1985): each residual is divided by ``√(1 − h_i)``, ``h_i`` its leverage (the
diagonal of ``J H⁺ Jᵀ``), so unknowns that few samples determine (a free initial state,
the parameters of a short transient) are not understated.

Output error replaces that meat by one from the *noise* of its residuals
(:func:`noise_meat`): rows that are several outputs per sample, each output's noise a
stationary process of its own level (a robust scale) and autocorrelation, correlated
between outputs, cleaned of the law's localised, repeatable misfit (Huber ψ), prewhitened
by a VAR(1) when it is not white, Bartlett window with a per-output plug-in bandwidth:
the information of an output-error fit sits in a few transients, where the scores' own
estimate is both noisy and inflated by the law's misfit there.

``H⁺`` is the pseudo-inverse on the well-conditioned directions of the column-normalised
Jacobian; a singular value below ``rcond`` times the largest marks an exactly degenerate
direction, reported with the columns that load on it.

What it covers: the scatter of the estimate around the parameters that the same law fitted
to the same application without its random measurement error would give (the pseudo-true
value of an M-estimator). A constant offset within one application — a sensor's drift, a
pad-memory offset of the coefficient that the law does not contain — is indistinguishable
from a parameter and is not in it (docs/identification.md, *Standard errors*). A known
error process besides the noise (the generator's within-application model error) enters
as a known ``meat`` (``sandwich(..., meat=JᵀB V BᵀJ)``,
:func:`modelgen.identify.calibration.extra_covariance`).
"""

from __future__ import annotations

import numpy as np


def column_norms(X: np.ndarray) -> np.ndarray:
    """The Euclidean norm of each column of a float64 matrix ``X`` (m, k): ``numpy.linalg.norm(X,
    axis=0)``, the same operations (``sqrt(add.reduce(X * X, axis=0))``, the same numbers to the
    bit) without its argument handling and its copy of ``X`` by ``conj``: the column
    normalisation of every regression of the fits (4 calls per fit, 3.4 % of the default
    study's identification by py-spy, most of it that handling and copy)."""
    return np.sqrt(np.add.reduce(X * X, axis=0))

__all__ = ["sandwich", "sensitivity", "scores", "long_run", "bandwidth", "noise_meat", "noise_autocovariance", "clean",
           "HUBER_C"]


def scores(J: np.ndarray, r: np.ndarray, time_index=None) -> np.ndarray:
    """Per-time scores ``g_t = Σ J_iᵀ r_i`` (T, k) over the rows i of each time index, in
    the order of the time indices.

    ``time_index`` (m,) integers (any order) or None (every row its own time, in row order)."""
    g = J * r[:, None]
    if time_index is None or not g.shape[0]:
        return g
    time_index = np.asarray(time_index)
    order = np.argsort(time_index, kind="stable")
    _, start = np.unique(time_index[order], return_index=True)
    return np.add.reduceat(g[order], start, axis=0)


def bandwidth(g: np.ndarray) -> float:
    """Andrews' (1991) AR(1) plug-in bandwidth of the Bartlett kernel for scores ``g`` (T, k)."""
    T = g.shape[0]
    if T < 4:
        return 0.0
    x = g - g.mean(axis=0)
    sd = x.std(axis=0)
    x = x[:, sd > 0] / sd[sd > 0]
    if x.shape[1] == 0:
        return 0.0
    num = den = 0.0
    for col in x.T:
        a, b = col[:-1], col[1:]
        rho = float(np.clip(a @ b / max(a @ a, 1e-300), -0.97, 0.97))
        s2 = float(np.mean((b - rho * a) ** 2))
        num += 4.0 * rho ** 2 * s2 ** 2 / ((1.0 - rho) ** 6 * (1.0 + rho) ** 2)
        den += s2 ** 2 / (1.0 - rho) ** 4
    alpha = num / den if den > 0 else 0.0
    return float(min(1.1447 * (alpha * T) ** (1.0 / 3.0), T / 2.0))


def long_run(g: np.ndarray, lags: float | None = None, prewhiten: bool = True) -> tuple[np.ndarray, float]:
    """Long-run covariance ``S`` (k, k) of scores ``g`` (T, k) (not centred: at a
    least-squares solution they sum to zero) and the bandwidth used.

    Andrews–Monahan (1992): the scores are prewhitened by a VAR(1), ``g_t = A g_{t−1} + u_t``
    (singular values of ``A`` capped at :data:`MAX_PREWHITEN`), the Newey–West estimate of
    ``u`` with the data-driven bandwidth is recoloured, ``S = (I − A)⁻¹ S_u (I − A)⁻ᵀ``.
    Prewhitening removes most of the downward bias of the Bartlett kernel for persistent
    scores (an AR(1) of 0.8 over 400 samples: standard errors 10 % low without it)."""
    T, k = g.shape
    A = None
    if prewhiten and T > 4 * k + 4:
        A = np.linalg.lstsq(g[:-1], g[1:], rcond=None)[0].T
        U, sv, Vt = np.linalg.svd(A)
        A = (U * np.minimum(sv, MAX_PREWHITEN)) @ Vt
        u = g[1:] - g[:-1] @ A.T
    else:
        u = g
    L = bandwidth(u) if lags is None else float(lags)
    S = u.T @ u
    for lag in range(1, int(np.floor(L)) + 1):
        w = 1.0 - lag / (L + 1.0)
        G = u[:-lag].T @ u[lag:]
        S += w * (G + G.T)
    if A is not None:
        S *= T / (T - 1.0)
        B = np.linalg.inv(np.eye(k) - A)
        S = B @ S @ B.T
    return S, L


#: cap on the singular values of the prewhitening VAR(1) (Andrews and Monahan 1992)
MAX_PREWHITEN = 0.97


#: clipping point of the Huber ψ that cleans the residuals of the noise meat (robust scales)
HUBER_C = 2.5


def _robust_scale(x: np.ndarray, limit: int = 2000) -> float:
    """Rousseeuw and Croux's (1993) Qn: 2.2219 × the h(h−1)/2-th smallest pairwise distance
    |x_i − x_j|, h = ⌊n/2⌋ + 1, with its small-sample factor — the SD for normal x, 50 %
    breakdown like the median absolute deviation but 82 % efficient (its relative
    standard error over 500 samples 3.5 %, the MAD's 5.2 %). More than ``limit`` samples:
    an evenly strided subset of ``limit``."""
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if x.size > limit:
        x = x[np.linspace(0, x.size - 1, limit).astype(np.int64)]
    n = x.size
    if n < 2:
        return 0.0
    i, j = np.triu_indices(n, 1)
    d = np.abs(x[i] - x[j])
    h = n // 2 + 1
    k = min(h * (h - 1) // 2, d.size) - 1
    q = float(np.partition(d, k)[k])
    if n <= 9:
        factor = (0.399, 0.994, 0.512, 0.844, 0.611, 0.857, 0.669, 0.872)[n - 2]
    else:
        factor = n / (n + 1.4) if n % 2 else n / (n + 3.8)
    return 2.2219 * factor * q


def clean(E: np.ndarray, valid=None, c: float = HUBER_C) -> np.ndarray:
    """Residuals ``E`` (T, p) of p outputs, each output cleaned by a Huber ψ on its robust
    scale and brought to that scale: ``s ψ_c(e/s) / rms(ψ_c(e/s))``, s the Qn scale of the
    valid rows (:func:`_robust_scale`; invalid rows 0). The level of the noise is the robust scale; its
    correlation (in time, between outputs) is that of the clipped series.

    The residual of a fitted law is its noise *plus* what the law misses where the data are
    hard to follow — the transient after an input step that the smoothed inputs blur, a
    spike —: localised, a few samples long, and the same in every repetition of the
    measurement, so not part of the estimate's scatter: they barely move a scale of 50 %
    breakdown (a few per cent of the samples), and clipped they count in the
    correlations as noise of the output's own level. Consistent for Gaussian noise."""
    E = np.asarray(E, dtype=np.float64)
    T, p = E.shape
    valid = np.ones(T, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    X = np.zeros((T, p))
    for o in range(p):
        x = E[valid, o]
        s = _robust_scale(x)
        if not s > 0:
            s = float(np.sqrt(np.mean(x * x))) if x.size else 0.0
        if s > 0:
            y = np.clip(x / s, -c, c)
            X[valid, o] = s * y / np.sqrt(np.mean(y * y))
    return X


def noise_autocovariance(X: np.ndarray, valid=None, lags=None):
    """Windowed autocovariances ``C(l)`` (L+1, p, p), ``C(l)[o, q] = w_l cov(x_o,t, x_q,t+l)``,
    of the cleaned residuals ``X`` (T, p) (:func:`clean`; rows with ``valid``
    False are missing and 0), and the bandwidth L.

    Biased sample autocovariances over the valid rows, Bartlett weights
    ``w_l = 1 − l/(L+1)``. Bandwidth: Andrews' (1991) AR(1) plug-in per output from the
    lag-1 autocorrelation of that output's series,
    ``L_o = 1.1447 (α_o T)^{1/3}``, ``α_o = 4ρ_o² / ((1 − ρ_o)² (1 + ρ_o)²)``; the window is
    the largest ``L_o`` (one window for every output keeps the covariance positive
    semi-definite: the biased sample autocovariance sequence is, and so is its product with
    the Bartlett window). ``lags`` overrides L."""
    X = np.asarray(X, dtype=np.float64)
    T, p = X.shape
    valid = np.ones(T, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    n = max(int(np.count_nonzero(valid)), 1)
    factor = 1.0 / n
    if lags is None:
        L = 0.0
        both = valid[:-1] & valid[1:]
        for o in range(p):
            a, b = X[:-1, o][both], X[1:, o][both]
            den = float(np.sqrt((a @ a) * (b @ b)))
            rho = float(np.clip(a @ b / den, -0.97, 0.97)) if den > 0 else 0.0
            alpha = 4.0 * rho * rho / ((1.0 - rho) ** 2 * (1.0 + rho) ** 2)
            L = max(L, 1.1447 * (alpha * n) ** (1.0 / 3.0))
        L = float(min(L, T / 2.0))
    else:
        L = float(lags)
    nl = int(np.floor(L))
    C = np.empty((nl + 1, p, p))
    for lag in range(nl + 1):
        C[lag] = (1.0 - lag / (L + 1.0)) * factor * (X[:T - lag].T @ X[lag:])
    return C, L


def _persistent(X: np.ndarray, both: np.ndarray) -> bool:
    """Some output's lag-1 autocorrelation (over the pairs ``both``) outside ±2/√n, the band
    of white noise: only then are lags and the VAR(1) prewhitening worth their variance."""
    n = int(np.count_nonzero(both))
    a, b = X[:-1][both], X[1:][both]
    den = np.sqrt(np.sum(a * a, axis=0) * np.sum(b * b, axis=0))
    rho = np.where(den > 0, np.sum(a * b, axis=0) / np.where(den > 0, den, 1.0), 0.0)
    return bool(np.any(np.abs(rho) > 2.0 / np.sqrt(max(n, 1))))


def noise_meat(J: np.ndarray, r: np.ndarray, outputs: int, valid=None, lags=None, n_params=None,
               prewhiten: bool = True):
    """The covariance of the score ``Jᵀe`` (k, k) for residual rows ``r`` (m,) that are
    ``outputs`` outputs per sample, sample-major (row ``t·p + o``), when the noise ``e`` is a
    stationary process per output (its own level and autocorrelation, correlated between
    outputs) that does not depend on the unknowns.

    The residuals are cleaned (:func:`clean`). When no output's lag-1 autocorrelation is
    outside the ±2/√n band of white noise the noise is taken as white (no lags: their
    estimates would only add variance); otherwise it is prewhitened by a VAR(1) fitted to it,
    ``e_t = A e_{t−1} + u_t`` (singular values of A capped at :data:`MAX_PREWHITEN`); the
    score is then ``Σ_t J_tᵀ e_t = Σ_s K_sᵀ u_s`` with ``K_s = J_s + Aᵀ K_{s+1}`` (J_s (p, k)
    the rows of sample s), and

        S = Σ_{|l| ≤ L} Σ_s K_sᵀ C_u(l) K_{s+l}

    with the windowed autocovariances ``C_u`` of the innovations
    (:func:`noise_autocovariance`), times the degrees-of-freedom factor m / (m − k)
    (``n_params`` k, default the columns of J).

    Against the Newey–West estimate of the scores (:func:`long_run`) every sample informs
    the noise level, not only those where J is large. When the information on a parameter
    sits in a few transients (a law's response to a step, a heating phase) the scores'
    own estimate rests on those few samples — standard errors varying by 15–25 % between
    noise realisations, z wider than normal — and a misfit of the law at those same
    samples counts there as noise with weight J² — standard errors too large.
    Returns ``(S, L)``."""
    J = np.asarray(J, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    m, k = J.shape
    p = int(outputs)
    T = m // p
    valid = np.ones(T, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    X = clean(r[:T * p].reshape(T, p), valid)
    K = np.where(valid[:, None, None], J[:T * p].reshape(T, p, k), 0.0)
    both = valid[:-1] & valid[1:]
    persistent = _persistent(X, both)
    if lags is None and not persistent:
        lags = 0.0
    if prewhiten and np.count_nonzero(both) > 4 * p + 4 and persistent:
        A = np.linalg.lstsq(X[:-1][both], X[1:][both], rcond=None)[0].T
        U_, sv, Vt = np.linalg.svd(A)
        A = (U_ * np.minimum(sv, MAX_PREWHITEN)) @ Vt
        U = X.copy()
        U[1:] = np.where(both[:, None], X[1:] - X[:-1] @ A.T, 0.0)
        U[~valid] = 0.0
        for t in range(T - 2, -1, -1):
            K[t] += A.T @ K[t + 1]
        X = U
    C, L = noise_autocovariance(X, valid, lags=lags)
    S = np.einsum("toa,oq,tqb->ab", K, C[0], K)
    for lag in range(1, C.shape[0]):
        G = np.einsum("toa,oq,tqb->ab", K[:T - lag], C[lag], K[lag:])
        S += G + G.T
    kk = k if n_params is None else int(n_params)
    n = int(np.count_nonzero(valid)) * p
    S *= n / max(n - kk, 1)
    return S, L


def _meat(Jn: np.ndarray, r: np.ndarray, U: np.ndarray, time_index, noise, n_local: int):
    """The score covariance of one block of independent rows (k, k), its bandwidth and its
    number of scores: from the noise of each output (``noise``, :func:`noise_meat`) or the
    Newey–West estimate of the HC2-corrected scores. ``U`` (m, g): the left singular
    vectors of the well-conditioned directions (the leverages); ``n_local``: unknowns of
    the block beyond the columns of ``Jn`` (profiled out of them) for the degrees of freedom."""
    if noise is not None:
        S, L = noise_meat(Jn, r, noise["outputs"], noise.get("valid"), n_params=U.shape[1] + n_local)
        return S, L, int(r.size // noise["outputs"])
    # HC2: residuals divided by sqrt(1 - leverage), so unknowns fixed by few samples
    # (an initial state, a short transient) are not understated
    leverage = np.sum(U ** 2, axis=1)
    g = scores(Jn, r / np.sqrt(np.clip(1.0 - leverage, 1e-3, None)), time_index)
    S, L = long_run(g)
    return S, L, int(g.shape[0])


def _block_meat(Jn: np.ndarray, r: np.ndarray, U: np.ndarray, blocks):
    """The sum of :func:`_meat` over independent row blocks (the applications of a joint fit),
    each ``{"rows": slice, "time_index", "noise", "n_local"}``; the largest bandwidth and the
    total number of scores."""
    S, L, n = np.zeros((Jn.shape[1], Jn.shape[1])), 0.0, 0
    for b in blocks:
        rows = b["rows"]
        S_b, L_b, n_b = _meat(Jn[rows], r[rows], U[rows], b.get("time_index"), b.get("noise"), b.get("n_local", 0))
        S, L, n = S + S_b, max(L, L_b), n + n_b
    return S, L, n


def _decomposed(J: np.ndarray, rcond: float):
    """The column norms of ``J`` (zero columns 1), the column-normalised ``Jn``, its thin SVD
    ``U, s, Vt`` and the well-conditioned directions ``good`` (singular value above ``rcond``
    times the largest): what every covariance of :func:`sandwich` inverts."""
    norms = column_norms(J)
    norms = np.where(norms > 0, norms, 1.0)
    Jn = J / norms
    U, s, Vt = np.linalg.svd(Jn, full_matrices=False)
    good = s > rcond * s[0] if s.size and s[0] > 0 else np.zeros(J.shape[1], dtype=bool)
    return norms, Jn, U, s, Vt, good


def _normalised_inverse(s: np.ndarray, Vt: np.ndarray, good: np.ndarray) -> np.ndarray:
    """``H⁺`` of the column-normalised Jacobian on its well-conditioned directions."""
    V = Vt[good]
    return (V.T / s[good] ** 2) @ V


def sensitivity(J: np.ndarray, B: np.ndarray, rcond: float = 1e-9, kept: bool = False) -> tuple:
    """``D = H⁺ JᵀB`` (k, q), the first-order move of the least-squares unknowns under an error
    ``B c`` (m, q) in the residual rows, with the pseudo-inverse of :func:`sandwich`, so that
    ``D V Dᵀ`` is exactly ``sandwich(J, r, meat=JᵀB V BᵀJ)`` for any ``V`` (q, q); and
    ``G = Bᵀ(I − Π)B`` (q, q), Π the projector on J's well-conditioned column space: the part of
    the error the unknowns have not absorbed, which the residual keeps. ``kept``: also
    ``(I − Π)B`` (m, q), that part row by row (``(D, G, (I − Π)B)``)."""
    J = np.asarray(J, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    norms, Jn, U, s, Vt, good = _decomposed(J, rcond)
    Hinv = _normalised_inverse(s, Vt, good)
    D = (Hinv @ (Jn.T @ B)) / norms[:, None]
    UB = U[:, good].T @ B
    if kept:
        return D, B.T @ B - UB.T @ UB, B - U[:, good] @ UB
    return D, B.T @ B - UB.T @ UB


def sandwich(J: np.ndarray, r: np.ndarray, time_index=None, rcond: float = 1e-9, meat=None, noise=None,
             blocks=None):
    """Covariance of the unknowns at a least-squares solution.

    J (m, k), r (m,); ``time_index`` (m,) the sample each row belongs to (rows of one sample,
    e.g. several outputs, form one score). ``meat`` (k, k): the covariance of the score
    ``Jᵀr`` when it is known another way (equation error: the sensor noise propagated
    through the smoothers, :mod:`.noise`); default the Newey–West estimate from the
    residuals. ``noise``: {"outputs": p, "valid": (T,) bool or None} for residual rows that
    are p outputs per sample, sample-major (output error): the meat from the noise's
    autocovariance, :func:`noise_meat`, instead. Returns
    ``(cov (k, k), condition, degenerate, info)``: ``degenerate`` the set of column
    indices loading on directions with singular value < rcond * largest;
    ``info`` {"bandwidth", "n_scores"}.

    ``blocks``: rows that fall into independent blocks, each with its own noise (the
    applications of the joint fit of shared parameters, :mod:`.shared`): a list of
    ``{"rows": slice, "time_index": (rows,) or None, "noise": layout or None, "n_local":
    unknowns of the block profiled out of J}``; the meat is the sum of the blocks' meats,
    each the one its rows would have alone (``noise`` or Newey–West).
    """
    J = np.asarray(J, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    norms, Jn, U, s, Vt, good = _decomposed(J, rcond)
    degenerate = set()
    for i in np.nonzero(~good)[0]:
        degenerate |= set(np.nonzero(np.abs(Vt[i]) > 0.1)[0].tolist())
    if meat is not None:
        S, L, n_scores = np.asarray(meat, dtype=np.float64) / norms[:, None] / norms[None, :], float("nan"), 0
    elif blocks is not None:
        S, L, n_scores = _block_meat(Jn, r, U[:, good], blocks)
    else:
        S, L, n_scores = _meat(Jn, r, U[:, good], time_index, noise, 0)
    Hinv = _normalised_inverse(s, Vt, good)
    cov = Hinv @ S @ Hinv
    cov = cov / norms[:, None] / norms[None, :]
    condition = float(s[0] / s[-1]) if s.size and s[-1] > 0 else float("inf")
    return cov, condition, degenerate, {"bandwidth": L, "n_scores": n_scores}
