"""Partial pooling of per-application parameters: the procedure's population as the prior.

Every application of a procedure is one realisation of the friction: its parameters
``z_i`` (p,) are drawn from the procedure's population, and its estimator reports an
estimate of those parameters it determines, with their covariance. An application that
does not excite some direction (a drag held at one operating point: the rates' library
columns nearly collinear, standard errors above the value) reports those parameters as
not determined; dropping it would bias every statistic over applications towards the
applications that do excite them. Instead (a random-effects / empirical-Bayes model):

* ``z_i ~ N(m, S)`` — the population, in a transformed space: logarithms for parameters
  positive wherever they are estimated (log-normal scatter), the values otherwise;
* ``y_i = P_i z_i + e_i, e_i ~ N(0, C_i)`` — the estimate of application ``i`` on the
  components it determines (``P_i`` selects them), ``C_i`` the marginal covariance of
  those components (the estimator's covariance mapped to the transformed space by the
  delta method);
* ``m, S`` by maximum likelihood of the marginal model ``y_i ~ N(P_i m, P_i S P_iᵀ + C_i)``
  (:func:`fit_population`: EM, every application weighted by its own precision, the
  missing components integrated out; the estimate of ``S`` is the spread of the *true*
  parameters, the estimation noise removed);
* every application's posterior ``N(mu_i, V_i)``: precision ``V_i⁻¹ = S⁻¹ + P_iᵀ C_i⁻¹ P_i``,
  mean ``mu_i = V_i (S⁻¹ m + P_iᵀ C_i⁻¹ y_i)`` — the precision-weighted combination of its
  own estimate and the population. Directions the application determines keep (almost)
  their own estimate; directions it does not come from the population, conditioned on
  the determined ones through the population's correlations;
* the population's own uncertainty (:func:`replicate_populations`): ``m, S`` refitted on
  resamples of the applications; every application's posterior under each replicate;
* the share of applications with an event given all the data (:func:`share_given_data`):
  the mean of the posterior predictive probabilities and its standard deviation, the
  applications' own uncertainty plus the population's;
* :func:`with_accuracy_floor`: a relative floor on every estimate's variance, for the
  systematic errors a least-squares covariance does not describe.

Shapes: n applications, p parameters. Units: those of the estimates (tribometer units in
:mod:`modelgen.identify`); the transformed space is dimensionless where logarithmic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Population", "Posteriors", "estimate_information", "fit_population", "posteriors", "posteriors_from",
           "pool", "replicate_populations", "share_given_data", "with_accuracy_floor"]

#: relative floor on the population variance of a component (keeps S invertible when the
#: estimates explain the whole spread)
_VARIANCE_FLOOR = 1e-10


@dataclass
class Population:
    """The procedure's population of parameters in the transformed space.

    ``names`` (p,); ``log`` (p,) bool: component is ``log(parameter)``; ``mean`` (p,);
    ``cov`` (p, p); ``n_applications``: applications that determine at least one
    component; ``n_complete``: those that determine every component; ``iterations``,
    ``converged``: of the EM; ``log_likelihood``: of the marginal model at the estimate.
    """

    names: tuple
    log: np.ndarray
    mean: np.ndarray
    cov: np.ndarray
    n_applications: int
    n_complete: int
    iterations: int
    converged: bool
    log_likelihood: float
    #: how the maximum was reached: "EM", or the sentence of :func:`_polish` where the EM
    #: stopped unconverged and the marginal likelihood was maximised directly
    method: str = "EM"

    def median(self) -> dict:
        """Population median (log components) or mean of every parameter, natural units."""
        values = np.where(self.log, np.exp(self.mean), self.mean)
        return {k: float(v) for k, v in zip(self.names, values)}

    def spread(self) -> dict:
        """Standard deviation of every component in the transformed space (of ln where log)."""
        return {k: float(v) for k, v in zip(self.names, np.sqrt(np.diag(self.cov)))}


@dataclass
class Posteriors:
    """Per-application posteriors (transformed space) and what each application determined.

    ``mean`` (n, p), ``cov`` (n, p, p); ``observed`` (n, p) bool: the application's own
    estimate of the component entered; ``usable`` (n,) bool: the application has a
    posterior (it determined at least one component, or ``borrow_all``).
    """

    mean: np.ndarray
    cov: np.ndarray
    observed: np.ndarray
    usable: np.ndarray

    def natural(self, log: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior median (log components) / mean (n, p) in natural units and the covariance
        (n, p, p) mapped back to first order (``diag(x) V diag(x)`` for log components)."""
        x = np.where(log[None, :], np.exp(self.mean), self.mean)
        d = np.where(log[None, :], x, 1.0)
        return x, self.cov * d[:, :, None] * d[:, None, :]


def transform(estimates: np.ndarray, covariances: np.ndarray, log: np.ndarray):
    """Estimates (n, p) and covariances (n, p, p) in the transformed space; a log component
    whose estimate is not positive is not observed there (NaN)."""
    x = np.asarray(estimates, dtype=np.float64)
    C = np.asarray(covariances, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        y = np.where(log[None, :], np.log(np.where(x > 0, x, np.nan)), x)
        d = np.where(log[None, :], 1.0 / x, 1.0)
        Cz = C * d[:, :, None] * d[:, None, :]
    return y, Cz


def observed_components(y: np.ndarray, Cz: np.ndarray) -> np.ndarray:
    """(n, p) bool: components with a finite estimate and a finite, positive variance whose
    covariances with the other observed components are finite."""
    var = np.einsum("kii->ki", Cz)
    obs = np.isfinite(y) & np.isfinite(var) & (var > 0)
    for _ in range(2):   # a finite variance with a non-finite covariance to an observed one: drop
        bad = ~np.isfinite(np.where(obs[:, :, None] & obs[:, None, :], Cz, 0.0))
        obs &= ~bad.any(axis=2)
    return obs


def _information(y, Cz, obs):
    """Information matrices A (n, p, p) and vectors b (n, p) of every application's estimate
    on its observed components (zero elsewhere)."""
    n, p = y.shape
    A = np.zeros((n, p, p))
    b = np.zeros((n, p))
    for pattern in np.unique(obs, axis=0):
        rows = np.flatnonzero(np.all(obs == pattern, axis=1))
        idx = np.flatnonzero(pattern)
        if not idx.size:
            continue
        block = Cz[np.ix_(rows, idx, idx)]
        block = 0.5 * (block + block.transpose(0, 2, 1))
        inv = np.linalg.pinv(block, hermitian=True)
        A[np.ix_(rows, idx, idx)] = inv
        b[np.ix_(rows, idx)] = np.einsum("kij,kj->ki", inv, y[np.ix_(rows, idx)])
    return A, b


def _posterior(A, b, mean, cov):
    """Posterior means (n, p) and covariances (n, p, p) under the prior N(mean, cov).

    Written without the prior's inverse, ``V = (I + S A)⁻¹ S`` and ``mu = (I + S A)⁻¹ (m +
    S b)`` (the same as ``(S⁻¹ + A)⁻¹`` and ``V (S⁻¹ m + b)`` where S is invertible): a
    population covariance that is singular, or nearly (some combination of the parameters
    not varying between applications; its variance floor is 1e-10 of the component's), is an
    ordinary prior: the posterior stays at the population along the directions it does not
    vary in, instead of inverting a matrix of condition number up to 1e10. ``I + S A`` is
    invertible for any positive semi-definite S and A (its eigenvalues are those of
    ``I + S^½ A S^½``)."""
    n, p = b.shape
    G = np.eye(p)[None] + np.einsum("ij,kjl->kil", cov, A)          # I + S A_i
    V = np.linalg.solve(G, np.broadcast_to(cov, (n, p, p)))
    V = 0.5 * (V + V.transpose(0, 2, 1))
    mu = np.linalg.solve(G, (mean[None] + b @ cov.T)[:, :, None])[:, :, 0]
    return mu, V


def _weights(A, G):
    """``W_i = P_iᵀ (P_i S P_iᵀ + C_i)⁻¹ P_i`` (n, p, p) from the information ``A_i`` and
    ``G_i = I + A_i S``: ``A_i (I + S A_i)⁻¹`` (the precision of application i's estimate
    about the population mean; the generalised least-squares weight of the mean)."""
    W = np.linalg.solve(G, A)                                        # (I + A S)⁻¹ A = A (I + S A)⁻¹
    return 0.5 * (W + W.transpose(0, 2, 1))


class _EMStep:
    """One EM update of (mean, cov) for fixed information matrices ``A`` and vectors ``b``:
    restricted maximum likelihood (REML, the default) or maximum likelihood (``reml``
    False).

    REML integrates the population mean out under a flat prior (Harville 1977; Laird, Lange
    & Stram 1987), so the covariance is not shrunk by the mean's own uncertainty: the mean
    is the generalised least-squares one, ``m = (Σ W_i)⁻¹ Σ (I + A_i S)⁻¹ b_i``, with
    covariance ``V_m = (Σ W_i)⁻¹`` (:func:`_weights`), and the covariance update
    ``S = (1/n) Σ [(mu_i − m)(mu_i − m)ᵀ + V_i + V_i A_i V_m A_i V_i]`` — the last term the
    mean's uncertainty in each application's deviation from it (ML leaves it out, its S is
    biased low by about ``1/n`` of the estimates' spread)."""

    def __init__(self, A, b, floor, reml: bool = True):
        self.A, self.b, self.floor, self.reml = A, b, floor, reml

    def __call__(self, mean, cov):
        n, p = self.b.shape
        if self.reml:
            G = np.eye(p)[None] + np.einsum("kij,jl->kil", self.A, cov)     # I + A_i S
            Vm = np.linalg.inv(_weights(self.A, G).sum(axis=0))
            mean = Vm @ np.linalg.solve(G, self.b[:, :, None])[:, :, 0].sum(axis=0)
        mu, V = _posterior(self.A, self.b, mean, cov)
        new_mean = mean if self.reml else mu.mean(axis=0)
        r = mu - new_mean[None]
        new_cov = (V.sum(axis=0) + r.T @ r) / n
        if self.reml:
            VA = np.einsum("kij,kjl->kil", V, self.A)
            new_cov = new_cov + np.einsum("kij,jl,kml->im", VA, Vm, VA) / n
        return new_mean, 0.5 * (new_cov + new_cov.T) + np.diag(self.floor)


def _patterns(y, Cz, obs) -> list:
    """The applications grouped by pattern of observed components (those that observe the
    same ones), once per fit: per pattern its components ``idx``, its applications'
    estimate covariances ``C`` (k, q, q) and estimates ``y`` (k, q)."""
    groups = []
    for pattern in np.unique(obs, axis=0):
        idx = np.flatnonzero(pattern)
        if not idx.size:
            continue
        rows = np.flatnonzero(np.all(obs == pattern, axis=1))
        groups.append((idx, Cz[np.ix_(rows, idx, idx)], y[np.ix_(rows, idx)]))
    return groups


def _by_pattern(groups, mean, cov):
    """Per pattern of observed components (:func:`_patterns`): its components ``idx``, the
    marginal covariances ``M`` (k, q, q) of its applications' estimates and their residuals
    ``r`` (k, q) from the population mean."""
    for idx, C, y in groups:
        yield idx, cov[np.ix_(idx, idx)][None] + C, y - mean[idx][None]


def _information_on_mean(groups, cov):
    """``H = Σ_i W_i`` (p, p), the information on the population mean (``W_i = P_iᵀ M_i⁻¹ P_i``
    with ``M_i = P_i S P_iᵀ + C_i``), and the blocks ``(idx, M_i⁻¹)`` per pattern."""
    p = cov.shape[0]
    blocks = []
    H = np.zeros((p, p))
    for idx, M, _ in _by_pattern(groups, np.zeros(p), cov):
        Mi = np.linalg.inv(M)
        blocks.append((idx, Mi))
        H[np.ix_(idx, idx)] += Mi.sum(axis=0)
    return H, blocks


def _restricted_logdet(groups, cov) -> float:
    """REML's term ``log det H`` alone (:func:`_restricted` without its gradient part: the
    likelihood's value needs only this; the same numbers)."""
    return float(np.linalg.slogdet(_information_on_mean(groups, cov)[0])[1])


def _restricted(groups, cov):
    """REML's term: ``log det H`` of ``H = Σ_i W_i`` (the information on the population mean,
    ``W_i = P_iᵀ M_i⁻¹ P_i`` with ``M_i = P_i S P_iᵀ + C_i``) and its gradient's part
    ``Σ_i W_i H⁻¹ W_i`` (p, p): ``d log det H = −tr(Σ_i W_i H⁻¹ W_i dS)``."""
    p = cov.shape[0]
    H, blocks = _information_on_mean(groups, cov)
    Hi = np.linalg.inv(H)
    D = np.zeros((p, p))
    for idx, Mi in blocks:
        D[np.ix_(idx, idx)] += np.einsum("kij,jl,klm->im", Mi, Hi[np.ix_(idx, idx)], Mi)
    return float(np.linalg.slogdet(H)[1]), D


def _marginal_log_likelihood(groups, mean, cov, reml: bool = False) -> float:
    """The marginal log-likelihood of the estimates at (mean, cov); ``reml``: the restricted
    one, ``− ½ log det Σ_i W_i`` added (:func:`_restricted`; its maximum over the mean is the
    REML criterion at cov)."""
    total = 0.0
    for idx, M, r in _by_pattern(groups, mean, cov):
        sign, logdet = np.linalg.slogdet(M)
        quad = np.einsum("ki,ki->k", r, np.linalg.solve(M, r[:, :, None])[:, :, 0])
        total += float(np.sum(-0.5 * (logdet + quad + idx.size * np.log(2 * np.pi))))
    if reml:   # the value only: the gradient part of _restricted (a k-fold triple product) is not needed
        total -= 0.5 * _restricted_logdet(groups, cov)
    return total


def _marginal_gradient(groups, mean, cov, reml: bool = False):
    """The marginal (``reml``: restricted) log-likelihood, its gradient in ``mean`` (p,) and
    in ``cov`` (p, p) (symmetric: d ll = g_m . dm + tr(G dS))."""
    p = mean.size
    gm, G, total = np.zeros(p), np.zeros((p, p)), 0.0
    for idx, M, r in _by_pattern(groups, mean, cov):
        Mi = np.linalg.inv(M)
        a = np.einsum("kij,kj->ki", Mi, r)
        total += float(np.sum(-0.5 * (np.linalg.slogdet(M)[1] + np.einsum("ki,ki->k", r, a)
                                      + idx.size * np.log(2 * np.pi))))
        gm[idx] += a.sum(axis=0)
        G[np.ix_(idx, idx)] += 0.5 * (np.einsum("ki,kj->ij", a, a) - Mi.sum(axis=0))
    if reml:
        logdet, D = _restricted(groups, cov)
        total -= 0.5 * logdet
        G += 0.5 * D
    return total, gm, G


#: smallest eigenvalue of the population's correlation matrix below which it counts as
#: singular (the EM's stopping rule is then checked by the direct maximisation, :func:`_polish`)
_SINGULAR = 1e-4


def _near_singular(cov: np.ndarray) -> bool:
    sd = np.sqrt(np.diag(cov))
    return bool(np.linalg.eigvalsh(cov / np.outer(sd, sd))[0] < _SINGULAR)


#: gradient (per standardised parameter) below which the direct maximisation has converged
_POLISH_GTOL = 1e-6


def _polish(groups, mean, cov, floor, reml: bool = True):
    """Where the EM stops unconverged — it crawls (sublinearly) when the maximum lies where
    the population covariance is singular, some combination of the parameters not varying
    between applications — the marginal likelihood maximised directly from the EM's point:
    BFGS with the analytic gradient over the mean and the Cholesky factor ``L`` of the
    covariance (``S = D L Lᵀ D``, ``D`` the EM's standard deviations), where a singular
    ``S`` is an ordinary point, not an edge. Returns (mean, cov, converged, sentence)."""
    from scipy.optimize import minimize

    p = mean.size
    tri = np.tril_indices(p)
    sd = np.sqrt(np.diag(cov))
    D = np.diag(sd)

    def unpack(t):
        L = np.zeros((p, p))
        L[tri] = t[p:]
        return t[:p] * sd, D @ L @ L.T @ D, L

    def objective(t):
        m, S, L = unpack(t)
        ll, gm, G = _marginal_gradient(groups, m, S + np.diag(floor), reml)
        return -ll, -np.concatenate([gm * sd, (2 * D @ G @ D @ L)[tri]])

    start = _marginal_log_likelihood(groups, mean, cov, reml)
    try:
        L0 = np.linalg.cholesky(cov / np.outer(sd, sd))
        res = minimize(objective, np.concatenate([mean / sd, L0[tri]]), jac=True, method="BFGS",
                       options={"gtol": _POLISH_GTOL, "maxiter": 2000})
    except (np.linalg.LinAlgError, ValueError):
        return mean, cov, False, "its direct maximisation failed"
    m, S, _ = unpack(res.x)
    S = 0.5 * (S + S.T) + np.diag(floor)
    ll = _marginal_log_likelihood(groups, m, S, reml)
    if not (np.isfinite(ll) and ll >= start):
        return mean, cov, False, "its direct maximisation did not improve on it"
    ok = bool(np.max(np.abs(res.jac)) < _POLISH_GTOL * 10)
    rank = int(np.sum(np.linalg.eigvalsh(S / np.outer(np.sqrt(np.diag(S)), np.sqrt(np.diag(S)))) > 1e-6))
    return m, S, ok, (f"the EM crawled; the marginal likelihood maximised directly (BFGS on the covariance's "
                      f"Cholesky factor, {res.nit} steps): +{ll - start:.3g} in log-likelihood, largest gradient "
                      f"{np.max(np.abs(res.jac)):.1g}, " + ("converged" if ok else "not converged")
                      + f"; the population covariance has rank {rank} of {p}")


def fit_population(estimates, covariances, names=None, log=None, max_iter: int = 2000,
                   tol: float = 1e-7, start: tuple | None = None, reml: bool = True) -> Population:
    """Population mean and covariance (transformed space) by EM on the random-effects model.

    ``estimates`` (n, p): NaN where an application does not determine a component;
    ``covariances`` (n, p, p) of the estimates (natural units; NaN rows/columns where not
    determined); ``log`` (p,) bool: components modelled in logarithms (default: those
    positive in every application that estimates them). ``start``: (mean, cov) to start
    the EM from (a fit of similar data, e.g. the full set for a resample). ``reml``:
    restricted maximum likelihood (the default; the covariance not biased low by the mean's
    own uncertainty, :class:`_EMStep`), else maximum likelihood; ``log_likelihood`` is
    then the restricted one. Raises ValueError
    when fewer than two applications determine some component.
    """
    x = np.atleast_2d(np.asarray(estimates, dtype=np.float64))
    n, p = x.shape
    names = tuple(names) if names is not None else tuple(f"p{j}" for j in range(p))
    if log is None:
        with np.errstate(invalid="ignore"):
            log = np.array([bool(np.all(x[np.isfinite(x[:, j]), j] > 0)) for j in range(p)])
    log = np.asarray(log, dtype=bool)
    y, Cz = transform(x, covariances, log)
    obs = observed_components(y, Cz)
    counts = obs.sum(axis=0)
    if np.any(counts < 2):
        missing = [names[j] for j in np.flatnonzero(counts < 2)]
        raise ValueError(f"fewer than two applications determine {', '.join(missing)}")
    A, b = _information(y, Cz, obs)
    # start: precision-free moments of the observed components
    mean = np.array([np.mean(y[obs[:, j], j]) for j in range(p)])
    var0 = np.array([np.var(y[obs[:, j], j]) for j in range(p)])
    scale = np.maximum(var0, 1e-300)
    cov = np.diag(np.maximum(var0, _VARIANCE_FLOOR * np.maximum(mean ** 2, 1.0)))
    floor = _VARIANCE_FLOOR * np.maximum(scale, np.maximum(mean ** 2, 1.0) * 1e-6)
    if start is not None:
        mean, cov = np.array(start[0], dtype=np.float64), np.array(start[1], dtype=np.float64)
    step = _EMStep(A, b, floor, reml)
    groups = _patterns(y, Cz, obs)
    converged, it = False, 0
    loglik = _marginal_log_likelihood(groups, mean, cov, reml)
    while it < max_iter:
        # SQUAREM (Varadhan & Roland 2008): two EM steps, an extrapolation along them, one
        # more EM step from there; kept only where the marginal likelihood does not fall
        m1, c1 = step(mean, cov)
        m2, c2 = step(m1, c1)
        it += 2
        r = np.concatenate([m1 - mean, (c1 - cov).ravel()])
        v = np.concatenate([m2 - 2 * m1 + mean, (c2 - 2 * c1 + cov).ravel()])
        nv = float(np.linalg.norm(v))
        best_m, best_c, best_ll = m2, c2, None
        if nv > 0:
            a = -float(np.linalg.norm(r)) / nv
            if a < -1.0:
                me = mean - 2 * a * (m1 - mean) + a * a * (m2 - 2 * m1 + mean)
                ce = cov - 2 * a * (c1 - cov) + a * a * (c2 - 2 * c1 + cov)
                ce = 0.5 * (ce + ce.T)
                if np.all(np.linalg.eigvalsh(ce) > 0):
                    me, ce = step(me, ce)
                    it += 1
                    ll_e = _marginal_log_likelihood(groups, me, ce, reml)
                    ll_2 = _marginal_log_likelihood(groups, m2, c2, reml)
                    best_m, best_c, best_ll = (me, ce, ll_e) if ll_e >= ll_2 else (m2, c2, ll_2)
        new_loglik = best_ll if best_ll is not None else _marginal_log_likelihood(groups, best_m, best_c, reml)
        sd = np.sqrt(np.diag(best_c))
        change = max(np.max(np.abs(best_m - mean) / sd), np.max(np.abs(best_c - cov) / np.outer(sd, sd)))
        mean, cov = best_m, best_c
        if change < tol or abs(new_loglik - loglik) < tol * 1e-3:
            converged = True
            break
        loglik = new_loglik
    method = "EM"
    if not converged or _near_singular(cov):
        # the EM crawls towards a singular covariance: its steps (and its likelihood's) become
        # small before it is there, so its stopping rule is no proof of the maximum there
        mean, cov, converged, method = _polish(groups, mean, cov, floor, reml)
    complete = int(np.sum(np.all(obs, axis=1)))
    return Population(names, log, mean, cov, int(np.sum(obs.any(axis=1))), complete, it, converged,
                      _marginal_log_likelihood(groups, mean, cov, reml), method)


def posteriors(population: Population, estimates, covariances, borrow_all=False) -> Posteriors:
    """Every application's posterior under the population (module doc).

    ``borrow_all``: bool, or (n,) bool per application: applications that determine no
    component get the population itself, ``N(mean, cov)`` (otherwise they have no
    posterior, ``usable`` False)."""
    return posteriors_from(population, estimate_information(estimates, covariances, population.log), borrow_all)


def estimate_information(estimates, covariances, log) -> tuple:
    """What the applications' estimates say in the transformed space of the components
    ``log`` (p,) bool: ``(observed (n, p) bool, A (n, p, p), b (n, p))``, the information
    matrices and vectors of :func:`_information`. It depends on the population only through
    ``log``: the posteriors under several populations of the same components (the
    replicates of :func:`replicate_populations`) share it (:func:`posteriors_from`)."""
    x = np.atleast_2d(np.asarray(estimates, dtype=np.float64))
    y, Cz = transform(x, covariances, np.asarray(log, dtype=bool))
    obs = observed_components(y, Cz)
    A, b = _information(y, Cz, obs)
    return obs, A, b


def posteriors_from(population: Population, information: tuple, borrow_all=False) -> Posteriors:
    """:func:`posteriors` from the estimates' :func:`estimate_information` (computed with
    ``population.log``): the same numbers."""
    obs, A, b = information
    mu, V = _posterior(A, b, population.mean, population.cov)
    usable = obs.any(axis=1) | np.broadcast_to(np.asarray(borrow_all, dtype=bool), obs.shape[:1])
    mu[~usable] = np.nan
    V[~usable] = np.nan
    return Posteriors(mu, V, obs, usable)


def pool(estimates, covariances, names=None, log=None, usable=None):
    """(Population, Posteriors) of the applications ``usable`` (n,) bool (default: all):
    the population fitted on them, the posteriors of every one of them (NaN elsewhere)."""
    x = np.atleast_2d(np.asarray(estimates, dtype=np.float64))
    C = np.asarray(covariances, dtype=np.float64)
    keep = np.ones(x.shape[0], dtype=bool) if usable is None else np.asarray(usable, dtype=bool)
    pop = fit_population(x[keep], C[keep], names, log)
    post = posteriors(pop, np.where(keep[:, None], x, np.nan), np.where(keep[:, None, None], C, np.nan))
    return pop, post


def with_accuracy_floor(estimates, covariances, relative: float) -> np.ndarray:
    """Covariances (n, p, p) with ``(relative * scale_j)^2`` added to the variance of every
    component ``j`` an application estimates, ``scale_j`` the median |estimate| of ``j``
    over the applications: no estimate is taken to be more accurate than that share of the
    component's typical size. Adds variance only (never information); NaN stays NaN.

    Why: a least-squares covariance describes white measurement noise. Where the data fix
    one combination of the parameters almost exactly (an equation-error regression's
    steady-state direction: relative standard error ~3e-7), the systematic errors it does
    not describe (derivative filtering, sensor dynamics) dominate by orders of magnitude;
    a population prior cannot correct a direction the application's own likelihood pins
    down, and the posterior is then over-confident (docs/identification.md)."""
    x = np.atleast_2d(np.asarray(estimates, dtype=np.float64))
    C = np.array(covariances, dtype=np.float64, copy=True)
    if not relative:
        return C
    with np.errstate(invalid="ignore"):
        scale = np.array([np.median(np.abs(col[np.isfinite(col)])) if np.isfinite(col).any() else 0.0
                          for col in x.T])
    add = np.where(np.isfinite(x), (float(relative) * scale[None, :]) ** 2, 0.0)
    idx = np.arange(x.shape[1])
    C[:, idx, idx] = C[:, idx, idx] + add
    return C


def replicate_populations(estimates, covariances, population: Population, n_replicates: int = 20,
                          seed=0, tol: float = 1e-4, max_iter: int = 500, executor=None) -> list[Population]:
    """The population's own uncertainty: ``population`` refitted on ``n_replicates``
    resamples of the applications (with replacement; EM started at ``population``).
    A resample on which some component is determined by fewer than two applications is
    skipped (the list may be shorter). ``seed``: int or tuple of ints; ``tol``, ``max_iter``:
    of each refit's EM (:func:`fit_population`; a replicate is one draw of the population's
    uncertainty, 1e-4 of a standard deviation is far below that uncertainty). ``executor``:
    where the refits run (:mod:`modelgen.runtime.executor`, one task each; None: here); the
    resamples are drawn here first, in the same order, so the replicates are the same."""
    x = np.atleast_2d(np.asarray(estimates, dtype=np.float64))
    C = np.asarray(covariances, dtype=np.float64)
    words = [int(w) for w in np.atleast_1d(seed)]
    rng = np.random.default_rng(np.random.SeedSequence(words + [0x5EED]))
    fixed = (population.names, population.log, max_iter, tol, (population.mean, population.cov))
    tasks = [(x[rows], C[rows], *fixed) for rows in (rng.integers(0, x.shape[0], x.shape[0])
                                                     for _ in range(int(n_replicates)))]
    from ..runtime.executor import map_or_here

    return [r for r in map_or_here(executor, _replicate, tasks) if r is not None]


def _replicate(task: tuple) -> Population | None:
    """One replicate of :func:`replicate_populations` (an executor task), None where the
    resample does not determine the population; with one BLAS thread wherever it runs."""
    from ..runtime.blas import blas_threads

    x, C, names, log, max_iter, tol, start = task
    with blas_threads(1):
        try:
            return fit_population(x, C, names, log, max_iter=max_iter, tol=tol, start=start)
        except (ValueError, np.linalg.LinAlgError):
            return None


def share_given_data(p, draws: int | None = None) -> dict:
    """The share of applications with an event (e.g. stable) given every application's data.

    ``p`` (n, B): P(event of application i | its data, population replicate b) — B
    replicates of the population (:func:`replicate_populations`; B = 1: the population
    taken as known); NaN where a replicate gives none (replaced by the application's mean
    over the others). ``draws``: when each ``p`` is the share of that many Monte Carlo draws,
    the sampling noise of the draws is removed from the variances (None: ``p`` exact).

    Returns ``expected`` = mean over applications of the posterior predictive
    ``p_i = mean_b p_ib`` and the standard deviation of the realised share around it,
    ``sd = sqrt(within + population)``: ``within = E_b[sum_i p_ib (1 - p_ib)] / n^2`` (each
    application's outcome uncertain given its posterior, independent given the population)
    and ``population = Var_b(mean_i p_ib)`` (one population for all: its uncertainty moves
    every application together); each component also as an sd, and ``p`` (n,)."""
    p = np.atleast_2d(np.asarray(p, dtype=np.float64))
    n, B = p.shape
    with np.errstate(invalid="ignore"):
        row = np.nanmean(np.where(np.isfinite(p), p, np.nan), axis=1) if n else np.zeros(0)
    p = np.where(np.isfinite(p), p, row[:, None])
    bern = np.sum(p * (1.0 - p), axis=0)                       # (B,)
    k = float(draws) if draws else None
    if k and k > 1:
        bern = bern * k / (k - 1.0)
    within = float(np.mean(bern)) / n ** 2
    between = 0.0
    if B > 1:
        between = float(np.var(p.mean(axis=0), ddof=1))
        if k:
            between -= within / k                              # the draws' own noise in each replicate
        between = max(between, 0.0)
    return {"expected": float(np.mean(row)), "sd": float(np.sqrt(within + between)),
            "sd_within": float(np.sqrt(within)), "sd_population": float(np.sqrt(between)), "p": row,
            "n_replicates": int(B)}
