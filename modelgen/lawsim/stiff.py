"""The integration of a friction law that is not linear in its states: one adaptive stiff
integration per application.

LSODA (``scipy.integrate.odeint``: the stepping loop in Fortran) with the law's rates and
exact Jacobian, to :data:`RTOL` (absolute :data:`ATOL` per unit of each state's scale),
the inputs between samples as the shared convention says (:mod:`.hold`, linear). It is the
nonlinear branch of the project's one friction-law integrator
(:func:`modelgen.lawsim.exponential.integrate`, the fits' simulation) and of the synthetic
generator (:mod:`modelgen.data.truthode`, which chains the applications through the
pauses); laws linear in their states take exact exponential steps instead.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import UserError
from . import hold as _hold

#: tolerances of the per-application integration (relative; absolute per unit of the state's scale)
RTOL = 1e-9
ATOL = 1e-12


def application(f, jac, x0, U, p, dt, rtol, atol, law, app, hold: str = _hold.DEFAULT) -> np.ndarray:
    """States (m, n) at the m samples of one application (inputs U (n_u, m) between samples
    as ``hold`` says)."""
    from scipy.integrate import ODEintWarning, odeint

    m = U.shape[1]
    if m < 2:
        return np.asarray(x0, dtype=np.float64)[None, :]
    rows = U.T.tolist()
    slopes = (np.diff(U, axis=1).T / dt).tolist()
    last = m - 2
    linear = hold == "linear"

    def u_at(t):
        k = min(max(int(t / dt), 0), last)
        if not linear:
            return rows[k]
        s = t - k * dt
        return [a + s * b for a, b in zip(rows[k], slopes[k])]

    def rhs(y, t):
        return f(y, u_at(t), p)

    def dfun(y, t):
        return jac(y, u_at(t), p)

    t = np.arange(m) * dt
    scale = np.maximum(np.abs(np.asarray(x0, dtype=np.float64)), 1.0)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", ODEintWarning)       # a failure is reported below, once
        try:
            X, info = odeint(rhs, x0, t, Dfun=dfun, rtol=rtol, atol=atol * scale, mxstep=100000,
                             full_output=True, tfirst=False)
        except (ValueError, OverflowError, ZeroDivisionError) as exc:
            raise UserError(f"law {law.name!r}: the states leave the law's domain in application {app + 1} "
                            f"({exc})", source=law.source) from None
    if info.get("message") != "Integration successful." or not np.all(np.isfinite(X)):
        raise UserError(f"law {law.name!r}: the integration of application {app + 1} failed "
                        f"({info.get('message', 'non-finite states')})", source=law.source)
    return X
