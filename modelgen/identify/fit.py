"""Per-application friction-law fits (paper sections 2.3 and 3).

``fit_application(app, law, options)`` turns one tribometer application into an
:class:`ApplicationFit`:

* **Coulomb** (a law without states): the coefficient of friction is the mean of the
  TV-smoothed COF; ``coulomb = {mu_mean, mu_min, mu_max}`` of the *smoothed* signal.  The
  smoothed signal is used because eq. (22) splits the data into model response + model
  bias + sensor noise: the band must measure the bias (how far a constant is from the
  friction physics), not white sensor noise, whose min/max grow with the sample count.
* **Laws with states** (Ostermeyer): TVR (:mod:`modelgen.identify.tvr`) smooths the
  measured states (mu, T_p) and returns their derivatives; the inputs (F_n, v_r) are
  smoothed quadratically (they are set-point profiles).  The known-structure library
  (:func:`modelgen.identify.library.known_structure`) turns each rate into a linear
  regression; the coefficients map back to the physical parameters (alpha, beta, gamma,
  delta, epsilon, T0 in tribometer units: W, °C, s).  Missing samples (NaN) get TVR
  fidelity weight zero and are left out of the regressions, means and bands.
  Optionally an output-error fit refines them (simulate and match with
  :func:`scipy.optimize.least_squares`).  The fitted law is simulated from the measured
  initial state; ``bias = smoothed measurement - simulation`` gives the bands.

Identifiability: each rate's library is column-normalised and its condition number
reported.  A parameter is set to NaN and the status becomes ``"non-identifiable"``, with
the reason, when its formula uses a coefficient in an exactly degenerate direction (e.g. a
constant friction power makes ``1`` and ``F_n*v_r`` collinear in the temperature rate, so
T0 and epsilon cannot be separated), when its rate's regression explains almost none of
the measured rate (a flat application), when its standard error exceeds its value, or
when the fitted rate does not relax (a positive own-rate coefficient, a law that diverges).
Values are never invented.

Everything here is a pure function of its arguments; inputs and outputs pickle, so
:func:`fit_procedure` can map over any executor with a ``map(fn, items)`` method.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..data.validate import READER_COLUMNS
from . import bands as _bands
from . import library as _library
from .tvr import smooth, smooth_quadratic

__all__ = ["FitOptions", "PreparedLaw", "ApplicationFit", "prepare", "fit_application", "fit_procedure"]


@dataclass(frozen=True)
class FitOptions:
    """Settings of one fit (all picklable numbers).

    alpha_mu, alpha_T: TVR weights (s^2, see :mod:`modelgen.identify.tvr`) for the COF
        and the temperature.
    tau_inputs: time scale (s) of the quadratic smoothing of the controlled inputs
        (normal force, speed), which are smooth set-point profiles plus sensor noise.
    trim: fraction of samples left out of the regression at each end (TVR boundary).
    rcond: singular values of a rate's column-normalised library below ``rcond`` times the
        largest count as exactly degenerate (those coefficients are not determined at all).
    max_rel_se: a parameter whose standard error (delta method, residual variance inflated
        by the residual correlation time) exceeds this fraction of its value is reported
        as not identifiable.
    min_r2: if a rate's regression explains less than this fraction of the variance of the
        measured rate, the parameters in that rate are reported as not identifiable (a flat
        application: the derivative is noise, any fit to it is spurious).
    refine: also run the output-error fit and keep it where it matches the data better.
    trace_points: samples kept in ``ApplicationFit.trace`` (0: no trace).
    tvr_tol: convergence tolerance of the TVR iterations.
    """

    alpha_mu: float = 0.003
    alpha_T: float = 0.003
    tau_inputs: float = 0.1
    trim: float = 0.0
    rcond: float = 1e-9
    max_rel_se: float = 1.0
    min_r2: float = 0.1
    refine: bool = False
    trace_points: int = 500
    tvr_tol: float = 1e-3

    @classmethod
    def coerce(cls, options) -> FitOptions:
        if options is None:
            return cls()
        if isinstance(options, cls):
            return options
        from modelgen.errors import UserError

        unknown = set(options) - set(cls.__dataclass_fields__)
        if unknown:
            raise UserError(f"unknown fit option {sorted(unknown)[0]!r}")
        return cls(**options)


@dataclass
class PreparedLaw:
    """What a fit needs from a ``FrictionLaw``, as picklable plain data."""

    name: str
    params: tuple[str, ...]
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    measured: dict[str, str]
    coefficient: str
    library: _library.Library | None
    simulator: _bands.LawSimulator | None


def prepare(law) -> PreparedLaw:
    """Derive the library and simulator of a ``FrictionLaw`` once (idempotent)."""
    if isinstance(law, PreparedLaw):
        return law
    states = tuple(s.name for s in law.states)
    return PreparedLaw(
        name=law.name,
        params=tuple(p.name for p in law.params),
        states=states,
        inputs=tuple(s.name for s in law.inputs),
        measured=dict(law.measured),
        coefficient=str(law.coefficient),
        library=_library.known_structure(law) if states else None,
        simulator=_bands.simulator(law) if states else None,
    )


@dataclass
class _RefitStats:
    """Sufficient statistics of each rate's regression for exact shifted refits."""

    grams: list          # per rate: Psi^T Psi (n_basis, n_basis)
    moments: list        # per rate: Psi^T y (n_basis,)
    expansions: list     # per rate: shift_expansion terms
    n_basis: list
    blocked: tuple       # parameter indices set to NaN (not identifiable)
    rcond: float         # degeneracy threshold of the fit (singular values, normalised)


@dataclass
class ApplicationFit:
    """Result of fitting one application (picklable).

    application: id; law: law name; status: "ok" | "non-identifiable" | "failed";
    reason: why not ok ("" if ok); params: law parameter -> value (tribometer units,
    NaN when not determined); diagnostics: numbers about the fit (condition numbers,
    residuals, TVR iterations, ...); mu_band, T_band: (min, max) of the bias
    measured(smoothed) - simulated; coulomb: mean/min/max of the smoothed COF;
    trace: downsampled arrays for bias figures (keys time, mu, mu_sim, T, T_sim) or None;
    covariance: (n_params, n_params) delta-method covariance of ``params`` (their order,
    tribometer units) from the regression, NaN rows and columns for parameters set to
    NaN; None without a regression (Coulomb, failed). Not updated by ``refine``.
    """

    application: int
    law: str
    status: str
    reason: str
    params: dict
    diagnostics: dict = field(default_factory=dict)
    mu_band: tuple = (float("nan"), float("nan"))
    T_band: tuple = (float("nan"), float("nan"))
    coulomb: dict = field(default_factory=dict)
    trace: dict | None = None
    _library: object = field(default=None, repr=False)
    _stats: object = field(default=None, repr=False)
    covariance: np.ndarray | None = field(default=None, repr=False)

    def corners(self) -> np.ndarray:
        """The paper's four envelope shifts (4, 2): (mu lo|hi) x (T lo|hi) of the bands."""
        (a, b), (c, d) = self.mu_band, self.T_band
        return np.array([[a, c], [a, d], [b, c], [b, d]], dtype=np.float64)

    def refit(self, shifts) -> np.ndarray:
        """Parameters refitted to the data shifted by constants.

        shifts: (K, 2) rows ``(d_mu, d_T)`` added to the measured (smoothed) mu and T_p
        (the derivatives do not change).  Returns (K, n_params) in the order of
        ``params``; exact (same least-squares problem as the fit on shifted data), from
        stored Gram matrices: no signal is touched.  Coulomb: ``mean + d_mu``.
        """
        shifts = np.atleast_2d(np.asarray(shifts, dtype=np.float64))
        names = list(self.params)
        if self.status == "failed" and self._stats is None and self._library is None:
            return np.full((shifts.shape[0], len(names)), np.nan)
        if self._library is None:  # Coulomb: the constant is the mean
            return (self.params[names[0]] + shifts[:, :1]).reshape(-1, 1)
        stats: _RefitStats = self._stats
        lib: _library.Library = self._library
        n_states = len(lib.states)
        d = np.zeros((shifts.shape[0], n_states))
        d[:, :min(n_states, shifts.shape[1])] = shifts[:, :n_states]
        coefs = []
        for G, h, terms, nb in zip(stats.grams, stats.moments, stats.expansions, stats.n_basis):
            C = _library.shift_matrix(terms, nb, d)               # (K, nb, k)
            A = np.einsum("kbi,bc,kcj->kij", C, G, C)
            rhs = np.einsum("kbi,b->ki", C, h)
            scale = np.sqrt(np.einsum("kii->ki", A))
            scale = np.where(scale > 0, scale, 1.0)
            An = A / scale[:, :, None] / scale[:, None, :]
            inv = np.linalg.pinv(An, rcond=max(stats.rcond**2, 1e-15), hermitian=True)
            xi = np.einsum("kij,kj->ki", inv, rhs / scale) / scale
            coefs.append(xi)
        out = lib.to_parameters(coefs)
        if stats.blocked:
            out[:, list(stats.blocked)] = np.nan
        return out


class BatchRefit:
    """:meth:`ApplicationFit.refit` for many applications in one vectorised solve.

    ``BatchRefit(fits)`` stacks the stored regression statistics of the fits of one law
    (same library) once; ``batch(apps, shifts)`` with ``apps`` (K,) int indices into
    ``fits`` and ``shifts`` (K, 2) rows ``(d_mu, d_T)`` returns (K, n_params) in the order
    of the fits' ``params``, equal to ``fits[apps[i]].refit(shifts[i])`` row by row (to
    rounding: the same normal equations, multiplied in another order).
    Rows of fits without refit statistics (failed, Coulomb) are NaN.
    """

    def __init__(self, fits: list):
        self.have = np.array([f._stats is not None and f._library is not None for f in fits], dtype=bool)
        self.n_params = len(fits[0].params) if fits else 0
        first = next((f for f, h in zip(fits, self.have) if h), None)
        self.library = first._library if first is not None else None
        self.rates = []
        if first is None:
            return
        stats = [f._stats if h else None for f, h in zip(fits, self.have)]
        for j, (terms, nb) in enumerate(zip(first._stats.expansions, first._stats.n_basis)):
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
        if self.library is None:
            return np.full((apps.size, self.n_params), np.nan)
        n_states = len(self.library.states)
        d = np.zeros((apps.size, n_states))
        d[:, :min(n_states, shifts.shape[1])] = shifts[:, :n_states]
        coefs = []
        for terms, nb, G, h in self.rates:
            C = _library.shift_matrix(terms, nb, d)               # (K, nb, k)
            Ct = C.transpose(0, 2, 1)
            A = Ct @ G[apps] @ C
            rhs = (Ct @ h[apps][:, :, None])[:, :, 0]
            scale = np.sqrt(np.einsum("kii->ki", A))
            scale = np.where(scale > 0, scale, 1.0)
            An = A / scale[:, :, None] / scale[:, None, :]
            inv = np.linalg.pinv(An, rcond=self.rcond[apps], hermitian=True)
            coefs.append((inv @ (rhs / scale)[:, :, None])[:, :, 0] / scale)
        out = self.library.to_parameters(coefs)
        out[self.blocked[apps]] = np.nan
        return out


def _failed(app_id, prepared: PreparedLaw, reason: str, diagnostics=None) -> ApplicationFit:
    return ApplicationFit(int(app_id), prepared.name, "failed", reason,
                          {p: float("nan") for p in prepared.params}, diagnostics or {})


def _downsample(n: int, points: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(points, n)).round().astype(int))


def _correlation_time(e: np.ndarray) -> float:
    """Integrated autocorrelation time of residuals ``e`` (samples, >= 1)."""
    e = e - e.mean()
    n = e.size
    spec = np.fft.rfft(e, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[:n]
    if acf[0] <= 0:
        return 1.0
    rho = acf / acf[0]
    neg = np.nonzero(rho <= 0)[0]
    stop = int(neg[0]) if neg.size else n
    return float(max(1.0, 1.0 + 2.0 * np.sum(rho[1:stop])))


def _regress(lib: _library.Library, j: int, values: dict, target: np.ndarray, rows: slice, rcond: float):
    """Least squares of one rate.

    Returns the coefficients (k,), their covariance (k, k) (residual variance inflated by
    the residuals' correlation time, since smoothed signals are not independent samples),
    the indices of terms in exactly-degenerate directions, and diagnostics.
    """
    Theta = lib.evaluate(values, j)[rows]
    y = target[rows]
    norms = np.linalg.norm(Theta, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    X = Theta / norms
    U, s, Vt = np.linalg.svd(X, full_matrices=False)
    good = s > rcond * s[0]
    inv = np.where(good, 1.0 / np.where(good, s, 1.0), 0.0)
    xi = (Vt.T @ (inv * (U.T @ y))) / norms
    flagged = set()
    for i in np.nonzero(~good)[0]:
        flagged |= set(np.nonzero(np.abs(Vt[i]) > 0.1)[0].tolist())
    resid = y - Theta @ xi
    dof = max(y.size - Theta.shape[1], 1)
    tau = _correlation_time(resid)
    sigma2 = float(resid @ resid) / dof * tau
    V = Vt[good]
    cov = sigma2 * (V.T / s[good] ** 2) @ V
    cov = cov / norms[:, None] / norms[None, :]
    ss = float(np.sum((y - y.mean()) ** 2))
    diag = {
        "condition": float(s[0] / s[-1]) if s[-1] > 0 else float("inf"),
        "r2": float(1.0 - resid @ resid / ss) if ss > 0 else float("nan"),
        "rmse": float(np.sqrt(np.mean(resid**2))),
        "correlation_time": tau,
    }
    return xi, cov, flagged, diag


def _parameter_covariance(lib: _library.Library, coefs: list, covs: list) -> np.ndarray:
    """Covariance (n_params, n_params) of the parameters: delta method, J C J^T with the
    numerical Jacobian J of the coefficient -> parameter map and the block-diagonal
    coefficient covariance C of the rates' regressions (NaN entries count as unbounded)."""
    flat = np.concatenate(coefs)
    sizes = [c.size for c in coefs]
    cov = np.zeros((flat.size, flat.size))
    o = 0
    for c, k in zip(covs, sizes):
        cov[o:o + k, o:o + k] = c
        o += k
    h = 1e-6 * np.maximum(np.abs(flat), 1e-300)
    pert = np.concatenate([flat + np.diag(h), flat - np.diag(h)])  # (2K, K)
    split = np.cumsum(sizes)[:-1]
    vals = lib.to_parameters(np.split(pert, split, axis=1))
    J = (vals[: flat.size] - vals[flat.size:]).T / (2 * h)  # (n_params, K)
    with np.errstate(invalid="ignore"):
        return J @ np.nan_to_num(cov, nan=np.inf, posinf=1e300) @ J.T


def _weights(values: np.ndarray) -> np.ndarray | None:
    """TVR fidelity weights (n,): zero on missing (NaN/inf) samples; None when none is missing."""
    finite = np.isfinite(values)
    return None if finite.all() else finite.astype(np.float64)


def _dt(app) -> float:
    rate = getattr(app, "rate_hz", None)
    if rate and np.isfinite(rate) and rate > 0:
        return 1.0 / float(rate)
    return float(np.median(np.diff(np.asarray(app.time, dtype=np.float64))))


def fit_application(app, law, options=None) -> ApplicationFit:
    """Fit one application (an ``Application`` of :mod:`modelgen.data`) -> :class:`ApplicationFit`.

    ``law``: a ``FrictionLaw`` or a :class:`PreparedLaw` (prepare once when fitting many);
    ``options``: :class:`FitOptions`, a mapping of its fields, or ``None``.
    """
    prepared = prepare(law)
    opts = FitOptions.coerce(options)
    app_id = int(app.id)
    reader = dict(getattr(app, "decisions", None) or {})
    if getattr(app, "status", "ok") != "ok":
        return _failed(app_id, prepared, getattr(app, "reason", "") or "failed in reading", reader)
    mu_raw = np.asarray(app.mu, dtype=np.float64)
    n = mu_raw.size
    # missing samples (NaN: dropouts, spikes, missing rows, marked by the reader) get zero
    # TVR fidelity weight and are left out of every regression, mean and band
    observed = np.isfinite(mu_raw)
    if np.count_nonzero(observed) < 20:
        return _failed(app_id, prepared, f"only {np.count_nonzero(observed)} samples (need >= 20)", reader)
    dt = _dt(app)
    smooth_kw = {"tol": opts.tvr_tol}
    mu_s, dmu, info_mu = smooth(mu_raw, dt, opts.alpha_mu, return_info=True, weights=_weights(mu_raw),
                                **smooth_kw)
    mu_seen = mu_s[observed]
    coulomb = {"mu_mean": float(mu_seen.mean()), "mu_min": float(mu_seen.min()), "mu_max": float(mu_seen.max())}
    diagnostics = {**reader, "n_samples": n, "rate_hz": 1.0 / dt, "tvr_iterations_mu": info_mu.iterations}
    idx = _downsample(n, opts.trace_points) if opts.trace_points else None
    time = np.asarray(app.time, dtype=np.float64)

    if prepared.library is None:
        mean = coulomb["mu_mean"]
        params = {p: (mean if p == prepared.coefficient else float("nan")) for p in prepared.params}
        trace = None
        if idx is not None:
            trace = {"time": time[idx], "mu": mu_s[idx], "mu_sim": np.full(idx.size, mean)}
        return ApplicationFit(app_id, prepared.name, "ok", "", params, diagnostics,
                              mu_band=(coulomb["mu_min"] - mean, coulomb["mu_max"] - mean),
                              coulomb=coulomb, trace=trace)

    lib = prepared.library
    columns = {"mu": mu_raw}
    values, derivs = {}, {}
    for state in prepared.states:
        col = prepared.measured.get(state, state)
        if state == prepared.coefficient:
            values[state], derivs[state] = mu_s, dmu
            continue
        raw = np.asarray(getattr(app, col), dtype=np.float64)
        columns[state] = raw
        observed &= np.isfinite(raw)
        s, d, info = smooth(raw, dt, opts.alpha_T, return_info=True, weights=_weights(raw), **smooth_kw)
        values[state], derivs[state] = s, d
        diagnostics[f"tvr_iterations_{state}"] = info.iterations
    for name in prepared.inputs:
        raw = np.asarray(getattr(app, prepared.measured.get(name, name)), dtype=np.float64)
        observed &= np.isfinite(raw)
        values[name] = smooth_quadratic(raw, dt, opts.tau_inputs, weights=_weights(raw))
    if not all(np.all(np.isfinite(v)) for v in values.values()):
        return _failed(app_id, prepared, "non-finite samples", diagnostics)

    cut = int(round(opts.trim * n))
    rows = observed.copy()
    rows[:cut] = False
    rows[n - cut:] = False
    diagnostics["n_missing"] = int(n - np.count_nonzero(observed))
    coefs, covs, flagged_terms = [], [], []
    conditions, unexplained = [], []
    for j, state in enumerate(lib.states):
        xi, cov, flagged, d = _regress(lib, j, values, derivs[state], rows, opts.rcond)
        coefs.append(xi)
        covs.append(cov)
        flagged_terms.append(flagged)
        conditions.append(d["condition"])
        if not d["r2"] >= opts.min_r2:
            unexplained.append(j)
        diagnostics.update({f"{k}_{state}": v for k, v in d.items()})
    diagnostics["condition_number"] = float(max(conditions))
    raw_params = lib.to_parameters(coefs)
    deps = lib.depends_on()
    degenerate = [i for i, p in enumerate(lib.parameters)
                  if any(k in flagged_terms[j] for j, k in deps[p])]
    param_cov = _parameter_covariance(lib, coefs, covs)
    errors = np.sqrt(np.abs(np.diag(param_cov)))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = errors / np.abs(raw_params)
    for p, e in zip(lib.parameters, rel):
        diagnostics[f"rel_se_{p}"] = float(e)
    flat = [i for i, p in enumerate(lib.parameters)
            if i not in degenerate and any(j in unexplained for j, _ in deps[p])]
    vague = [i for i in range(len(lib.parameters))
             if i not in degenerate and i not in flat and not (rel[i] <= opts.max_rel_se)]
    blocked = sorted(degenerate + flat + vague)
    status, reason = "ok", ""
    if blocked:
        parts = []
        if degenerate:
            groups = [f"{lib.states[j]}' terms {', '.join(lib.term_names(j)[k] for k in sorted(t))}"
                      for j, t in enumerate(flagged_terms) if t]
            parts.append(f"{', '.join(lib.parameters[i] for i in degenerate)} not separable: collinear "
                         f"library columns ({'; '.join(groups)})")
        if flat:
            rates = ", ".join(f"{lib.states[j]}'" for j in unexplained)
            parts.append(f"{', '.join(lib.parameters[i] for i in flat)} not determined by the data "
                         f"(the law explains less than {opts.min_r2:.0%} of the variance of {rates})")
        if vague:
            parts.append(f"{', '.join(lib.parameters[i] for i in vague)} not determined by the data "
                         f"(standard error > {opts.max_rel_se:g} x value)")
        status = "non-identifiable"
        reason = "; ".join(parts) + "; the inputs or states do not vary enough within the application"
        raw_params[blocked] = np.nan
    inputs = np.array([values[name] for name in prepared.inputs])
    rates = prepared.simulator.relaxation_rates(
        [dict(zip(lib.parameters, raw_params))[p] for p in prepared.simulator.params], inputs)
    if rates is not None:
        growing = [j for j, a in enumerate(rates) if a > 0]
        diagnostics.update({f"relaxation_rate_{s}": float(a) for s, a in zip(lib.states, rates)})
        drop = [i for i, p in enumerate(lib.parameters)
                if i not in blocked and any(j in growing for j, _ in deps[p])]
        if growing:
            note = (f"{', '.join(lib.parameters[i] for i in drop) or 'the fit'} rejected: the fitted "
                    + ", ".join(f"{lib.states[j]}' does not relax ({rates[j]:+.3g} 1/s at the mean inputs)"
                                for j in growing))
            status = "non-identifiable"
            reason = f"{reason}; {note}" if reason else note
            raw_params[drop] = np.nan
            blocked = sorted(blocked + drop)
    params = dict(zip(lib.parameters, raw_params.tolist()))
    sim_params = np.array([params[p] for p in prepared.simulator.params])
    x0 = np.array([values[s][0] for s in prepared.states])
    simulated = None
    if status == "ok":
        simulated = prepared.simulator.simulate(sim_params, x0, inputs, dt, backend="auto")
        if opts.refine:
            refined, sim_ref, info = _output_error(prepared, sim_params, x0, inputs, dt, values, observed)
            diagnostics.update(info)
            if info["output_error_cost"] < info["equation_error_cost"]:
                sim_params, simulated = refined, sim_ref
                params = dict(zip(prepared.simulator.params, refined.tolist()))
                diagnostics["refined"] = True
        if not np.all(np.isfinite(simulated)):
            status, reason = "failed", "the fitted law diverges when simulated over the application"
    mu_band = T_band = (float("nan"), float("nan"))
    trace = None
    if simulated is not None and status == "ok":
        state_names = list(prepared.states)
        i_mu = state_names.index(prepared.coefficient) if prepared.coefficient in state_names else 0
        i_T = 1 - i_mu if len(state_names) == 2 else None
        seen = {k: v[observed] for k, v in values.items()}
        sim_seen = simulated[:, observed]
        mu_band = _bands.bias_band(seen[state_names[i_mu]], sim_seen[i_mu])
        diagnostics["rmse_sim_mu"] = float(np.sqrt(np.mean((seen[state_names[i_mu]] - sim_seen[i_mu]) ** 2)))
        if i_T is not None:
            T_band = _bands.bias_band(seen[state_names[i_T]], sim_seen[i_T])
            diagnostics["rmse_sim_T"] = float(np.sqrt(np.mean((seen[state_names[i_T]] - sim_seen[i_T]) ** 2)))
        if idx is not None:
            trace = {"time": time[idx], "mu": values[state_names[i_mu]][idx], "mu_sim": simulated[i_mu][idx]}
            if i_T is not None:
                trace.update(T=values[state_names[i_T]][idx], T_sim=simulated[i_T][idx])
    stats = _refit_stats(lib, values, derivs, rows, tuple(blocked), opts.rcond)
    param_cov[blocked, :] = np.nan
    param_cov[:, blocked] = np.nan
    return ApplicationFit(app_id, prepared.name, status, reason, params, diagnostics, mu_band, T_band,
                          coulomb, trace, lib, stats, param_cov if not diagnostics.get("refined") else None)


def _refit_stats(lib, values, derivs, rows, blocked, rcond) -> _RefitStats:
    grams, moments, expansions, nbs = [], [], [], []
    for j, state in enumerate(lib.states):
        basis, terms = _library.shift_expansion(lib.rates[j].exponents, len(lib.states))
        Psi = _library.monomials({k: v[rows] for k, v in values.items()}, lib.variables, basis)
        y = derivs[state][rows]
        grams.append(Psi.T @ Psi)
        moments.append(Psi.T @ y)
        expansions.append(terms)
        nbs.append(len(basis))
    return _RefitStats(grams, moments, expansions, nbs, blocked, rcond)


def _output_error(prepared: PreparedLaw, p0, x0, inputs, dt, values, observed):
    """Refine parameters by matching the simulated states to the smoothed measurements
    at the observed samples (``observed`` (T,) bool)."""
    from scipy.optimize import least_squares

    sim = prepared.simulator
    target = np.array([values[s] for s in sim.states])
    weights = 1.0 / np.maximum(target.std(axis=1, keepdims=True), 1e-12)
    step = max(1, target.shape[1] // 1000)
    keep = np.flatnonzero(observed)[::step]

    def residual(logp):
        y = sim.simulate(np.exp(logp) * np.sign(p0), x0, inputs, dt, backend="numpy")
        r = ((y - target) * weights)[:, keep].ravel()
        return np.where(np.isfinite(r), r, 1e6)

    signs_ok = np.all(p0 != 0) and np.all(np.isfinite(p0))
    base = residual(np.log(np.abs(p0))) if signs_ok else None
    eq_cost = float(0.5 * base @ base) if base is not None else float("inf")
    if not signs_ok:
        return p0, None, {"equation_error_cost": eq_cost, "output_error_cost": float("inf")}
    res = least_squares(residual, np.log(np.abs(p0)), method="trf", x_scale=1.0, max_nfev=200)
    p = np.exp(res.x) * np.sign(p0)
    y = sim.simulate(p, x0, inputs, dt, backend="numpy")
    return p, y, {"equation_error_cost": eq_cost, "output_error_cost": float(res.cost),
                  "output_error_nfev": int(res.nfev)}


def _fit_chunk(apps: list, law, options) -> list[ApplicationFit]:
    """Fit consecutive applications in one task (amortises sending the law to a worker)."""
    prepared = prepare(law)
    return [fit_application(app, prepared, options) for app in apps]


def fit_procedure(procedure, law, executor=None, options=None, chunk_size: int = 16) -> list[ApplicationFit]:
    """Fit every application of a ``Procedure`` (in id order) -> list of :class:`ApplicationFit`.

    ``executor``: anything with ``map(fn, items)`` returning results in order
    (:mod:`modelgen.uq.executor`); ``None`` runs in this process.  Tasks are chunks of
    ``chunk_size`` consecutive applications; the prepared law travels with each task and
    no state is shared between tasks.
    """
    prepared = prepare(law)
    opts = FitOptions.coerce(options)
    apps = procedure.applications()
    if executor is None:
        return [fit_application(app, prepared, opts) for app in apps]
    task = functools.partial(_fit_chunk, law=prepared, options=opts)
    batches, batch = [], []
    for app in apps:
        batch.append(app)
        if len(batch) == chunk_size:
            batches.append(batch)
            batch = []
    if batch:
        batches.append(batch)
    return [fit for part in executor.map(task, batches) for fit in part]


def parameter_rows(fits: list[ApplicationFit]) -> list[dict]:
    """Flat table rows (one per application) for ``parameters.csv``."""
    rows = []
    for f in fits:
        row = {"application": f.application, "law": f.law, "status": f.status, "reason": f.reason}
        row.update(f.params)
        row.update({"mu_mean": f.coulomb.get("mu_mean", np.nan), "mu_min": f.coulomb.get("mu_min", np.nan),
                    "mu_max": f.coulomb.get("mu_max", np.nan),
                    "mu_bias_min": f.mu_band[0], "mu_bias_max": f.mu_band[1],
                    "T_bias_min": f.T_band[0], "T_bias_max": f.T_band[1]})
        for k in ("condition_number", "r2_mu", "r2_T_p", "rmse_sim_mu", "rmse_sim_T", "n_samples", "rate_hz",
                  "n_missing"):
            row[k] = f.diagnostics.get(k, np.nan)
        for k in READER_COLUMNS:
            row[k] = f.diagnostics.get(k)
        rows.append(row)
    return rows
