"""Least-squares strategies on the law's casadi graph: algebraic laws and output error.

* :class:`AlgebraicLeastSquares` — a law without states whose coefficient is an
  expression of parameters and inputs (a Stribeck curve ``mu_k + (mu_s - mu_k)*exp(-v_r/v_s)``):
  nonlinear least squares of the measured coefficient against the expression over the
  application's samples (inputs smoothed quadratically). A bare-parameter coefficient
  without inputs (Coulomb) has the closed form: the mean of the TV-smoothed coefficient.
* :class:`OutputError` — laws with unmeasured states, or any law with states when asked:
  simulate the law along the measured inputs from its initial state and minimise the
  error of every measured output (:mod:`.casadi_law`, RK4 unrolled with ``mapaccum``).
  The data are averaged over each ``oe_step`` so that the comparison grid is coarse but no
  sample is thrown away, the grid split where an input jumps (:mod:`.grid`: no window
  straddles a velocity step); each output is weighted by the inverse of its noise level
  (the RMS of raw minus TV-smoothed signal).

Both solve by bounded Gauss–Newton with exact Jacobians (:mod:`.gauss_newton`) in
transformed parameters: ``p = sign * exp(θ)`` for parameters whose law file declares a sign
(``sign = "positive"`` or ``"negative"``), ``p = θ`` otherwise (a parameter without a declared
sign may change sign, e.g. a rate-and-state ``b`` of a velocity-strengthening surface);
``fixed`` parameters stay at their defaults. The covariance
is the sandwich of :mod:`.covariance` (output error: the meat from the noise of each
output, :func:`.covariance.noise_meat`) mapped to the parameters' units. A parameter in an exactly
degenerate direction of the Jacobian, or with a standard error above ``max_rel_se`` times
its value, is NaN and the application ``non-identifiable`` with the reason.

Where the law's output is not defined at some samples while its states are (``log(v_r)``
in a hold at ``v_r = 0``, where the ageing law heals), both strategies leave those samples
out of the residual (weight 0; output error integrates the states through them) and record
them (:func:`undefined_diagnostics`); a sample whose inputs come within
:data:`NOISE_BAND` noise levels of such a value counts too. A rate that is not defined
there fails the fit, naming it (:func:`_undefined_note`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import bands as _bands
from . import gauss_newton
from . import grid as _grid
from .base import Estimator, downsample

#: an output-error fit whose finest comparison grid does not resolve the fitted law's
#: relaxation (:meth:`OutputError._not_resolved`) is not determined (False: kept as fitted,
#: the behaviour of before, for benchmarks/bench_stiff.py)
FLAG_UNRESOLVED = True
#: at most this many RK4 steps per comparison interval of the finest grid (two samples); a
#: fit whose law relaxes faster than one grid.MAX_STEP_RELAXATIONS per step even so is
#: flagged not resolved (:meth:`OutputError._not_resolved`); 1 turns sub-stepping off (a
#: benchmark's before)
MAX_SUBSTEPS = 16
#: the sub-steps' length in the fitted law's relaxation times (``h·|λ|`` per RK4 step), where
#: the finest grid's interval is longer than grid.MAX_STEP_RELAXATIONS: rate-and-state at
#: D_c 0.05 m, 4 m/s, 100 Hz (h·|λ| = 1.6 at two samples) with COF noise / 1000 and the speed
#: exact, benchmarks/bench_ramps.py seed 5: a 0.6-4.6 % off in four of five applications on one
#: step, 0.04-0.13 % on two or three sub-steps (0.67-0.81 per step), 0.03-0.13 % at 0.25
SUBSTEP_RELAXATIONS = 0.25

#: scales ``g`` of the matched quantity at which the defaults' law is tried as a start
#: (:meth:`_LeastSquares._orbit_start`): half decades over 10^-3..10^3 about the data's scale
ORBIT = tuple(10.0 ** (k / 2.0) for k in range(-6, 7))
#: starts whose costs agree to this relative amount are ties (broken towards g = 1)
ORBIT_TIE = 1e-9

#: node offsets of the output-error window-mean quadrature (:data:`.casadi_law.STENCIL`)
STENCIL = (-2, -1, 0, 1, 2)


def compiled(*args, **kwargs):
    """:func:`modelgen.identify.casadi_law.compiled` (casadi and sympy imported when a law is compiled)."""
    from .casadi_law import compiled as _compiled

    return _compiled(*args, **kwargs)


__all__ = ["AlgebraicLeastSquares", "OutputError", "Transform", "constant_estimate"]


#: a signed parameter whose magnitude a fit stepped below this has gone onto its bound (0): its
#: column dr/dθ = p dr/dp has vanished (exactly, in floating point, far out), the pseudo-inverse
#: drops it alone, and the other parameters' covariance is then the one conditional on p = 0 —
#: measured on Ostermeyer output error (temperature noise 1.5 K) with T0 stepped to exp(-4e5):
#: epsilon 11x its truth at a relative standard error of 0.08 %. The covariance is then
#: computed with that column in the parameter's own units (dr/dp, finite), so the coupling
#: enters the others' standard errors (there: 3.7 %, still no cover for a boundary solution),
#: and every parameter of the fit is reported as not determined, with the reason.
STEPPED_OUT = 1e-100


class Transform:
    """Free parameters <-> θ: logarithms for parameters with a declared sign, else the value."""

    def __init__(self, law, names, start: dict):
        self.names = tuple(names)
        self.index = [law.params.index(n) for n in self.names]
        self.base = np.array([law.defaults.get(p, 0.0) for p in law.params], dtype=np.float64)
        #: the data's scale of each free parameter (:mod:`.data_scale`; 1 where not mapped):
        #: θ is ``log(|p| / scale)`` or ``p / scale``, the same numbers in any units of the data
        scales = getattr(law, "scales", {}) or {}
        self.scale = np.array([float(scales.get(n, 1.0)) for n in self.names], dtype=np.float64)
        signs, lo, hi = [], [], []
        declared = getattr(law, "signs", {}) or {}
        for n, k in zip(self.names, self.scale):
            b = law.bounds.get(n)
            sign = float(declared.get(n, 0))
            signs.append(sign)
            if b is None:
                lo.append(-np.inf)
                hi.append(np.inf)
            elif sign:
                ends = sorted(np.log(np.abs(b) / k) if k != 1.0 else np.log(np.abs(b)))
                lo.append(ends[0])
                hi.append(ends[1])
            else:
                lo.append(b[0] / k)
                hi.append(b[1] / k)
        self.signs = np.array(signs)
        self.lower, self.upper = np.array(lo), np.array(hi)
        # the bounds in value space: exp(log(bound)) can miss a bound by a rounding step
        ends = [sorted(law.bounds[n]) if law.bounds.get(n) is not None else (-np.inf, np.inf) for n in self.names]
        self.value_lower = np.array([e[0] for e in ends], dtype=np.float64)
        self.value_upper = np.array([e[1] for e in ends], dtype=np.float64)
        #: columns whose Jacobian is taken in the parameter's own units (dp, not dθ): the
        #: covariance of a fit that stepped a signed parameter onto its bound (:data:`STEPPED_OUT`)
        self.linear = np.zeros(len(self.names), dtype=bool)

    def to_theta(self, values: dict) -> np.ndarray:
        out = []
        for n, sign in zip(self.names, self.signs):
            v = float(values[n])
            k = self.scale[self.names.index(n)]
            if sign:
                fallback = self.base[self.index[self.names.index(n)]]
                v = v if np.isfinite(v) and v * sign > 0 else fallback
                v = np.log(abs(v) / k) if k != 1.0 else np.log(abs(v))
            elif k != 1.0:
                v = v / k
            out.append(v)
        return np.clip(np.array(out, dtype=np.float64), self.lower, self.upper)

    def full(self, theta: np.ndarray, base=None) -> np.ndarray:
        """All law parameters (n_p,) from θ (k,): the free ones from θ, the rest from ``base``."""
        p = (self.base if base is None else base).copy()
        with np.errstate(over="ignore"):
            signed = self.signs != 0            # exp of a signed parameter's log only: 0 * exp(large) is NaN
            p[self.index] = np.where(signed, self.signs * np.exp(np.where(signed, theta, 0.0)), theta) * self.scale
        p[self.index] = np.clip(p[self.index], self.value_lower, self.value_upper)
        return p

    def jacobian_factor(self, theta: np.ndarray) -> np.ndarray:
        """dp/dθ (k,) for the free parameters (1 for the :attr:`linear` columns)."""
        logged = (self.signs != 0) & ~self.linear     # exp of those only: 0 * exp(large) is NaN (and warns)
        with np.errstate(over="ignore"):
            return np.where(logged, self.signs * np.exp(np.where(logged, theta, 0.0)), 1.0) * self.scale

    def stepped_out(self, theta: np.ndarray) -> np.ndarray:
        """(k,) bool: signed parameters whose |p| = exp(θ) is below :data:`STEPPED_OUT`."""
        with np.errstate(over="ignore"):
            return (self.signs != 0) & (np.exp(np.minimum(theta, 0.0)) < STEPPED_OUT)


#: a fit is at the edge of the evaluable region (:meth:`_LeastSquares._at_edge`) when its
#: undamped Gauss–Newton step is longer than this many standard errors of a parameter and
#: the residual is not finite at one of the fractions EDGE_PROBES of that step
EDGE_STEP_SE = 1.0
EDGE_PROBES = (1.0, 0.5, 0.25, 0.125, 0.0625)


class _LeastSquares(Estimator):
    """Shared machinery: transform, solve, covariance, identifiability, status."""

    def _free(self) -> tuple[str, ...]:
        return tuple(p for p in self.law.params if p not in self.law.fixed)

    def _to_data(self, signals) -> None:
        """The law mapped to this application's data scale (:func:`.data_scale.to_data`):
        its defaults as the start, its ``[fit] bounds`` and the solver's coordinates."""
        from .data_scale import to_data

        self.law = to_data(self.law, signals)
        if self.law.data_scale is not None:
            self.diagnostics_["data_scale"] = self.law.data_scale

    def _residual(self, theta: np.ndarray, shift=None):  # pragma: no cover - interface
        raise NotImplementedError

    def _solve(self, start: dict):
        """Gauss–Newton from ``start`` (name -> value); sets params_, covariance_, status_."""
        law, opts = self.law, self.options
        free = self._free()
        self.transform_ = Transform(law, free, start)
        solution = self._descend(self._orbit_starts(start, free), free)
        self.solution_ = solution
        self.diagnostics_.update({"gauss_newton_iterations": solution.iterations, "cost": solution.cost,
                                  "converged": solution.converged})
        if not np.isfinite(solution.cost):
            self.status_, self.reason_ = "failed", f"least squares: {solution.message}" + _undefined_note(
                law, self.signals_)
            return False
        k = len(free)
        J = self._covariance_jacobian(solution)
        cov_theta, condition, degenerate = gauss_newton.covariance(
            J, solution.r, opts.rcond, time_index=self._time_index(solution.r),
            noise=self._noise_layout(solution.r))
        cov_theta = cov_theta[:k, :k]
        self.cov_theta_ = cov_theta
        degenerate = {i for i in degenerate if i < k}
        p = self.transform_.full(solution.theta[:k])
        factor = self.transform_.jacobian_factor(solution.theta[:k])
        self.transform_.linear[:] = False
        with np.errstate(over="ignore", invalid="ignore"):   # a parameter stepped far out: its error is inf
            cov = cov_theta * factor[:, None] * factor[None, :]
            errors = np.sqrt(np.abs(np.diag(cov)))
        self.diagnostics_["condition_number"] = condition
        values = dict(zip(law.params, p.tolist()))
        # a positive parameter stepped onto its bound 0 (exp of a large negative theta: 1e-300 and
        # below) has an error that overflows against it: rel inf, flagged below with the reason
        # ("ran onto the bound"), not numpy's overflow warning on stderr
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            rel = errors / np.abs([values[n] for n in free])
        for n, e in zip(free, rel):
            self.diagnostics_[f"rel_se_{n}"] = float(e)
        blocked, parts = self._unidentified(free, degenerate, rel, condition)
        for i in blocked:
            values[free[i]] = float("nan")
        self.params_ = values
        self.covariance_ = _embed(cov, [law.params.index(n) for n in free], len(law.params),
                                  [law.params.index(free[i]) for i in blocked])
        self.status_ = "non-identifiable" if blocked else "ok"
        self.reason_ = "; ".join(parts)
        self._at_edge(solution, cov_theta)
        return True

    def _descend(self, starts: list, free: tuple):
        """Gauss–Newton from each start (name -> value) in turn; the solution of least cost
        (the first of those within :data:`ORBIT_TIE` of it). Sets ``lower_``, ``upper_`` and,
        where the fit has them, ``start_params_`` to the start of that solution."""
        law = self.law
        best = None
        for start in starts:
            if len(starts) > 1 and hasattr(self, "start_params_"):
                self.start_params_ = start
            extra = self._extra0()
            theta0 = np.concatenate([self.transform_.to_theta({n: start.get(n, law.defaults.get(n, 0.0))
                                                               for n in free}), extra])
            self.lower_ = np.concatenate([self.transform_.lower, np.full(extra.size, -np.inf)])
            self.upper_ = np.concatenate([self.transform_.upper, np.full(extra.size, np.inf)])
            solution = gauss_newton.solve(lambda t: self._residual(t), theta0, self.lower_, self.upper_,
                                          max_iter=self.options.max_iter)
            if best is None or solution.cost < best[0].cost * (1.0 - ORBIT_TIE) or not np.isfinite(best[0].cost):
                best = (solution, start)
        if len(starts) > 1 and hasattr(self, "start_params_"):
            self.start_params_ = best[1]
        if best[1] is not starts[0]:
            self.diagnostics_["orbit_start"] = ", ".join(f"{n}={best[1][n]:.6g}" for n in free
                                                         if best[1][n] != starts[0][n])
        return best[0]

    def _orbit_starts(self, start: dict, free: tuple) -> list:
        """``start``, and the start on the law's similarity orbit that fits the application
        best where that is another: the parameters started at their (mapped) defaults and
        carrying a quantity exponent ``e`` scaled together by ``g ** e`` for each ``g`` of
        :data:`ORBIT` (the defaults' law read at another scale of the quantity), the one of
        least cost at the start (within :data:`ORBIT_TIE` of it, the one nearest ``g = 1``).
        Neither is always the better: on Stribeck fits the least-cost start can lie where the
        characteristic is flat (``v_s`` far below the speeds) and lead onto that plateau, the
        defaults into another minimum; both are descended (:meth:`_descend`). A start stated by
        the user, handed over by another fit, or of a law not mapped to the data
        (:mod:`.data_scale`) is the only one."""
        from .data_scale import quantity_exponents

        law = self.law
        exps = quantity_exponents(law) if law.scales else None
        explicit = {k for k, v in (getattr(self, "start", None) or {}).items() if np.isfinite(v)}
        moved = [n for n in free if exps and exps.get(n) and n not in law.stated and n not in explicit]
        if not moved:
            return [start]
        found = []
        for g in ORBIT:
            candidate = {**start, **{n: start[n] * g ** exps[n] for n in moved}}
            found.append((self._start_cost(candidate), abs(np.log(g)), candidate))
        finite = [f for f in found if np.isfinite(f[0])]
        if not finite:
            return [start]
        least = min(f[0] for f in finite)
        chosen = min((f for f in finite if f[0] <= least * (1.0 + ORBIT_TIE)), key=lambda f: f[1])
        return [start] if chosen[1] == 0.0 else [start, chosen[2]]

    def _start_cost(self, params: dict) -> float:
        """½‖r‖² at a candidate start (its free initial states at their start for it)."""
        held = getattr(self, "start_params_", None)
        if held is not None:
            self.start_params_ = params
        try:
            theta = np.concatenate([self.transform_.to_theta({n: params[n] for n in self.transform_.names}),
                                    self._extra0()])
            with np.errstate(all="ignore"):
                r, _ = self._residual(theta)
        finally:
            if held is not None:
                self.start_params_ = held
        r = np.asarray(r, dtype=np.float64)
        if not (r.size and np.all(np.isfinite(r))):
            return float("inf")
        with np.errstate(over="ignore"):     # a candidate far out: an infinite cost, silently
            return 0.5 * float(r @ r)

    def _at_edge(self, solution, cov_theta: np.ndarray) -> None:
        """A fit stopped where the objective cannot be evaluated just beyond it is not an
        optimum: the undamped Gauss–Newton step from the solution moves a parameter by more
        than :data:`EDGE_STEP_SE` of its standard errors and the residual is not finite at
        some point of that step (:data:`EDGE_PROBES`). The solver stopped because its trials
        failed, not because the gradient vanished (an unmeasured state's steady start that
        does not exist beyond the point: the fitted values sat at that edge, many standard
        errors from the truth). Every fitted parameter NaN, the fit ``non-identifiable``
        with the reason, as :meth:`OutputError._not_resolved`; diagnostic ``edge_step_se``.
        A fit with a parameter on its ``[fit]`` bound is left to :func:`.base.flag_bounds`: its
        step points beyond the bound by construction, and the boundary solution is the reason."""
        k = len(self.transform_.names)
        if self.status_ != "ok" or not k or _on_a_bound(solution.theta[:k], self.lower_[:k], self.upper_[:k]):
            return
        with np.errstate(all="ignore"):
            delta = np.linalg.lstsq(solution.J, -solution.r, rcond=None)[0]
            se = np.sqrt(np.abs(np.diag(cov_theta)))
            size = float(np.max(np.abs(delta[:k]) / se)) if np.all(se > 0) else float("inf")
        self.diagnostics_["edge_step_se"] = size
        if not size > EDGE_STEP_SE:
            return
        theta = solution.theta
        lo, hi = self.lower_, self.upper_
        failed = [t for t in EDGE_PROBES
                  if not np.all(np.isfinite(self._residual(np.clip(theta + t * delta, lo, hi))[0]))]
        if not failed:
            return
        law = self.law
        fitted = [n for n in law.params if n not in law.fixed]
        self.params_ = {**self.params_, **{n: float("nan") for n in fitted}}
        index = [law.params.index(n) for n in fitted]
        self.covariance_ = self.covariance_.copy()
        self.covariance_[index, :] = np.nan
        self.covariance_[:, index] = np.nan
        self.status_ = "non-identifiable"
        self.reason_ = (f"at the edge of where the law can be evaluated: the fit stopped where a step of "
                        f"{size:.3g} standard errors towards the optimum makes the residual not finite "
                        f"(at {min(failed):g} of it), so its values are not an optimum and their standard "
                        "errors do not hold; look at the law's steady start or its domain")

    def _unidentified(self, free, degenerate, rel, condition) -> tuple[list, list]:
        """The free parameters' indices the fit does not determine, and one sentence per kind:
        not separable (degenerate), not determined (relative standard error above
        ``max_rel_se``), every one at a boundary solution (a parameter stepped onto its bound:
        the others are conditional on it and their linearised standard errors do not hold;
        Ostermeyer, temperature noise 1.5 K: beta to 0, gamma 39 standard errors off)."""
        max_rel_se = self.options.max_rel_se
        blocked = sorted(set(degenerate) | {i for i, e in enumerate(rel) if not e <= max_rel_se})
        parts = []
        if degenerate:
            parts.append(f"{', '.join(free[i] for i in sorted(degenerate))} not separable: the outputs do not "
                         f"change independently with them (rank-deficient Jacobian, condition {condition:.3g})")
        vague = [i for i in blocked if i not in degenerate]
        if vague:
            parts.append(f"{', '.join(free[i] for i in vague)} not determined by the data (standard error > "
                         f"{max_rel_se:g} x value)")
        if parts:
            parts[-1] += "; the inputs or states do not vary enough within the application"
        stepped = self.diagnostics_.get("stepped_out")
        if stepped:
            blocked = list(range(len(free)))
            parts.append(f"the fit ran onto the bound of {stepped} (stepped to 0): a boundary solution, the "
                         "other parameters conditional on it and their standard errors not valid")
        return blocked, parts

    def _covariance_jacobian(self, solution) -> np.ndarray:
        """The Jacobian the covariance is computed from: the solver's (dr/dθ), except for
        parameters stepped onto their bound (:meth:`Transform.stepped_out`), whose columns are
        re-evaluated in their own units (``transform_.linear`` stays set for the mapping of
        the covariance to the parameters; the caller resets it)."""
        k = len(self.transform_.names)
        stepped = self.transform_.stepped_out(solution.theta[:k])
        if not stepped.any():
            return solution.J
        self.transform_.linear[:] = stepped
        _, J = self._residual(solution.theta)
        self.diagnostics_["stepped_out"] = ", ".join(n for n, s in zip(self.transform_.names, stepped) if s)
        return np.asarray(J, dtype=np.float64)

    def _time_index(self, r):
        """The sample of each residual row (None: one row per sample)."""
        return None

    def _noise_layout(self, r):
        """The residual rows' layout for the noise meat (None: Newey–West of the scores)."""
        return None

    def _extra0(self) -> np.ndarray:
        """Start of unknowns beyond the parameters (free initial states)."""
        return np.zeros(0)

    def refit(self, shifts) -> np.ndarray:
        """Refits to data shifted by constants on the band outputs: Gauss–Newton from the fit."""
        shifts = np.atleast_2d(np.asarray(shifts, dtype=np.float64))
        out = np.full((shifts.shape[0], len(self.law.params)), np.nan)
        if self._refitter is not None:
            return self._refitter(shifts)
        if self.status_ != "ok":
            return out
        theta = self.solution_.theta
        for k, d in enumerate(shifts):
            sol = gauss_newton.solve(lambda t, d=d: self._residual(t, d), theta, self.lower_, self.upper_,
                                     max_iter=max(5, self.options.max_iter // 4))
            if np.isfinite(sol.cost):
                out[k] = self.transform_.full(sol.theta[:len(self.transform_.names)])
        return out


def _embed(cov: np.ndarray, index: list, n: int, blocked: list) -> np.ndarray:
    """(n, n) covariance in the law's parameter order from the free parameters' (k, k):
    zeros for parameters not fitted (fixed), NaN rows and columns for blocked ones."""
    full = np.zeros((n, n))
    full[np.ix_(index, index)] = cov
    full[blocked, :] = np.nan
    full[:, blocked] = np.nan
    return full


class ConstantRefit:
    """Refit of a bare-parameter coefficient to shifted data: ``mean + d`` (picklable),
    clipped into the ``[fit] bounds`` (``lower``, ``upper``); a ``fixed`` coefficient
    stays at ``mean`` (its default) whatever the shift.

    The band's ends are the measured extremes themselves (``min``, ``max``), not
    ``mean + (extreme - mean)``, which can differ in the last bit.
    """

    def __init__(self, index: int, n_params: int, mean: float, lo: float, hi: float, band: tuple,
                 lower: float = -np.inf, upper: float = np.inf, fixed: bool = False):
        self.index, self.n_params = index, n_params
        self.mean, self.lo, self.hi, self.band = mean, lo, hi, band
        self.lower, self.upper, self.fixed = lower, upper, fixed

    def __call__(self, shifts: np.ndarray) -> np.ndarray:
        out = np.full((shifts.shape[0], self.n_params), np.nan)
        d = shifts[:, 0]
        if getattr(self, "fixed", False):
            out[:, self.index] = self.mean
            return out
        value = self.mean + d
        value = np.where(d == self.band[0], self.lo, np.where(d == self.band[1], self.hi, value))
        out[:, self.index] = np.clip(value, getattr(self, "lower", -np.inf), getattr(self, "upper", np.inf))
        return out


def constant_estimate(law, mean: float) -> float:
    """A bare-parameter coefficient's estimate from the mean of the measured coefficient:
    its default when ``[fit] fixed``, else the mean clipped into its ``[fit] bounds``."""
    name = law.coefficient
    if name in law.fixed:
        return float(law.defaults[name])
    lo, hi = law.bounds.get(name, (-np.inf, np.inf))
    return float(np.clip(mean, lo, hi))


class AlgebraicLeastSquares(_LeastSquares):
    """Nonlinear least squares of the coefficient against ``coefficient(params, inputs)``."""

    strategy = "algebraic"

    def fit(self, application, signals=None) -> AlgebraicLeastSquares:
        signals = self._start(application, signals)
        if signals is None:
            return self
        law, opts = self.law, self.options
        mu_s, _ = self._coefficient_statistics(signals)
        output = law.bands[0] if law.bands else next(iter(law.outputs))
        if law.coefficient in law.params and not law.inputs:
            return self._constant(mu_s, output, signals)
        self._to_data(signals)
        law = self.law
        self.u_ = np.array([signals.quadratic(law.column(n), opts.tau_inputs) for n in law.inputs])
        y = signals.raw(self.coefficient_column())
        self.observed_ = self.observed(signals)
        if not np.all(np.isfinite(self.u_)):
            self.reason_ = "non-finite samples"
            return self
        self.diagnostics_["n_missing"] = int(signals.n - np.count_nonzero(self.observed_))
        self.casadi_ = compiled(law.law)
        if not self._mask_undefined(signals):
            return self
        self.y_ = np.where(self.observed_, y, 0.0)
        seen = self.observed_
        noise = float(np.sqrt(np.mean((y[seen] - mu_s[seen]) ** 2)))
        self.w_ = 1.0 / max(noise, 1e-12 * max(np.abs(y[seen]).max(), 1.0))
        self.W_ = (self.w_ * seen)[None, :]
        self._function = self.casadi_.residual_function(self.u_.shape[1])
        if not self._solve(dict(law.defaults)):
            return self
        fitted = self._curve(self.transform_.full(self.solution_.theta))
        fitted = np.where(np.isfinite(fitted), fitted, np.nan)     # where the law is not defined (masked)
        self.fitted_ = fitted
        seen = self.observed_
        resid = self.y_[seen] - fitted[seen]
        ss = float(np.sum((self.y_[seen] - self.y_[seen].mean()) ** 2))
        self.diagnostics_["r2_mu"] = float(1.0 - resid @ resid / ss) if ss > 0 else float("nan")
        if self.status_ == "ok":
            self._band(mu_s, fitted, output, signals)
        return self

    def _constant(self, mu_s, output, signals):
        """Closed form for a bare-parameter coefficient: the mean of the smoothed coefficient,
        or its default when fixed, clipped into its bounds (:func:`constant_estimate`)."""
        law = self.law
        stats = self.coefficient_stats_
        name = law.coefficient
        fixed = name in law.fixed
        unclipped = stats["mu_mean"]
        value = constant_estimate(law, unclipped)
        self.params_ = {p: (value if p == name else law.defaults.get(p, float("nan"))) for p in law.params}
        self.status_, self.reason_ = "ok", ""
        band = (stats["mu_min"] - value, stats["mu_max"] - value)
        self.bands_ = {output: band}
        idx = downsample(signals.n, self.options.trace_points) if self.options.trace_points else None
        if idx is not None:
            self.trace_ = {"time": signals.time[idx], "measured": {output: mu_s[idx]},
                           "simulated": {output: np.full(idx.size, value)}}
        lower, upper = law.bounds.get(name, (-np.inf, np.inf))
        if fixed:
            self._refitter = ConstantRefit(law.params.index(name), len(law.params), value, value, value, band,
                                           fixed=True)
        elif value != unclipped:   # on a bound: refits are the shifted means, clipped
            self._refitter = ConstantRefit(law.params.index(name), len(law.params), unclipped, np.nan, np.nan,
                                           (np.nan, np.nan), lower, upper)
        else:
            self._refitter = ConstantRefit(law.params.index(name), len(law.params), value, stats["mu_min"],
                                           stats["mu_max"], band, lower, upper)
        return self

    def _curve(self, p: np.ndarray, u=None) -> np.ndarray:
        u = self.u_ if u is None else u
        with np.errstate(all="ignore"):
            _, H = self.casadi_.simulate_function(u.shape[1])(p, [], [], u, 0.0)
        return np.asarray(H, dtype=np.float64)[0]

    def _mask_undefined(self, signals) -> bool:
        """Leave out the samples where the coefficient is not finite at the law's defaults, at the
        smoothed inputs the fit uses or at the measured ones (``log(v_r)`` in a hold): not
        ``observed_``, recorded (:func:`undefined_diagnostics`). False (failed, with the
        reason) when fewer than :data:`MIN_DEFINED` samples remain."""
        law = self.law
        p = np.array([law.defaults.get(k, np.nan) for k in law.params], dtype=np.float64)
        raw = _raw_inputs(signals, law, self.u_)
        bad = ~np.isfinite(self._curve(p)) | _not_defined(lambda u: self._curve(p, u), raw,
                                                          input_noise_band(raw, self.u_))[0]
        if not bad.any():
            return True
        left = undefined_diagnostics(self.diagnostics_, law, signals, bad, raw, self.observed_)
        self.observed_ = self.observed_ & ~bad
        if left < MIN_DEFINED:
            self.reason_ = f"only {left} samples where the law is defined (need >= {MIN_DEFINED})" + _undefined_note(
                law, signals)
            return False
        return True

    def _residual(self, theta, shift=None):
        p = self.transform_.full(theta)
        target = self.y_ if shift is None else self.y_ + shift[0]
        r, J = self._function(p, [], [], self.u_, target[None, :], self.W_, 0.0)
        r = np.asarray(r, dtype=np.float64).ravel()
        with np.errstate(invalid="ignore", over="ignore"):   # a step far out: a rejected step, silently
            J = np.asarray(J, dtype=np.float64)[:, self.transform_.index] * self.transform_.jacobian_factor(theta)
        return r, J

    def _band(self, mu_s, fitted, output, signals):
        seen = getattr(self, "observed_", np.ones(mu_s.size, dtype=bool))
        self.bands_ = {output: _bands.bias_band(mu_s[seen], fitted[seen])}
        self.diagnostics_[f"rmse_sim_{output}"] = float(np.sqrt(np.mean((mu_s[seen] - fitted[seen]) ** 2)))
        idx = downsample(signals.n, self.options.trace_points) if self.options.trace_points else None
        if idx is not None:
            self.trace_ = {"time": signals.time[idx], "measured": {output: mu_s[idx]},
                           "simulated": {output: fitted[idx]}}


#: the fewest samples, and comparison windows, at which the law must be defined for a fit
MIN_DEFINED, MIN_DEFINED_NODES = 20, 5
#: an input sample within this many robust noise levels of an input value where the law's
#: output is not defined does not measure the law: a hold whose speed sensor reads noise
#: about 0 (the reader takes its magnitude) is a hold. Without it, slide-hold-slide records
#: with 0.5 mm/s of speed noise in the holds gave every application ``ok`` with a 63 % and
#: b 60 % off (z -36 and -14; benchmarks/bench_slide_hold_slide.py --hold-noise 0.0005)
NOISE_BAND = 3.0


def input_noise_band(raw: np.ndarray, smoothed: np.ndarray) -> np.ndarray:
    """(n_u, 1): :data:`NOISE_BAND` robust noise levels of each input, 1.4826 MAD of the raw
    input about its quadratic smoothing (0 for a noise-free input)."""
    if not raw.size:
        return np.zeros((raw.shape[0], 1))
    d = raw - smoothed
    level = [1.4826 * float(np.median(np.abs(x[np.isfinite(x)] - np.median(x[np.isfinite(x)]))))
             if np.isfinite(x).any() else 0.0 for x in d]
    return NOISE_BAND * np.array(level)[:, None]


_NUMPY_OUTPUTS: dict = {}


def _numpy_outputs(fl):
    """The law's outputs as one numpy function of (states..., inputs..., parameters...) in
    the law's orders (sympy ``lambdify``, built once per law and process): evaluated at every
    sample many times over by :func:`_to_edge`, where a casadi call cost 4-9 ms a time."""
    key = (fl.name, str(fl.coefficient), tuple(fl.outputs), str(fl.rates))
    if key not in _NUMPY_OUTPUTS:
        import sympy as sp

        exprs = [sp.sympify(fl.outputs[name][1]) for name in fl.outputs]
        _NUMPY_OUTPUTS[key] = sp.lambdify([*fl.states, *fl.inputs, *fl.params], exprs, modules="numpy")
    return _NUMPY_OUTPUTS[key]


def _to_edge(evaluate, raw: np.ndarray, band: np.ndarray, bad: np.ndarray, steps: int = 30) -> np.ndarray:
    """``raw`` (n_u, n) with each ``bad`` sample at which ``evaluate`` is finite at the measured
    inputs moved along its noise ``band`` towards where it is not, to the last point before
    it stops being finite (bisection in ``steps`` halvings): the input of a reading within
    noise of a value where the law is not defined, at that value. ``raw`` itself when none."""
    def undefined(u):
        with np.errstate(all="ignore"):
            return ~np.isfinite(np.atleast_2d(np.asarray(evaluate(u), dtype=np.float64))).all(axis=0)

    todo = bad & ~undefined(raw)
    if not todo.any():
        return raw
    out = raw.copy()
    for direction in (-1.0, 1.0):
        sel = todo & undefined(raw + direction * band)
        lo, hi = np.zeros(raw.shape[1]), np.ones(raw.shape[1])
        for _ in range(steps):
            mid = 0.5 * (lo + hi)
            gone = undefined(raw + direction * mid * band)
            lo, hi = np.where(gone, lo, mid), np.where(gone, mid, hi)
        out[:, sel] = (raw + direction * lo * band)[:, sel]
        todo &= ~sel
    return out


def _not_defined(evaluate, raw: np.ndarray, band: np.ndarray) -> np.ndarray:
    """(n_out, n) bool: per output the samples at which ``evaluate(inputs)`` (outputs (n_out,
    n)) is not finite at the measured inputs or at either end of their noise ``band`` (n_u,
    1), every input moved together; only samples whose inputs are all finite."""
    bad = False
    for shift in ((0.0, -1.0, 1.0) if np.any(band > 0) else (0.0,)):
        with np.errstate(all="ignore"):
            out = np.atleast_2d(np.asarray(evaluate(raw + shift * band), dtype=np.float64))
        bad = bad | ~np.isfinite(out)
    return bad & np.isfinite(raw).all(axis=0)


def _raw_inputs(signals, law, smoothed: np.ndarray) -> np.ndarray:
    """The law's inputs (n_u, n) as measured, the smoothed value where a sample is missing."""
    if not law.inputs:
        return np.zeros((0, signals.n))
    raw = np.array([signals.raw(law.column(name)) for name in law.inputs])
    return np.where(np.isfinite(raw), raw, smoothed)


def undefined_diagnostics(diagnostics: dict, law, signals, bad: np.ndarray, inputs: np.ndarray,
                          observed: np.ndarray) -> int:
    """Record the samples ``bad`` (n,) at which the law's output is not defined and which the
    fit leaves out: ``n_undefined``, ``undefined_s`` (their duration), ``undefined`` (how many
    spans, the first's time and inputs) into ``diagnostics``; returns the number of samples
    that remain (``observed``, present in the law's columns, and defined)."""
    n_bad = int(np.count_nonzero(bad))
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(np.int8), [0]])))
    starts, ends = edges[::2], edges[1::2]
    k = int(starts[0])
    at = ", ".join(f"{name} = {v[k]:.6g}" for name, v in zip(law.inputs, inputs))
    diagnostics["n_undefined"] = n_bad
    diagnostics["undefined_s"] = float(f"{n_bad * signals.dt:.12g}")
    diagnostics["undefined"] = (f"the law's output is not defined at {n_bad} of {signals.n} samples (at the "
                                f"measured inputs or within {NOISE_BAND:g} noise levels of them) in "
                                f"{starts.size} span(s), the first t = {signals.time[k]:.6g}-"
                                f"{signals.time[ends[0] - 1]:.6g} s ({at}): left out of the residual, the "
                                f"states integrated through")
    return int(np.count_nonzero(observed & ~bad))


def _undefined_note(law, signals) -> str:
    """Why a fit's residual is not finite, where it is the law itself: the samples at which
    its coefficient or a rate is not finite at the measured inputs (parameters at their
    defaults, states at 1), e.g. a rate ``v_r*log(v_r)`` in a hold at ``v_r = 0``, naming
    which expressions; "" if none."""
    fl = law.law
    if fl is None or not law.inputs:
        return ""
    values = [signals.raw(law.column(name)) for name in law.inputs]
    present = np.all([np.isfinite(v) for v in values], axis=0)
    named = [("its coefficient", fl.coefficient),
             *((f"the rate of {s.name}", r) for s, r in zip(fl.states, list(fl.rates)))]
    bad, which = _not_finite(fl, law, values, present, named)
    where = np.flatnonzero(present & bad)
    if not where.size:
        return ""
    k = int(where[0])
    at = ", ".join(f"{name} = {v[k]:.6g}" for name, v in zip(law.inputs, values))
    return (f"; the law is not defined at {where.size} of {present.size} samples, where {' and '.join(which)} "
            f"{'is' if len(which) == 1 else 'are'} not finite (first at t = {signals.time[k]:.6g} s: {at}; a hold "
            "or a reversal of the inputs?)")


def _not_finite(fl, law, values, present, named) -> tuple[np.ndarray, list]:
    """Samples (n,) at which any of the ``named`` (label, sympy expression) is not finite or
    not real, and the labels of those that are somewhere; nothing on an evaluation error."""
    import sympy

    symbols = [*fl.inputs, *fl.params, *fl.states]
    args = [*values, *[law.defaults.get(p.name, 1.0) for p in fl.params], *[1.0] * len(fl.states)]
    bad, which = np.zeros(present.size, dtype=bool), []
    try:
        for label, expr in named:
            with np.errstate(all="ignore"):
                out = np.asarray(sympy.lambdify(symbols, expr, modules="numpy")(*args), dtype=np.complex128)
            here = np.broadcast_to(~np.isfinite(out) | (out.imag != 0), present.shape) & present
            if here.any():
                bad |= here
                which.append(label)
    except Exception:   # noqa: BLE001 - a diagnosis only: no note rather than a second failure
        return np.zeros(present.size, dtype=bool), []
    return bad, which


class OutputError(_LeastSquares):
    """Simulate the law along the measured inputs and fit its measured outputs (casadi).

    ``start``: optional initial parameters (e.g. the equation-error estimate); default the
    law's defaults. ``weights``: optional weights of the outputs (n_out,), 1/noise level,
    instead of those measured from the data (the calibration fits a noise-free twin of an
    application with the weights of the noisy one).
    """

    strategy = "output-error"

    def __init__(self, law, options=None, start: dict | None = None, weights=None):
        super().__init__(law, options)
        self.start = start
        self.weights = None if weights is None else np.asarray(weights, dtype=np.float64)
        #: RK4 steps per comparison interval (:meth:`.casadi_law.CasadiLaw._step`): 1, more
        #: where the finest grid does not resolve the fitted law (:meth:`_not_resolved`)
        self.substeps = 1
        #: whether an ``ok`` fit is checked for inputs the sampling does not resolve
        #: (:meth:`_inputs_not_resolved`; off for the calibration's noise-free twin, whose
        #: standard errors are not the noisy fit's and whose estimate is its target)
        self.check_inputs = True

    def fit(self, application, signals=None) -> OutputError:
        signals = self._start(application, signals)
        if signals is None:
            return self
        opts = self.options
        self._to_data(signals)
        mu_s, _ = self._coefficient_statistics(signals)
        stride = max(1, int(round(opts.oe_step / signals.dt))) if opts.oe_step > 0 else 1
        self.stride_ = stride
        smoothed, raw = self._output_signals(signals, mu_s)
        inputs = np.array([signals.quadratic(self.law.column(n), opts.tau_inputs) for n in self.law.inputs])
        if not np.all(np.isfinite(inputs)):
            self.reason_ = "non-finite samples"
            return self
        self.grid_ = _grid.comparison_grid(_raw_inputs(signals, self.law, inputs), stride, self.substeps > 1)
        self.nodes_ = self.grid_.index
        if not self.grid_.uniform:                   # the grid split at the inputs' jumps
            self.diagnostics_["n_input_jumps"] = self.grid_.n_jumps
        self.smoothed_ = smoothed
        self.u_ = self._grid_inputs(signals, inputs, stride)
        self._set_targets(signals, smoothed, raw, stride)
        self._compile_residual(smoothed)
        self.solution_ = None
        self.start_params_ = self._start_parameters()
        self.undefined_ = None
        if not self._mask_undefined(signals, inputs, stride):
            return self
        self._set_window_means()
        if not self._solve(self.start_params_):
            if self._diverged_at_start():           # the grid does not resolve the law at its start
                self._resolved_refit(application, signals, self._start_relaxations(), stride, True)
            return self
        worst = self._step_relaxations()
        if self._resolved_refit(application, signals, worst, stride, self.status_ in ("ok", "non-identifiable")):
            return self
        self._not_resolved(worst, stride, signals.dt)
        if self._inputs_not_resolved(application, signals, stride):
            return self
        self._finish(signals)
        return self

    def _resolved_refit(self, application, signals, worst: float, stride: int, substep: bool) -> bool:
        """The fit again on a grid that resolves ``worst`` (the longest interval in the law's
        relaxation times): a finer stride, else on the finest grid RK4 sub-steps between its
        nodes (``substep``); False where the grid already does (or can do no better)."""
        finer = _grid.stride_for(worst, stride)
        if finer < stride:                          # the grid is coarse for the law's relaxation
            self.options = dataclasses.replace(self.options, oe_step=finer * signals.dt)
            self.fit(application, signals)
            self.diagnostics_.setdefault("oe_step_law", self.options.oe_step)
            return True
        need = min(int(np.ceil(worst / SUBSTEP_RELAXATIONS)), MAX_SUBSTEPS) if worst > _grid.MAX_STEP_RELAXATIONS else 1
        if self.substeps < need and substep:
            self.substeps = need                    # the finest grid: RK4 sub-steps between its nodes
            self.fit(application, signals)
            self.diagnostics_["oe_substeps"] = self.substeps
            return True
        return False

    def _diverged_at_start(self) -> bool:
        """The least squares failed at its start point (residual or normal equations not finite
        there, before any step)."""
        solution = getattr(self, "solution_", None)
        return solution is not None and solution.iterations == 0 and not np.isfinite(solution.cost)

    def _start_relaxations(self) -> float:
        """:func:`.grid.step_relaxations` at the start parameters along the measured states
        (the simulation from the start can already have overflowed; an unmeasured state where
        its simulation is finite). The explicit RK4 steps diverge where an interval is several
        relaxation times: the Ostermeyer law at a quarter of its gamma on its own 10-s stops
        (``benchmarks/bench_adequacy.py``: 100-300 N at 3-8 m/s, alpha (beta + |F_n v|) up to
        240 1/s) is 11-19 relaxation times per 0.1-s step at the equation-error estimate, and the
        start overflowed (6 of 10 applications failed there, with a start within 10 % of the
        truth) before the grid was ever refined for the law."""
        law = self.law
        p = np.array([self.start_params_.get(k, law.defaults.get(k, np.nan)) for k in law.params], dtype=np.float64)
        with np.errstate(all="ignore"):
            X, _ = self.simulate(p)
        X = np.array(X, dtype=np.float64)
        names = list(law.outputs)
        for i, state in enumerate(law.states):
            if state in names:
                X[i] = self.y_[names.index(state)]
        return _grid.step_relaxations(self.casadi_, p, X, self.u_, self.dt_)

    def _step_relaxations(self) -> float:
        """:func:`.grid.step_relaxations` at the solution (the law's relaxation along the record)."""
        p = self.transform_.full(self.solution_.theta[:len(self.transform_.names)])
        X, _ = self.simulate(p)
        return _grid.step_relaxations(self.casadi_, p, X, self.u_, self.dt_)

    def _not_resolved(self, worst: float, stride: int, dt: float) -> None:
        """The fit on the finest grid it may take (``stride``) whose intervals are still longer
        than :data:`.grid.MAX_STEP_RELAXATIONS` of the fitted law's relaxation time: the RK4
        step between nodes misses the law's transient (rate-and-state at D_c 0.05 m and 4 m/s,
        ``h·|λ|`` = 1.6 at two samples of 100 Hz: a, D_c up to 15 % off at a standard error
        that says 1 %), so its values are not the law's. Every fitted parameter NaN, the fit
        ``non-identifiable`` with the reason (where the study pools, borrowed from the
        population, as any boundary solution: :func:`.base.flag_bounds`); diagnostic
        ``oe_step_relaxations``. Off with :data:`FLAG_UNRESOLVED` (a benchmark's before)."""
        worst = worst / self.substeps               # per RK4 step
        self.diagnostics_["oe_step_relaxations"] = worst
        if not (FLAG_UNRESOLVED and worst > _grid.MAX_STEP_RELAXATIONS and self.status_ in ("ok", "non-identifiable")):
            return
        self._blank_fitted()
        step = stride * dt / self.substeps
        note = (f"not resolved: the law relaxes faster than the sampling (an RK4 step of {step:.3g} s, "
                f"{self.substeps} per comparison step of {stride} sample{'s' if stride > 1 else ''}, is {worst:.2g} "
                f"of the fitted law's relaxation times, > {_grid.MAX_STEP_RELAXATIONS:g}): its transients fall "
                "between the samples and the values are not the law's; sample faster")
        self.reason_ = f"{self.reason_}; {note}" if self.status_ == "non-identifiable" and self.reason_ else note
        self.status_ = "non-identifiable"

    def _blank_fitted(self) -> None:
        """Every fitted parameter NaN, and its rows and columns of the covariance."""
        law = self.law
        fitted = [n for n in law.params if n not in law.fixed]
        self.params_ = {**self.params_, **{n: float("nan") for n in fitted}}
        if self.covariance_ is not None:
            index = [law.params.index(n) for n in fitted]
            self.covariance_ = self.covariance_.copy()
            self.covariance_[index, :] = np.nan
            self.covariance_[:, index] = np.nan

    def _inputs_not_resolved(self, application, signals, stride: int) -> bool:
        """An ``ok`` fit whose estimate depends on how the inputs went between the nodes by
        more than its standard errors (:func:`.input_resolution.input_shift`: the fitted law
        driven by the inputs' monotone cubic between the nodes instead of the line moves a
        parameter by more than :data:`.input_resolution.INPUT_SHIFT_SE` standard errors;
        diagnostic ``input_shift_se``, the largest shift). On a grid coarser than two samples
        the fit is repeated on a finer one (True; the shift falls with the square of the
        interval, diagnostic ``oe_step_inputs``); on the finest it is not ``ok``: every fitted
        parameter NaN, ``non-identifiable`` with the reason (as :meth:`_not_resolved`)."""
        from . import input_resolution

        if self.status_ != "ok" or not FLAG_UNRESOLVED or not self.check_inputs:
            return False
        se = np.sqrt(np.abs(np.diag(self.cov_theta_)))
        shifts = input_resolution.input_shift(self, se)
        if shifts is None:
            return False
        kind, worst, size = input_resolution.largest(shifts)
        self.diagnostics_["input_shift_se"] = size
        if not size > input_resolution.INPUT_SHIFT_SE:
            return False
        if stride > 2 and kind == "cubic":     # a finer grid straightens the line, not a jump
            finer = max(2, min(stride - 1, int(stride * np.sqrt(0.5 * input_resolution.INPUT_SHIFT_SE / size))))
            self.options = dataclasses.replace(self.options, oe_step=finer * signals.dt)
            self.fit(application, signals)
            self.diagnostics_.setdefault("oe_step_inputs", self.options.oe_step)
            return True
        self._blank_fitted()
        self.status_ = "non-identifiable"
        self.reason_ = input_resolution.reason(kind, self.transform_.names[worst], size,
                                               f"standard errors (> {input_resolution.INPUT_SHIFT_SE:g})",
                                               "the values and their standard errors do")

    def _rest_inputs(self, signals, evaluate, raw, band, bad, inputs, stride) -> None:
        """The states' inputs at the samples that are undefined only within their noise band
        (a hold read as noise about 0): moved to the edge of the region where the output is
        not defined (:func:`_to_edge`; the speed to 0, not the folded noise's mean 0.4 mm/s,
        which the ageing law integrated as creep: b 0.4 standard errors high, 80 % coverage),
        and the grid inputs ``u_`` rebuilt from them; ``n_at_rest`` counts them."""
        moved = _to_edge(evaluate, raw, band, bad)
        if moved is raw:
            return
        self.diagnostics_["n_at_rest"] = int(np.count_nonzero((moved != raw).any(axis=0)))
        if stride <= 1:
            self.u_ = np.where(moved != raw, moved, inputs)[:, self.nodes_]
            return
        for i in range(moved.shape[0]):
            self.u_[i] = self.grid_.inputs(moved[i], inputs[i])

    def _mask_undefined(self, signals, inputs: np.ndarray, stride: int) -> bool:
        """Leave out of the residual the comparison windows where an output of the law is not
        defined while its states are: the law simulated at the start parameters along the
        measured inputs, each output evaluated at every sample's inputs (the states of the
        sample's window); a window with a sample where an output is not finite (``log(v_r)``
        in a hold at ``v_r = 0``, where ``theta`` integrates) gets weight 0 for that output and
        counts as not present. The states still integrate through it. Diagnostics
        ``n_undefined`` / ``undefined_s`` (samples and their duration) and ``undefined``
        (where, in words) when there are any. False (the fit failed, with the reason) when
        fewer than :data:`MIN_DEFINED` samples remain; a simulation whose states are not
        finite is left to the solver, whose failure names the rate (:func:`_undefined_note`)."""
        law = self.law
        p = np.array([self.start_params_.get(k, law.defaults.get(k, np.nan)) for k in law.params], dtype=np.float64)
        z = self._extra0()[:self.n_free_states_]
        with np.errstate(all="ignore"):
            X, H = (np.asarray(a, dtype=np.float64) for a in
                    self.casadi_.simulate_function(self.nodes_.size, not self.grid_.uniform, self.substeps)(
                        p, z, self.xm_, self.u_, self.dt_))
        if not np.all(np.isfinite(X)) or not np.all(np.isfinite(p)):
            return True
        raw = _raw_inputs(signals, law, inputs)
        node = self.grid_.of_sample
        output = _numpy_outputs(law.law)
        states = list(X[:, node])

        def evaluate(u):
            return np.array([np.broadcast_to(h, (signals.n,)) for h in output(*states, *u, *p)], dtype=np.float64)

        band = input_noise_band(raw, inputs)
        bad = _not_defined(evaluate, raw, band)
        if not bad.any() and np.all(np.isfinite(H)):
            return True
        self._rest_inputs(signals, evaluate, raw, band, bad.any(axis=0), inputs, stride)
        nodes_bad = np.array([self.grid_.means(np.where(b, 1.0, 0.0))[0] > 0 for b in bad]) | ~np.isfinite(H)
        self.W_ = self.W_ * ~nodes_bad
        self.present_ = self.present_ & ~nodes_bad.any(axis=0)
        self.undefined_ = nodes_bad
        left = undefined_diagnostics(self.diagnostics_, law, signals, bad.any(axis=0), raw, self.observed(signals))
        if left < MIN_DEFINED or np.count_nonzero(self.present_) < MIN_DEFINED_NODES:
            self.status_ = "failed"
            self.reason_ = (f"only {left} samples where the law is defined (need >= {MIN_DEFINED})"
                            + _undefined_note(law, signals))
            return False
        return True

    def _output_signals(self, signals, mu_s: np.ndarray) -> tuple[dict, dict]:
        """Per output: its smoothed signal (the coefficient's own smoothing ``mu_s``, TVR for
        the others) and its raw samples -> (smoothed, raw)."""
        opts = self.options
        smoothed, raw = {}, {}
        coefficient_column = self.coefficient_column()
        for name, column in self.law.outputs.items():
            alpha = opts.alpha_mu if column == coefficient_column else opts.alpha_T
            smoothed[name] = mu_s if column == coefficient_column else signals.tvr(column, alpha, opts.tvr_tol)[0]
            raw[name] = signals.raw(column)
        return smoothed, raw

    def _set_targets(self, signals, smoothed: dict, raw: dict, stride: int) -> None:
        """The fitted targets on the comparison grid: window means of the raw outputs
        (``y_``), which windows have a sample (``present_``), the outputs' weights (``w_``:
        1/noise level of raw against smoothed, or the given ``weights``), the residual
        weights ``W_`` and the grid step ``dt_``."""
        law = self.law
        means = [self.grid_.means(raw[name]) for name in law.outputs]
        self.y_ = np.array([m for m, _ in means])
        present = np.array([c > 0 for _, c in means])
        self.present_ = np.all(present, axis=0)
        self.diagnostics_["n_missing"] = int(signals.n - np.count_nonzero(self.observed(signals)))
        noise = np.array([np.sqrt(np.nanmean((raw[k] - smoothed[k]) ** 2)) for k in law.outputs])
        self.w_ = 1.0 / np.maximum(noise, 1e-12 * np.maximum(np.abs(self.y_).max(axis=1), 1.0))
        if self.weights is not None:
            self.w_ = self.weights.copy()
        self.W_ = self.w_[:, None] * present * self.grid_.weights[None, :]
        self.dt_ = self.grid_.steps(signals.dt)

    def _compile_residual(self, smoothed: dict) -> None:
        """The casadi simulation of the law with its measured states started at their first
        smoothed value and the others free (all free with ``oe_initial == "free"``), and its
        residual function on the comparison grid."""
        law = self.law
        free_states = tuple(s for s in law.states
                            if s not in law.outputs and law.initial_state.get(s, "free") == "free")
        measured_states = law.measured_states
        if self.options.oe_initial == "free":
            free_states, measured_states = free_states + measured_states, ()
        self.casadi_ = compiled(law.law, measured_states, free_states)
        self.xm_ = np.array([smoothed[s][self.nodes_[0]] for s in self.casadi_.measured_states])
        self.means_ = _grid.WINDOW_MEANS and not self.grid_.uniform and self.nodes_.size > 2
        self._function = self.casadi_.residual_function(self.nodes_.size, not self.grid_.uniform, self.means_,
                                                        self.substeps)
        self.G_ = ()
        self.n_free_states_ = len(self.casadi_.free_states)

    def _set_window_means(self) -> None:
        """The quadrature weights ``G_`` of the simulated outputs' window means
        (:func:`.grid.window_weights`) over the nodes whose outputs are defined."""
        if not self.means_:
            return
        undefined = getattr(self, "undefined_", None)
        usable = self.grid_.hi > self.grid_.lo
        if undefined is not None:
            usable = usable & ~undefined.any(axis=0)
        from .casadi_law import stencil_matrix

        self.G_ = stencil_matrix(_grid.window_weights(self.grid_, usable, STENCIL), usable)

    def _start_parameters(self) -> dict:
        """The law's defaults, overridden by the finite values of ``start``."""
        start = dict(self.law.defaults)
        start.update({k: v for k, v in (self.start or {}).items() if np.isfinite(v)})
        return start

    def _grid_inputs(self, signals, inputs: np.ndarray, stride: int) -> np.ndarray:
        """The inputs on the comparison grid (n_u, n_nodes): with ``stride`` > 1 the means of
        the *raw* input over the same windows as the outputs' means (:meth:`.grid.Grid.inputs`;
        the quadratic smoothing where a window has no sample; no window straddles a jump of
        an input, :mod:`.grid`), else the smoothed input.

        Both choices matter for the estimate, not only for its standard error: the smoothed
        input blurs a velocity step over ``tau_inputs`` and the law's simulated transient
        then misses the measured one, and a point sample of the input beside a window mean of
        the output misses the curvature inside the window. Either misfit is the same in every
        repetition of the measurement, so no noise-based standard error covers it, yet it
        moves the parameters (velocity steps of rate-and-state friction: a, b off by about
        one standard error). The window mean of the raw input carries its sensor noise
        reduced by the window, which is small against the output's."""
        if not inputs.size:
            return np.zeros((0, self.nodes_.size))
        if stride <= 1:
            return inputs[:, self.nodes_]
        return np.array([self.grid_.inputs(signals.raw(self.law.column(name)), inputs[i])
                         for i, name in enumerate(self.law.inputs)])

    def _extra0(self) -> np.ndarray:
        """Free initial states start at the first averaged value of the output of the same
        name; an unmeasured one at its steady state for the first input at the start
        parameters (else at 1)."""
        names = list(self.law.outputs)
        first = {s: (self.y_[names.index(s), 0] if self.present_[0] else self.smoothed_[s][0]) for s in names}
        out = np.array([first.get(s, 1.0) for s in self.casadi_.free_states])
        hidden = [i for i, s in enumerate(self.casadi_.free_states) if s not in first]
        if hidden:
            outputs = tuple(s for s in self.casadi_.free_states if s in first)
            steady = compiled(self.law.law, self.casadi_.measured_states, outputs)
            p = np.array([self.start_params_.get(k, self.law.defaults.get(k, np.nan)) for k in self.law.params])
            try:
                x0 = steady.initial_state(p, [first[s] for s in outputs], self.xm_,
                                          self.u_[:, 0] if self.u_.size else [])
            except RuntimeError:
                x0 = np.full(len(self.law.states), np.nan)
            for i in hidden:
                value = x0[list(self.law.states).index(self.casadi_.free_states[i])]
                if np.isfinite(value):
                    out[i] = value
        return out

    def _residual(self, theta, shift=None):
        k = len(self.transform_.names)
        p = self.transform_.full(theta[:k])
        z = theta[k:]
        target = self.y_
        if shift is not None:
            target = target.copy()
            for b, name in enumerate(self.law.bands[:len(shift)]):
                target[list(self.law.outputs).index(name)] += shift[b]
        r, J = self._function(p, z, self.xm_, self.u_, target, self.W_, self.dt_, *self.G_)
        r = np.asarray(r, dtype=np.float64).ravel()
        J = np.asarray(J, dtype=np.float64)
        with np.errstate(invalid="ignore", over="ignore"):
            Jp = J[:, self.transform_.index] * self.transform_.jacobian_factor(theta[:k])
        return r, np.hstack([Jp, J[:, self.casadi_.n_p:]])

    def _z0(self):
        if not self.n_free_states_:
            return np.zeros(0)
        return self.solution_.theta[len(self.transform_.names):]

    def _time_index(self, r):
        return np.arange(r.size) // len(self.law.outputs)

    def _noise_layout(self, r):
        """Outputs per sample and the samples where every output is present: the meat of the
        covariance is the noise's autocovariance per output (:func:`.covariance.noise_meat`)."""
        return {"outputs": len(self.law.outputs), "valid": self.present_}

    def simulate(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States (n_x, n_nodes) and outputs (n_out, n_nodes) on the comparison grid."""
        X, H = self.casadi_.simulate_function(self.nodes_.size, not self.grid_.uniform, self.substeps)(
            params, self._z0(), self.xm_, self.u_, self.dt_)
        return np.asarray(X, dtype=np.float64), np.asarray(H, dtype=np.float64)

    def cost_at(self, params: dict) -> float:
        """½‖r‖² of the output error at the given parameters (inf if not finite)."""
        p = np.array([params.get(k, self.law.defaults.get(k, np.nan)) for k in self.law.params], dtype=np.float64)
        if not np.all(np.isfinite(p)):
            return float("inf")
        r, _ = self._function(p, self._z0(), self.xm_, self.u_, self.y_, self.W_, self.dt_, *self.G_)
        r = np.asarray(r, dtype=np.float64).ravel()
        return 0.5 * float(r @ r) if np.all(np.isfinite(r)) else float("inf")

    def _finish(self, signals):
        p = self.transform_.full(self.solution_.theta[:len(self.transform_.names)])
        X, H = self.simulate(p)
        undefined = getattr(self, "undefined_", None)
        undefined = np.zeros(H.shape, dtype=bool) if undefined is None else undefined
        undefined = undefined | (self.grid_.hi == self.grid_.lo)[None, :]    # nodes without samples
        H = np.where(undefined, np.nan, H)          # not defined there: neither compared nor traced
        if not np.all(np.isfinite(X)) or not np.all(np.isfinite(H) | undefined):
            self.status_, self.reason_ = "failed", "the fitted law diverges when simulated over the application"
            return
        seen = self.present_
        measured = {k: self.smoothed_[k][self.nodes_] for k in self.law.outputs}
        simulated = dict(zip(self.law.outputs, H))
        for name, y in zip(self.law.outputs, self.y_):
            ss = float(np.sum((y[seen] - y[seen].mean()) ** 2))
            resid = y[seen] - simulated[name][seen]
            self.diagnostics_[f"r2_{name}"] = float(1.0 - resid @ resid / ss) if ss > 0 else float("nan")
        if self.status_ != "ok":
            return
        for name in self.law.bands:
            self.bands_[name] = _bands.bias_band(measured[name][seen], simulated[name][seen])
        for name in self.law.outputs:
            bias = measured[name][seen] - simulated[name][seen]
            self.diagnostics_[f"rmse_sim_{name}"] = float(np.sqrt(np.mean(bias ** 2)))
        if self.options.trace_points:
            real = np.flatnonzero(self.grid_.hi > self.grid_.lo)     # not the two nodes at a jump
            idx = real[downsample(real.size, self.options.trace_points)]
            self.trace_ = {"time": signals.time[self.nodes_][idx],
                           "measured": {k: v[idx] for k, v in measured.items()},
                           "simulated": {k: v[idx] for k, v in simulated.items()}}


def _on_a_bound(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    """Whether a solver coordinate lies on a finite end of its bounds (to 1e-9 relative)."""
    tol = 1e-9 * np.maximum(1.0, np.abs(theta))
    return bool(np.any((np.isfinite(lower) & (theta - lower <= tol)) | (np.isfinite(upper) & (upper - theta <= tol))))
