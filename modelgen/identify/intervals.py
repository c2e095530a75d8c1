"""95 % intervals of the reported parameters (``lo_<p>``, ``hi_<p>`` in ``parameters.csv``).

A standard error describes a parameter's scatter to first order; an interval
``estimate ± 1.96 se`` is right only where the parameter is linear in what the fit
estimates with Gaussian error. Each strategy's interval is built where that holds:

* **equation error** estimates the regression coefficients ``c`` (Gaussian to first order,
  covariance ``C``: the sandwich with the bias corrections' noise propagated) and reports
  the parameters as functions ``p = g(c)`` of them (:attr:`.library.Library.parameter_map`,
  for the Ostermeyer law ratios such as ``beta = c_0_1/c_0_2``). The interval is the
  *profile* of the coefficients' Gaussian likelihood: every value ``θ`` for which some
  coefficients with ``g(c) = θ`` lie inside the 95 % confidence region of one constraint,
  ``min_{g(c) = θ} (c − ĉ)ᵀ C⁻¹ (c − ĉ) ≤ χ²₁(0.95)`` (a test of ``g(c) = θ`` inverted, so
  the interval does not depend on how the parameter is written). Each parameter is put
  over a common denominator, ``g = N(c)/D(c)`` (sympy's ``fraction``), and the constraint
  is taken as ``N(c) − θ D(c) = 0``, which has no pole. Where ``N`` and ``D`` are affine in
  the coefficients (every parameter of the shipped laws) the constraint is linear in ``c``
  and the profile is exact in closed form: **Fieller's interval**, the ``θ`` with
  ``(N̂ − θ D̂)² ≤ χ² · var(N − θ D)`` — a quadratic inequality in ``θ`` whose interval is
  bounded exactly when the denominator is significant, ``D̂² > χ² var(D)``; a constant
  denominator gives ``estimate ± 1.96 se`` again. Otherwise (a product of coefficients, a
  root) the minimum distance to the curved constraint is found by iterated linearisation
  (:func:`profile_distance`) and the ends by bisection. Where the set is unbounded (the
  denominator not significantly different from zero) the parameter is **not determined**
  at 95 %: its interval is ``(−inf, inf)``, never a finite one, and the equation-error fit
  names it and the reason in its diagnostics ``unbounded`` / ``unbounded_reason``
  (:func:`unbounded_flags`) and reports it as not determined (``non-identifiable``; where the
  study pools, the application borrows it from the procedure's population).
* **output error and algebraic least squares**: ``p ± 1.96 se`` from the covariance they
  report (:func:`from_estimator`; a shared parameter's from its joint standard error
  ``se_shared_<p>``). The interval symmetric in ``ln|p|``, where a signed parameter is fitted,
  was measured on the calibration table and is not better (docs/identification.md).

A parameter that is not determined (NaN) has a NaN interval, an unbounded one
``(−inf, inf)``, a fixed one ``(p, p)``. An estimate on (or within its standard error of) a
``[fit]`` bound gets none: the fit is a boundary solution and is reported as not determined
(:func:`.base.flag_bounds`), as an unbounded interval makes a parameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Z95", "Q95", "Form", "parameter_forms", "coefficient_intervals", "profile_distance",
           "ratio_interval", "from_estimator", "finalise", "unbounded_reason", "unbounded_flags", "as_dict"]

#: the two-sided 95 % normal quantile and its square (χ²₁ at 0.95)
Z95 = 1.959963984540054
Q95 = Z95 * Z95


@dataclass(frozen=True)
class Form:
    """One parameter ``p = N(c) / D(c)`` of the flat coefficient vector ``c`` (K,).

    ``affine``: N and D are affine, ``N = n0 + n·c``, ``D = d0 + d·c`` (``n``, ``d`` (K,));
    otherwise ``num``/``den`` evaluate them and ``num_grad``/``den_grad`` their gradients
    (callables of the K coefficients)."""

    affine: bool
    n0: float = 0.0
    n: np.ndarray | None = None
    d0: float = 1.0
    d: np.ndarray | None = None
    num: object = None
    den: object = None
    num_grad: object = None
    den_grad: object = None
    #: the denominator in the coefficient symbols (for the reason when it is not significant)
    denominator: str = "1"
    #: a form that is not affine: the indices of the coefficients it depends on (its
    #: callables take those, in this order)
    support: tuple = ()

    def h(self, c: np.ndarray, theta: float) -> float:
        """``N(c) − θ D(c)``."""
        if self.affine:
            return float(self.n0 + self.n @ c - theta * (self.d0 + self.d @ c))
        return float(self.num(*c) - theta * self.den(*c))

    def h_grad(self, c: np.ndarray, theta: float) -> np.ndarray:
        if self.affine:
            return self.n - theta * self.d
        return (np.asarray(self.num_grad(*c), dtype=np.float64).ravel()
                - theta * np.asarray(self.den_grad(*c), dtype=np.float64).ravel())

    def den_value(self, c: np.ndarray) -> float:
        return float(self.d0 + self.d @ c) if self.affine else float(self.den(*c))

    def den_gradient(self, c: np.ndarray) -> np.ndarray:
        if self.affine:
            return self.d
        return np.asarray(self.den_grad(*c), dtype=np.float64).ravel()


_FORMS: dict = {}


def parameter_forms(library) -> list[Form]:
    """The :class:`Form` of every parameter of a known-structure library (cached per map;
    those the library holds, :meth:`~.library.Library.compile_parameter_map`, without sympy)."""
    held = getattr(library, "_forms", None)
    if held is not None:
        return held
    key = (tuple(library.parameters), tuple(library.parameter_map[p] for p in library.parameters),
           tuple(r.size for r in library.rates))
    if key not in _FORMS:
        _FORMS[key] = _derive_forms(library)
    return _FORMS[key]


def portable_forms(library) -> list[Form] | None:
    """:func:`parameter_forms` with every callable as generated NumPy source
    (:class:`~modelgen.lawsim.facts.SourceFunction`: picklable, no sympy where it runs);
    None when a callable cannot be held so."""
    from dataclasses import replace

    from ..lawsim.facts import SourceFunction

    def portable(fn):
        return None if fn is None else SourceFunction.of(fn)

    forms = [form if form.affine else replace(form, num=portable(form.num), den=portable(form.den),
                                              num_grad=portable(form.num_grad), den_grad=portable(form.den_grad))
             for form in parameter_forms(library)]
    held = [f for form in forms for f in (form.num, form.den, form.num_grad, form.den_grad) if f is not None]
    return forms if all(isinstance(f, SourceFunction) for f in held) else None


def _derive_forms(library) -> list[Form]:
    import sympy

    symbols = [sympy.Symbol(library.coefficient_symbol(j, k))
               for j, rate in enumerate(library.rates) for k in range(rate.size)]
    return [_form(sympy.sympify(library.parameter_map[p]), symbols) for p in library.parameters]


def _affine(expr, symbols):
    """``(constant, coefficient vector)`` of an expression affine in ``symbols``, or None."""
    import sympy

    try:
        poly = sympy.Poly(sympy.expand(expr), *symbols)
    except sympy.PolynomialError:
        return None
    if poly.total_degree() > 1 or not all(c.is_number for c in poly.coeffs()):
        return None
    vec = np.array([float(poly.coeff_monomial(s)) for s in symbols], dtype=np.float64)
    return float(poly.coeff_monomial(1)), vec


def _form(expr, symbols) -> Form:
    import sympy

    num, den = sympy.fraction(sympy.together(expr))
    a, b = _affine(num, symbols), _affine(den, symbols)
    if a is not None and b is not None:
        return Form(True, a[0], a[1], b[0], b[1], denominator=str(den))
    support = tuple(i for i, s in enumerate(symbols) if s in expr.free_symbols)
    used = [symbols[i] for i in support]
    grad = [sympy.lambdify(used, [sympy.diff(e, s) for s in used], modules="numpy") for e in (num, den)]
    return Form(False, num=sympy.lambdify(used, num, modules="numpy"),
                den=sympy.lambdify(used, den, modules="numpy"), num_grad=grad[0], den_grad=grad[1],
                denominator=str(den), support=support)


def ratio_interval(N: float, D: float, vnn: float, vnd: float, vdd: float, q: float = Q95) -> tuple[float, float]:
    """Fieller's interval of ``N / D`` for (N, D) jointly Gaussian with variances ``vnn``,
    ``vdd`` and covariance ``vnd``: the θ with ``(N − θD)² ≤ q (vnn − 2θ vnd + θ² vdd)``.
    ``(−inf, inf)`` when that set is unbounded (``D² ≤ q vdd``: the denominator not
    significant)."""
    A = D * D - q * vdd
    if not A > 0:
        return -np.inf, np.inf
    B = N * D - q * vnd                     # the quadratic A θ² − 2 B θ + C ≤ 0
    C = N * N - q * vnn
    disc = max(B * B - A * C, 0.0)          # ≥ 0: θ = N/D is inside
    root = np.sqrt(disc)
    # the smaller-magnitude root as C / (B ± root): no cancellation
    far = B + np.copysign(root, B) if B != 0 else root
    ends = (far / A, C / far) if far != 0 else (0.0, 0.0)
    return float(min(ends)), float(max(ends))


def profile_distance(form: Form, c_hat: np.ndarray, cov: np.ndarray, theta: float,
                     iterations: int = 50, tol: float = 1e-12) -> float:
    """``min (c − ĉ)ᵀ C⁻¹ (c − ĉ)`` over the coefficients with ``N(c) − θ D(c) = 0``: the
    minimum of the quadratic on the constraint linearised at the current point, iterated
    (exact in one step for an affine form). Uses only ``C`` (a singular covariance is fine:
    the minimum lies in its range)."""
    c = c_hat.copy()
    d2 = np.inf
    for _ in range(iterations):
        g = form.h_grad(c, theta)
        s = float(g @ cov @ g)
        if not s > 0:
            return np.inf
        lam = (form.h(c, theta) + g @ (c_hat - c)) / s
        new = lam * lam * s
        c = c_hat - lam * (cov @ g)
        if abs(new - d2) <= tol * max(new, 1.0):
            return float(new)
        d2 = new
    return float(d2)


def _denominator_distance(form: Form, c_hat: np.ndarray, cov: np.ndarray) -> float:
    """The profile distance of ``D(c) = 0`` (the limit θ → ±inf of the constraint over θ)."""
    if form.affine:
        dv = form.den_value(c_hat)
        s = float(form.d @ cov @ form.d)
        return dv * dv / s if s > 0 else np.inf
    proxy = Form(False, num=form.den, den=lambda *c: 0.0, num_grad=form.den_grad,
                 den_grad=lambda *c: np.zeros(len(c)))
    return profile_distance(proxy, c_hat, cov, 0.0)


def _numeric_end(form, c_hat, cov, theta_hat, step, sign, q) -> float:
    """The end of the profile interval on one side of ``theta_hat`` (``sign`` ±1): the
    first θ outward where the distance exceeds ``q`` (bracketed by doubling ``step``, then
    bisected); ``sign · inf`` when none within 10¹² steps."""
    inner, outer = theta_hat, theta_hat + sign * step
    while profile_distance(form, c_hat, cov, outer) <= q:
        inner, step = outer, 2.0 * step
        outer = theta_hat + sign * step
        if step > 1e12 * max(abs(theta_hat), abs(step) * 1e-12, 1e-300):
            return sign * np.inf
    for _ in range(100):
        mid = 0.5 * (inner + outer)
        if mid in (inner, outer):
            break
        if profile_distance(form, c_hat, cov, mid) <= q:
            inner = mid
        else:
            outer = mid
        if abs(outer - inner) <= 1e-10 * max(abs(theta_hat), abs(step)):
            break
    return float(0.5 * (inner + outer))


def form_interval(form: Form, c_hat: np.ndarray, cov: np.ndarray, theta_hat: float, se: float,
                  q: float = Q95, numeric: bool = False) -> tuple[float, float]:
    """The profile interval of one parameter (value ``theta_hat``, delta-method ``se``):
    Fieller's closed form for an affine form, else the numerical profile (``numeric``: the
    numerical profile in any case, to check the two against each other). ``c_hat``, ``cov``:
    the coefficients the form depends on (its ``support``, or those of its ``n``, ``d``)."""
    if form.affine and not numeric:
        N = form.n0 + form.n @ c_hat
        D = form.den_value(c_hat)
        return ratio_interval(float(N), D, float(form.n @ cov @ form.n), float(form.n @ cov @ form.d),
                              float(form.d @ cov @ form.d), q)
    if not _denominator_distance(form, c_hat, cov) > q:
        return -np.inf, np.inf
    step = se * np.sqrt(q) if np.isfinite(se) and se > 0 else max(abs(theta_hat), 1.0) * 1e-3
    return (_numeric_end(form, c_hat, cov, theta_hat, step, -1.0, q),
            _numeric_end(form, c_hat, cov, theta_hat, step, 1.0, q))


def coefficient_intervals(library, coefs: list, cov: np.ndarray, values: np.ndarray, se: np.ndarray,
                          q: float = Q95) -> np.ndarray:
    """(n_params, 2) profile intervals of an equation-error fit's parameters ``values`` from
    its coefficients ``coefs`` (one array per rate) and their joint covariance ``cov``
    (K, K); ``se`` the delta-method standard errors (the numerical profile's first step).
    A row is NaN where the value, or a covariance entry the parameter depends on, is not
    finite; ``(−inf, inf)`` where the interval is unbounded."""
    flat = np.concatenate([np.asarray(c, dtype=np.float64) for c in coefs])
    cov = np.asarray(cov, dtype=np.float64)
    out = np.full((len(library.parameters), 2), np.nan)
    for i, form in enumerate(parameter_forms(library)):
        used = _support(form, flat.size)
        sub = cov[np.ix_(used, used)]
        if not (np.isfinite(values[i]) and np.all(np.isfinite(flat[used])) and np.all(np.isfinite(sub))):
            continue
        restricted = _restrict(form, used, flat)
        with np.errstate(all="ignore"):
            out[i] = form_interval(restricted, flat[used], sub, float(values[i]), float(se[i]), q)
    return out


def _support(form: Form, size: int) -> np.ndarray:
    """The indices of the coefficients a form depends on."""
    if not form.affine:
        return np.array(form.support, dtype=np.int64)
    return np.flatnonzero((form.n != 0) | (form.d != 0))


def _restrict(form: Form, used: np.ndarray, flat: np.ndarray) -> Form:
    if not form.affine:
        return form
    return Form(True, form.n0, form.n[used], form.d0, form.d[used], denominator=form.denominator)


def unbounded_reason(library, names: list[str]) -> str:
    """The sentence for parameters whose interval is unbounded: what they are divided by is
    within 1.96 standard errors of zero (named by its library terms where it is one
    coefficient)."""
    forms = dict(zip(library.parameters, parameter_forms(library)))
    parts = []
    for name in names:
        parts.append(f"{name} (divided by {_denominator_words(library, forms[name].denominator)})")
    return (f"{', '.join(parts)}: not determined at 95 % by the data, the interval is unbounded (the "
            "denominator is within 1.96 standard errors of 0)")


def _denominator_words(library, text: str) -> str:
    import re

    found = re.fullmatch(r"-?c_(\d+)_(\d+)", text.strip())
    if not found:
        return text
    j, k = int(found.group(1)), int(found.group(2))
    return f"the coefficient of {library.term_names(j)[k]} in d{library.states[j]}/dt"


def from_estimator(est, q: float = Q95) -> dict:
    """Intervals (name -> (lo, hi)) of a least-squares estimator from its covariance,
    ``p ± 1.96 se`` (a shared parameter's from ``se_shared_<p>``; a fixed one ``(p, p)``).
    Empty without a covariance. (The interval symmetric in ``ln|p|``, the scale a signed
    parameter is fitted on, was measured and is not better: docs/identification.md.)"""
    cov = getattr(est, "covariance_", None)
    if cov is None:
        return {}
    law, diag = est.law, est.diagnostics_
    se = np.sqrt(np.abs(np.diag(np.asarray(cov, dtype=np.float64))))
    z = np.sqrt(q)
    out = {}
    for i, name in enumerate(law.params):
        value = float(est.params_.get(name, np.nan))
        e = float(diag.get(f"se_shared_{name}", se[i]))
        if name in law.fixed:
            out[name] = (value, value)
        elif np.isfinite(value) and np.isfinite(e):
            out[name] = (value - z * e, value + z * e)
        else:
            out[name] = (np.nan, np.nan)
    return out


def finalise(params: dict, intervals: dict | None) -> dict:
    """The intervals as reported: one per parameter, NaN where the parameter is not
    determined (NaN) unless its interval is unbounded (kept as ``(−inf, inf)``)."""
    intervals = intervals or {}
    out = {}
    for name, value in params.items():
        lo, hi = intervals.get(name, (np.nan, np.nan))
        unbounded = np.isinf(lo) and np.isinf(hi)
        out[name] = (float(lo), float(hi)) if np.isfinite(value) or unbounded else (np.nan, np.nan)
    return out


def unbounded_flags(library, intervals: np.ndarray, raw: np.ndarray) -> dict:
    """Equation error's hook: the reported parameters (finite in ``raw``) whose interval (row
    of ``intervals``, (n_params, 2)) is unbounded, as diagnostics: ``unbounded`` (their names,
    comma-separated) and ``unbounded_reason`` (:func:`unbounded_reason`); empty when none.
    The data do not bound such a parameter at 95 % even where its standard error is finite:
    the fit reports it as not determined."""
    names = library.parameters
    hit = [names[i] for i in range(len(names)) if np.isfinite(raw[i])
           and np.isinf(intervals[i, 0]) and np.isinf(intervals[i, 1])]
    if not hit:
        return {}
    return {"unbounded": ", ".join(hit), "unbounded_reason": unbounded_reason(library, hit)}


def as_dict(library, intervals: np.ndarray) -> dict:
    """name -> (lo, hi) from (n_params, 2) rows in the library's parameter order."""
    return {p: (float(lo), float(hi)) for p, (lo, hi) in zip(library.parameters, intervals)}
