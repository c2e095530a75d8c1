"""The smoothers' own bias on the signal, and its correction in the equation-error fit.

Equation error regresses TVR derivatives of the measured states on a library of smoothed
states and inputs. TV smoothing is biased where the signal is curved: it rounds a corner
of the derivative (the start of a stop braking, where the contact temperature leaves its
steady state and its rate goes from 0 to its ramp value within the thermal time constant)
and lets the derivative at a free end take the value of its neighbours. The bias is a
property of the smoother and the signal, not of the noise, and where a parameter is
determined by exactly those samples it dominates: on the Ostermeyer law's own 60-s stop
brakings the thermal rate's δ is −1.4 % and T0 −27 % off on noise-free data (37 standard
errors of the noisy fit), 1.6 of the noisy fit's standard errors (35-38 % coverage).

It is estimated by re-smoothing the signal the fitted law says the data hold:

* the law fitted by the first (uncorrected) regression is simulated over the application
  from the smoothed initial state, driven by the smoothed inputs: ``x`` (n,) per state;
* each state's smoother, frozen at its solution on the data (TVR's last lagged-diffusivity
  system ``S = W + α/dt⁴ D₂ᵀ diag(q) D₂``: the smoothed signal is ``S⁻¹ W f`` exactly, with
  ``q`` from the data's own curvature, noise included), is applied to ``x``: the value's
  bias ``S⁻¹ W x − x`` and the derivative's ``d/dt(S⁻¹ W x) − rate(x)`` (the law's own
  rate along ``x``, so the difference quotient's error is in it too);
* each input's quadratic smoother is applied to the smoothed input (its bias at a corner
  is then underestimated: the corner is already rounded once);
* the regression is repeated on the smoothed data minus these biases.

This is the first step of a parametric bootstrap of the whole estimator without noise,
with the smoother linearised at the data: one simulation and one banded solve per column.
On noise-free stops it removes 97 % of the bias (δ −36.5 of −37.7 standard errors of the
noisy fit). It is evaluated at the biased fit: where it moves a parameter by more than a
standard error, the equation-error fit evaluates it a second time at the corrected law
(then 99.7 %) and rejects what does not settle
(:meth:`.equation_error.EquationError._settle_smoothing`). The noise's share of the bias
(errors in variables) is :func:`.noise.regressor_noise_bias`.

The correction is evaluated at a noisy first fit, so it carries that fit's noise: the
corrected coefficients move by ``(I + J) δξ`` where the regression alone moves by ``δξ``
(:func:`correction_jacobian`, the exact first-order derivative of the whole correction at
fixed data), and the equation-error covariance is propagated by it.
"""

from __future__ import annotations

import functools

import numpy as np

from . import tvr as _tvr
from .base import _weights
from .noise import normal_pseudo_solver

__all__ = ["frozen_system", "signal_bias", "corrected_data", "correction_jacobian"]


def frozen_system(u: np.ndarray, dt: float, alpha: float | None, scale: float, weights=None,
                  eps_rel: float = 1e-2, tau: float | None = None) -> np.ndarray:
    """Lower banded form (3, n) of a smoother's linear operator frozen at its solution
    ``u`` (n,): TVR's lagged-diffusivity system ``W + α/dt⁴ D₂ᵀ diag(q) D₂`` with ``q`` the
    diffusivity of ``(u − mean)/scale`` (:func:`.tvr.smooth`; ``scale``:
    :attr:`.tvr.TVRInfo.scale`), or for ``tau`` the quadratic smoother's (linear) system."""
    n = u.size
    if tau is not None:
        return _tvr._quadratic_system(n, tau**4 / dt**4, weights)
    if not scale > 0:
        return _tvr._system(np.zeros(n - 2), n, 0.0, weights)
    eps = (eps_rel / alpha) ** 2
    z = _tvr._second_difference(np.asarray(u, dtype=np.float64) / scale, dt)
    return _tvr._system(1.0 / np.sqrt(z * z + eps), n, alpha / dt**4, weights)


def signal_bias(system: np.ndarray, x: np.ndarray, dt: float, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """``(S⁻¹ W x − x, d/dt(S⁻¹ W x))``: what the frozen smoother ``system`` makes of a
    noise-free signal ``x`` (n,): the value's error, and the smoothed derivative (its error
    is that minus the signal's own rate)."""
    rhs = x if weights is None else weights * x
    s = _tvr.solve_banded(system, rhs)
    return s - x, _tvr._gradient(s, dt)


def _frozen_states(est, signals, values: dict) -> dict:
    """Per state: its TV smoother frozen at its solution on the data (banded system) and the
    fidelity weights; computed once per fit (kept on ``est`` for the smoothed data ``values``)."""
    memo = getattr(est, "_frozen_memo", None)
    if memo is not None and memo[0] is values:
        return memo[1]
    law, opts = est.law, est.options
    coefficient_column = est.coefficient_column()
    out = {}
    for state in law.states:
        column = law.column(state)
        alpha = opts.alpha_mu if column == coefficient_column else opts.alpha_T
        weights = _weights(signals.raw(column))
        _, _, info = signals.tvr(column, alpha, opts.tvr_tol)
        out[state] = (frozen_system(values[state], signals.dt, alpha, info.scale, weights), weights)
    est._frozen_memo = (values, out)
    return out


def _simulation_parameters(lib, sim, coefs: list, params=None) -> np.ndarray:
    """The simulator's parameter vector (n_sim,) of the library coefficients ``coefs``."""
    params = dict(zip(lib.parameters, (lib.to_parameters(coefs) if params is None else params).tolist()))
    return np.array([params.get(k, np.nan) for k in sim.params])


def corrected_data(est, signals, values: dict, derivs: dict, coefs: list, params=None) -> tuple[dict, dict] | None:
    """The smoothed states, inputs and state derivatives minus the smoothers' own bias on the
    signal of the law fitted with coefficients ``coefs`` (module doc), as ``(values,
    derivs)`` dicts like the arguments; None when that law cannot be simulated over the
    application (a non-finite coefficient or a diverging law: nothing to correct with).

    ``est``: the :class:`~.equation_error.EquationError` (law, options, columns);
    ``params``: the law parameters of ``coefs`` (library order) when already at hand."""
    law = est.law
    lib = law.library
    x = _simulate(est, signals, values, coefs, params)
    if x is None:
        return None
    along = {s: x[i] for i, s in enumerate(law.states)}
    along.update({name: values[name] for name in law.inputs})
    out_values, out_derivs = dict(values), dict(derivs)
    for i, (state, (system, weights)) in enumerate(_frozen_states(est, signals, values).items()):
        bias, smoothed_rate = signal_bias(system, x[i], signals.dt, weights)
        out_values[state] = values[state] - bias
        out_derivs[state] = derivs[state] - (smoothed_rate - lib.evaluate(along, i) @ coefs[i])
    for name in law.inputs:
        weights = _weights(signals.raw(law.column(name)))
        system = frozen_system(values[name], signals.dt, None, 1.0, weights, tau=est.options.tau_inputs)
        bias, _ = signal_bias(system, values[name], signals.dt, weights)
        out_values[name] = values[name] - bias
    return out_values, out_derivs


def _state_slopes(lib, values: dict, states) -> dict:
    """``(state, rate j) -> ∂Θ_j/∂state`` (n, k_j) at ``values``, exactly (each monomial's
    derivative is its exponent times the monomial of one degree less)."""
    from .library import monomials

    slopes = {}
    n = next(iter(values.values())).shape[0]
    for name in states:
        v = lib.variables.index(name)
        for j in range(len(lib.states)):
            exponents = np.array(lib.rates[j].exponents, dtype=np.int64).reshape(-1, len(lib.variables))
            power = exponents[:, v]
            lowered = exponents.copy()
            lowered[:, v] = np.maximum(power - 1, 0)
            live = power > 0
            out = np.zeros((n, power.size))
            if live.any():
                out[:, live] = monomials(values, lib.variables, [tuple(r) for r in lowered[live]]) * power[live]
            slopes[name, j] = out
    return slopes


@functools.lru_cache(maxsize=1)
def _kernel():
    """The law simulation's compiled sweep of affine steps (or None), looked up once."""
    from ..lawsim.exponential import _sweep_kernel

    return _sweep_kernel()


def _sensitivities(lib, at: list, along: dict, slopes_along: dict, dt: float) -> np.ndarray | None:
    """``∂x/∂ξ`` (K, n_states, n) of the law's simulated states to its coefficients ``at``:
    the variational equation ``Ẋ = A(t) X + B(t)`` along the simulated signal ``along``, with
    ``A = ∂f/∂x`` (``slopes_along`` · ξ) and ``B = ∂f/∂ξ`` (the library itself: every rate is
    linear in its coefficients), ``X(0) = 0`` (the start state is measured). One step per
    sample, ``X ← e^{hA} X + h φ₁(hA) B`` with both at the interval's midpoint (their Taylor
    series to third order: ``h|A|`` is about 1e-2 at 100 Hz), composed by the compiled sweep of
    the law simulation (:mod:`modelgen.lawsim.exponential`), one coefficient at a time; None
    without a C compiler. Component-major (one (n,) array per matrix entry): stacked 2 × 2
    products cost more than their arithmetic."""
    kernel = _kernel()
    if kernel is None:
        return None
    states = lib.states
    m = len(states)
    n = along[states[0]].size
    # A_is = ∂f_i/∂x_s at the interval midpoints, times h
    hA = [[None] * m for _ in range(m)]
    for i in range(m):
        for s_, name in enumerate(states):
            a = slopes_along[name, i] @ at[i]
            hA[i][s_] = (0.5 * dt) * (a[:-1] + a[1:])

    def product(X, Y):
        return [[sum(X[i][k] * Y[k][j] for k in range(m)) for j in range(m)] for i in range(m)]

    hA2 = product(hA, hA)
    hA3 = product(hA2, hA)
    E = np.empty((n - 1, m, m))
    phi = [[None] * m for _ in range(m)]
    for i in range(m):
        for j in range(m):
            E[:, i, j] = hA[i][j] + hA2[i][j] / 2.0 + hA3[i][j] / 6.0 + (1.0 if i == j else 0.0)
            phi[i][j] = dt * (hA[i][j] / 2.0 + hA2[i][j] / 6.0 + (1.0 if i == j else 0.0))
    offsets = np.concatenate([[0], np.cumsum([c.size for c in at])]).astype(int)
    K = int(offsets[-1])
    out = np.empty((K, m, n))
    start = np.zeros(m)
    F = np.empty((n - 1, m))
    for k_state in range(m):                        # B: rate k_state's coefficients enter f_k_state only
        theta = lib.evaluate(along, k_state)
        mid = 0.5 * (theta[:-1] + theta[1:])
        for c in range(theta.shape[1]):
            for i in range(m):
                F[:, i] = phi[i][k_state] * mid[:, c]
            col = np.empty((m, n))
            kernel(1, m, n, E.ctypes.data, F.ctypes.data, start.ctypes.data, col.ctypes.data)
            out[offsets[k_state] + c] = col
    return out


def _simulated_sensitivities(est, signals, values: dict, at: list) -> tuple | None:
    """The simulated states (n_states, n) at the coefficients ``at`` and their sensitivities
    (K, n_states, n) by forward differences of one batched simulation of K + 1 coefficient
    sets (without a C compiler for :func:`_sensitivities`)."""
    from ..lawsim.exponential import integrate

    law = est.law
    lib, sim = law.library, law.simulator
    offsets = np.concatenate([[0], np.cumsum([c.size for c in at])]).astype(int)
    flat = np.concatenate(at)
    K = flat.size
    h = 1e-6 * np.where(np.abs(flat) > 0, np.abs(flat), 1.0)
    sets = np.vstack([flat, flat + np.diag(h)])                      # (K + 1, K)
    lib_params = lib.to_parameters(np.split(sets, offsets[1:-1], axis=1))
    p = lib_params[:, [lib.parameters.index(k) for k in sim.params]]
    if not np.all(np.isfinite(p)):
        return None
    inputs = np.array([values[name] for name in law.inputs])
    x0 = np.array([values[s][0] for s in law.states])
    X = integrate(sim.unit, p, np.tile(x0, (K + 1, 1)), np.broadcast_to(inputs, (K + 1, *inputs.shape)),
                  signals.dt, diverged="nan")                         # (K + 1, n_states, n)
    if not np.all(np.isfinite(X)):
        return None
    return X[0], (X[1:] - X[0]) / h[:, None, None]


def _simulate(est, signals, values: dict, coefs: list, params=None) -> np.ndarray | None:
    """The law's simulated states (n_states, n) at the coefficients ``coefs`` along the
    smoothed inputs from the smoothed states' first values, kept as the estimator's last
    simulation (``_simulated_memo``); None when its parameters or states are not finite."""
    law = est.law
    p = _simulation_parameters(law.library, law.simulator, coefs, params)
    if not np.all(np.isfinite(p)):
        return None
    inputs = np.array([values[name] for name in law.inputs])
    x = law.simulator.simulate(p, np.array([values[s][0] for s in law.states]), inputs, signals.dt)
    if not np.all(np.isfinite(x)):
        return None
    est._simulated_memo = (np.concatenate(coefs).tobytes(), x)
    return x


def _simulated_at(est, signals, values: dict, at: list) -> np.ndarray | None:
    """The law's simulated states (n_states, n) at the coefficients ``at`` (the last
    simulation, :func:`corrected_data`'s, when it was made there); None when not finite."""
    memo = getattr(est, "_simulated_memo", None)
    if memo is not None and memo[0] == np.concatenate(at).tobytes():
        return memo[1]
    return _simulate(est, signals, values, at)


def correction_jacobian(est, signals, values: dict, at: list, fitted_values: dict, fitted_derivs: dict,
                        coefs: list, rows: np.ndarray, slopes: dict | None = None) -> np.ndarray | None:
    """``J = ∂ξ/∂ξ_at`` (K, K): how the coefficients ``coefs`` of the regression on the
    corrected data ``fitted_values``, ``fitted_derivs`` (:func:`corrected_data` at the
    coefficients ``at``) move with the coefficients the correction was evaluated at, the
    data held fixed. The correction is a function of a noisy first fit, so its noise enters
    the corrected coefficients: to first order ``δξ = (I + J) δξ_u`` with ``δξ_u`` the
    regression's own response to the noise (its sandwich covariance), and ``(I + J) C (I +
    J)ᵀ`` is the corrected estimator's covariance (:meth:`.equation_error.EquationError.fit`).

    Linearised exactly along the correction's steps: the simulated signal's sensitivities to
    the coefficients (forward differences of one batched simulation of K + 1 coefficient
    sets), each state's frozen smoother applied to them (one banded solve with K right-hand
    sides per state), then the regression's first-order response to the changed target
    (``−d/dt S⁻¹W δx + δ(Θ(x) ξ_at)``) and to the changed regressors (``−(S⁻¹W − I) δx``).
    The inputs' correction does not depend on the coefficients. ``slopes``: ``∂Θ_j/∂state``
    at ``fitted_values`` when at hand (:func:`.noise.library_slopes`). None when the law
    cannot be simulated there."""
    law, opts = est.law, est.options
    lib = law.library
    offsets = np.concatenate([[0], np.cumsum([c.size for c in at])]).astype(int)
    K = int(offsets[-1])
    x = _simulated_at(est, signals, values, at)
    if x is None:
        return None
    along = {s: x[i] for i, s in enumerate(law.states)}
    along.update({name: values[name] for name in law.inputs})
    slopes_along = _state_slopes(lib, along, law.states)
    dX = _sensitivities(lib, at, along, slopes_along, signals.dt)
    if dX is None:
        both = _simulated_sensitivities(est, signals, values, at)
        dX = None if both is None else both[1]
    if dX is None or not np.all(np.isfinite(dX)):
        return None
    if slopes is None or not all((state, j) in slopes for state in law.states for j in range(len(lib.states))):
        slopes = _state_slopes(lib, fitted_values, law.states)
    frozen = _frozen_states(est, signals, values)
    d_x, d_value, d_rate = {}, {}, {}
    for i, state in enumerate(law.states):
        system, weights = frozen[state]
        Z = np.ascontiguousarray(dX[:, i, :].T)                        # (n, K)
        smoothed = _tvr.solve_banded(system, Z if weights is None else weights[:, None] * Z)
        d_value[state] = smoothed - Z                                  # δ(value bias): v_c moves by minus this
        d_rate[state] = _tvr._gradient(smoothed, signals.dt)           # δ(smoothed rate of x)
        d_x[state] = Z
    sel = rows if not rows.all() else slice(None)
    J = np.zeros((K, K))
    for j, state in enumerate(lib.states):
        lo, hi = offsets[j], offsets[j + 1]
        # the target: y_c = y − (d/dt S⁻¹W x − Θ(x) ξ_at)
        d_target = -d_rate[state]
        for s in law.states:
            d_target = d_target + (slopes_along[s, j] @ at[j])[:, None] * d_x[s]
        d_target[:, lo:hi] += lib.evaluate(along, j)
        # the regressors: Θ(v − bias): δΘ = −Σ_s ∂Θ/∂s ⊙ δbias_s
        library_values = lib.evaluate(fitted_values, j)
        theta = library_values[sel]
        resid = (fitted_derivs[state] - library_values @ coefs[j])[sel]
        rhs = theta.T @ d_target[sel]
        for s in law.states:
            slope = slopes[s, j][sel]
            db = d_value[s][sel]
            rhs -= slope.T @ (resid[:, None] * db)                     # δΘᵀ e
            rhs += theta.T @ ((slope @ coefs[j])[:, None] * db)        # − Θᵀ δΘ ξ
        J[lo:hi] = normal_pseudo_solver(theta, opts.rcond)(rhs)
    return J
