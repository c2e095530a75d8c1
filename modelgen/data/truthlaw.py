"""Integrating any friction law of a law file as the truth of a synthetic procedure.

The law is a compiled unit (:func:`modelgen.lawsim.unit.law_unit`: its rates, Jacobian and
affine split as NumPy functions, generated from its symbolic form and cached by the law
file's hash) and is integrated by the project's one friction-law integrator,
:class:`modelgen.lawsim.exponential.Integrator`: all applications at once, exact
matrix-exponential steps at the interval-mean input for laws linear in their states,
exponential Rosenbrock-Euler sub-steps chosen by step doubling for the others (see there).

Between applications a law's states are carried over: frozen while not sliding, except
the state that is the temperature (it cools towards ambient in the pause) and states
declared ``pause = "law"`` in the law file, which follow the law's own rate with the
sliding inputs at rest (the ageing law of rate-and-state friction heals: theta grows by
the hold time). The start states of
all applications follow from each application's end map: exact affine maps for linear
laws (one sweep with unit start states), Newton iterations on the chain of end maps
with finite-difference Jacobians for nonlinear laws.
"""

from __future__ import annotations

import numpy as np

from ..errors import UserError
from ..lawsim import hold as _hold
from ..lawsim.exponential import Integrator
from ..lawsim.exponential import integrate as _integrate
from ..lawsim.expm import phi_step
from ..lawsim.unit import LawUnit, law_unit

#: the input convention between samples (shared with the fits: :mod:`modelgen.lawsim.hold`)
INPUT_HOLD = _hold.DEFAULT
#: the compiled form of a law (a :class:`~modelgen.lawsim.unit.LawUnit`)
CompiledLaw = LawUnit

__all__ = ["CompiledLaw", "Integrator", "PauseMap", "carry_over", "compiled", "simulate", "thermal_model"]




def thermal_model(ambient: float, rise: float, time_constant: float) -> CompiledLaw:
    """The disc thermal model ``T' = (ambient + rise * |F_n v| - T) / time_constant``.

    Used for the temperature column of a law without a temperature state; inputs are
    the normal force (N) and the speed (m/s), ``rise`` in °C/W, ``time_constant`` in s.
    """
    import sympy as sp

    from ..symbolic.derive import FrictionLaw

    T, F, v = sp.symbols("T_disc F_n v", real=True)
    rate = (sp.Float(ambient) + sp.Float(rise) * sp.Abs(F * v) - T) / sp.Float(time_constant)
    law = FrictionLaw(name="disc thermal model", title="", params=(), states=(T,), inputs=(F, v),
                      rates=sp.Matrix([rate]), coefficient=T, measured={})
    return law_unit(law)


class PauseMap:
    """What the states do in a pause: the states ``evolving`` (indices) follow the law's
    rates with the inputs at rest (``rest(i)``: the inputs of the pause after application i,
    a list of floats in the law's input order), the others stay frozen.

    Integrated by :data:`PAUSE_SUBSTEPS` exponential Rosenbrock-Euler steps — exact for a
    law linear in its states (the inputs are constant in a pause): the ageing law
    ``theta' = 1 - v_r theta / D_c`` at rest gives ``theta + pause``.
    """

    def __init__(self, integrator: Integrator, evolving, rest):
        self.integrator, self.evolving, self.rest = integrator, tuple(evolving), rest

    def __call__(self, i: int, x: np.ndarray, pause: float) -> np.ndarray:
        if not self.evolving or pause <= 0:
            return x
        law = self.integrator.law
        n = len(law.states)
        p = self.integrator._p(np.array([i]), shape_tail=0)
        u = [np.array([float(v)]) for v in self.rest(i)]
        y = [np.array([float(v)]) for v in x]
        steps = 1 if law.linear else PAUSE_SUBSTEPS
        for _ in range(steps):
            f, J = law.rates_and_jacobian(y, u, p)
            f = [np.broadcast_to(f[k], (1,)) if k in self.evolving else None for k in range(n)]
            J = [[None if (k not in self.evolving or e is None) else np.broadcast_to(e, (1,)) for e in J[k]]
                 for k in range(n)]
            F = phi_step(J, f, pause / steps)
            y = [yi if Fi is None else yi + Fi for yi, Fi in zip(y, F)]
        return np.array([float(v[0]) for v in y])


#: sub-steps of a pause for a law nonlinear in its states
PAUSE_SUBSTEPS = 64


def carry_over(integrator: Integrator, first, pause, temperature_index, ambient: float,
               cooling_rate: float, store=None, offsets=None, max_iterations: int = 12,
               pause_map: PauseMap | None = None) -> np.ndarray:
    """Start states (n_states, n_apps) of every application.

    ``first``: start state of application 1 (n,); after application i its end state
    carries over, the state ``temperature_index`` (or None) cooling towards ``ambient``
    at ``cooling_rate`` 1/s during ``pause[i]`` s; the states of ``pause_map`` follow the
    law at rest (healing), the other states stay frozen.
    With ``store`` (n flat arrays) and ``offsets`` the trajectories from these starts are
    written from the same sweeps: for a linear law by superposition of the input response
    and the responses to unit start states (one sweep), for a nonlinear law from the last
    Newton iteration (whose starts agree with the returned ones to 1e-11).
    """
    n = len(integrator.law.states)
    n_apps = len(integrator.n_samples)
    cool = np.exp(-cooling_rate * np.asarray(pause, dtype=float))
    first = np.asarray(first, dtype=float)
    linear = integrator.law.linear
    guess = np.zeros((n, n_apps)) if linear else np.repeat(first[:, None], n_apps, axis=1)
    columns = None
    if store is not None:
        columns = [np.empty((n + 1 if linear else 1, int(offsets[-1]))) for _ in range(n)]
    for _ in range(1 if linear else max_iterations):
        c, jac = _end_maps(integrator, guess, columns, offsets)
        starts = _chain(first, c, jac, guess, temperature_index, ambient, cool, pause, pause_map)
        if linear:
            guess = starts
            break
        change = float(np.max(np.abs(starts - guess) / (np.abs(starts) + 1e-12))) if n_apps else 0.0
        if change < 1e-11:
            break   # the stored trajectories belong to ``guess``
        guess = starts
    if store is not None:
        if linear:   # input response + sum over j of start_j * response to unit start j
            per_row = [np.repeat(guess[j], np.diff(offsets)) for j in range(n)]
            for i in range(n):
                store[i][:] = columns[i][0]
                for j in range(n):
                    store[i] += per_row[j] * columns[i][j + 1]
        else:
            for i in range(n):
                store[i][:] = columns[i][0]
    return guess


def _end_maps(integrator: Integrator, guess, columns, offsets):
    """End states at ``guess`` (n, n_apps) and their Jacobian (n, n, n_apps) w.r.t. the start.

    Linear laws: unit start columns integrated without the input term (exact); others:
    forward differences."""
    n, n_apps = guess.shape
    linear = integrator.law.linear
    step = np.ones(n) if linear else 1e-6 * np.maximum(np.max(np.abs(guess), axis=1), 1e-6)
    batch = np.repeat(guess[:, None, :], n + 1, axis=1)
    for j in range(n):
        batch[j, j + 1] += step[j]
    ends = np.array(integrator.sweep(np.arange(n_apps), list(batch), store=columns, offsets=offsets,
                                     homogeneous=linear))
    if not np.all(np.isfinite(ends)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(ends), axis=(0, 1)))[0])
        raise UserError(f"law {integrator.law.name!r}: non-finite states in application {bad + 1}",
                        source=integrator.law.source)
    c = ends[:, 0, :]
    if linear:
        return c, ends[:, 1:, :]
    return c, (ends[:, 1:, :] - c[:, None, :]) / step[None, :, None]


def _chain(first, c, jac, guess, temperature_index, ambient, cool, pause=None, pause_map=None):
    """Start states along the procedure from the linearised end maps and the pause map."""
    n, n_apps = c.shape
    starts = np.empty((n, n_apps))
    x = first.copy()
    for i in range(n_apps):
        starts[:, i] = x
        x = c[:, i] + jac[:, :, i] @ (x - guess[:, i])
        if pause_map is not None and i + 1 < n_apps:
            x = pause_map(i, x, float(pause[i]))
        if temperature_index is not None:
            x[temperature_index] = ambient + (x[temperature_index] - ambient) * cool[i]
    return starts



def simulate(law, params: dict, inputs: dict, dt: float, x0: dict) -> dict:
    """Integrate a friction law over B applications of equal length (the generator's scheme).

    ``law``: a law-file path, a :class:`~modelgen.symbolic.spec.LawSpec` or a :class:`CompiledLaw`;
    ``params``: name -> (B,) array or scalar; ``inputs``: input name -> (B, T) sampled
    every ``dt`` s; ``x0``: state name -> (B,) start states. No carry-over between the
    applications. Returns state name -> (B, T) and ``"coefficient"`` -> (B, T).
    """
    law = compiled(law)
    missing = [name for name in (*law.params, *law.inputs, *law.states)
               if name not in params and name not in inputs and name not in x0]
    if missing:
        raise UserError(f"law {law.name!r}: no value for {', '.join(missing)}", source=law.source)
    u_all = [np.atleast_2d(np.asarray(inputs[name], dtype=float)) for name in law.inputs]
    B, T = (u_all[0].shape if u_all else (len(np.atleast_1d(x0[law.states[0]])), 0))
    p = {name: np.broadcast_to(np.asarray(params[name], dtype=float), (B,)) for name in law.params}
    q = np.stack([p[name] for name in law.params], axis=1) if law.params else np.zeros((B, 0))
    start = np.stack([np.broadcast_to(np.asarray(x0[name], dtype=float), (B,)) for name in law.states], axis=1) \
        if law.states else np.zeros((B, 0))
    u = np.stack(u_all, axis=1) if u_all else np.zeros((B, 0, T))
    X = _integrate(law, q, start, u, dt)
    out = {name: X[:, i] for i, name in enumerate(law.states)}
    x = [out[name] for name in law.states]
    out["coefficient"] = np.broadcast_to(law.coefficient(x, u_all, [p[n][:, None] for n in law.params]),
                                         (B, T)).copy()
    return out


def compiled(law) -> CompiledLaw:
    """A law file path, LawSpec or compiled law as a compiled law (:func:`~modelgen.lawsim.unit.law_unit`)."""
    return law_unit(law)
