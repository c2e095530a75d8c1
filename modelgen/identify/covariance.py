"""The one covariance of every least-squares estimate: a sandwich with a HAC meat.

Every strategy (equation error, nonlinear least squares, output error, the joint fit of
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

``H⁺`` is the pseudo-inverse on the well-conditioned directions of the column-normalised
Jacobian; a singular value below ``rcond`` times the largest marks an exactly degenerate
direction, reported with the columns that load on it.

What it covers: the scatter of the estimate around the parameters that the same law fitted
to the same application without its random measurement error would give (the pseudo-true
value of an M-estimator). A constant offset within one application — a sensor's drift, a
pad-memory offset of the coefficient that the law does not contain — is indistinguishable
from a parameter and is not in it (docs/identification.md, *Standard errors*).
"""

from __future__ import annotations

import numpy as np

__all__ = ["sandwich", "scores", "long_run", "bandwidth"]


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


def sandwich(J: np.ndarray, r: np.ndarray, time_index=None, rcond: float = 1e-9, meat=None):
    """Covariance of the unknowns at a least-squares solution.

    J (m, k), r (m,); ``time_index`` (m,) the sample each row belongs to (rows of one sample,
    e.g. several outputs, form one score). ``meat`` (k, k): the covariance of the score
    ``Jᵀr`` when it is known another way (equation error: the sensor noise propagated
    through the smoothers, :mod:`.noise`); default the Newey–West estimate from the
    residuals. Returns ``(cov (k, k), condition, degenerate, info)``: ``degenerate`` the
    set of column indices loading on directions with singular value < rcond * largest;
    ``info`` {"bandwidth", "n_scores"}.
    """
    J = np.asarray(J, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    m, k = J.shape
    norms = np.linalg.norm(J, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    Jn = J / norms
    U, s, Vt = np.linalg.svd(Jn, full_matrices=False)
    good = s > rcond * s[0] if s.size and s[0] > 0 else np.zeros(k, dtype=bool)
    degenerate = set()
    for i in np.nonzero(~good)[0]:
        degenerate |= set(np.nonzero(np.abs(Vt[i]) > 0.1)[0].tolist())
    if meat is None:
        # HC2: residuals divided by sqrt(1 - leverage), so unknowns fixed by few samples
        # (an initial state, a short transient) are not understated
        leverage = np.sum(U[:, good] ** 2, axis=1)
        g = scores(Jn, r / np.sqrt(np.clip(1.0 - leverage, 1e-3, None)), time_index)
        S, L = long_run(g)
        n_scores = int(g.shape[0])
    else:
        S, L, n_scores = np.asarray(meat, dtype=np.float64) / norms[:, None] / norms[None, :], float("nan"), 0
    V = Vt[good]
    Hinv = (V.T / s[good] ** 2) @ V
    cov = Hinv @ S @ Hinv
    cov = cov / norms[:, None] / norms[None, :]
    condition = float(s[0] / s[-1]) if s.size and s[-1] > 0 else float("inf")
    return cov, condition, degenerate, {"bandwidth": L, "n_scores": n_scores}
