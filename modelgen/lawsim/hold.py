"""The input convention: what a sampled input is between two samples.

A law is driven by inputs sampled at times ``t_0 < t_1 < ...`` (a measured velocity, a
commanded load-point speed). Between two samples the integrators need a value; two
conventions exist and every integrator of the project uses one of these, by name:

* ``"linear"`` — the input varies linearly from ``u_k`` at ``t_k`` to ``u_{k+1}`` at
  ``t_{k+1}`` (a sampled continuous signal: a measured speed, a force ramp). This is the
  convention of the fits (:mod:`modelgen.identify.casadi_law`: RK4 stages at ``u_k``,
  ``(u_k + u_{k+1})/2`` and ``u_{k+1}``) and of the one integrator
  (:mod:`modelgen.lawsim.exponential`: exact steps at the interval's mean input; LSODA
  along the interpolated input), which simulates the fits and makes the synthetic data.
  :data:`DEFAULT` is this one, so data made by the generator are fitted with the
  convention they were made with.
* ``"zoh"`` — zero-order hold: ``u_k`` holds on ``[t_k, t_{k+1})`` and the input jumps at
  ``t_{k+1}`` (a commanded schedule: a velocity step at ``t_k`` starts exactly there; the
  convention of rsfmodel's load-point velocity). A step written as two samples becomes a
  ramp over one interval under ``"linear"`` (centred half an interval early), a jump
  under ``"zoh"``.
"""

from __future__ import annotations

import numpy as np

#: the conventions, by name
HOLDS = ("linear", "zoh")
#: the convention of the fits and of the synthetic generator
DEFAULT = "linear"


def check(hold: str) -> str:
    """``hold`` if it is a known convention, else ValueError naming the choices."""
    if hold not in HOLDS:
        raise ValueError(f"unknown input convention {hold!r} (choose from {', '.join(HOLDS)})")
    return hold


def at_fraction(u0, u1, theta, hold: str = DEFAULT):
    """The input at the fraction ``theta`` in [0, 1) of the interval from sample ``u0`` to ``u1``."""
    if hold == "zoh":
        return u0
    return u0 + theta * (u1 - u0)


def interval_mean(u0, u1, hold: str = DEFAULT):
    """The mean input over an interval (the exact single-step input of an affine law)."""
    if hold == "zoh":
        return u0
    return 0.5 * (u0 + u1)


def rk4_stages(u0, u1, hold: str = DEFAULT):
    """The inputs of the three RK4 stage times (start, middle, end) of one interval."""
    if hold == "zoh":
        return u0, u0, u0
    return u0, 0.5 * (u0 + u1), u1


def breakpoints(time: np.ndarray, values: np.ndarray, hold: str = DEFAULT) -> np.ndarray:
    """Sample indices where the input's time course is not smooth: segments between two
    consecutive ones can be integrated without restarting.

    ``time`` (n,) s, increasing; ``values`` (n_inputs, n) sampled inputs. ``zoh``: where a
    value changes (a jump); ``linear``: where the slope changes (a kink). Always holds 0
    and n - 1.
    """
    u = np.atleast_2d(np.asarray(values, dtype=np.float64))
    n = u.shape[1]
    if n < 2:
        return np.array([0, max(n - 1, 0)])
    if hold == "zoh":
        change = np.any(u[:, 1:] != u[:, :-1], axis=0)            # jump at sample k + 1
        inner = np.flatnonzero(change) + 1
    else:
        slope = np.diff(u, axis=1) / np.diff(np.asarray(time, dtype=np.float64))
        scale = np.max(np.abs(slope), axis=1, keepdims=True) + 1e-300
        kink = np.any(np.abs(slope[:, 1:] - slope[:, :-1]) > 1e-12 * scale, axis=0)
        inner = np.flatnonzero(kink) + 1
    return np.unique(np.concatenate([[0], inner[inner < n - 1], [n - 1]]))
