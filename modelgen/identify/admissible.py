"""Where a fitted law is physical: the law file's ``[admissible]`` region.

A law file declares parameter bounds, conditions on the parameters and whether the law's
own dynamics must relax (``relax = true``: every eigenvalue of the Jacobian of its rates
with respect to its states negative at the operating point). The Jacobian is derived
symbolically from the law (``FrictionLaw.admissible["jacobian"]``); nothing here knows a
particular law. :func:`violations` lists what a parameter set breaks, in words;
:func:`law_eigenvalue` is the largest real part of the law's own eigenvalues.

Everything is evaluated with the functions lambdified once per law with its facts
(:class:`modelgen.lawsim.facts.LawFacts`: cached with the derivation, no sympy on a warm run).
"""

from __future__ import annotations

import math

import numpy as np

def _facts(law):
    """The law's sympy-free facts (:func:`modelgen.lawsim.facts.facts_of`): its names, region
    and the functions lambdified once from its expressions."""
    from ..lawsim.facts import facts_of

    return facts_of(law)


def _functions(law):
    """``(conditions, jacobian, rates)`` numpy functions of the law (built once with its facts)."""
    fns = _facts(law).functions
    return fns["conditions"], fns["jacobian"], fns["relax_rates"]


def _region(law) -> dict:
    """The ``[admissible]`` bounds, relax and number of conditions of the law."""
    return _facts(law).admissible_plain


def table(law) -> bool:
    """Whether the law file declares an admissible region (``[admissible]`` bounds, conditions
    or relax)."""
    spec = _region(law)
    return bool(spec["bounds"] or spec["n_conditions"] or spec["relax"])


def bounds(law) -> dict:
    """The ``[admissible]`` bounds of the law: parameter name -> (lo, hi) (empty when it
    declares none)."""
    return {k: (float(lo), float(hi)) for k, (lo, hi) in _region(law)["bounds"].items()}


def _bare_coefficient(law) -> str | None:
    """The parameter that is the law's coefficient of friction itself (Coulomb's ``mu``), or
    None."""
    facts = _facts(law)
    name = facts.coefficient_text
    return name if name in set(facts.parameter_names) else None


def declared(law) -> bool:
    """Whether :func:`outside` has anything to check for ``law``: its declared region
    (:func:`table`) or a parameter that is its coefficient of friction, which every law holds
    to :func:`coefficient_range` whatever its file declares."""
    facts = _facts(law)
    spec = facts.admissible_plain
    return bool(spec["bounds"] or spec["n_conditions"] or spec["relax"]) \
        or facts.coefficient_text in set(facts.parameter_names)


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
    facts = _facts(law)
    p = [float(params.get(s, np.nan)) for s in facts.parameter_names]
    u = [float(inputs.get(s, np.nan)) for s in facts.input_names]
    x = np.array([float((states or {}).get(s, 1.0)) for s in facts.state_names])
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
    spec = _region(law)
    out = beyond_bounds(law, params, skip)
    conditions, _, _ = _functions(law)
    values = [float(params.get(s, np.nan)) for s in _facts(law).parameter_names]
    for reason, fn in conditions:
        with np.errstate(all="ignore"):
            ok = float(fn(*values)) > 0
        if not ok:
            out.append(reason)
    if spec["relax"] and inputs is not None:
        lam = law_eigenvalue(law, params, inputs, states)
        if not lam < 0:
            out.append(f"the law's own dynamics do not relax (largest eigenvalue of its state Jacobian "
                       f"{lam:+.3g} 1/s at the mean inputs)")
    return out


def project(law, params: dict) -> dict:
    """A start inside the bounds: parameters outside them replaced by their defaults."""
    out = dict(params)
    for name, (lo, hi) in _region(law)["bounds"].items():
        value = out.get(name, np.nan)
        if not (math.isfinite(value) and lo <= value <= hi):
            out[name] = law.defaults.get(name, value)
    return out


def beyond_bounds(law, params: dict, skip: tuple = ()) -> list[str]:
    """Each finite parameter of ``params`` (name -> float, the law's units) outside the law's
    ``[admissible]`` bounds, as a phrase (``"beta = -1009 < 0"``), in the bounds' order; a
    parameter not given or not determined (NaN), or in ``skip``, is not judged (the bounds
    part of :func:`violations`)."""
    out = []
    for name, (lo, hi) in _region(law)["bounds"].items():
        value = float(params.get(name, np.nan))
        if name in skip or not math.isfinite(value):
            continue
        if value < lo:
            out.append(f"{name} = {value:.4g} < {lo:g}")
        elif value > hi:
            out.append(f"{name} = {value:.4g} > {hi:g}")
    return out


def _mark_range(out: np.ndarray, value: np.ndarray, lo: float, hi: float, what: str) -> None:
    """``out[i] = "<what> = <value> < lo"`` (or ``> hi``) where ``value[i]`` leaves [lo, hi] and
    ``out[i]`` is still "" (in place)."""
    for i in np.flatnonzero((out == "") & (value < lo)):
        out[i] = f"{what} = {value[i]:.4g} < {lo:g}"
    for i in np.flatnonzero((out == "") & (value > hi)):
        out[i] = f"{what} = {value[i]:.4g} > {hi:g}"


def outside(law, params: dict, signs_only: bool = False) -> list[str]:
    """What the law parameters ``params`` (name -> float or (N,), the law's units) break of
    the law's declared bounds and conditions, per set: a list of N phrases ("" inside; the
    relax check needs an operating point and is not made here). Parameters not given are
    the law's defaults. ``signs_only``: only bounds at 0 (a parameter's sign), which hold in
    model units as in the law's since the similarity factors are positive — for values
    given in model units."""
    spec = _region(law)
    names = list(_facts(law).parameter_names)
    n = max([np.size(v) for v in params.values()] or [1])
    values = {k: np.broadcast_to(np.asarray(params.get(k, law.defaults.get(k, np.nan)), dtype=np.float64), (n,))
              for k in names}
    out = np.full(n, "", dtype=object)
    for name, (lo, hi) in spec["bounds"].items():
        value = values.get(name)
        if value is not None and not (signs_only and 0.0 not in (lo, hi)):
            _mark_range(out, value, lo, hi, name)
    if spec["n_conditions"] and not signs_only:
        conditions, _, _ = _functions(law)
        for reason, fn in conditions:
            with np.errstate(all="ignore"):
                held = np.broadcast_to(np.asarray(fn(*[values[k] for k in names]), dtype=np.float64), (n,))
            out[(out == "") & ~(held > 0) & np.all([np.isfinite(values[k]) for k in names], axis=0)] = reason
    bare = _bare_coefficient(law)
    if bare is not None:     # the coefficient is dimensionless: its range holds in model units too
        _mark_range(out, values[bare], *coefficient_range(law), f"the coefficient of friction {bare}")
    return [str(x) for x in out]


def refuse_given(law, given: dict, option: str = "--set") -> None:
    """Refuse user-given law parameter values (name -> float, model units) of the wrong sign
    for the law's declared admissible bounds, or a coefficient of friction given as a
    parameter outside :func:`coefficient_range` (any law): one line naming ``option`` and the
    parameter (a UserError, exit 2)."""
    from ..errors import UserError

    mine = {k: float(v) for k, v in given.items() if k in set(_facts(law).parameter_names)}
    if not mine:
        return
    why = outside(law, mine, signs_only=True)[0]
    bare = _bare_coefficient(law)
    if why and bare in mine and why.startswith("the coefficient of friction"):
        lo, hi = coefficient_range(law)
        raise UserError(f"{option} {bare}={mine[bare]:g}: {why}: a coefficient of friction lies in "
                        f"[{lo:g}, {hi:g}] (the friction law {law.name!r}, whatever its [admissible] declares)")
    if why:
        name = why.split(" ", 1)[0] if why.split(" ", 1)[0] in mine else next(iter(mine))
        raise UserError(f"{option} {name}={mine[name]:g}: outside the admissible region of the friction law "
                        f"{law.name!r} ({why}); the law file's [admissible] declares where it is physical")


# --- what every friction law must meet, declared region or not --------------------------

def coefficient_range(law) -> tuple[float, float]:
    """The values a coefficient of friction may take: the law file's ``[fit] ranges
    coefficient``, else the measurement reader's physical range [0, 2]."""
    from modelgen.symbolic.spec import COEFFICIENT_KEY, COEFFICIENT_RANGE

    ranges = getattr(getattr(law, "fit", None), "ranges", None) or {}
    lo, hi = ranges.get(COEFFICIENT_KEY, COEFFICIENT_RANGE)
    return float(lo), float(hi)


def _coefficient_functions(law):
    """``(coefficient, rates, names)`` numpy functions of (params, inputs, states) and those
    names (built once with the law's facts; rates None for a law without states; coefficient
    None when it uses other symbols)."""
    facts = _facts(law)
    names = (facts.parameter_names, facts.input_names, facts.state_names)
    return facts.functions["coefficient"], facts.functions["rates"], names


def _column(values, k: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(values, dtype=np.float64), (k,))


def _batched_steady(law, rates, p: list, u: list, x0: np.ndarray, iterations: int = 30,
                    groups: np.ndarray | None = None) -> np.ndarray:
    """The law's steady states (n_states, K) at K input points ``u`` (n_inputs lists of (K,)) by
    damped Newton from ``x0`` (n_states, K), every point at once with the law's symbolic
    Jacobian; NaN at a point where it does not converge or stops at a point that is not a root
    (:func:`modelgen.lawsim.steady.is_root_batch`: the rates decay along an asymptote, or their
    Jacobian is singular there).

    ``groups`` (K,) ints 0..G-1 (None: one group): the points of G independent problems
    (:func:`steady_coefficients_many`: one application's parameters ``p``, given per point,
    and points each), each iterating exactly as it would alone: a group stops when every one
    of its points has converged, the others go on (a singular Newton matrix: the
    pseudo-inverse for its group's points, as alone)."""
    _, jacobian, _ = _functions(law)
    n, k = x0.shape
    if jacobian is None:
        return np.full((n, k), np.nan)
    x = x0.copy()
    gid = np.zeros(k, dtype=np.int64) if groups is None else np.asarray(groups, dtype=np.int64)
    n_groups = int(gid.max()) + 1 if k else 0

    def residual(z):
        return np.array([_column(f, k) for f in rates(*p, *u, *z)])

    def small(z, g):
        return np.abs(g) <= np.maximum(1e-8 * (1.0 + np.abs(z)), 1e-8)

    f = residual(x)
    for _ in range(iterations):
        done = np.ones(n_groups, dtype=bool)
        np.logical_and.at(done, gid, np.all(small(x, f), axis=0))
        live = ~done[gid]
        if not live.any():
            break
        J = np.array([[_column(v, k) for v in row] for row in jacobian(*p, *u, *x)]).transpose(2, 0, 1)
        ok = np.all(np.isfinite(J), axis=(1, 2)) & np.all(np.isfinite(f), axis=0) & live
        trial, g = _damped_step(residual, x, f, _newton_step(J, f, ok, gid), ok)
        x, f = np.where(live, trial, x), np.where(live, g, f)
    converged = np.all(np.isfinite(x), axis=0) & np.all(small(x, f), axis=0)
    converged &= _roots(jacobian, residual, p, u, x, k)
    x[:, ~converged] = np.nan
    return x


def _newton_step(J: np.ndarray, f: np.ndarray, ok: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """The Newton step (n, K) ``-J⁻¹ f`` at the points ``ok`` (zero elsewhere); where a matrix
    is singular, by the pseudo-inverse for every point of its group (``groups`` (K,), as
    :func:`_batched_steady` takes them: the step each group takes alone)."""
    dx = np.zeros_like(f)
    if not ok.any():
        return dx
    try:
        dx[:, ok] = -np.linalg.solve(J[ok], f[:, ok].T[..., None])[..., 0].T
        return dx
    except np.linalg.LinAlgError:
        pass
    for g in np.unique(groups[ok]):
        mine = ok & (groups == g)
        try:
            dx[:, mine] = -np.linalg.solve(J[mine], f[:, mine].T[..., None])[..., 0].T
        except np.linalg.LinAlgError:
            dx[:, mine] = -np.einsum("kij,jk->ik", np.linalg.pinv(J[mine]), f[:, mine])
    return dx


def _damped_step(residual, x: np.ndarray, f: np.ndarray, dx: np.ndarray, ok: np.ndarray):
    """``(x + s dx, residual there)`` with the step ``s`` halved (at most 20 times, per point
    ``ok``) where it does not lower |f| (a log argument stepped below 0)."""
    step = np.ones(x.shape[1])
    for _ in range(20):
        trial = x + step * dx
        g = residual(trial)
        worse = ~(np.sum(g ** 2, axis=0) <= np.sum(f ** 2, axis=0)) & (step > 1e-6) & ok
        if not worse.any():
            break
        step[worse] *= 0.5
    return trial, g


def _roots(jacobian, residual, p: list, u: list, x: np.ndarray, k: int) -> np.ndarray:
    """Whether each of the ``k`` points ``x`` (n_states, k) where the rates are small is a root
    and not an asymptote (:func:`modelgen.lawsim.steady.is_root_batch`), judged one Newton step
    further on (a slow law's small Jacobian makes the step at a tolerance-sized rate large; at a
    root one more step shrinks it quadratically, along an asymptote it stays)."""
    from ..lawsim.steady import ROOT_CONDITION_LIMIT, equilibrated_condition, is_root_batch

    def jac(z):
        return np.array([[_column(v, k) for v in row] for row in jacobian(*p, *u, *z)]).transpose(2, 0, 1)

    J = jac(x)
    ok = np.all(np.isfinite(x), axis=0) & (equilibrated_condition(J) < ROOT_CONDITION_LIMIT)
    z = x.copy()
    idx = np.flatnonzero(ok)
    if idx.size:
        z[:, idx] -= np.linalg.solve(J[idx], residual(x)[:, idx].T[..., None])[..., 0].T
    return ok & is_root_batch(z, residual(z), jac(z))


def steady_coefficients(law, params: dict, inputs: dict, states: dict | None = None) -> np.ndarray:
    """The law's coefficient of friction (K,) at its steady state for each of K input points
    (``inputs``: name -> (K,) or a number; Newton from ``states``, else 1 for each state);
    NaN where the steady state is not found or the coefficient is not finite there."""
    coefficient, rates, (pnames, unames, snames) = _coefficient_functions(law)
    k = max([np.size(v) for v in inputs.values()] or [1])
    if coefficient is None:
        return np.full(k, np.nan)
    p = [float(params.get(s, law.defaults.get(s, np.nan))) for s in pnames]
    u = [_column(inputs.get(s, np.nan), k) for s in unames]
    x = np.array([_column(float((states or {}).get(s, 1.0)), k) for s in snames]).reshape(-1, k)
    return _steady_values(law, coefficient, rates, p, u, x, k, snames)


def _steady_values(law, coefficient, rates, p: list, u: list, x: np.ndarray, k: int, snames,
                   groups: np.ndarray | None = None) -> np.ndarray:
    """The real coefficient (k,) at the steady states from ``x`` (NaN where not found, complex
    or not finite): :func:`steady_coefficients` after its arguments (``groups``:
    :func:`_batched_steady`'s)."""
    with np.errstate(all="ignore"):
        if rates is not None:
            x = _batched_steady(law, rates, p, u, x, groups=groups)
        value = np.asarray(coefficient(*p, *u, *x), dtype=np.complex128) if x.size or not snames \
            else np.full(k, np.nan)
    value = np.broadcast_to(value, (k,))
    real = value.real.copy()
    real[(value.imag != 0) | ~np.isfinite(real)] = np.nan
    return real


def steady_coefficients_many(law, jobs: list) -> list | None:
    """:func:`steady_coefficients` of several parameter sets, each at its own input points:
    ``jobs`` a list of ``(params, inputs, states)``; the list of their results, computed
    together (one Newton iteration over every point of every job, each job stopping as it
    would alone, a singular Newton matrix by the pseudo-inverse for its job: the same numbers
    as one by one), or None where the root test's solve raises (as :func:`steady_coefficients`
    then does for some job: solve them one by one). The fit's check of a group of
    applications (:func:`modelgen.identify.fit._steady_checks`): alone, the Python around the
    iteration costs more than its arithmetic (some twenty points per application)."""
    coefficient, rates, (pnames, unames, snames) = _coefficient_functions(law)
    sizes = [max([np.size(v) for v in inputs.values()] or [1]) for _, inputs, _ in jobs]
    if coefficient is None:
        return [np.full(k, np.nan) for k in sizes]
    if not jobs:
        return []
    k = int(sum(sizes))
    groups = np.repeat(np.arange(len(jobs)), sizes)
    p = [np.repeat([float(params.get(s, law.defaults.get(s, np.nan))) for params, _, _ in jobs], sizes)
         for s in pnames]
    u = [np.concatenate([_column(inputs.get(s, np.nan), m) for (_, inputs, _), m in zip(jobs, sizes)])
         for s in unames]
    x = np.array([np.concatenate([_column(float((states or {}).get(s, 1.0)), m)
                                  for (_, _, states), m in zip(jobs, sizes)]) for s in snames]).reshape(-1, k)
    try:
        values = _steady_values(law, coefficient, rates, p, u, x, k, snames, groups)
    except np.linalg.LinAlgError:
        return None
    return np.split(values, np.cumsum(sizes)[:-1])


def steady_coefficient(law, params: dict, inputs: dict, states: dict | None = None) -> float:
    """:func:`steady_coefficients` at one input point (name -> value)."""
    return float(steady_coefficients(law, params, inputs, states)[0])


def steady_points(inputs: dict | None) -> dict | None:
    """The input points (name -> (K,)) at which :func:`unphysical` takes the steady coefficient
    of ``inputs`` (its argument): those where every input is finite; None when it takes none
    (no inputs, or the first point, the mean inputs, not finite)."""
    if inputs is None:
        return None
    points = {k: np.atleast_1d(np.asarray(v, dtype=np.float64)) for k, v in inputs.items()}
    k = max([v.size for v in points.values()] or [1])
    finite = np.all([np.broadcast_to(np.isfinite(v), (k,)) for v in points.values()], axis=0) if points \
        else np.ones(k, dtype=bool)
    if not finite[0]:
        return None
    return {name: np.broadcast_to(v, (k,))[finite] for name, v in points.items()}


def unphysical(law, params: dict, inputs: dict, states: dict | None = None, along=None,
               steady: np.ndarray | None = None) -> list[str]:
    """What a fitted law breaks of what every friction law must meet, whatever its file
    declares: its coefficient of friction finite and within :func:`coefficient_range`
    along the application (``along``: the fitted coefficient at the application's samples)
    and at its steady state at every input point of ``inputs`` (name -> (K,): first the
    application's mean inputs, where it must be finite, then inputs it visited, where it may
    be undefined but not finite outside the range; ``states``: a start for the steady
    state; ``steady``: the steady coefficients at :func:`steady_points` of ``inputs`` computed
    already, :func:`steady_coefficients_many`). One phrase each (empty: physical)."""
    lo, hi = coefficient_range(law)
    out = []
    if along is not None and np.size(along):
        a = np.asarray(along, dtype=np.float64)
        bad = ~(np.isfinite(a) & (a >= lo) & (a <= hi))
        if bad.any():
            seen = a[np.isfinite(a)]
            low, high = (seen.min(), seen.max()) if seen.size else (np.nan, np.nan)
            out.append(f"the fitted coefficient of friction leaves [{lo:g}, {hi:g}] along the application "
                       f"(from {low:.4g} to {high:.4g}; {int(bad.sum())} of {a.size} trace samples outside)")
    points = steady_points(inputs)
    if points is None:
        return out
    mu = steady_coefficients(law, params, points, states) if steady is None else steady
    # the first point (the mean inputs) must have a finite steady coefficient; elsewhere a law
    # may be undefined (the ageing law at rest) but never finite and outside the range
    bad = ~(np.isfinite(mu) & (mu >= lo) & (mu <= hi))
    bad[1:] &= np.isfinite(mu[1:])
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        where = ", ".join(f"{name} = {v[i]:.4g}" for name, v in points.items())
        value = "not finite (no steady state found)" if not np.isfinite(mu[i]) else f"{mu[i]:.4g}"
        at = "the mean inputs" if i == 0 else "inputs the application visited"
        out.append(f"the fitted law's steady coefficient of friction at {at} ({where}) is {value}, outside "
                   f"[{lo:g}, {hi:g}] (at {int(bad.sum())} of the {mu.size} input points checked)")
    return out
