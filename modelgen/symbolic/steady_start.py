"""Where the numeric steady-state search starts: where the law is defined.

A model without a closed-form steady state is solved by Newton iteration per parameter
set (:mod:`modelgen.reference`, the generated evaluators), started from a guess that is an
expression of the parameters. The former guess linearised the residual at all zeros —
where a law with ``log(F_n)`` or ``F_n**0.5`` is not defined (``F_n = 0``), so Newton
never started. Here the steady state at the **default parameters** is found once, while
the model is derived, and serves as the guess:

1. the residual linearised at zero, when it is finite there and Newton converges from it
   (the former guess, kept for the laws it served);
2. otherwise by stages from the model's operating point: the mechanics without friction
   (the coefficient set to 0; defined at rest) give the coordinates and algebraic
   coordinates, hence the contact quantities; the law's rates solved for its states at
   those inputs (from a few starts); then Newton on the whole residual from there.

When neither gives a finite, converged steady state at the defaults — a root, where the
Jacobian is nonsingular and the full Newton step vanishes, not an asymptote such as
``exp(mu) -> 0`` as ``mu -> -inf`` (:func:`is_root`) — the model is
refused at load (:func:`default_steady_state` returns the reason).
"""

from __future__ import annotations

import numpy as np
import sympy as sp

# a root: the full Newton step there is below STEP_TOLERANCE (relative to 1 + max|x|) and the
# Jacobian's equilibrated condition number below CONDITION_LIMIT -- the rule every evaluator
# applies per parameter set (one definition, :mod:`modelgen.lawsim.steady`)
from ..lawsim.steady import ROOT_CONDITION_LIMIT as CONDITION_LIMIT
from ..lawsim.steady import ROOT_STEP_TOLERANCE as STEP_TOLERANCE
from ..lawsim.steady import equilibrated_condition, limited_relaxation

TOLERANCE = 1e-9
STATE_STARTS = (1.0, 0.5, 0.1, 10.0, 0.0)
ASYMPTOTE = ("Newton runs along an asymptote, not to a root: the residual only tends to zero while the "
             "state runs away, the full Newton step does not shrink or the Jacobian is singular there")


def _functions(rows, unknowns):
    f = sp.lambdify(unknowns, list(rows), modules="numpy")
    J = sp.lambdify(unknowns, sp.Matrix(rows).jacobian(unknowns).tolist(), modules="numpy")
    n, m = len(rows), len(unknowns)
    return (lambda x: _values(f, x, (n,)).ravel(), lambda x: _values(J, x, (n, m)).reshape(n, m))


def _values(fn, x, shape) -> np.ndarray:
    """``fn(*x)`` as :func:`_real`; NaN where Python's scalar arithmetic raises (a complex
    division by zero: ``1/sqrt(-F_n)`` at ``F_n = 0``), so Newton treats it as undefined."""
    try:
        return _real(fn(*x))
    except (ZeroDivisionError, OverflowError):
        return np.full(shape, np.nan)


def _real(values) -> np.ndarray:
    """float64 array; NaN where a value is complex (a law evaluated outside its domain)."""
    z = np.asarray(values, dtype=np.complex128)
    out = z.real.copy()
    out[np.abs(z.imag) > 1e-12 * np.maximum(1.0, np.abs(z.real))] = np.nan
    return out


def _newton(rows, unknowns, start) -> np.ndarray | None:
    """Damped Newton on ``rows`` (numbers and ``unknowns`` only) from ``start``; None when it
    does not converge to a finite root."""
    if not unknowns:
        return np.empty(0)
    f, J = _functions(rows, unknowns)
    x = np.asarray(start, dtype=np.float64).copy()
    with np.errstate(all="ignore"):
        r = f(x)
        if not np.all(np.isfinite(r)):
            return None
        scale = 1.0 + np.max(np.abs(x))
        for _ in range(100):
            if np.max(np.abs(r)) <= TOLERANCE * scale:
                return x
            jac = J(x)
            if not np.all(np.isfinite(jac)):
                return None
            step = np.linalg.lstsq(jac, -r, rcond=None)[0]
            t = 1.0
            for _ in range(30):
                trial = x + t * step
                r_trial = f(trial)
                if np.all(np.isfinite(r_trial)) and np.max(np.abs(r_trial)) < np.max(np.abs(r)):
                    break
                t /= 2
            else:
                return None
            x, r = trial, r_trial
            scale = 1.0 + np.max(np.abs(x))
    return x if np.max(np.abs(r)) <= TOLERANCE * scale else None


def is_root(f, J, x) -> bool:
    """Whether ``x`` (where the residual is already small) is a root and not an asymptote.

    A rate like ``exp(mu)`` decays towards zero only as ``mu -> -inf``: its residual gets as
    small as any tolerance while ``x`` runs away. At a simple root the Jacobian is nonsingular
    and the full Newton step is of the order of the residual over the Jacobian (tiny); along an
    asymptote the Jacobian decays with the residual and the step stays of order one.
    """
    if not np.all(np.isfinite(x)):
        return False
    with np.errstate(all="ignore"):
        jac = J(x)
        if not np.all(np.isfinite(jac)):
            return False
        if jac.size and not equilibrated_condition(jac[None])[0] < CONDITION_LIMIT:
            return False
        step = np.linalg.lstsq(jac, -f(x), rcond=None)[0] if jac.size else np.empty(0)
    return bool(np.all(np.abs(step) <= STEP_TOLERANCE * (1.0 + np.max(np.abs(x), initial=0.0))))


def _root(rows, unknowns, start) -> tuple[np.ndarray | None, bool]:
    """``(root, asymptote)``: Newton's root of ``rows`` from ``start`` when it passes
    :func:`is_root`; ``(None, True)`` when Newton converged to an asymptote."""
    x = _newton(rows, unknowns, start)
    if x is None or not unknowns:
        return x, False
    if is_root(*_functions(rows, unknowns), x):
        return x, False
    return None, True


def default_steady_state(residual: sp.Matrix, unknowns, defaults: dict, linear_guess: dict, n_mechanics: int,
                         frictionless: sp.Matrix, relaxes=None) -> tuple[dict | None, str, bool]:
    """``(steady state at the defaults {unknown: float}, "", from_linear_guess)``, or
    ``(None, why, False)``; ``from_linear_guess``: Newton converged from the linearisation at zero.

    residual: the steady-state residual (rows: coordinates, algebraic coordinates, law
    states) in the parameters and ``unknowns`` (the same order); defaults: parameter symbol
    -> value; linear_guess: the residual's linearisation at zero (unknown -> expression);
    n_mechanics: how many unknowns (and rows) are coordinates and algebraic coordinates;
    frictionless: the mechanics rows with the friction coefficient set to zero.
    ``relaxes(root)``: whether the friction law's own dynamics relax at a root; a root where
    they grow (no operating point a brake stays at) is replaced by one where they relax,
    searched from the law-state starts of the second stage, when there is one.
    """
    found, why, linear = _default_root(residual, list(unknowns), defaults, linear_guess, n_mechanics, frictionless)
    if found is None or relaxes is None or relaxes(found):
        return found, why, linear
    other = _relaxing_root(residual.xreplace(defaults), list(unknowns), n_mechanics, frictionless.xreplace(defaults),
                           found, relaxes)
    return (other, "", False) if other is not None else (found, why, linear)


def _relaxing_root(at, unknowns, n_mechanics: int, frictionless, found: dict, relaxes) -> dict | None:
    """A root of ``at`` where the law relaxes, from the mechanics at rest and law-state starts
    (:data:`STATE_STARTS` and multiples of the root ``found``'s states); None without one."""
    mech, law = unknowns[:n_mechanics], unknowns[n_mechanics:]
    rest = _newton(frictionless, mech, np.zeros(len(mech)))
    if rest is None or not law:
        return None
    states0 = np.array([found[u] for u in law])
    starts = [np.full(len(law), v) for v in STATE_STARTS] + [f * states0 for f in (0.5, 1.5, 2.0, -1.0)]
    law_rows = at[n_mechanics:, :].xreplace(dict(zip(mech, rest)))
    for start in starts:
        states, _ = _root(law_rows, law, start)
        if states is None:
            continue
        x, _ = _root(at, unknowns, np.concatenate([rest, states]))
        if x is not None and relaxes(dict(zip(unknowns, x))):
            return dict(zip(unknowns, x))
    return None


def _law_starts(law_rows, law: list):
    """Starts of the law states' Newton at the mechanics' rest: :data:`STATE_STARTS`, then the
    state reached from 1 by the limited relaxation along the law's own rates (the fits' and
    simulate's start, :func:`modelgen.lawsim.steady.limited_relaxation`), which crosses a flat
    tail where Newton from every constant runs away (``z' = -a (z + tanh(z)/2 - z2 v_r)/(1 +
    (z - z2 v_r)^4)`` at z2 v_r = 5, root 4.5001)."""
    for value in STATE_STARTS:
        yield np.full(len(law), value)
    if law:
        relaxed, _ = limited_relaxation(*_functions(law_rows, law), np.ones(len(law)))
        yield relaxed


def _default_root(residual: sp.Matrix, unknowns: list, defaults: dict, linear_guess: dict, n_mechanics: int,
                  frictionless: sp.Matrix) -> tuple[dict | None, str, bool]:
    """:func:`default_steady_state` before the law's relaxation is judged."""
    at = residual.xreplace(defaults)
    start = [sp.sympify(linear_guess.get(u, 0)).xreplace(defaults) for u in unknowns]
    try:
        start = np.array([complex(sp.N(v)).real if not sp.sympify(v).free_symbols else np.nan for v in start])
    except (TypeError, ValueError):
        start = np.full(len(unknowns), np.nan)
    asymptote = False
    if np.all(np.isfinite(start)):
        x, asymptote = _root(at, unknowns, start)
        if x is not None:
            return dict(zip(unknowns, x)), "", True
    mech, law = unknowns[:n_mechanics], unknowns[n_mechanics:]
    rest = _newton(frictionless.xreplace(defaults), mech, np.zeros(len(mech)))
    if rest is None:
        return None, "the mechanics without friction have no steady state at the default parameters", False
    law_rows = at[n_mechanics:, :].xreplace(dict(zip(mech, rest)))
    for start in _law_starts(law_rows, law):
        states, away = _root(law_rows, law, start)
        asymptote |= away
        if states is None:
            continue
        x, away = _root(at, unknowns, np.concatenate([rest, states]))
        asymptote |= away
        if x is not None:
            return dict(zip(unknowns, x)), "", False
    why = ASYMPTOTE if asymptote else ("Newton from the mechanics at rest and the law's states there does not "
                                       "converge to a finite value")
    return None, f"the steady state is not finite at the default parameters ({why})", False
