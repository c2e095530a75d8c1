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
"""

from __future__ import annotations

import numpy as np

from . import tvr as _tvr
from .base import _weights

__all__ = ["frozen_system", "signal_bias", "corrected_data"]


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


def corrected_data(est, signals, values: dict, derivs: dict, coefs: list, params=None) -> tuple[dict, dict] | None:
    """The smoothed states, inputs and state derivatives minus the smoothers' own bias on the
    signal of the law fitted with coefficients ``coefs`` (module doc), as ``(values,
    derivs)`` dicts like the arguments; None when that law cannot be simulated over the
    application (a non-finite coefficient or a diverging law: nothing to correct with).

    ``est``: the :class:`~.equation_error.EquationError` (law, options, columns);
    ``params``: the law parameters of ``coefs`` (library order) when already at hand."""
    law, opts = est.law, est.options
    lib, sim = law.library, law.simulator
    params = dict(zip(lib.parameters, (lib.to_parameters(coefs) if params is None else params).tolist()))
    p = np.array([params.get(k, np.nan) for k in sim.params])
    if not np.all(np.isfinite(p)):
        return None
    inputs = np.array([values[name] for name in law.inputs])
    x = sim.simulate(p, np.array([values[s][0] for s in law.states]), inputs, signals.dt)
    if not np.all(np.isfinite(x)):
        return None
    along = {s: x[i] for i, s in enumerate(law.states)}
    along.update({name: values[name] for name in law.inputs})
    coefficient_column = est.coefficient_column()
    out_values, out_derivs = dict(values), dict(derivs)
    for i, state in enumerate(law.states):
        column = law.column(state)
        alpha = opts.alpha_mu if column == coefficient_column else opts.alpha_T
        weights = _weights(signals.raw(column))
        _, _, info = signals.tvr(column, alpha, opts.tvr_tol)
        system = frozen_system(values[state], signals.dt, alpha, info.scale, weights)
        bias, smoothed_rate = signal_bias(system, x[i], signals.dt, weights)
        out_values[state] = values[state] - bias
        out_derivs[state] = derivs[state] - (smoothed_rate - lib.evaluate(along, i) @ coefs[i])
    for name in law.inputs:
        weights = _weights(signals.raw(law.column(name)))
        system = frozen_system(values[name], signals.dt, None, 1.0, weights, tau=opts.tau_inputs)
        bias, _ = signal_bias(system, values[name], signals.dt, weights)
        out_values[name] = values[name] - bias
    return out_values, out_derivs
