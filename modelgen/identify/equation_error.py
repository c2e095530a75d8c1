"""Equation error: TVR derivatives + known-structure regression (paper sections 2.3, 3).

Every state of the law is measured: TVR (:mod:`modelgen.identify.tvr`) smooths each
state's column and returns its derivative (the coefficient column with ``alpha_mu``, the
others with ``alpha_T``); the inputs are smoothed quadratically (set-point profiles). The
known-structure library (:func:`modelgen.identify.library.known_structure`) turns each rate
into a linear regression whose coefficients map back to the law parameters. The fitted
law is simulated from the measured initial state; ``bias = smoothed measurement −
simulation`` gives the bands. This is the fast path and the initial guess of the output
error fit.

Two biases of the estimator are removed (each recorded per parameter in standard errors):
the smoothers' own bias on the signal (``smoothing_bias_<p>``, :mod:`.smoothing_bias`: a
first fit's law is simulated and re-smoothed by each smoother frozen at the data; the
regression is repeated on the data less that bias, a second time where the first step
exceeds :data:`SETTLE_SMOOTHING_BIAS`), and the regressors' noise (errors in variables,
``eiv_bias_<p>``, :func:`.noise.regressor_noise_bias`: subtracted from the coefficients to
first order). Both corrections are functions of the noisy data, and their noise is propagated
into the covariance (:meth:`EquationError._propagated`: the smoothing correction's Jacobian
with respect to the first fit, :func:`.smoothing_bias.correction_jacobian`, where it moved a
parameter by more than :data:`PROPAGATE_SMOOTHING_BIAS`; the errors-in-variables correction's
exact de-attenuation). A parameter whose errors-in-variables bias exceeds :data:`MAX_EIV_BIAS`
(where the first-order estimate is a lower bound), or whose smoothing correction does not
settle (:data:`MAX_SMOOTHING_RESIDUAL`), is rejected with the reason.

Identifiability: each rate's library is column-normalised and its condition number
reported. A parameter is NaN and the status ``non-identifiable``, with the reason, when
its formula uses a coefficient in an exactly degenerate direction (e.g. a constant input
makes two library columns collinear), when its rate's regression explains almost none of
the measured rate (a flat application), when its standard error exceeds its value, or
when the fitted rate does not relax (a positive own-rate coefficient: the law diverges).
Values are never invented.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import bands as _bands
from . import intervals as _intervals
from . import library as _library
from . import tvr as _tvr
from .base import Estimator, _weights, downsample
from .covariance import sandwich
from .dense import column_norms, pinv_hermitian, svd_thin
from .gauss_newton import correlation_time
from .noise import equation_error_meat, library_slopes, regressor_noise_bias

__all__ = ["EquationError", "ShiftedRefit", "BatchRefit", "remaining_smoothing_error"]


@dataclass
class ShiftedRefit:
    """Exact refits of an equation-error fit to data shifted by constants (picklable).

    Per rate: ``grams`` ΨᵀΨ, ``moments`` Ψᵀy over the shift-expansion basis, ``expansions``
    and ``n_basis`` (:func:`modelgen.identify.library.shift_expansion`); ``blocked``:
    parameter indices that stay NaN; ``state_of_band``: state index of each band output.
    """

    library: object
    grams: list
    moments: list
    expansions: list
    n_basis: list
    blocked: tuple
    rcond: float
    state_of_band: tuple

    def __call__(self, shifts: np.ndarray) -> np.ndarray:
        lib = self.library
        d = _shift_rows(self, shifts)
        coefs = []
        for G, h, terms, nb in zip(self.grams, self.moments, self.expansions, self.n_basis):
            C = _library.shift_matrix(terms, nb, d)               # (K, nb, k)
            A = np.einsum("kbi,bc,kcj->kij", C, G, C)
            rhs = np.einsum("kbi,b->ki", C, h)
            inv, scale = _scaled_pinv(A, max(self.rcond**2, 1e-15))
            coefs.append(np.einsum("kij,kj->ki", inv, rhs / scale) / scale)
        out = lib.to_parameters(coefs)
        if self.blocked:
            out[:, list(self.blocked)] = np.nan
        return out


def _scaled_pinv(A: np.ndarray, rcond) -> tuple[np.ndarray, np.ndarray]:
    """The pseudo-inverse of each stacked Gram matrix ``A`` (K, k, k) scaled to a unit
    diagonal (``rcond``: :func:`.dense.pinv_hermitian`'s, a float or (K,)), and the scale
    (K, k): ``A⁺ b = (inv @ (b / scale)) / scale``."""
    scale = np.sqrt(np.einsum("kii->ki", A))
    scale = np.where(scale > 0, scale, 1.0)
    An = A / scale[:, :, None] / scale[:, None, :]
    return pinv_hermitian(An, rcond), scale


def _shift_rows(refit: ShiftedRefit, shifts: np.ndarray) -> np.ndarray:
    """Band-order shifts (K, d) -> state-order shifts (K, n_states)."""
    d = np.zeros((shifts.shape[0], len(refit.library.states)))
    for b, j in enumerate(refit.state_of_band[:shifts.shape[1]]):
        if j >= 0:
            d[:, j] = shifts[:, b]
    return d


class BatchRefit:
    """:meth:`ApplicationFit.refit` for many equation-error fits in one vectorised solve.

    ``BatchRefit(fits)`` stacks the stored regression statistics of the fits of one law
    (same library) once; ``batch(apps, shifts)`` with ``apps`` (K,) int indices into
    ``fits`` and ``shifts`` (K, d) rows in the law's band order returns (K, n_params) in the
    order of the fits' ``params``, equal to ``fits[apps[i]].refit(shifts[i])`` row by row
    (to rounding: the same normal equations, multiplied in another order). Rows of fits
    without equation-error refit statistics (failed, other strategies) are NaN.
    """

    def __init__(self, fits: list):
        refits = [getattr(f, "_refitter", None) for f in fits]
        self.have = np.array([isinstance(r, ShiftedRefit) for r in refits], dtype=bool)
        self.n_params = len(fits[0].params) if fits else 0
        self.first = next((r for r, h in zip(refits, self.have) if h), None)
        self.rates = []
        if self.first is None:
            return
        stats = [r if h else None for r, h in zip(refits, self.have)]
        for j, (terms, nb) in enumerate(zip(self.first.expansions, self.first.n_basis)):
            G = np.stack([st.grams[j] if st else np.eye(nb) for st in stats])
            h = np.stack([st.moments[j] if st else np.zeros(nb) for st in stats])
            self.rates.append((terms, nb, G, h))
        self.rcond = np.array([max(st.rcond ** 2, 1e-15) if st else 1e-15 for st in stats])
        self.blocked = np.zeros((len(fits), self.n_params), dtype=bool)
        for i, st in enumerate(stats):
            if st is None:
                self.blocked[i] = True
            elif st.blocked:
                self.blocked[i, list(st.blocked)] = True

    def __call__(self, apps, shifts) -> np.ndarray:
        apps = np.asarray(apps, dtype=np.int64).ravel()
        shifts = np.atleast_2d(np.asarray(shifts, dtype=np.float64))
        if self.first is None:
            return np.full((apps.size, self.n_params), np.nan)
        d = _shift_rows(self.first, shifts)
        coefs = []
        for terms, nb, G, h in self.rates:
            C = _library.shift_matrix(terms, nb, d)               # (K, nb, k)
            Ct = C.transpose(0, 2, 1)
            A = Ct @ G[apps] @ C
            rhs = (Ct @ h[apps][:, :, None])[:, :, 0]
            inv, scale = _scaled_pinv(A, self.rcond[apps])
            coefs.append((inv @ (rhs / scale)[:, :, None])[:, :, 0] / scale)
        out = self.first.library.to_parameters(coefs)
        out[self.blocked[apps]] = np.nan
        return out


def _regress(theta: np.ndarray, target: np.ndarray, rows: slice, rcond: float, correlation: bool = True):
    """Least squares of one rate on its library matrix ``theta`` (n, k): coefficients (k,),
    the regression (library rows (m, k), residuals (m,)) for the joint covariance, indices
    of terms in exactly-degenerate directions, diagnostics (``correlation``: with the
    residuals' correlation time, :func:`.gauss_newton.correlation_time`)."""
    Theta = theta[rows]
    y = target[rows]
    xi, s, Vt, good = _solve(Theta, y, rcond)
    flagged = set()
    for i in np.nonzero(~good)[0]:
        flagged |= set(np.nonzero(np.abs(Vt[i]) > 0.1)[0].tolist())
    resid = y - Theta @ xi
    ss = float(np.sum((y - y.mean()) ** 2))
    diag = {
        "condition": float(s[0] / s[-1]) if s[-1] > 0 else float("inf"),
        "r2": float(1.0 - resid @ resid / ss) if ss > 0 else float("nan"),
        "rmse": float(np.sqrt(np.mean(resid**2))),
    }
    if correlation:
        diag["correlation_time"] = correlation_time(resid)
    return xi, (Theta, resid), flagged, diag


def _solve(Theta: np.ndarray, y: np.ndarray, rcond: float):
    """Least squares ``Theta ξ ≈ y`` on column-normalised ``Theta`` (m, k), singular values
    below ``rcond`` of the largest dropped: ``(ξ (k,), s, Vt, good)``."""
    norms = column_norms(Theta)
    norms = np.where(norms > 0, norms, 1.0)
    U, s, Vt = svd_thin(Theta / norms)
    good = s > rcond * s[0]
    inv = np.where(good, 1.0 / np.where(good, s, 1.0), 0.0)
    return (Vt.T @ (inv * (U.T @ y))) / norms, s, Vt, good


def _normal_solve(Theta: np.ndarray, y: np.ndarray, rcond: float) -> np.ndarray:
    """:func:`_solve`'s coefficients by the normal equations of the column-normalised
    ``Theta`` (eigenvalues below ``rcond²`` dropped): a tenth of the cost, for a fit that
    only has to be close (the law whose signal the smoothers' bias is evaluated on)."""
    norms = column_norms(Theta)
    norms = np.where(norms > 0, norms, 1.0)
    X = Theta / norms
    return pinv_hermitian(X.T @ X, max(rcond**2, 1e-15)) @ (X.T @ y) / norms


def coefficient_covariance(regressions: list, samples: np.ndarray, rcond: float, meat=None) -> np.ndarray:
    """Joint covariance (K, K) of the coefficients of every rate: the sandwich of
    :func:`.covariance.sandwich` over the stacked regressions (block-diagonal library,
    residuals of all rates), with ``meat`` the scores' covariance from the sensor noise
    (:func:`.noise.equation_error_meat`) — or, without it, the Newey–West estimate with
    the rates' rows at one sample forming one score. ``regressions``: (Theta (m, k_j),
    resid (m,)) per rate on the same ``samples`` (m,)."""
    sizes = [T.shape[1] for T, _ in regressions]
    m = samples.size
    if meat is not None and all(T.shape[0] >= T.shape[1] for T, _ in regressions):
        # with the meat known, the sandwich uses the Jacobian only through JᵀJ (column norms,
        # singular values and right singular vectors): the R factors of the rates' blocks
        # have the same JᵀJ at a fraction of the size (k × k instead of (rates · m) × k)
        R = _block_diagonal([np.linalg.qr(T, mode="r") for T, _ in regressions])
        cov, _, _, _ = sandwich(R, np.zeros(R.shape[0]), None, rcond, meat=meat)
        return cov
    J = np.zeros((m * len(regressions), sum(sizes)))
    o = 0
    for j, (T, _) in enumerate(regressions):
        J[j * m:(j + 1) * m, o:o + T.shape[1]] = T
        o += T.shape[1]
    r = np.concatenate([e for _, e in regressions])
    cov, _, _, _ = sandwich(J, r, np.tile(samples, len(regressions)), rcond, meat=meat)
    return cov


def _block_diagonal(blocks: list) -> np.ndarray:
    """``scipy.linalg.block_diag(*blocks)`` of 2-D float blocks (the same array), without
    importing ``scipy.linalg`` on a warm study's path."""
    out = np.zeros((sum(b.shape[0] for b in blocks), sum(b.shape[1] for b in blocks)))
    r = c = 0
    for b in blocks:
        out[r:r + b.shape[0], c:c + b.shape[1]] = b
        r, c = r + b.shape[0], c + b.shape[1]
    return out


def _parameter_covariance(lib, coefs: list, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Covariance (n_params, n_params) of the parameters by the delta method (numerical
    Jacobian of the coefficient -> parameter map) from the coefficients' joint covariance
    ``cov`` (K, K), and their standard errors."""
    flat = np.concatenate(coefs)
    sizes = [c.size for c in coefs]
    h = 1e-6 * np.maximum(np.abs(flat), 1e-300)
    pert = np.concatenate([flat + np.diag(h), flat - np.diag(h)])  # (2K, K)
    split = np.cumsum(sizes)[:-1]
    vals = lib.to_parameters(np.split(pert, split, axis=1))
    J = (vals[: flat.size] - vals[flat.size:]).T / (2 * h)  # (n_params, K)
    with np.errstate(invalid="ignore", over="ignore"):
        C = np.nan_to_num(cov, nan=np.inf, posinf=1e300)
        full = J @ C @ J.T
        var = np.einsum("pk,kl,pl->p", J, C, J)
    return full, np.sqrt(np.abs(var))


def _coefficient_likelihood(coefs: list, cov: np.ndarray) -> dict | None:
    """The regressions' Gaussian likelihood in coefficient space (every coefficient, before
    any parameter is flagged): ``{"space": "coefficients", "estimate" (K,), "covariance"
    (K, K)}`` with the coefficients' joint covariance (:func:`coefficient_covariance`);
    degenerate directions carry zero variance and no information. Used to pool applications
    (:mod:`.population`); None when a coefficient or the covariance is not finite."""
    flat = np.concatenate(coefs)
    cov = np.asarray(cov, dtype=np.float64)
    if not (np.all(np.isfinite(flat)) and np.all(np.isfinite(cov))):
        return None
    return {"space": "coefficients", "estimate": flat, "covariance": cov}


def _unidentified(lib, rel, flagged, unexplained, max_rel_se):
    """Indices of the parameters the data do not determine, by kind: ``degenerate`` (a term
    it multiplies is flagged collinear), ``flat`` (it enters a rate the law does not explain)
    and ``vague`` (relative standard error not within ``max_rel_se``); each parameter in the
    first kind that applies."""
    deps, names = lib.depends_on(), lib.parameters
    degenerate = [i for i, p in enumerate(names) if any(k in flagged[j] for j, k in deps[p])]
    flat = [i for i, p in enumerate(names)
            if i not in degenerate and any(j in unexplained for j, _ in deps[p])]
    vague = [i for i in range(len(names))
             if i not in degenerate and i not in flat and not rel[i] <= max_rel_se]
    return degenerate, flat, vague


def _identifiability_sentences(lib, opts, degenerate, flat, vague, flagged, unexplained):
    """One sentence per kind of undetermined parameter (:func:`_unidentified`), the last one
    ending with the likely cause."""
    names = lib.parameters
    parts = []
    if degenerate:
        groups = [f"{lib.states[j]}' terms {', '.join(lib.term_names(j)[k] for k in sorted(t))}"
                  for j, t in enumerate(flagged) if t]
        parts.append(f"{', '.join(names[i] for i in degenerate)} not separable: collinear "
                     f"library columns ({'; '.join(groups)})")
    if flat:
        rates = ", ".join(f"{lib.states[j]}'" for j in unexplained)
        parts.append(f"{', '.join(names[i] for i in flat)} not determined by the data "
                     f"(the law explains less than {opts.min_r2:.0%} of the variance of {rates})")
    if vague:
        parts.append(f"{', '.join(names[i] for i in vague)} not determined by the data "
                     f"(standard error > {opts.max_rel_se:g} x value)")
    if parts:
        parts[-1] += "; the inputs or states do not vary enough within the application"
    return parts


#: largest lag-1 correlation of a state's ``raw - TV-smoothed`` residual the equation-error
#: fit accepts. White sensor noise gives at most 0.036 over the 922 series of the default
#: procedure (100 Hz), 0.198 at 1 kHz, 0.017 at 5 kHz, -0.24 at 10 Hz; a smoother that
#: removes the record's dynamics (the default procedure with its time column in minutes)
#: 0.68 ... 0.97 in the worse-smoothed output of every application
MAX_SMOOTHING_LAG1 = 0.5

#: coloured sensor noise (an anti-aliasing filter) passes the check when ``raw - smoothed``
#: is no more correlated than the noise itself (:func:`_noise_lag1`) plus this margin
NOISE_LAG1_MARGIN = 0.2

#: the noise of a column is taken as AR(1) in the covariance when its lag-1 correlation
#: (:func:`_noise_lag1`) exceeds this; white noise gives 0.00-0.16 over the 922 series of the
#: default procedure (100 Hz; standard error of the estimate about 0.09 at 1500 samples)
MIN_NOISE_COLOUR = 0.3


#: largest bias of a parameter from the smoothed regressors' noise (errors in variables,
#: :func:`.noise.regressor_noise_bias`, in standard errors) the equation-error fit corrects and
#: accepts: the first-order estimate is accurate while small (delta on the Ostermeyer law's own
#: 60-s stops: -0.76 estimated, -0.85 % = -0.8 standard errors measured with exact derivatives)
#: and a lower bound where large (alpha, beta, gamma there: 3-10, and the corrected estimates
#: are still 5-24 standard errors low). The default procedure's fits reach at most 0.54
MAX_EIV_BIAS = 1.0


#: a first correction for the smoothers' own bias (:mod:`.smoothing_bias`) larger than this many
#: standard errors is evaluated a second time, on the corrected law: the first, evaluated on the
#: biased fit, leaves a few per cent of the bias (3 % on the Ostermeyer law's noise-free 60-s
#: stops), so below one standard error it leaves less than about 0.05
SETTLE_SMOOTHING_BIAS = 1.0

#: the smoothers' bias correction is a function of a noisy first fit, and its noise is propagated
#: into the covariance (:func:`.smoothing_bias.correction_jacobian`) where it moved some parameter
#: by more than this share of its value. Its effect on the standard errors depends on the smoother
#: and the signal, not on the noise level: below 2 % it grew them by at most 3.1 % (median 1 %) on
#: the default procedure (430 of 461 fits) and 3.2 % under 3x COF noise; above, by up to 8 % there
#: and 15-21 % at 1 kHz (every fit's correction above 5 %)
PROPAGATE_SMOOTHING_BIAS = 0.02

#: largest remaining error of the smoothing correction (standard errors, estimated from its
#: two steps, :func:`remaining_smoothing_error`) the fit accepts: a bias of 0.5 standard
#: errors leaves a 95 % interval covering 92 %. The stops' second steps leave 0.002-0.05
MAX_SMOOTHING_RESIDUAL = 0.5


def remaining_smoothing_error(step: np.ndarray, change: np.ndarray) -> np.ndarray:
    """What the smoothing correction leaves of a parameter's bias after its second step
    (standard errors), from its two steps read as a fixed-point iteration: the first moved
    the parameter by ``step``, the second by ``change``, so each step shrinks the last by
    ``c = change / |step|`` and the steps not taken sum to ``change c / (1 - c) = change² /
    (|step| - change)``; ``change`` where the iteration does not contract (``c >= 1``).

    The whole tail, not its first term (``change²/|step|``, the estimate before): on the
    stops of the Ostermeyer law the iteration contracts fast (c of a few per cent, the two
    agree), but on a drag at constant speed, where ``epsilon`` and ``T0`` are told apart only
    at the two force ramps, it contracts by about half per step, and the first term alone
    called 0.16-0.46 standard errors left where 0.35-0.97 were; those fits were ``ok`` with
    epsilon and T0 at median z -2.7 / +2.6 (``benchmarks/bench_ee_drags.py``)."""
    step, change = np.abs(step), np.abs(change)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(change < step, change * change / (step - change), change)


def _lag1(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    x = x - x.mean() if x.size else x
    power = float(np.dot(x, x))
    return float(np.dot(x[1:], x[:-1]) / power) if x.size > 2 and power > 0 else 0.0


def _noise_lag1(raw: np.ndarray) -> float:
    """The lag-1 correlation φ of the sensor noise of ``raw``, read from its second
    differences, which a slow signal hardly enters (first differences do: a temperature
    ramp of 10-s stops at 100 Hz dominates them). For AR(1) noise of lag-1 correlation φ,
    ``ρ = corr(Δ²e_t, Δ²e_t-1) = (φ² - 3φ + 4) / (2(φ - 3))``: -2/3 for white noise, -1/2
    as φ -> 1; inverted here (ρ clipped to that range). Independent of the time column and
    of the smoothing weight, so a smoother that removes real dynamics is still told apart."""
    rho = min(max(_lag1(np.diff(raw, 2)), -2.0 / 3.0), -0.5)
    b = 3.0 + 2.0 * rho
    return float(np.clip(0.5 * (b - np.sqrt(max(b * b - 4.0 * (4.0 + 6.0 * rho), 0.0))), 0.0, 1.0))


class EquationError(Estimator):
    """TVR + known-structure regression (every state measured). See the module doc."""

    strategy = "equation-error"
    #: variable -> (columns (n, q), variances (q,)): a known error process in that measured
    #: column besides its white noise, counted in the standard errors
    #: (:func:`.noise.equation_error_meat`; the calibration's generator knows its own,
    #: :func:`.calibration.within_error_process`); None: the sensor noise alone
    model_error: dict | None = None

    def fit(self, application, signals=None) -> EquationError:
        signals = self._start(application, signals)
        if signals is None:
            return self
        law, opts = self.law, self.options
        lib = law.library
        mu_s, dmu = self._coefficient_statistics(signals)
        values, derivs = self._smoothed(signals, mu_s, dmu)
        if values is None:
            self.reason_ = "non-finite samples"
            return self
        n = signals.n
        cut = int(round(opts.trim * n))
        observed = self.observed(signals)
        rows = observed.copy()
        rows[:cut] = False
        rows[n - cut:] = False
        self.diagnostics_["n_missing"] = int(n - np.count_nonzero(observed))
        # the smoothers' own bias on the signal of a first fit, removed (smoothing_bias)
        first = [_normal_solve(lib.evaluate(values, j)[rows], derivs[state][rows], opts.rcond)
                 for j, state in enumerate(lib.states)]
        p_first = lib.to_parameters(first)
        fitted_values, fitted_derivs = self._without_smoothing_bias(signals, values, derivs, first, p_first)
        # the library on the corrected data, evaluated once for the regressions, the scores'
        # covariance, the errors-in-variables bias and the refit data (each evaluated it again)
        thetas = [lib.evaluate(fitted_values, j) for j in range(len(lib.states))]
        coefs, regressions, flagged, unexplained, conditions = [], [], [], [], []
        for j, state in enumerate(lib.states):
            xi, regression, bad, d = _regress(thetas[j], fitted_derivs[state], rows, opts.rcond,
                                            opts.residual_diagnostics)
            coefs.append(xi)
            regressions.append(regression)
            flagged.append(bad)
            conditions.append(d["condition"])
            if not d["r2"] >= opts.min_r2:
                unexplained.append(j)
            self.diagnostics_.update({f"{k}_{state}": v for k, v in d.items()})
        self.diagnostics_["condition_number"] = float(max(conditions))
        smoothers, noise, colour = self._noise(signals, values)
        slopes = library_slopes(lib, fitted_values, smoothers, noise)
        meat = equation_error_meat(lib, fitted_values, coefs, fitted_derivs, rows, smoothers, noise, signals.dt,
                                   colour, slopes, self.model_error, thetas=thetas)
        coefficient_cov = coefficient_covariance(regressions, np.flatnonzero(rows), opts.rcond, meat)
        # the regressors' noise's bias (errors in variables), removed to first order
        eiv, eiv_jacobians = regressor_noise_bias(lib, fitted_values, coefs, rows, smoothers, noise, signals.dt,
                                                  opts.rcond, slopes=slopes, jacobian=True, thetas=thetas)
        corrected = [c - b for c, b in zip(coefs, eiv)]
        full_cov, errors = _parameter_covariance(lib, corrected, coefficient_cov)
        p_smoothed = lib.to_parameters(coefs)
        at = first
        settled = self._settle_smoothing(signals, values, derivs, rows, p_first, coefs, p_smoothed, errors)
        if settled is not None:
            at = coefs
            fitted_values, fitted_derivs, coefs, p_smoothed = settled
            corrected = [c - b for c, b in zip(coefs, eiv)]
        # the corrections' own noise (each is evaluated at a noisy fit): propagated to first order
        plain = errors if settled is None else _parameter_covariance(lib, corrected, coefficient_cov)[1]
        material = fitted_values is not values and self._material_smoothing_correction(p_first, p_smoothed)
        coefficient_cov = self._propagated(signals, values, at, fitted_values, fitted_derivs, coefs, rows,
                                           settled is not None, eiv_jacobians, coefficient_cov,
                                           None if settled is not None else slopes, material)
        full_cov, errors = _parameter_covariance(lib, corrected, coefficient_cov)
        with np.errstate(divide="ignore", invalid="ignore"):
            for name, e, e0 in zip(lib.parameters, errors, plain):
                self.diagnostics_[f"correction_se_factor_{name}"] = float(e / e0)
        self.likelihood_ = _coefficient_likelihood(corrected, coefficient_cov)
        raw = lib.to_parameters(corrected)
        limits = _intervals.coefficient_intervals(lib, corrected, coefficient_cov, raw, errors)
        self.intervals_ = _intervals.as_dict(lib, limits)
        shifts = self._record_biases(p_first, p_smoothed, raw, errors, fitted_values is not values)
        blocked, reasons = self._identifiability(raw, errors, flagged, unexplained)
        blocked, reasons = self._unbounded(raw, limits, blocked, reasons)
        raw[blocked] = np.nan
        blocked, reasons = self._bias_checks(raw, shifts, blocked, reasons)
        inputs = np.array([values[name] for name in law.inputs])
        blocked, reasons = self._relaxation(raw, inputs, blocked, reasons)
        blocked, reasons = self._smoothing_residual(signals, values, observed, raw, blocked, reasons)
        self.params_ = dict(zip(lib.parameters, raw.tolist()))
        self.status_ = "non-identifiable" if blocked else "ok"
        self.reason_ = "; ".join(reasons)
        full_cov[blocked, :] = np.nan
        full_cov[:, blocked] = np.nan
        self.covariance_ = full_cov
        self._simulate_and_band(values, inputs, signals, observed)
        # refits reproduce the corrected coefficients: the target less the fitted rate of the eiv bias
        if settled is not None:          # the data corrected again: their library too
            thetas = [lib.evaluate(fitted_values, j) for j in range(len(lib.states))]
        refit_derivs = {s: fitted_derivs[s] - thetas[j] @ eiv[j] for j, s in enumerate(lib.states)}
        self._refitter = self._refit_data(fitted_values, refit_derivs, rows, tuple(blocked))
        self.values_, self.inputs_ = values, inputs
        return self

    # ------------------------------------------------------------------ steps
    def _smoothed(self, signals, mu_s, dmu):
        law, opts = self.law, self.options
        values, derivs = {}, {}
        coefficient_column = self.coefficient_column()
        for state in law.states:
            column = law.column(state)
            if column == coefficient_column:
                values[state], derivs[state] = mu_s, dmu
                continue
            s, d, info = signals.tvr(column, opts.alpha_T, opts.tvr_tol)
            values[state], derivs[state] = s, d
            self.diagnostics_[f"tvr_iterations_{state}"] = info.iterations
        for name in law.inputs:
            values[name] = signals.quadratic(law.column(name), opts.tau_inputs)
        if not all(np.all(np.isfinite(v)) for v in values.values()):
            return None, None
        return values, derivs

    def _noise(self, signals, values) -> tuple[dict, dict, dict]:
        """Per library variable: the smoother's linear response (banded H, weights), the
        noise level of its column (RMS of raw minus smoothed, column units) and its colour:
        the lag-1 correlation of raw minus smoothed (at most 0.95) when the raw second
        differences show coloured noise (:func:`_noise_lag1` above :data:`MIN_NOISE_COLOUR`),
        else 0 (white)."""
        law, opts = self.law, self.options
        smoothers, noise, colour = {}, {}, {}
        self._noise_lag1s = {}           # column -> (raw, samples, φ): :meth:`_smoothing_residual` reads it again
        coefficient_column = self.coefficient_column()
        for name in (*law.states, *law.inputs):
            column = law.column(name)
            raw = signals.raw(column)
            weights = _weights(raw)
            if name in law.states:
                alpha = opts.alpha_mu if column == coefficient_column else opts.alpha_T
                _, _, info = signals.tvr(column, alpha, opts.tvr_tol)
                H = _tvr.response(values[name], signals.dt, alpha, info.scale, weights)
            else:
                H = _tvr.response(values[name], signals.dt, None, weights=weights, tau=opts.tau_inputs)
            seen = np.isfinite(raw)
            smoothers[name] = (H, weights)
            noise[name] = float(np.sqrt(np.mean((raw[seen] - values[name][seen]) ** 2))) if seen.any() else 0.0
            # coloured (second differences): AR(1) of the residual's own lag-1 correlation, which
            # the noise level is the RMS of too (the second differences cannot tell 0.8 from 1)
            phi = _noise_lag1(raw[seen])
            self._noise_lag1s[column] = (raw, seen, phi)
            coloured = phi > MIN_NOISE_COLOUR
            colour[name] = min(max(_lag1(raw[seen] - values[name][seen]), 0.0), 0.95) if coloured else 0.0
        return smoothers, noise, colour

    def _identifiability(self, raw, errors, flagged, unexplained):
        """The parameters the data do not determine (sorted indices) and one sentence per
        kind: not separable (collinear library columns), not explained (a rate the law
        explains too little of), vague (relative standard error above ``max_rel_se``)."""
        lib, opts = self.law.library, self.options
        rel = self._relative_errors(raw, errors)
        degenerate, flat, vague = _unidentified(lib, rel, flagged, unexplained, opts.max_rel_se)
        parts = _identifiability_sentences(lib, opts, degenerate, flat, vague, flagged, unexplained)
        return sorted(degenerate + flat + vague), parts

    def _unbounded(self, raw, limits, blocked, reasons):
        """The parameters whose 95 % interval is unbounded (what they are divided by is within
        1.96 standard errors of 0) are not determined by the data, whatever their standard
        error says: they join ``blocked`` (borrowed from the procedure's population where it
        pools) with the sentence, and are named in the diagnostics ``unbounded`` /
        ``unbounded_reason``."""
        flags = _intervals.unbounded_flags(self.law.library, limits, raw)
        self.diagnostics_.update(flags)
        if not flags:
            return blocked, reasons
        hit = np.flatnonzero(np.isfinite(raw) & np.isinf(limits[:, 0]) & np.isinf(limits[:, 1]))
        return sorted(set(blocked) | set(hit.tolist())), [*reasons, flags["unbounded_reason"]]

    def _relative_errors(self, raw, errors):
        """Each parameter's standard error relative to its value, recorded as ``rel_se_<p>``
        in the diagnostics."""
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = errors / np.abs(raw)
        for p, e in zip(self.law.library.parameters, rel):
            self.diagnostics_[f"rel_se_{p}"] = float(e)
        return rel

    # ------------------------------------------- biases of the estimator, corrected
    @staticmethod
    def _material_smoothing_correction(before, after) -> bool:
        """Whether the smoothers' bias correction moved some parameter (``before`` the first,
        uncorrected fit, ``after`` corrected) by more than :data:`PROPAGATE_SMOOTHING_BIAS` of
        its value (then its noise is propagated)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            moved = np.abs(before - after) / np.abs(after)
        moved = moved[np.isfinite(moved)]
        return bool(moved.size and np.max(moved) > PROPAGATE_SMOOTHING_BIAS)

    def _propagated(self, signals, values, at, fitted_values, fitted_derivs, coefs, rows, settled, eiv_jacobians,
                    cov, slopes=None, material=True):
        """The coefficients' covariance with the noise of the two corrections propagated: the
        smoothers' bias is evaluated at the coefficients ``at`` of a noisy fit, so the corrected
        coefficients move by ``(I + J) δξ`` where the regression alone moves by ``δξ``
        (:func:`.smoothing_bias.correction_jacobian`; after a second evaluation ``I + J + J²``,
        J taken at the second point for both), and the errors-in-variables correction
        de-attenuates them by its Jacobian ``E`` (:func:`.noise.regressor_noise_bias`):
        ``(E T) C (E T)ᵀ`` with ``T`` the smoothing part; returned for the coefficients'
        covariance ``cov`` (K, K). The factor by which each parameter's standard error grows is
        recorded by :meth:`fit` as ``correction_se_factor_<p>``."""
        from .smoothing_bias import correction_jacobian

        K = cov.shape[0]
        E = np.zeros((K, K))
        o = 0
        for block in eiv_jacobians:
            E[o:o + block.shape[0], o:o + block.shape[0]] = block
            o += block.shape[0]
        T = E
        if material and np.all(np.isfinite(cov)):     # J mixes the rates: a non-finite entry would spread
            J = correction_jacobian(self, signals, values, at, fitted_values, fitted_derivs, coefs, rows, slopes)
            if J is not None and np.all(np.isfinite(J)):
                T = E @ (np.eye(K) + J + (J @ J if settled else 0.0))
        with np.errstate(invalid="ignore", over="ignore"):
            return T @ cov @ T.T

    def _without_smoothing_bias(self, signals, values, derivs, first, params):
        """The smoothed data less the smoothers' own bias on the signal of the law fitted
        with the coefficients ``first`` (parameters ``params``,
        :func:`.smoothing_bias.corrected_data`); the data as they are when that law cannot
        be simulated."""
        from .smoothing_bias import corrected_data

        out = corrected_data(self, signals, values, derivs, first, params)
        return (values, derivs) if out is None else out

    def _settle_smoothing(self, signals, values, derivs, rows, p_first, coefs, p_coefs, errors):
        """A second correction where the first moved a parameter by more than
        :data:`SETTLE_SMOOTHING_BIAS` standard errors: the smoothers' bias re-evaluated on the
        law of the corrected coefficients ``coefs`` (parameters ``p_coefs``; the first was
        evaluated on the biased fit, parameters ``p_first``). Returns the data, coefficients and
        parameters so corrected, ``(values, derivs, coefs, params)``, or None (not needed, or
        that law cannot be simulated). The remaining error of each parameter is estimated from
        the two steps as a fixed-point iteration (:func:`remaining_smoothing_error`: the sum of
        the steps not taken), recorded in standard errors as ``smoothing_residual_<p>`` beside
        the iteration's contraction per step, ``smoothing_contraction_<p>``; :meth:`_bias_checks` rejects it above
        :data:`MAX_SMOOTHING_RESIDUAL`."""
        from .smoothing_bias import corrected_data

        lib = self.law.library
        with np.errstate(divide="ignore", invalid="ignore"):
            step = (p_first - p_coefs) / errors
        self.smoothing_residual_ = np.zeros(step.size)
        if not np.any(np.abs(step[np.isfinite(step)]) > SETTLE_SMOOTHING_BIAS):
            return None
        out = corrected_data(self, signals, values, derivs, coefs, p_coefs)
        if out is None:
            return None
        second = [_solve(lib.evaluate(out[0], j)[rows], out[1][state][rows], self.options.rcond)[0]
                  for j, state in enumerate(lib.states)]
        p_second = lib.to_parameters(second)
        with np.errstate(divide="ignore", invalid="ignore"):
            change = np.abs(p_coefs - p_second) / errors
            contraction = change / np.abs(step)
        residual = remaining_smoothing_error(step, change)
        self.smoothing_residual_ = np.where(np.isfinite(step), residual, 0.0)
        for p, r, c in zip(lib.parameters, self.smoothing_residual_, contraction):
            self.diagnostics_[f"smoothing_residual_{p}"] = float(r)
            self.diagnostics_[f"smoothing_contraction_{p}"] = float(c)
        return out[0], out[1], second, p_second

    def _record_biases(self, raw_first, raw_smoothed, raw, errors, simulated):
        """Each parameter's two corrected biases in standard errors, recorded as
        ``smoothing_bias_<p>`` (the smoothers' own bias on the signal; NaN when the first
        fit could not be simulated) and ``eiv_bias_<p>`` (the regressors' noise):
        ``(smoothing, eiv)`` arrays."""
        with np.errstate(divide="ignore", invalid="ignore"):
            smoothing = (raw_first - raw_smoothed) / errors if simulated else np.full(raw.size, np.nan)
            eiv = (raw_smoothed - raw) / errors
        for p, a, b in zip(self.law.library.parameters, smoothing, eiv):
            self.diagnostics_[f"smoothing_bias_{p}"] = float(a)
            self.diagnostics_[f"eiv_bias_{p}"] = float(b)
        return smoothing, eiv

    def _bias_checks(self, raw, shifts, blocked, reasons):
        """Reject the parameters whose corrected bias is too large for the correction to be
        trusted: errors in variables above :data:`MAX_EIV_BIAS` standard errors (there the
        first-order estimate is a lower bound), and a smoothing correction that does not
        settle (remaining error above :data:`MAX_SMOOTHING_RESIDUAL`, :meth:`_settle_smoothing`).
        The rejected (corrected) values stay in ``biased_start_``: a start for output error
        (not reported)."""
        lib = self.law.library
        smoothing, eiv = shifts
        names = lib.parameters
        residual = getattr(self, "smoothing_residual_", np.zeros(len(names)))
        noisy = [i for i in range(len(names)) if i not in blocked and abs(eiv[i]) > MAX_EIV_BIAS]
        curved = [i for i in range(len(names)) if i not in blocked and i not in noisy
                  and not residual[i] <= MAX_SMOOTHING_RESIDUAL]
        notes = []
        if noisy:
            notes.append(f"{', '.join(names[i] for i in noisy)} rejected: the noise of the smoothed states and "
                         "inputs biases the regression (errors in variables) by "
                         + ", ".join(f"{eiv[i]:+.1f}" for i in noisy)
                         + " standard errors (first-order estimate, a lower bound: the estimate corrected by it is "
                           "still biased): the law keeps the state within its noise of the quasi-steady value; "
                           "use output error")
        if curved:
            notes.append(f"{', '.join(names[i] for i in curved)} rejected: the TV smoothing's own bias on the "
                         "signal (a curved state, a corner of its rate) biases the regression by "
                         + ", ".join(f"{smoothing[i]:+.1f}" for i in curved)
                         + " standard errors, and its correction does not settle (remaining error "
                         + ", ".join(f"{residual[i]:.2g}" for i in curved)
                         + f" standard errors, above {MAX_SMOOTHING_RESIDUAL:g}): lower --alpha-mu / --alpha-T "
                           "or use output error")
        drop = noisy + curved
        if not drop:
            return blocked, reasons
        self.biased_start_ = {names[i]: float(raw[i]) for i in drop}
        self.unsettled_ = tuple(names[i] for i in curved)      # the smoothing's bias did not settle
        raw[drop] = np.nan
        return sorted(blocked + drop), reasons + notes

    def _relaxation(self, raw, inputs, blocked, reasons):
        lib, sim = self.law.library, self.law.simulator
        rates = sim.relaxation_rates([dict(zip(lib.parameters, raw))[p] for p in sim.params], inputs)
        if rates is None:
            return blocked, reasons
        deps = lib.depends_on()
        growing = [j for j, a in enumerate(rates) if a > 0]
        self.diagnostics_.update({f"relaxation_rate_{s}": float(a) for s, a in zip(lib.states, rates)})
        if not growing:
            return blocked, reasons
        drop = [i for i, p in enumerate(lib.parameters)
                if i not in blocked and any(j in growing for j, _ in deps[p])]
        note = (f"{', '.join(lib.parameters[i] for i in drop) or 'the fit'} rejected: the fitted "
                + ", ".join(f"{lib.states[j]}' does not relax ({rates[j]:+.3g} 1/s at the mean inputs)"
                            for j in growing))
        raw[drop] = np.nan
        return sorted(blocked + drop), reasons + [note]

    def _known_noise_lag1(self, column: str, raw: np.ndarray, rows: np.ndarray, f: np.ndarray) -> float:
        """:func:`_noise_lag1` of ``f = raw[rows]``: the value :meth:`_noise` found for the same
        column and samples (every sample of the state's column present: the same numbers), else
        computed (a profile of the default study's fits: its 6 calls per fit were 1.6 %)."""
        known = getattr(self, "_noise_lag1s", {}).get(column)
        if known is not None and known[0] is raw and np.array_equal(known[1], rows):
            return known[2]
        return _noise_lag1(f)

    def _smoothing_residual(self, signals, values, observed, raw, blocked, reasons):
        """Reject the rates of every state whose TV smoothing leaves structure in ``raw -
        smoothed`` (lag-1 correlation above :data:`MAX_SMOOTHING_LAG1`, white sensor noise
        gives about 0, and above the noise's own lag-1 correlation read from the raw second
        differences plus :data:`NOISE_LAG1_MARGIN`: coloured noise is no bias). The
        derivative is then biased and the covariance, which takes that residual as white
        noise, far too small: the TVR weight (s^2) is long against the record's own time
        scale (a time column in minutes, a record of fast dynamics)."""
        lib, opts = self.law.library, self.options
        coefficient_column = self.coefficient_column()
        smeared = {}
        for j, state in enumerate(lib.states):
            column = self.law.column(state)
            measured = signals.raw(column)
            f = measured[observed]
            correlation = _lag1(f - values[state][observed])
            noise = self._known_noise_lag1(column, measured, observed, f)
            if correlation > max(MAX_SMOOTHING_LAG1, noise + NOISE_LAG1_MARGIN):
                alpha = opts.alpha_mu if column == coefficient_column else opts.alpha_T
                smeared[j] = (column, correlation, noise, alpha)
        if not smeared:
            return blocked, reasons
        deps = lib.depends_on()
        drop = [i for i, p in enumerate(lib.parameters) if i not in blocked and any(j in smeared for j, _ in deps[p])]
        note = (f"{', '.join(lib.parameters[i] for i in drop) or 'the fit'} rejected: the TV smoothing leaves "
                + ", ".join(f"structure in {column!r} (lag-1 correlation {c:.2f} of raw - smoothed; its noise: "
                            f"{nc:.2f}) at the weight {a:g} s^2" for column, c, nc, a in smeared.values())
                + f", long against the record's time scale (sampling step {signals.dt:.3g} s): lower --alpha-mu / "
                  "--alpha-T, or check that the time column is in seconds")
        raw[drop] = np.nan
        return sorted(blocked + drop), reasons + [note]

    def _simulate_and_band(self, values, inputs, signals, observed):
        law, sim = self.law, self.law.simulator
        if self.status_ != "ok":
            return
        p = np.array([self.params_[k] for k in sim.params])
        x0 = np.array([values[s][0] for s in law.states])
        simulated = sim.simulate(p, x0, inputs, signals.dt)
        if not np.all(np.isfinite(simulated)):
            self.status_, self.reason_ = "failed", "the fitted law diverges when simulated over the application"
            return
        self.set_bands({s: values[s] for s in law.states}, dict(zip(law.states, simulated)), signals, observed)

    def set_bands(self, measured: dict, simulated: dict, signals, observed) -> None:
        """Bands and simulation RMSE over the observed samples, and the trace, from
        measured (smoothed) and simulated outputs."""
        law = self.law
        idx = downsample(signals.n, self.options.trace_points) if self.options.trace_points else None
        for name in law.bands:
            self.bands_[name] = _bands.bias_band(measured[name][observed], simulated[name][observed])
        for name in measured:
            bias = measured[name][observed] - simulated[name][observed]
            self.diagnostics_[f"rmse_sim_{name}"] = float(np.sqrt(np.mean(bias ** 2)))
        if idx is not None:
            self.trace_ = {"time": signals.time[idx], "measured": {k: v[idx] for k, v in measured.items()},
                           "simulated": {k: np.asarray(simulated[k])[idx] for k in measured}}

    def _refit_data(self, values, derivs, rows, blocked) -> ShiftedRefit:
        lib = self.law.library
        grams, moments, expansions, nbs = [], [], [], []
        for j, state in enumerate(lib.states):
            basis, terms = _library.shift_expansion(lib.rates[j].exponents, len(lib.states))
            Psi = _library.monomials({k: v[rows] for k, v in values.items()}, lib.variables, basis)
            y = derivs[state][rows]
            grams.append(Psi.T @ Psi)
            moments.append(Psi.T @ y)
            expansions.append(terms)
            nbs.append(len(basis))
        state_of_band = tuple(lib.states.index(b) if b in lib.states else -1 for b in self.law.bands)
        return ShiftedRefit(lib, grams, moments, expansions, nbs, blocked, self.options.rcond, state_of_band)
