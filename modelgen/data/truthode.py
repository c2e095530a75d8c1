"""The truth of a law that is not linear in its states: one adaptive stiff integration per
application, chained along the procedure.

:mod:`.truthlaw` integrates all applications at once, which needs every application's start
state in advance: for a nonlinear law these come from Newton iterations on the chain of end
maps, each iteration a sweep per state (finite differences), and the sweep itself takes
exponential Rosenbrock sub-steps in Python, as many for every application as the stiffest
one needs. Here each application is integrated by LSODA (``scipy.integrate.odeint``: the
stepping loop in Fortran, the law's rates and exact Jacobian as scalar ``math`` functions)
from the end state of the one before, mapped through the pause (the temperature state
cools towards ambient, states declared ``pause = "law"`` follow the law's own rates at rest,
every other state is held — the map of :func:`.truthlaw.carry_over`).
The inputs between samples follow the shared convention (:data:`modelgen.lawsim.hold.DEFAULT`,
linear interpolation), so the data are made as the fits read them.
"""

from __future__ import annotations


import numpy as np

from ..lawsim.stiff import ATOL, RTOL, application

#: the per-application integration (kept under its former name)
_application = application

def scalar_functions(law):
    """``(rates, jacobian)`` of a law (anything :func:`modelgen.lawsim.unit.law_unit` takes) as
    functions of Python floats ``(x list, u list, p list) -> list`` (its compiled unit's,
    lambdified with the ``math`` module where the law's functions have a counterpart there)."""
    from ..lawsim.unit import law_unit

    return law_unit(law).scalar()


def carry_over(integrator, first, pause, temperature_index, ambient: float, cooling_rate: float, store=None,
               offsets=None, rtol: float = RTOL, atol: float = ATOL, pause_map=None) -> np.ndarray:
    """Start states (n_states, n_apps) of every application, with the same arguments and
    results as :func:`.truthlaw.carry_over` (``store``: the trajectories are written too;
    ``pause_map``: the states that follow the law's own rates in a pause, a
    :class:`.truthlaw.PauseMap`, applied as there: before the temperature cools)."""
    law = integrator.law
    f, jac = scalar_functions(law)
    n, n_apps = len(law.states), len(integrator.n_samples)
    dt = integrator.dt
    starts = np.empty((n, n_apps))
    x = np.asarray(first, dtype=np.float64).copy()
    cool = np.exp(-cooling_rate * np.asarray(pause, dtype=np.float64))
    for app in range(n_apps):
        starts[:, app] = x
        m = int(integrator.n_samples[app])
        U = np.array([a[0] for a in integrator.inputs(np.array([app]), np.arange(m))]).reshape(-1, m)
        p = [float(np.ravel(v)[0]) for v in integrator._p(np.array([app]), shape_tail=0)]
        X = application(f, jac, x, U, p, dt, rtol, atol, law, app)
        if store is not None:
            lo = int(offsets[app])
            for i in range(n):
                store[i][lo:lo + m] = X[:, i]
        x = X[-1].copy()
        if pause_map is not None and app + 1 < n_apps:
            x = pause_map(app, x, float(pause[app]))
        if temperature_index is not None:
            x[temperature_index] = ambient + (x[temperature_index] - ambient) * cool[app]
    return starts
