"""Where a fitted law is physical: the law file's ``[admissible]`` region.

A law file declares parameter bounds, conditions on the parameters and whether the law's
own dynamics must relax (``relax = true``: every eigenvalue of the Jacobian of its rates
with respect to its states negative at the operating point). The Jacobian is derived
symbolically from the law (``FrictionLaw.admissible["jacobian"]``); nothing here knows a
particular law. :func:`violations` lists what a parameter set breaks, in words;
:func:`law_eigenvalue` is the largest real part of the law's own eigenvalues.

Everything is evaluated with functions lambdified once per process and law.
"""

from __future__ import annotations

import math

import numpy as np

_FUNCTIONS: dict = {}
_KEYS: dict = {}   # id(law) -> (law, key): the printed key once per law object, not per call


def _key(law) -> tuple:
    """The cache key of ``law``: its name and printed expressions (printing a sympy matrix
    costs milliseconds, so it is done once per law object)."""
    held = _KEYS.get(id(law))
    if held is not None and held[0] is law:
        return held[1]
    spec = law.admissible or {}
    key = (law.name, tuple(str(p) for p in law.params), str(law.rates), str(spec.get("jacobian")),
           tuple((reason, str(expr)) for reason, expr in spec.get("conditions", [])))
    if len(_KEYS) > 256:
        _KEYS.clear()
    _KEYS[id(law)] = (law, key)
    return key


def _functions(law):
    """``(conditions, jacobian, rates)`` numpy functions of the sympy law (cached)."""
    import sympy as sp

    spec = law.admissible or {}
    key = _key(law)
    if key not in _FUNCTIONS:
        params = list(law.params)
        args = params + list(law.inputs) + list(law.states)
        conditions = [(reason, sp.lambdify(params, expr, modules="numpy"))
                      for reason, expr in spec.get("conditions", [])]
        jac = spec.get("jacobian")
        jacobian = sp.lambdify(args, jac.tolist(), modules="numpy") if jac is not None and jac.rows else None
        depends = bool(jac is not None and jac.rows and jac.free_symbols & set(law.states))
        rates = sp.lambdify(args, list(law.rates), modules="numpy") if depends else None
        _FUNCTIONS[key] = (conditions, jacobian, rates)
    return _FUNCTIONS[key]


def declared(law) -> bool:
    """Whether the law declares an admissible region (bounds, conditions or relax)."""
    spec = getattr(law, "admissible", None) or {}
    return bool(spec.get("bounds") or spec.get("conditions") or spec.get("relax"))


def _steady_states(law, p: list, u: list, start: np.ndarray, rates) -> np.ndarray:
    """The law's steady state at the inputs ``u`` by Newton from ``start`` (the start itself
    when Newton does not converge)."""
    from scipy.optimize import root

    def f(x):
        return np.asarray(rates(*p, *u, *x), dtype=np.float64)

    with np.errstate(all="ignore"):
        sol = root(f, start, method="hybr")
    return sol.x if sol.success and np.all(np.isfinite(sol.x)) else start


def law_eigenvalue(law, params: dict, inputs: dict, states: dict | None = None) -> float:
    """Largest real part (1/s) of the eigenvalues of d(rates)/d(states) at ``inputs`` (name ->
    value) and the law's steady state there (started from ``states``, else 1); NaN for a law
    without states or where it is not finite."""
    _, jacobian, rates = _functions(law)
    if jacobian is None:
        return float("nan")
    p = [float(params.get(str(s), np.nan)) for s in law.params]
    u = [float(inputs.get(str(s), np.nan)) for s in law.inputs]
    x = np.array([float((states or {}).get(str(s), 1.0)) for s in law.states])
    if rates is not None:
        x = _steady_states(law, p, u, x, rates)
    with np.errstate(all="ignore"):
        J = np.array(jacobian(*p, *u, *x), dtype=np.float64)
    if not np.all(np.isfinite(J)):
        return float("nan")
    return float(np.max(np.linalg.eigvals(J).real))


def violations(law, params: dict, inputs: dict | None = None, states: dict | None = None,
               skip: tuple = ()) -> list[str]:
    """What ``params`` (name -> value, the law's units) break of the law's admissible region,
    one phrase each (empty: admissible). ``inputs``: the operating point of the relax
    check (name -> value); ``skip``: parameters not checked (held fixed)."""
    spec = getattr(law, "admissible", None) or {}
    out = []
    for name, (lo, hi) in spec.get("bounds", {}).items():
        value = float(params.get(name, np.nan))
        if name in skip or not math.isfinite(value):
            continue
        if value < lo:
            out.append(f"{name} = {value:.4g} < {lo:g}")
        elif value > hi:
            out.append(f"{name} = {value:.4g} > {hi:g}")
    conditions, _, _ = _functions(law)
    values = [float(params.get(str(s), np.nan)) for s in law.params]
    for reason, fn in conditions:
        with np.errstate(all="ignore"):
            ok = float(fn(*values)) > 0
        if not ok:
            out.append(reason)
    if spec.get("relax") and inputs is not None:
        lam = law_eigenvalue(law, params, inputs, states)
        if not lam < 0:
            out.append(f"the law's own dynamics do not relax (largest eigenvalue of its state Jacobian "
                       f"{lam:+.3g} 1/s at the mean inputs)")
    return out


def project(law, params: dict) -> dict:
    """A start inside the bounds: parameters outside them replaced by their defaults."""
    spec = getattr(law, "admissible", None) or {}
    out = dict(params)
    for name, (lo, hi) in spec.get("bounds", {}).items():
        value = out.get(name, np.nan)
        if not (math.isfinite(value) and lo <= value <= hi):
            out[name] = law.defaults.get(name, value)
    return out


def outside(law, params: dict, signs_only: bool = False) -> list[str]:
    """What the law parameters ``params`` (name -> float or (N,), the law's units) break of
    the law's declared bounds and conditions, per set: a list of N phrases ("" inside; the
    relax check needs an operating point and is not made here). Parameters not given are
    the law's defaults. ``signs_only``: only bounds at 0 (a parameter's sign), which hold in
    model units as in the law's since the similarity factors are positive — for values
    given in model units."""
    spec = getattr(law, "admissible", None) or {}
    names = [str(s) for s in law.params]
    n = max([np.size(v) for v in params.values()] or [1])
    values = {k: np.broadcast_to(np.asarray(params.get(k, law.defaults.get(k, np.nan)), dtype=np.float64), (n,))
              for k in names}
    out = np.full(n, "", dtype=object)
    for name, (lo, hi) in spec.get("bounds", {}).items():
        value = values.get(name)
        if value is None or (signs_only and 0.0 not in (lo, hi)):
            continue
        for i in np.flatnonzero((out == "") & (value < lo)):
            out[i] = f"{name} = {value[i]:.4g} < {lo:g}"
        for i in np.flatnonzero((out == "") & (value > hi)):
            out[i] = f"{name} = {value[i]:.4g} > {hi:g}"
    if spec.get("conditions") and not signs_only:
        conditions, _, _ = _functions(law)
        for reason, fn in conditions:
            with np.errstate(all="ignore"):
                held = np.broadcast_to(np.asarray(fn(*[values[k] for k in names]), dtype=np.float64), (n,))
            out[(out == "") & ~(held > 0) & np.all([np.isfinite(values[k]) for k in names], axis=0)] = reason
    return [str(x) for x in out]


def refuse_given(law, given: dict, option: str = "--set") -> None:
    """Refuse user-given law parameter values (name -> float, model units) of the wrong sign
    for the law's declared admissible bounds: one line naming ``option`` and the parameter
    (a UserError, exit 2)."""
    from ..errors import UserError

    mine = {k: float(v) for k, v in given.items() if k in {str(s) for s in law.params}}
    if not mine:
        return
    why = outside(law, mine, signs_only=True)[0]
    if why:
        name = why.split(" ", 1)[0] if why.split(" ", 1)[0] in mine else next(iter(mine))
        raise UserError(f"{option} {name}={mine[name]:g}: outside the admissible region of the friction law "
                        f"{law.name!r} ({why}); the law file's [admissible] declares where it is physical")
