"""Integrating a law's states along sampled inputs to a stated accuracy.

The inputs between samples follow the chosen convention (:mod:`.hold`). The time axis is
cut at the samples where the input's time course is not smooth (every jump for ``zoh``,
every kink for ``linear``; runs of equal samples are one segment); inside a segment the
input is constant or linear in time and an adaptive implicit integrator (scipy's LSODA,
Radau when LSODA fails) with the law's exact Jacobian integrates to ``rtol``/``atol``,
reporting the states at every sample. Stiff laws cost nothing extra; the error is the
integrator's, not the sampling's.
"""

from __future__ import annotations

import numpy as np

from . import hold as _hold

#: default tolerances of the integration (relative, absolute per state)
RTOL = 1e-10
ATOL = 1e-12


class IntegrationFailed(Exception):
    """The integrator stopped; ``row`` is the sample index it could not reach."""

    def __init__(self, message: str, row: int):
        super().__init__(message)
        self.row = row


def integrate(fns, time, U, p, x0, hold: str = _hold.DEFAULT, rtol: float = RTOL, atol: float = ATOL,
              method: str = "LSODA") -> np.ndarray:
    """States (n_states, T) at the sample times ``time`` (T,) from ``x0`` (n_states,) at
    ``time[0]``; ``U`` (n_inputs, T) sampled inputs, ``p`` parameter values in the law's
    order, ``fns`` a :class:`~.compiled.LawFunctions`."""
    from scipy.integrate import solve_ivp

    time = np.asarray(time, dtype=np.float64)
    U = np.asarray(U, dtype=np.float64).reshape(len(fns.inputs), len(time))
    n, T = len(fns.states), len(time)
    X = np.empty((n, T))
    x = np.asarray(x0, dtype=np.float64).copy()
    if T == 0 or n == 0:
        return X
    X[:, 0] = x
    cuts = _hold.breakpoints(time, U, hold) if len(fns.inputs) else np.array([0, T - 1])
    p = list(p)
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b <= a:             # one sample: the states are the start states, nothing to integrate
            continue
        ta, tb = time[a], time[b]
        ua = U[:, a].copy()
        slope = np.zeros_like(ua) if hold == "zoh" else (U[:, b] - U[:, a]) / (tb - ta)

        def fun(t, y, ua=ua, slope=slope, ta=ta):
            return fns.rates(y, ua + (t - ta) * slope, p)

        def jac(t, y, ua=ua, slope=slope, ta=ta):
            return fns.jacobian(y, ua + (t - ta) * slope, p)

        for m in (method, "Radau"):
            with np.errstate(all="ignore"):
                sol = solve_ivp(fun, (ta, tb), x, method=m, t_eval=time[a:b + 1], jac=jac, rtol=rtol, atol=atol)
            if sol.success and sol.y.shape[1] == b - a + 1 and np.all(np.isfinite(sol.y)):
                break
        else:
            reached = a + (sol.y.shape[1] - 1 if sol.y.size else 0)
            raise IntegrationFailed(f"the integration stopped at t = {time[reached]:g} s ({sol.message})",
                                    int(reached))
        X[:, a:b + 1] = sol.y
        x = sol.y[:, -1].copy()
    return X
