"""Steady states of a law's states at fixed inputs: ``rates(x) = 0`` for the free states.

Three methods, tried in turn until one converges (the one used is reported):

1. ``newton`` — Newton's method with a backtracking line search on ``|f|`` from the guess;
2. ``pseudo-transient`` — implicit-Euler steps ``(I/h - J) dx = f`` along the law's own
   dynamics with a step ``h`` that grows by 4 while the residual falls (from 1e-3 s to
   1e12 s, where the step is a Newton step): it follows the relaxation of the law towards
   the steady state of a stable law from a guess far from it;
3. ``continuation`` — from a nearby steady state: the states of the guess are the steady
   state of the shifted problem ``f(x) - f(x_guess) = 0``; the shift is removed in steps
   ``f(x) - (1 - s) f(x_guess) = 0``, s = 0 → 1 (Newton corrector, secant predictor,
   step halved on failure, down to 1e-9).
4. ``relaxation`` — steps along the law's own rates limited per state,
   ``x += h f / (1 + h |∂f_i/∂x_i|)``, h from 1e-2 to 1e8 (:func:`_limited_relaxation`):
   reaches the relaxing root across a flat tail where implicit Euler's matrix turns singular.

A root where the law's own dynamics grow (an eigenvalue of the free states' Jacobian with a
positive real part) is replaced by one where they relax, found by Newton from further starts,
when there is one. A solution is accepted when a final Newton step changes no state by more
than 1e-11 of its magnitude, every rate is finite and the free states' Jacobian there is conditioned (the
root rule below); a converged point with a singular Jacobian (a steady state that is not
determined, or an asymptote) raises :class:`NoSteadyState` with the reason.

What a root is, wherever a steady state is solved (at load, :mod:`modelgen.symbolic.steady_start`;
per parameter set in the evaluators, :mod:`modelgen.reference` and the generated ones; the
fit-time check, :mod:`modelgen.identify.admissible`; this solver), is defined once here:
:func:`equilibrated_condition` below :data:`ROOT_CONDITION_LIMIT` and the full Newton step
below :data:`ROOT_STEP_TOLERANCE` (:func:`is_root_batch`).
"""

from __future__ import annotations

import numpy as np

#: relative change of every state in the final Newton step of an accepted solution
TOLERANCE = 1e-11


class NoSteadyState(Exception):
    """No method converged; the message says what each one reached."""


def _solve(J, f):
    """J^-1 f, or NaN when J is singular (a step that cannot be taken is a failure)."""
    try:
        with np.errstate(all="ignore"):
            return np.linalg.solve(J, f)
    except np.linalg.LinAlgError:
        return np.full_like(f, np.nan)


def _norm(f) -> float:
    return float(np.max(np.abs(f))) if f.size else 0.0


def _converged(x, dx) -> bool:
    return bool(np.all(np.abs(dx) <= TOLERANCE * np.maximum(np.abs(x), 1e-300)))


class _Problem:
    """The free states' rates and Jacobian with the fixed states held."""

    def __init__(self, rates, jacobian, guess, fixed):
        self.rates, self.jacobian = rates, jacobian
        self.x0 = np.array(guess, dtype=np.float64)
        for i, v in fixed.items():
            self.x0[i] = v
        self.free = np.array([i for i in range(len(self.x0)) if i not in fixed], dtype=np.int64)

    def full(self, z):
        x = self.x0.copy()
        x[self.free] = z
        return x

    def f(self, z):
        with np.errstate(all="ignore"):
            return self.rates(self.full(z))[self.free]

    def J(self, z):
        with np.errstate(all="ignore"):
            return self.jacobian(self.full(z))[np.ix_(self.free, self.free)]


def _newton(P, z, shift=None, max_iter=60, line_search=True):
    """Newton on ``f(z) - shift``; returns (z, converged)."""
    def g(v):
        r = P.f(v)
        return r if shift is None else r - shift

    r = g(z)
    for _ in range(max_iter):
        if not np.all(np.isfinite(r)):
            return z, False
        dz = _solve(P.J(z), r)
        if not np.all(np.isfinite(dz)):
            return z, False
        if _converged(z, dz):         # at round-off a line search cannot tell: the step decides
            z = z - dz
            return z, bool(np.all(np.isfinite(g(z))))
        step, norm = 1.0, _norm(r)
        while True:
            z_new = z - step * dz
            r_new = g(z_new)
            if not line_search or (np.all(np.isfinite(r_new)) and _norm(r_new) <= (1 - 1e-4 * step) * norm) \
                    or step < 1e-6:
                break
            step *= 0.5
        z, r = z_new, r_new
        if norm == 0.0:
            return z, True
    return z, False


def _pseudo_transient(P, z, max_iter=400):
    h = 1e-3
    r = P.f(z)
    n = len(z)
    for _ in range(max_iter):
        if not np.all(np.isfinite(r)):
            return z, False
        dz = _solve(np.eye(n) / h - P.J(z), r)
        z_new = z + dz
        r_new = P.f(z_new)
        if np.all(np.isfinite(z_new)) and np.all(np.isfinite(r_new)) and _norm(r_new) <= 2.0 * _norm(r) + 1e-300:
            if h >= 1e12 and _converged(z_new, dz):
                return z_new, True
            z, r, h = z_new, r_new, min(h * 4.0, 1e12)
        else:
            h /= 16.0
            if h < 1e-12:
                return z, False
    return z, False


#: pseudo-time steps of the limited relaxation (:func:`limited_relaxation`): from 1e-2
#: growing by 10^0.25 to 1e8, then held there (also the fits' steady start,
#: :func:`modelgen.identify.casadi_law._relaxed`, and the load-time one)
RELAX_STEPS = tuple(10.0 ** min(-2.0 + 0.25 * k, 8.0) for k in range(56))


def limited_relaxation(rates, jacobian, z):
    """``(z, converged)``: ``z += h f / (1 + h |∂f_i/∂z_i|)`` per state over :data:`RELAX_STEPS`
    (a step that is not finite is not taken), ``f = rates(z)``, ``jacobian(z)`` its square
    Jacobian: the flow for small ``h``, the diagonal Newton step where the law relaxes and a
    step limited to ``f / |∂f/∂z|`` along the flow where it does not. Implicit Euler's
    ``(I/h - J)`` turns singular on a flat tail where the rate grows with the state
    (``z' = -a (z + tanh(z)/2 - z2 v_r)/(1 + (z - z2 v_r)^4)`` from z = 1 at z2 v_r = 5: every
    other method stopped there), and Newton from 1 runs along the tail; this does not.
    Converged when the last step is below :data:`TOLERANCE` (the caller polishes and tests the
    root). One implementation for simulate's fourth start (:func:`steady_state`) and the load-time
    steady state (:mod:`modelgen.symbolic.steady_start`); the fits' casadi start
    (:func:`modelgen.identify.casadi_law._relaxed`) takes the same steps symbolically."""
    z = np.asarray(z, dtype=np.float64).copy()
    dz = np.full_like(z, np.inf)
    with np.errstate(all="ignore"):
        for h in RELAX_STEPS:
            r = rates(z)
            d = np.abs(np.diag(jacobian(z))) if z.size else np.zeros(0)
            dz = h * r / (1.0 + h * d)
            if np.all(np.isfinite(dz)) and np.all(np.isfinite(z + dz)):
                z = z + dz
        return z, bool(np.all(np.isfinite(rates(z))) and _converged(z, dz))


def _limited_relaxation(P, z):
    """:func:`limited_relaxation` of the free states."""
    return limited_relaxation(P.f, P.J, z)


def _continuation(P, z):
    shift0 = P.f(z)
    if not np.all(np.isfinite(shift0)):
        return z, False
    s, ds = 0.0, 0.05
    z_prev, s_prev = None, None
    while s < 1.0:
        target = min(1.0, s + ds)
        guess = z if z_prev is None else z + (z - z_prev) * (target - s) / (s - s_prev)
        z_new, ok = _newton(P, guess, shift=(1.0 - target) * shift0, max_iter=12, line_search=False)
        if not ok:
            z_new, ok = _newton(P, z, shift=(1.0 - target) * shift0, max_iter=30)
        if ok:
            z_prev, s_prev, z, s = z, s, z_new, target
            ds = min(ds * 2.0, 0.25)
        else:
            ds /= 4.0
            if ds < 1e-9:
                return z, False
    return z, True


#: Newton's further starts when the steady state found is one where the law grows on its own
OTHER_STARTS = (1.0, 0.5, 0.1, 10.0, 0.0)


def _grows(P, z) -> bool:
    """Whether the law's own dynamics grow at the root ``z``: an eigenvalue of the free states'
    Jacobian with a positive real part (an equilibrium the law leaves at the least disturbance)."""
    J = P.J(z)
    return bool(J.size and np.all(np.isfinite(J)) and np.linalg.eigvals(J).real.max() > 0)


def _relaxing(P, z) -> np.ndarray:
    """A root where the law relaxes, by Newton from multiples of ``z`` and a few constants; ``z``
    when there is none (``mu' = alpha (mu - 0.3)(mu - 0.5)`` started at 0.5, which it leaves at
    the least disturbance, instead of 0.3)."""
    starts = [f * z for f in (0.5, 1.5, 2.0, -1.0)] + [np.full_like(z, v) for v in OTHER_STARTS]
    for start in starts:
        other, ok = _newton(P, start)
        if ok and not _grows(P, other) and equilibrated_condition(P.J(other)[None])[0] < ROOT_CONDITION_LIMIT:
            return other
    return z


def steady_state(rates, jacobian, guess, fixed: dict | None = None) -> tuple[np.ndarray, str]:
    """Steady states ``x`` (n,) with ``rates(x)[free] = 0`` and the method that found them.

    ``rates(x)`` (n,) and ``jacobian(x)`` (n, n) of the full state vector; ``guess`` (n,);
    ``fixed``: index -> value of states held at a given value. Raises :class:`NoSteadyState`.
    """
    P = _Problem(rates, jacobian, guess, fixed or {})
    if not P.free.size:
        return P.x0, "given"
    z0 = P.x0[P.free]
    reached = []
    for name, method in (("newton", lambda z: _newton(P, z)), ("pseudo-transient", lambda z: _pseudo_transient(P, z)),
                         ("continuation", lambda z: _continuation(P, z)),
                         ("relaxation", lambda z: _limited_relaxation(P, z))):
        z, ok = method(z0.copy())
        if ok:
            z, ok = _newton(P, z)     # polish: the acceptance test is one final Newton step
        if ok:
            condition = float(equilibrated_condition(P.J(z)[None])[0])
            if condition < ROOT_CONDITION_LIMIT:
                return P.full(_relaxing(P, z) if _grows(P, z) else z), name
            # the evaluators' root rule (is_root_batch): a Newton that converges on a singular
            # Jacobian has found a point of a continuum (or an asymptote), not the steady state
            raise NoSteadyState(f"{name} reached |rate| {_norm(P.f(z)):.3g} where the Jacobian's equilibrated "
                                f"condition number is {condition:.3g} (limit {ROOT_CONDITION_LIMIT:.0e}): {NOT_A_ROOT}")
        reached.append(f"{name}: |rate| {_norm(P.f(z)):.3g}")
    raise NoSteadyState("; ".join(reached))


#: a root: the full Newton step there is below this, relative to 1 + max|x| (as at load,
#: :mod:`modelgen.symbolic.steady_start`)
ROOT_STEP_TOLERANCE = 1e-6
#: ... and the Jacobian, rows then columns scaled to a largest entry of 1, has an
#: infinity-norm condition number below this
ROOT_CONDITION_LIMIT = 1e12
NOT_A_ROOT = ("steady state is not a root (Newton stopped where the residual is small but its step does "
              "not vanish or the Jacobian is singular: an asymptote, not a steady state)")


def equilibrated_condition(jac: np.ndarray) -> np.ndarray:
    """Infinity-norm condition numbers (N,) of a stack of Jacobians ``jac`` (N, n, n) with
    every row, then every column, scaled to a largest entry of 1 (independent of the units of
    the equations and unknowns); inf where a row or column is zero or an entry is not finite.
    The generated C evaluators compute the same number (``model.c.j2``)."""
    jac = np.asarray(jac, dtype=np.float64)
    n_sets, n = jac.shape[0], jac.shape[-1]
    out = np.full(n_sets, np.inf)
    if n == 0:
        return np.ones(n_sets)
    with np.errstate(all="ignore"):
        rows = np.max(np.abs(jac), axis=2, keepdims=True)
        scaled = jac / rows
        cols = np.max(np.abs(scaled), axis=1, keepdims=True)
        scaled = scaled / cols
    ok = np.all(np.isfinite(scaled), axis=(1, 2)) & np.all(rows > 0, axis=(1, 2)) & np.all(cols > 0, axis=(1, 2))
    idx = np.flatnonzero(ok)
    try:       # every set at once: the same LAPACK inverse and reductions per set, so the same numbers
        inverse = np.linalg.inv(scaled[idx])
    except np.linalg.LinAlgError:      # a singular set among them: one by one, it stays inf
        return _conditions_one_by_one(scaled, idx, out)
    with np.errstate(all="ignore"):
        value = np.max(np.sum(np.abs(scaled[idx]), axis=2), axis=1) * np.max(np.sum(np.abs(inverse), axis=2), axis=1)
    out[idx] = np.where(np.isfinite(value), value, np.inf)
    return out


def _conditions_one_by_one(scaled: np.ndarray, idx: np.ndarray, out: np.ndarray) -> np.ndarray:
    """:func:`equilibrated_condition` of the sets ``idx`` of ``scaled`` one at a time into
    ``out`` (a singular one stays inf)."""
    for i in idx:
        try:
            inverse = np.linalg.inv(scaled[i])
        except np.linalg.LinAlgError:
            continue
        value = np.max(np.sum(np.abs(scaled[i]), axis=1)) * np.max(np.sum(np.abs(inverse), axis=1))
        out[i] = value if np.isfinite(value) else np.inf
    return out


def is_root_batch(x: np.ndarray, residual: np.ndarray, jac: np.ndarray) -> np.ndarray:
    """Whether each column of ``x`` (n, N), where Newton stopped, is a root and not an
    asymptote: the Jacobian ``jac`` (N, n, n) there is conditioned (:func:`equilibrated_condition`
    below :data:`ROOT_CONDITION_LIMIT`) and the full Newton step ``jac^-1 residual`` is below
    :data:`ROOT_STEP_TOLERANCE` (1 + max |x|). A residual that is only small because the
    state ran where the rates decay (``exp(mu)``, ``exp(-k mu**2)``) fails the step test."""
    x = np.asarray(x, dtype=np.float64)
    ok = np.all(np.isfinite(x), axis=0) & (equilibrated_condition(jac) < ROOT_CONDITION_LIMIT)
    idx = np.flatnonzero(ok)
    if idx.size:
        with np.errstate(all="ignore"):
            step = np.linalg.solve(jac[idx], residual[:, idx].T[..., None])[..., 0].T
        size = 1.0 + np.max(np.abs(x[:, idx]), axis=0, initial=0.0)
        ok[idx] = np.all(np.abs(step) <= ROOT_STEP_TOLERANCE * size, axis=0)
    return ok
