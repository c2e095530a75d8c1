"""Candidate-term libraries for regression on friction-law rates (paper section 2.3.2).

Two libraries, one interface (:class:`Library`):

* :func:`known_structure` — derived symbolically from a friction law.  Each rate
  ``d s_j/dt`` of the law is expanded as a polynomial in its states and inputs; the
  monomials are the candidate terms of that rate and their coefficients are expressions in
  the law parameters.  ``|F_n*v_r|`` (any ``Abs`` of inputs) is taken as the product itself
  under the sliding assumption ``F_n > 0, v_r > 0``.  sympy solves the coefficient
  equations for the physical parameters (Ostermeyer: ``mu' = -alpha*beta*mu - alpha*r*mu +
  alpha*gamma*T_p`` and ``T_p' = delta*T0 - delta*T_p + delta*epsilon*r`` give
  ``alpha = -c[mu*r]``, ``beta = c[mu]/c[mu*r]``, ...).
* :func:`polynomial` — every monomial of total degree <= ``degree`` in the states and
  input features such as the load-speed product ``r = F_n*v_r`` (path 2 of the paper's Fig. 2:
  discovery without expert knowledge); :mod:`.discovery` builds it from a law.

A monomial is stored as an exponent vector over ``variables`` (states first, then
inputs), so a library is a small picklable object of strings and integers; sympy is only
used while building it and, lazily, to evaluate the coefficient->parameter map.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from math import comb

import numpy as np

__all__ = ["Library", "RateTerms", "known_structure", "polynomial", "term_name"]


def term_name(variables: tuple[str, ...], exponents: tuple[int, ...]) -> str:
    """Readable name of a monomial, e.g. ``mu*F_n*v_r`` or ``1``."""
    parts = []
    for var, e in zip(variables, exponents):
        if e == 1:
            parts.append(var)
        elif e > 1:
            parts.append(f"{var}^{e}")
    return "*".join(parts) if parts else "1"


@dataclass(frozen=True)
class RateTerms:
    """Candidate terms of one rate ``d state/dt``.

    exponents: (k, n_variables) int — one monomial per row over ``Library.variables``.
    coefficients: k strings, the coefficient of each monomial in the law parameters
        (sympy syntax), or ``None`` for a discovery library.
    """

    state: str
    exponents: tuple[tuple[int, ...], ...]
    coefficients: tuple[str, ...] | None = None

    @property
    def size(self) -> int:
        return len(self.exponents)


@dataclass
class Library:
    """Candidate terms for every rate, evaluated on measured (smoothed) signals.

    variables: names the exponents refer to (states, then inputs).
    states: state names, one rate per state, in the law's order.
    rates: one :class:`RateTerms` per state.
    parameters: law parameter names (empty for a discovery library).
    parameter_map: parameter name -> sympy expression (string) in coefficient symbols
        ``c_<j>_<k>`` (rate j, term k); empty for a discovery library.
    """

    name: str
    variables: tuple[str, ...]
    states: tuple[str, ...]
    rates: tuple[RateTerms, ...]
    parameters: tuple[str, ...] = ()
    parameter_map: dict[str, str] = field(default_factory=dict)
    _compiled: object = field(default=None, repr=False, compare=False)

    def __getstate__(self):
        from ..lawsim.facts import SourceFunction

        state = dict(self.__dict__)
        if not isinstance(state["_compiled"], SourceFunction):   # its source travels; a function does not
            state["_compiled"] = None
        return state

    def compile_parameter_map(self) -> None:
        """Hold the coefficient -> parameter map, and the parameters' forms of the profile
        intervals (:func:`.intervals.parameter_forms`), as generated NumPy source
        (:class:`~modelgen.lawsim.facts.SourceFunction`, picklable), so that neither
        :meth:`to_parameters` nor the intervals need sympy in any process the library is sent to."""
        from ..lawsim.facts import SourceFunction

        if self.parameters and not isinstance(self._compiled, SourceFunction):
            self._compiled = SourceFunction.of(self._parameter_function())
        if self.parameters:
            from .intervals import portable_forms

            forms = portable_forms(self)
            if forms is not None:
                self.__dict__["_forms"] = forms

    def _parameter_function(self):
        import sympy

        symbols = [sympy.Symbol(self.coefficient_symbol(j, k))
                   for j, rate in enumerate(self.rates) for k in range(rate.size)]
        exprs = [sympy.sympify(self.parameter_map[p]) for p in self.parameters]
        return sympy.lambdify(symbols, exprs, modules="numpy")

    def term_names(self, j: int) -> list[str]:
        """Names of the candidate terms of rate ``j``."""
        return [term_name(self.variables, e) for e in self.rates[j].exponents]

    def coefficient_symbol(self, j: int, k: int) -> str:
        return f"c_{j}_{k}"

    def evaluate(self, values: dict[str, np.ndarray], j: int) -> np.ndarray:
        """Library matrix Theta (n, k) of rate ``j`` from ``values[name]`` arrays (n,)."""
        return monomials(values, self.variables, self.rates[j].exponents)

    def to_parameters(self, coefficients: list[np.ndarray]) -> np.ndarray:
        """Physical parameters from regression coefficients.

        coefficients: one array per rate, shape (..., k_j) (any common leading shape).
        Returns (..., n_parameters) float64, ordered like ``self.parameters``.
        """
        if not self.parameters:
            raise ValueError(f"library {self.name!r} has no parameter map")
        if all(type(c) is np.ndarray and c.ndim == 1 and c.dtype == np.float64 for c in coefficients):
            # one coefficient vector per rate (the fits' own calls, 2 900 per default study): the
            # parameters are scalars, so no moving of axes, broadcasting and stacking (50 of
            # the 60 us per call); the same numbers (:func:`to_parameters_reference`)
            flat = np.concatenate(coefficients)
            with np.errstate(divide="ignore", invalid="ignore"):
                out = self._function()(*flat)
            return np.array(out, dtype=np.float64)
        return self.to_parameters_reference(coefficients)

    def _function(self):
        """The compiled parameter map (built on first use)."""
        if self._compiled is None:
            self._compiled = self._parameter_function()
        return self._compiled

    def to_parameters_reference(self, coefficients: list[np.ndarray]) -> np.ndarray:
        """:meth:`to_parameters` for any common leading shape of the coefficients (what it
        did for every call before its one-vector-per-rate path; kept as its reference)."""
        fn = self._function()
        flat = np.concatenate([np.asarray(c, dtype=np.float64) for c in coefficients], axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = fn(*np.moveaxis(flat, -1, 0))
        lead = flat.shape[:-1]
        return np.stack([np.broadcast_to(np.asarray(o, dtype=np.float64), lead) for o in out], axis=-1)

    def depends_on(self) -> dict[str, set[tuple[int, int]]]:
        """For each parameter, the (rate, term) coefficients its formula uses."""
        import re

        out = {}
        for p in self.parameters:
            found = re.findall(r"c_(\d+)_(\d+)", self.parameter_map[p])
            out[p] = {(int(a), int(b)) for a, b in found}
        return out


def monomials(values: dict[str, np.ndarray], variables, exponents) -> np.ndarray:
    """Evaluate monomials (rows of ``exponents`` over ``variables``) -> (n, k) float64."""
    cols = []
    n = None
    for e in exponents:
        col = None
        for var, p in zip(variables, e):
            if p:
                x = np.asarray(values[var], dtype=np.float64)
                term = x if p == 1 else x**p
                col = term if col is None else col * term
        cols.append(col)
        if col is not None:
            n = col.shape[0]
    if n is None:
        n = np.asarray(next(iter(values.values()))).shape[0]
    if not cols or any(c is not None and c.ndim != 1 for c in cols):
        return np.column_stack([np.ones(n) if c is None else c for c in cols])
    out = np.empty((n, len(cols)))      # what column_stack makes, without its per-column checks
    for k, c in enumerate(cols):
        out[:, k] = 1.0 if c is None else c
    return out


def shift_expansion(exponents, n_states: int):
    """Exact expansion of monomials under a constant shift of the states.

    With states ``s -> s + d`` a monomial ``prod s_i^a_i * prod in_l^b_l`` becomes
    ``sum_{c<=a} prod binom(a_i, c_i) d_i^(a_i-c_i) s^c * in^b``.  Returns ``(basis, terms)``:
    ``basis`` the exponent rows of every monomial that appears, and per library term the
    list of ``(basis index, state-exponent deficit a-c, multiplicity)`` so that
    ``Theta(s+d) = Psi(s) @ C(d)`` with ``C[b, k] = sum mult * prod d^deficit``.
    """
    basis: list[tuple[int, ...]] = []
    index: dict[tuple[int, ...], int] = {}
    terms = []
    for e in exponents:
        a = e[:n_states]
        rest = tuple(e[n_states:])
        parts = []
        for c in itertools.product(*[range(ai + 1) for ai in a]):
            row = tuple(c) + rest
            if row not in index:
                index[row] = len(basis)
                basis.append(row)
            mult = 1
            for ai, ci in zip(a, c):
                mult *= comb(ai, ci)
            parts.append((index[row], tuple(ai - ci for ai, ci in zip(a, c)), mult))
        terms.append(parts)
    return tuple(basis), terms


def shift_matrix(terms, n_basis: int, shifts: np.ndarray) -> np.ndarray:
    """C(d) of :func:`shift_expansion` for shifts (K, n_states) -> (K, n_basis, k)."""
    shifts = np.atleast_2d(np.asarray(shifts, dtype=np.float64))
    K = shifts.shape[0]
    C = np.zeros((K, n_basis, len(terms)))
    for k, parts in enumerate(terms):
        for b, deficit, mult in parts:
            factor = np.full(K, float(mult))
            for i, p in enumerate(deficit):
                if p:
                    factor = factor * shifts[:, i] ** p
            C[:, b, k] += factor
    return C


def _positive_inputs(expr, inputs):
    import sympy

    pos = {s: sympy.Symbol(s.name, positive=True) for s in inputs}
    back = {v: k for k, v in pos.items()}
    return expr.xreplace(pos).xreplace(back)


def _rate_polynomial(law, state, rate, gens, inputs):
    """The rate of ``state`` as a sympy ``Poly`` in the states and inputs (inputs taken
    positive); raises :class:`~modelgen.errors.UserError` if it keeps an absolute value of a
    state or is not polynomial."""
    import sympy

    from modelgen.errors import UserError

    expr = sympy.expand(_positive_inputs(sympy.sympify(rate), inputs))
    if expr.has(sympy.Abs):
        raise UserError(f"friction law {law.name!r}: rate of {state} keeps an absolute value of a state")
    try:
        return sympy.Poly(expr, *gens)
    except sympy.PolynomialError as exc:
        raise UserError(f"friction law {law.name!r}: rate of {state} is not polynomial "
                        f"in states and inputs ({exc})") from None


def _rate_terms(j: int, state, poly, equations: list) -> RateTerms:
    """The :class:`RateTerms` of rate ``j`` from its polynomial; appends ``c_j_k = coefficient``
    for every term to ``equations``."""
    import sympy

    exps, coefs = [], []
    for k, (monom, coef) in enumerate(sorted(poly.terms())):
        exps.append(tuple(int(m) for m in monom))
        coefs.append(sympy.simplify(coef))
        equations.append(sympy.Eq(sympy.Symbol(f"c_{j}_{k}"), coef))
    return RateTerms(state.name, tuple(exps), tuple(str(c) for c in coefs))


def _unique_solution(law, equations: list, params: tuple) -> dict:
    """The parameters as functions of the coefficients: the one solution of the coefficient
    equations (of a square subset of them when there are more equations than parameters);
    raises :class:`~modelgen.errors.UserError` when there is none or more than one."""
    import sympy

    from modelgen.errors import UserError

    def determines(solutions) -> bool:
        return len(solutions) == 1 and set(solutions[0]) == set(params)

    swapped = _interchangeable(equations, params)
    if swapped:
        raise UserError(f"friction law {law.name!r}: the regression coefficients do not determine the parameters "
                        f"{', '.join(p.name for p in params)} uniquely (they are unchanged when {swapped[0].name} "
                        f"and {swapped[1].name} are interchanged)")
    solutions = sympy.solve(equations, params, dict=True) if len(equations) == len(params) else []
    if not solutions and len(equations) > len(params):
        for subset in itertools.combinations(equations, len(params)):
            solutions = sympy.solve(list(subset), params, dict=True)
            if determines(solutions):
                break
            solutions = []
    if not determines(solutions):
        raise UserError(f"friction law {law.name!r}: the regression coefficients do not determine "
                        f"the parameters {', '.join(p.name for p in params)} uniquely")
    return {p.name: str(sympy.simplify(solutions[0][p])) for p in params}


def _interchangeable(equations: list, params: tuple) -> tuple | None:
    """Two parameters whose interchange leaves every coefficient expression as it is
    (``-alpha (mu - mu_a)(mu - mu_b)(mu - mu_c)``: its coefficients are symmetric in the three
    roots), or None. Every solution then has a twin with the two swapped, so the parameters are
    not determined uniquely; sympy's solve of such a system (the roots of a general cubic in
    radicals) ran for more than 10 minutes before saying so."""
    import sympy

    exprs = [sympy.expand(eq.rhs) for eq in equations]
    present = set().union(*(e.free_symbols for e in exprs)) if exprs else set()
    for p, q in itertools.combinations([p for p in params if p in present], 2):
        if all(sympy.expand(e.xreplace({p: q, q: p})) == e for e in exprs):
            return p, q
    return None


def known_structure(law) -> Library:
    """Known-structure library of a friction law (``FrictionLaw`` of the symbolic core).

    Uses ``law.name``, ``law.params``, ``law.states``, ``law.inputs`` and ``law.rates``.
    Raises :class:`modelgen.errors.UserError` if a rate is not a polynomial in states and
    inputs, or if the coefficients do not determine the parameters uniquely.

    The derivation (sympy's expand, simplify and solve: 0.2-0.4 s with the imports it pulls
    in) is cached in the user's cache folder, keyed by the law's exact symbolic form
    (``srepr``: names, assumptions and rates), this module's code and the sympy version; an
    entry that does not read back as a library is derived again.
    """
    path = _library_cache_path(law)
    cached = _read_library(path)
    if cached is not None:
        return cached
    library = _derive_known_structure(law)
    _write_library(path, library)
    return library


def _library_cache_path(law):
    """The cache file of ``law``'s known-structure library (a JSON file)."""
    import hashlib
    from pathlib import Path

    import sympy

    from modelgen import paths

    text = repr((str(law.name), [sympy.srepr(x) for x in law.states], [sympy.srepr(x) for x in law.inputs],
                 [sympy.srepr(x) for x in law.params], [sympy.srepr(sympy.sympify(r)) for r in law.rates],
                 sympy.__version__, hashlib.sha256(Path(__file__).read_bytes()).hexdigest()))
    digest = hashlib.sha256(text.encode()).hexdigest()[:24]
    return paths.cache_dir() / "symbolic" / f"library-{digest}.json"


def _read_library(path) -> Library | None:
    """The library cached at ``path``, or None (missing, unreadable or not a library)."""
    import json

    try:
        d = json.loads(path.read_text())
        rates = tuple(RateTerms(str(r["state"]), tuple(tuple(int(e) for e in row) for row in r["exponents"]),
                                tuple(str(c) for c in r["coefficients"])) for r in d["rates"])
        return Library(name=str(d["name"]), variables=tuple(str(v) for v in d["variables"]),
                       states=tuple(str(v) for v in d["states"]), rates=rates,
                       parameters=tuple(str(v) for v in d["parameters"]),
                       parameter_map={str(k): str(v) for k, v in d["parameter_map"].items()})
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _write_library(path, library: Library) -> None:
    """Cache ``library`` at ``path`` (atomically); an unwritable cache only costs time."""
    import json

    from modelgen.runtime.atomic import write_text

    d = {"name": library.name, "variables": list(library.variables), "states": list(library.states),
         "rates": [{"state": r.state, "exponents": [list(e) for e in r.exponents],
                    "coefficients": list(r.coefficients)} for r in library.rates],
         "parameters": list(library.parameters), "parameter_map": dict(library.parameter_map)}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, json.dumps(d, indent=1) + "\n", fsync=False)
    except OSError:
        pass


def _derive_known_structure(law) -> Library:
    """:func:`known_structure` without its cache."""
    from modelgen.errors import UserError

    states = tuple(law.states)
    inputs = tuple(law.inputs)
    params = tuple(law.params)
    if not states:
        raise UserError(f"friction law {law.name!r} has no states: nothing to regress")
    gens = states + inputs
    equations = []
    rates = [_rate_terms(j, state, _rate_polynomial(law, state, rate, gens, inputs), equations)
             for j, (state, rate) in enumerate(zip(states, list(law.rates)))]
    mapping = _unique_solution(law, equations, params)
    return Library(
        name=f"known:{law.name}",
        variables=tuple(s.name for s in gens),
        states=tuple(s.name for s in states),
        rates=tuple(rates),
        parameters=tuple(p.name for p in params),
        parameter_map=mapping,
    )


def polynomial(states, power, degree: int = 2) -> Library:
    """Full polynomial library: every monomial of degree <= ``degree`` in states and features.

    ``states``: the law's state names; ``power``: one input-feature name or a tuple of them
    (e.g. the load-speed product ``r = F_n*v_r``), which the caller supplies as value columns.
    One identical term set per state rate.
    """
    features = (power,) if isinstance(power, str) else tuple(power)
    variables = tuple(states) + features
    exps = [e for d in range(degree + 1)
            for e in sorted(itertools.product(range(d + 1), repeat=len(variables)), reverse=True)
            if sum(e) == d]
    rate = lambda s: RateTerms(s, tuple(exps))  # noqa: E731
    return Library(name=f"polynomial{degree}", variables=variables, states=tuple(states),
                   rates=tuple(rate(s) for s in states))
