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


#: the most roots :func:`relaxing_roots` collects at the defaults (relaxing or not)
MAX_ROOTS = 8
#: law-state multiples of the root found that :func:`relaxing_roots` also starts from
STATE_FACTORS = (0.5, 1.5, 2.0, -1.0)


def relaxing_roots(residual: sp.Matrix, unknowns, defaults: dict, found: dict, n_mechanics: int, relaxes,
                   valid=None) -> list[dict]:
    """Every root of the steady-state residual at the defaults where the friction law relaxes
    and the validity conditions hold (``valid(root)``), ``found`` (the evaluators' root at the
    defaults) first: ``[found]`` when it is the only one, [] when ``found`` itself grows.

    Newton without a closed form reaches one root; a law with several relaxing steady states
    (``-alpha ((mu - 0.5)^3 - 0.04 (mu - 0.5)) + 0.001 alpha tanh(10 mu v_r)``: 0.31386 and
    0.71149 relaxing, 0.47459 growing) was solved at one of them without a word. The other roots are searched by
    **deflated Newton** (Farrell, Birkisson and Funke 2015): Newton on ``m(x) f(x)`` with
    ``m = prod_i (1/|x - r_i|^2 + 1)`` over the roots ``r_i`` known so far (each step the
    Newton step ``u`` scaled by ``1/(1 - u . grad log m)``), which cannot converge to a known
    root again; from beside ``found`` (its law states moved by 1 % of 1 + |state|, either way)
    and from the law-state starts (:data:`STATE_STARTS`, multiples :data:`STATE_FACTORS` of
    ``found``'s states), the mechanics at ``found``, each start repeated until it reaches no
    new root, at most :data:`MAX_ROOTS` roots. Each root is polished
    by Newton and must pass :func:`is_root` (a root, not an asymptote)."""
    unknowns = list(unknowns)
    if relaxes is None or not relaxes(found):
        return []
    f, J = _functions(residual.xreplace(defaults), unknowns)
    x0 = np.array([float(found[u]) for u in unknowns])
    law0 = x0[n_mechanics:]
    near = [law0 + k * 0.01 * (1.0 + np.abs(law0)) for k in (1.0, -1.0)]     # beside found, not on it
    starts = [np.concatenate([x0[:n_mechanics], s]) for s in
              near + [np.full(law0.size, v) for v in STATE_STARTS] + [k * law0 for k in STATE_FACTORS]]
    roots, kept = [x0], [dict(found)]
    for start in starts if law0.size else []:
        while len(roots) < MAX_ROOTS:
            x = _deflated_newton(f, J, start, roots)
            if x is None or not is_root(f, J, x) or any(_same(x, r) for r in roots):
                break
            roots.append(x)
            root = dict(zip(unknowns, x))
            if relaxes(root) and (valid is None or valid(root)):
                kept.append(root)
    return kept


def _same(x, root) -> bool:
    return bool(np.all(np.abs(x - root) <= 1e-7 * (1.0 + np.abs(root))))


def _deflation(x, roots) -> tuple[float, np.ndarray]:
    """``(m(x), grad log m(x))`` of the deflation ``m = prod_i (1/|e_i|^2 + 1)``, ``e_i = (x - r_i)
    / (1 + |r_i|)`` (each unknown on its root's scale)."""
    m, eta = 1.0, np.zeros_like(x)
    for r in roots:
        scale = 1.0 + np.abs(r)
        e = (x - r) / scale
        n2 = float(e @ e)
        if n2 == 0.0:
            return np.inf, eta
        m *= 1.0 / n2 + 1.0
        eta += -2.0 * e / scale / (n2 * (1.0 + n2))
    return m, eta


def _deflated_newton(f, J, start, roots, max_iter: int = 100) -> np.ndarray | None:
    """Newton on the deflated residual ``m(x) f(x)`` (:func:`_deflation`) from ``start``, with a
    backtracking line search on ``m |f|``; then plain Newton polishes the point. None when it
    stops (not finite, no decrease, no convergence)."""
    x = np.asarray(start, dtype=np.float64).copy()
    with np.errstate(all="ignore"):
        r = f(x)
        m, eta = _deflation(x, roots)
        for _ in range(max_iter):
            if not (np.all(np.isfinite(r)) and np.isfinite(m)):
                return None
            if np.max(np.abs(r), initial=0.0) <= TOLERANCE * (1.0 + np.max(np.abs(x), initial=0.0)):
                return _polished(f, J, x)
            jac = J(x)
            if not np.all(np.isfinite(jac)):
                return None
            u = np.linalg.lstsq(jac, -r, rcond=None)[0]
            denominator = 1.0 - float(eta @ u)
            step = u / denominator if denominator != 0.0 else u
            norm, t = m * np.max(np.abs(r)), 1.0
            for _ in range(30):
                trial = x + t * step
                r_trial = f(trial)
                m_trial, eta_trial = _deflation(trial, roots)
                if np.all(np.isfinite(r_trial)) and m_trial * np.max(np.abs(r_trial)) < norm:
                    break
                t /= 2
            else:
                return None
            x, r, m, eta = trial, r_trial, m_trial, eta_trial
    return None


def _polished(f, J, x, steps: int = 3) -> np.ndarray | None:
    """A few full Newton steps from ``x`` (near a root); None when a value is not finite."""
    for _ in range(steps):
        jac, r = J(x), f(x)
        if not (np.all(np.isfinite(jac)) and np.all(np.isfinite(r))):
            return None
        x = x - np.linalg.lstsq(jac, r, rcond=None)[0]
    return x if np.all(np.isfinite(x)) else None
