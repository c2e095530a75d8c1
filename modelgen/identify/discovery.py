"""Discovery of a law's structure from data: the paper's data-driven path (eq. 21).

Per application, every state's TVR derivative is regressed on a *full* polynomial library
by sparse regression: best subsets of up to four terms scored by the hold-out error of
eq. (21) on contiguous blocks (:class:`~.sparse.SubsetRegression`; the smallest support
within 10 % of the best score wins, of those the one of least total degree). The
coefficient of friction is smoothed less than for the fit (TVR weight
:data:`DISCOVERY_ALPHA_MU` = 0.001 s² instead of 0.003 s²): discovery compares many
candidate shapes of its derivative, and stronger smoothing flattens the differences.
Thresholded ridge (:class:`~.sparse.SparseRegression`) can be passed instead; on full
degree-3 libraries of slowly varying states its start, the full least-squares solution, is
dominated by near-collinear columns and it returns an empty or spurious support.
The library is built from the law's states and its input
features: the law's definitions that use only inputs (e.g. the load-speed
product ``r = F_n*v_r``; absolute values dropped under the sliding assumption), or the inputs
themselves when the law defines none. Every monomial of total degree <= ``degree`` is a
candidate (two states and one feature: 20 terms at degree 3).

The terms found are compared with the law's own structure (the known-structure library
mapped onto the same variables): ``matches_law`` is True when every rate's support is
exactly the law's. Discovery needs records whose inputs vary (e.g. stop brakings, where
the speed and so the load-speed product fall); on a held set point the library columns are
collinear and the eq. (21) penalty returns a small or empty support rather than a spurious
one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from . import library as _library
from .base import FitOptions, Signals, prepare
from .sparse import SparseRegression, SubsetRegression

__all__ = ["Discovery", "discover", "discover_procedure", "discovery_rows", "features_of"]

#: TVR weight (s^2) of the coefficient column when no options are given
DISCOVERY_ALPHA_MU = 0.001


def features_of(law) -> tuple[list[str], list]:
    """Input features of a ``FrictionLaw``: (names, sympy expressions in the inputs)."""
    inputs = set(law.inputs)
    pos = {s: sp.Symbol(s.name, positive=True) for s in law.inputs}
    back = {v: k for k, v in pos.items()}
    names, exprs = [], []
    for name, expr in law.definitions.items():
        if expr.free_symbols and expr.free_symbols <= inputs:
            names.append(name)
            exprs.append(sp.simplify(expr.xreplace(pos)).xreplace(back))
    if not names:
        names = [s.name for s in law.inputs]
        exprs = list(law.inputs)
    return names, exprs


def _expected_support(law, prepared, names: list[str], exprs: list) -> list[set] | None:
    """The law's own terms per rate as monomial names over (states, features), or None
    when a known term is not a monomial of the features."""
    lib = prepared.library
    if lib is None:
        return None
    n_states = len(lib.states)
    feats = []
    for expr in exprs:
        try:
            poly = sp.Poly(expr, *law.inputs)
        except sp.PolynomialError:
            return None
        if len(poly.terms()) != 1:
            return None
        feats.append(np.array(poly.terms()[0][0]))
    variables = tuple(lib.states) + tuple(names)
    out = []
    for rate in lib.rates:
        terms = set()
        for e in rate.exponents:
            state_part, input_part = list(e[:n_states]), np.array(e[n_states:])
            mapped = _as_features(input_part, feats)
            if mapped is None:
                return None
            terms.add(_library.term_name(variables, tuple(state_part) + tuple(mapped)))
        out.append(terms)
    return out


def _as_features(input_part: np.ndarray, feats: list) -> list[int] | None:
    if not input_part.any():
        return [0] * len(feats)
    for i, f in enumerate(feats):
        nz = f != 0
        if not nz.any() or np.any(input_part[~nz] != 0):
            continue
        k = input_part[nz] / f[nz]
        if np.allclose(k, k[0]) and k[0] == int(k[0]) and k[0] > 0:
            out = [0] * len(feats)
            out[i] = int(k[0])
            return out
    return None


@dataclass
class Discovery:
    """Result for one application: ``terms`` per state (names found), ``coefficients``
    per state (name -> value), ``expected`` per state (the law's terms, or None),
    ``matches_law`` (bool or None), ``condition_number`` per state, status and reason."""

    application: int
    status: str
    reason: str = ""
    terms: dict = field(default_factory=dict)
    coefficients: dict = field(default_factory=dict)
    expected: dict | None = None
    matches_law: bool | None = None
    condition_number: dict = field(default_factory=dict)
    n_candidates: int = 0


def discover(app, law, degree: int = 3, options=None, signals: Signals | None = None,
             regression: SparseRegression | SubsetRegression | None = None) -> Discovery:
    """Full-library sparse regression of every state rate of one application."""
    prepared = prepare(law)
    symbolic = prepared.law
    opts = FitOptions.coerce(options if options is not None else {"alpha_mu": DISCOVERY_ALPHA_MU})
    if getattr(app, "status", "ok") != "ok":
        return Discovery(int(app.id), "failed", getattr(app, "reason", "") or "failed in reading")
    missing = [s for s in prepared.states if s not in prepared.measured_states]
    if not prepared.states or missing:
        return Discovery(int(app.id), "failed", "discovery needs every state measured"
                         + (f" ({', '.join(missing)} is not)" if missing else " (the law has no states)"))
    signals = signals or Signals(app)
    names, exprs = features_of(symbolic)
    coefficient_column = prepared.coefficient_column
    values, derivs = {}, {}
    for state in prepared.states:
        column = prepared.column(state)
        alpha = opts.alpha_mu if column == coefficient_column else opts.alpha_T
        values[state], derivs[state], _ = signals.tvr(column, alpha, opts.tvr_tol)
    inputs = {s.name: signals.quadratic(prepared.column(s.name), opts.tau_inputs) for s in symbolic.inputs}
    for name, expr in zip(names, exprs):
        fn = sp.lambdify(list(symbolic.inputs), expr, modules="numpy")
        values[name] = np.broadcast_to(np.asarray(fn(*(inputs[s.name] for s in symbolic.inputs)),
                                                  dtype=np.float64), (signals.n,))
    lib = _library.polynomial(states=prepared.states, power=tuple(names), degree=degree)
    expected = _expected_support(symbolic, prepared, names, exprs)
    reg = regression or SubsetRegression()
    columns = {prepared.column(s) for s in prepared.states} | {prepared.column(s.name) for s in symbolic.inputs}
    rows = signals.observed(columns)
    result = Discovery(int(app.id), "ok", n_candidates=lib.rates[0].size)
    for j, state in enumerate(prepared.states):
        Theta = lib.evaluate(values, j)[rows]
        if isinstance(reg, SubsetRegression):
            reg.fit(Theta, derivs[state][rows], complexity=[sum(e) for e in lib.rates[j].exponents])
        else:
            reg.fit(Theta, derivs[state][rows])
        term_names = lib.term_names(j)
        found = [t for t, on in zip(term_names, reg.support_) if on]
        result.terms[state] = found
        result.coefficients[state] = {t: float(c) for t, c, on in zip(term_names, reg.coef_, reg.support_) if on}
        result.condition_number[state] = float(reg.condition_number_)
    if expected is not None:
        result.expected = dict(zip(prepared.states, (sorted(e) for e in expected)))
        result.matches_law = all(set(result.terms[s]) == set(result.expected[s]) for s in prepared.states)
    return result


def discover_procedure(procedure, law, degree: int = 3, options=None) -> list[Discovery]:
    """:func:`discover` for every application of a procedure (or a list), in order."""
    prepared = prepare(law)
    apps = procedure.applications() if hasattr(procedure, "applications") else procedure
    return [discover(app, prepared, degree, options) for app in apps]


def discovery_rows(found: list[Discovery]) -> list[dict]:
    """Flat rows (one per application) for ``discovery.csv``: terms found per state rate."""
    rows = []
    for d in found:
        row = {"application": d.application, "status": d.status, "reason": d.reason,
               "n_candidates": d.n_candidates, "matches_law": d.matches_law}
        for state, terms in d.terms.items():
            row[f"terms_{state}"] = " + ".join(terms) if terms else "(none)"
            row[f"expected_{state}"] = " + ".join(d.expected[state]) if d.expected else ""
            row[f"condition_{state}"] = d.condition_number.get(state, np.nan)
        rows.append(row)
    names = list(dict.fromkeys(k for r in rows for k in r))
    return [{k: r.get(k, "") for k in names} for r in rows]
