"""Symbolic derivation: ModelSpec -> SymbolicModel (sympy).

From the parsed files this module builds

* the nonlinear first-order system ``y' = f(y, p)`` with ``y = (coords, velocities,
  friction states)``, algebraic coordinates (the friction force) eliminated;
* the steady-sliding equilibrium (all rates zero, velocities zero): in closed form when
  the equations reduce to one polynomial of degree <= 2 after eliminating linear
  unknowns, with the branch chosen by the declared validity conditions at the defaults;
  otherwise ``equilibrium = None`` and a residual plus a start guess for Newton;
* the MAD second-order form ``M X'' + D X' + K X = 0`` of the paper's eq. (1) over
  ``X = (coords, algebraic, friction states)``, the coupling terms, and the first-order
  state matrix ``A`` whose eigenvalues are the finite eigenvalues of the MAD pencil.

Declared conditions ``Q > 0`` on a contact quantity ``Q`` (``F_n > 0``, ``v_r > 0``) are
assumptions of the steady-sliding branch: equilibrium and linearisation treat ``Q`` as
a positive symbol, so ``abs(F_n*v_r)`` becomes ``F_n*v_r`` and ``sign(...)`` becomes 1.
The nonlinear ``rhs`` keeps the expressions as written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import sympy as sp
from sympy.matrices.exceptions import NonInvertibleMatrixError

from . import expressions
from ..errors import ModelFileError
from .similarity import check_similarity
from .spec import FitSpec, LawSpec, ModelSpec

#: bump when the derivation changes; part of the on-disk cache key
SYMBOLIC_VERSION = 1


@dataclass
class FrictionLaw:
    """The friction law of a model, as the identification and simulation code needs it.

    ``rates``: Matrix (n_states, 1) of d(states)/dt in states, inputs and params;
    ``coefficient``: the coefficient of friction (a state or a parameter expression);
    ``measured``: symbol name -> measurement column.
    ``outputs``: compared output name -> (measurement column, sympy expression in states,
    inputs and params) — every measured state and the coefficient (``LawSpec.outputs``);
    ``bands``: the outputs that carry model-error bands, in order;
    ``similarity``: None (not declared) or {"quantity": sympy expression of the inputs,
    "text": as written, "exponents": name -> {"quantity": e, "time": e}};
    ``fit``: the law file's :class:`~modelgen.symbolic.spec.FitSpec`;
    ``defaults``: parameter name -> default value (the composed model's overrides applied);
    ``units``: parameter and state name -> unit text; ``source``: the law file's path.
    """

    name: str
    title: str
    params: tuple
    states: tuple
    inputs: tuple
    rates: sp.Matrix
    coefficient: sp.Expr
    measured: dict[str, str]
    definitions: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)
    bands: tuple = ()
    similarity: dict | None = None
    fit: FitSpec = field(default_factory=FitSpec)
    defaults: dict = field(default_factory=dict)
    units: dict = field(default_factory=dict)
    source: str = ""

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.inputs)


@dataclass
class SymbolicModel:
    """Everything derived from one model (see INTERFACES: symbolic core).

    Shapes: ``rhs`` (n_states, 1); ``M, D, K`` (n_mad, n_mad) over ``mad_coords``;
    ``A`` (n_finite, n_finite) over ``states``; coupling matrices rows = friction
    states (or coords for ``df_x_dmu``), columns = coords (or the coefficient).
    """

    name: str
    params: tuple
    coords: tuple
    velocities: tuple
    algebraic: tuple
    friction_states: tuple
    mad_coords: tuple
    states: tuple
    rhs: sp.Matrix
    equilibrium_symbols: tuple
    equilibrium: dict | None
    equilibrium_residual: sp.Matrix
    equilibrium_guess: dict
    validity: list
    M: sp.Matrix
    D: sp.Matrix
    K: sp.Matrix
    A: sp.Matrix
    coupling: dict
    n_finite: int
    friction_law: FrictionLaw
    # extensions used by the docs page and tests
    contact: dict = field(default_factory=dict)        # name -> expr in coords/velocities/params
    definitions: dict = field(default_factory=dict)    # name -> expr (mechanics + law)
    equations: dict = field(default_factory=dict)      # "forces", "residuals", "masses", "coefficient"
    equilibrium_notes: list = field(default_factory=list)
    # closed form as ordered steps (eq. symbol, expr in params and earlier eq. symbols)
    equilibrium_chain: list = field(default_factory=list)
    # (eq. symbol, coefficients highest power first) of the polynomial the chain starts from
    equilibrium_polynomial: tuple | None = None
    parameter_defaults: dict = field(default_factory=dict)  # Symbol -> default value
    # contact quantity -> expression in params and equilibrium symbols (velocities zero)
    # at the mechanics' declared operating point; None when it declares none
    operating_point: dict | None = None
    operating_point_description: str = ""

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(str(p) for p in self.params)

    def at_equilibrium(self) -> dict:
        """Substitution mad coord -> equilibrium symbol, velocities -> 0."""
        sub = dict(zip(self.mad_coords, self.equilibrium_symbols))
        sub.update({v: 0 for v in self.velocities})
        return sub


def _tidy(expr):
    """Cheap canonical form: cancel rational structure (no trig/hyperbolic simplification)."""
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(_tidy)
    try:
        return sp.factor_terms(sp.cancel(expr))
    except (sp.PolynomialError, TypeError, NotImplementedError):
        return expr


def _real(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


def friction_law(law: LawSpec) -> tuple[FrictionLaw, dict]:
    """The friction law of a law file alone in sympy, and its namespace (name -> expression).

    Parameters, inputs and states are real symbols named as in the file; definitions are
    expanded in place; the law file's facts (outputs, bands, similarity, fit settings,
    units, defaults) come along, and the similarity declaration is checked. Used by
    :func:`derive` (which applies a composed model's default overrides) and by anything
    that needs the law without a mechanics (e.g. the synthetic procedure generator).
    """
    params = tuple(_real(name) for name in law.parameters)
    inputs = tuple(_real(name) for name in law.inputs)
    states = tuple(_real(s.name) for s in law.states)
    namespace = dict(zip(law.parameters, params))
    namespace.update(dict(zip(law.inputs, inputs)))
    namespace.update({s.name: sym for s, sym in zip(law.states, states)})
    law_defs = {}
    for name, q in law.definitions.items():
        namespace[name] = law_defs[name] = expressions.to_sympy(q.tree, namespace)
    rates = sp.Matrix([expressions.to_sympy(s.rate, namespace) for s in law.states]) if states else sp.zeros(0, 1)
    coefficient = expressions.to_sympy(law.coefficient, namespace)
    law_obj = FrictionLaw(
        name=law.name, title=law.title, params=params, states=states, inputs=inputs, rates=rates,
        coefficient=coefficient, measured=dict(law.measured), definitions=law_defs,
        outputs=_outputs(law, namespace, coefficient), bands=tuple(law.bands), similarity=_similarity(law, namespace),
        fit=law.fit, defaults={name: p.default for name, p in law.parameters.items()},
        units={**{n: p.unit for n, p in law.parameters.items()}, **{s.name: s.unit for s in law.states}},
        source=str(law.path),
    )
    check_similarity(law_obj)
    return law_obj, namespace


def derive(spec: ModelSpec) -> SymbolicModel:
    """Derive the :class:`SymbolicModel` of a composed model spec."""
    mech, law = spec.mechanics, spec.law
    params = tuple(_real(name) for name in spec.parameters)
    psym = dict(zip(spec.parameters, params))
    coords = tuple(_real(c.name) for c in mech.coordinates)
    velocities = tuple(_real(f"{c.name}_dot") for c in mech.coordinates)
    vel_of = {c.name: v for c, v in zip(mech.coordinates, velocities)}
    algebraic = tuple(_real(a.name) for a in mech.algebraic)
    fstates = tuple(_real(s.name) for s in law.states)
    inputs = tuple(_real(name) for name in law.inputs)
    placeholder = _real(mech.coefficient)

    # mechanics namespace: definitions expand in place
    ns_mech = {name: psym[name] for name in mech.parameters}
    ns_mech.update({c.name: s for c, s in zip(mech.coordinates, coords)})
    definitions = {}
    for name, q in mech.definitions.items():
        ns_mech[name] = definitions[name] = expressions.to_sympy(q.tree, ns_mech, vel_of)
    contact = {name: expressions.to_sympy(q.tree, ns_mech, vel_of) for name, q in mech.contact.items()}
    # positive stand-ins for contact quantities declared "> 0" (steady-sliding branch)
    positive = {name: sp.Symbol(f"{name}__pos", positive=True) for name in _positive_contact(mech, law)}

    law_obj, ns_law = friction_law(law)
    law_obj.defaults = {name: spec.parameters[name].default for name in law.parameters}
    rates_law, coefficient_law = law_obj.rates, law_obj.coefficient
    definitions.update(law_obj.definitions)

    def mech_expr(tree, contact_values):
        ns = dict(ns_mech)
        ns.update(contact_values)
        ns.update({a.name: s for a, s in zip(mech.algebraic, algebraic)})
        ns[mech.coefficient] = placeholder
        return expressions.to_sympy(tree, ns, vel_of)

    def compose(contact_values):
        """Forces, residuals, rates and coefficient with the law plugged in."""
        input_values = {sym: contact_values[name] for name, sym in zip(law.inputs, inputs)}
        coefficient = coefficient_law.subs(input_values)
        forces = [mech_expr(c.force, contact_values).subs(placeholder, coefficient) for c in mech.coordinates]
        residuals = [mech_expr(a.residual, contact_values).subs(placeholder, coefficient) for a in mech.algebraic]
        rates = [rate.subs(input_values) for rate in rates_law]
        return forces, residuals, rates, coefficient

    masses = [expressions.to_sympy(c.mass, ns_mech) for c in mech.coordinates]
    forces, residuals, rates, coefficient = compose(contact)
    # assumed (steady-sliding) form: contact quantities positive, then expanded
    forces_p, residuals_p, rates_p, _ = compose({**contact, **positive})
    back = {positive[name]: contact[name] for name in positive}
    forces_a = [f.subs(back) for f in forces_p]
    residuals_a = [r.subs(back) for r in residuals_p]
    rates_a = [r.subs(back) for r in rates_p]

    eliminated = _solve_algebraic(mech, algebraic, residuals)
    eliminated_a = _solve_algebraic(mech, algebraic, residuals_a)
    accel = [_tidy(f.subs(eliminated) / m) for f, m in zip(forces, masses)]
    rhs = sp.Matrix(list(velocities) + accel + [r.subs(eliminated) for r in rates])
    rhs_a = sp.Matrix(list(velocities) + [_tidy(f.subs(eliminated_a) / m) for f, m in zip(forces_a, masses)]
                      + [r.subs(eliminated_a) for r in rates_a])

    mad = coords + algebraic + fstates
    eq_syms = tuple(_real(f"{s}_0") for s in mad)
    defaults = {psym[name]: p.default for name, p in spec.parameters.items()}
    at_rest = {v: 0 for v in velocities}
    equations = [f.subs(at_rest) for f in forces_a] + [r.subs(at_rest) for r in residuals_a] + \
                [r.subs(at_rest) for r in rates_a]
    to_eq = dict(zip(mad, eq_syms))

    conditions = []
    for cond in list(mech.validity) + list(law.validity):
        ns = dict(ns_mech)
        ns.update(contact)
        ns.update(ns_law)
        ns.update({name: sym for name, sym in zip(law.inputs, inputs)})
        expr = expressions.to_sympy(cond.tree, ns, vel_of)
        expr = expr.subs({sym: contact[name] for name, sym in zip(law.inputs, inputs)})
        conditions.append((cond.reason, _tidy(expr.subs(at_rest).subs(to_eq))))

    solution, chain, notes, extra, polynomial = _solve_equilibrium(
        equations, list(mad), defaults, conditions, to_eq, spec, coords, _contact_coords(contact, coords, velocities))
    residual = sp.Matrix(equations).subs(to_eq)
    if solution is not None:
        chain = [(to_eq[u], _tidy(value.subs(to_eq))) for u, value in chain]
        equilibrium = {}
        for symbol, value in chain:  # params only; repeated subexpressions are left for CSE
            equilibrium[symbol] = value.subs(equilibrium)
        equilibrium = {to_eq[s]: equilibrium[to_eq[s]] for s in mad}
        guess = dict(equilibrium)
    else:
        equilibrium = None
        chain = []
        guess = _linear_guess(residual, eq_syms)
    validity = conditions + extra

    M, D, K = _mad_matrices(masses, forces_a, residuals_a, rates_a, coords, velocities, algebraic, fstates)
    sub_eq = dict(to_eq)
    sub_eq.update(at_rest)
    M, D, K = (_tidy(mat.subs(sub_eq)) for mat in (M, D, K))
    states = coords + velocities + fstates
    A = _tidy(rhs_a.jacobian(states).subs(sub_eq))

    rates_m = sp.Matrix(rates_a) if fstates else sp.zeros(0, 1)
    forces_mu = sp.Matrix([mech_expr(c.force, {**contact, **positive}) for c in mech.coordinates])
    forces_mu = forces_mu.subs(_solve_algebraic(mech, algebraic, [mech_expr(a.residual, {**contact, **positive})
                                                                   for a in mech.algebraic])).subs(back)
    coupling = {
        "df_mu_dxdot": _jac(rates_m, velocities, len(fstates)).subs(sub_eq),
        "df_mu_dx": _jac(rates_m, coords, len(fstates)).subs(sub_eq),
        "df_mu_dmu": _jac(rates_m, fstates, len(fstates)).subs(sub_eq),
        "df_x_dmu": forces_mu.jacobian([placeholder]).subs(placeholder, coefficient).subs(sub_eq),
    }
    coupling = {key: _tidy(value) for key, value in coupling.items()}

    operating_point = None
    if mech.operating_point is not None:
        operating_point = {name: _tidy(contact[name].subs(at_rest).subs(to_eq))
                           for name in mech.operating_point.quantities}
    return SymbolicModel(
        name=spec.name, params=params, coords=coords, velocities=velocities, algebraic=algebraic,
        friction_states=fstates, mad_coords=mad, states=states, rhs=rhs, equilibrium_symbols=eq_syms,
        equilibrium=equilibrium, equilibrium_residual=residual, equilibrium_guess=guess, validity=validity,
        M=M, D=D, K=K, A=A, coupling=coupling, n_finite=len(states), friction_law=law_obj,
        contact=contact, definitions=definitions,
        equations={"masses": masses, "forces": forces, "residuals": residuals, "coefficient": coefficient,
                   "rates": rates},
        equilibrium_notes=notes, equilibrium_chain=chain, equilibrium_polynomial=polynomial,
        parameter_defaults=defaults, operating_point=operating_point,
        operating_point_description=mech.operating_point.description if mech.operating_point else "",
    )


def _outputs(law, ns_law, coefficient_law) -> dict:
    """Output name -> (column, expression): measured states and the coefficient."""
    states = {s.name for s in law.states}
    return {name: (column, ns_law[name] if name in states else coefficient_law)
            for name, column in law.outputs().items()}


def _similarity(law, ns_law) -> dict | None:
    if law.similarity is None:
        return None
    return {"quantity": expressions.to_sympy(law.similarity.quantity, ns_law), "text": law.similarity.text,
            "exponents": {k: dict(v) for k, v in law.similarity.exponents.items()}}


def _contact_coords(contact, coords, velocities) -> set:
    """Coordinates the contact quantities depend on at rest."""
    rest = {v: 0 for v in velocities}
    return {c for c in coords if any(expr.subs(rest).has(c) for expr in contact.values())}


def _positive_contact(mech, law) -> list[str]:
    """Contact quantities Q with a declared condition ``Q > 0`` (in the mechanics or the law)."""
    names = [c.tree[1] for c in list(mech.validity) + list(law.validity)
             if c.tree[0] == "name" and c.tree[1] in mech.contact]
    return list(dict.fromkeys(names))


def _jac(rows: sp.Matrix, cols, n_rows: int) -> sp.Matrix:
    if n_rows == 0 or not cols:
        return sp.zeros(n_rows, len(cols))
    return rows.jacobian(cols)


def _solve_algebraic(mech, algebraic, residuals) -> dict:
    """Solve the algebraic residuals for the algebraic coordinates (must be unique)."""
    if not algebraic:
        return {}
    try:
        solutions = sp.solve(residuals, list(algebraic), dict=True)
    except NotImplementedError:
        solutions = []
    if len(solutions) != 1 or set(solutions[0]) != set(algebraic):
        names = ", ".join(str(a) for a in algebraic)
        raise ModelFileError(f"key 'algebraic': the residuals cannot be solved uniquely for {names}",
                             source=str(mech.path))
    return solutions[0]


def _mad_matrices(masses, forces, residuals, rates, coords, velocities, algebraic, fstates):
    """MAD form of eq. (1): rows (coords, algebraic, states), cols X = (coords, algebraic, states)."""
    X = list(coords) + list(algebraic) + list(fstates)
    n, nc, na = len(X), len(coords), len(algebraic)
    M, D, K = sp.zeros(n, n), sp.zeros(n, n), sp.zeros(n, n)
    for i, (mass, force) in enumerate(zip(masses, forces)):
        M[i, i] = mass
        for j, v in enumerate(velocities):
            D[i, j] = -sp.diff(force, v)
        for j, x in enumerate(X):
            K[i, j] = -sp.diff(force, x)
    for a, residual in enumerate(residuals):
        i = nc + a
        for j, v in enumerate(velocities):
            D[i, j] = sp.diff(residual, v)
        for j, x in enumerate(X):
            K[i, j] = sp.diff(residual, x)
    for s, rate in enumerate(rates):
        i = nc + na + s
        for j, v in enumerate(velocities):
            D[i, j] = -sp.diff(rate, v)
        D[i, i] = 1
        for j, x in enumerate(X):
            K[i, j] = -sp.diff(rate, x)
    return M, D, K


# --------------------------------------------------------------------------- equilibrium


def _solve_equilibrium(equations, unknowns, defaults, conditions, to_eq, spec, coords, avoid):
    """Closed-form steady state by eliminating linear unknowns, then one polynomial of degree <= 2.

    Returns ``(solution, chain, notes, extra_validity)``: ``solution`` maps every unknown
    to an expression in the parameters (None -> numeric fallback); ``chain`` is the same
    solution as ordered steps ``(unknown, expr in params and earlier unknowns)``.
    """
    notes: list[str] = []
    order, remaining, pending = _eliminate_linear(equations, unknowns, avoid)
    roots: list = [None]
    owners: list = []
    if not remaining and not pending:
        notes.append("every unknown follows by eliminating linear equations: the steady state is unique")
    if remaining or pending:
        roots, owners = _polynomial_roots(remaining, pending, to_eq, notes)
    if not roots:
        notes.append("no closed form: the steady state is found by Newton iteration on the residual")
        return None, None, notes, [], None

    solutions, chains = [], []
    for root in roots:
        chain = ([root] if root else []) + list(reversed(order))
        solution = {}
        for unknown, value in chain:
            solution[unknown] = value.subs(solution)
        solutions.append(solution)
        chains.append(chain)
    index, why = _choose_branch(solutions, defaults, conditions, to_eq, equations, spec, coords)
    if why:
        notes.append(why)
    chosen = solutions[index]
    extra = [("no real steady state (discriminant < 0)", sp.factor(arg)) for arg in _sqrt_args(chosen)]
    polynomial = None
    if roots[index] is not None:
        u = roots[index][0]
        polynomial = (to_eq[u], [_tidy(c.subs(to_eq)) for c in sp.Poly(owners[index], u).all_coeffs()])
    return chosen, chains[index], notes, extra, polynomial


def _eliminate_linear(equations, unknowns, avoid):
    """Eliminate unknowns that appear linearly, one by one.

    Returns ``(order, remaining, pending)``: the eliminated ``(unknown, expression in the
    unknowns still remaining)`` in order, the unknowns left and the equations left.
    """
    order: list[tuple] = []
    remaining = list(unknowns)
    pending = [sp.numer(sp.together(e)) for e in equations]
    pending = [e for e in pending if e != 0]
    while True:
        pick = _linear_pick(pending, remaining, avoid)
        if pick is None:
            break
        index, unknown, value = pick
        order.append((unknown, value))
        remaining.remove(unknown)
        pending = [sp.numer(sp.together(e.subs(unknown, value))) for k, e in enumerate(pending) if k != index]
        pending = [e for e in pending if _tidy(e) != 0]
    return order, remaining, pending


def _polynomial_roots(remaining, pending, to_eq, notes):
    """Roots ``(unknown, root)`` of the one polynomial of degree <= 2 left, and the factor
    each root comes from; empty when none is left in that form."""
    if not (len(remaining) == 1 and len(pending) == 1):
        return [], []
    u = remaining[0]
    poly = _polynomial(pending[0], u)
    if poly is None or poly.degree() < 1:
        return [], []
    factors = [f for f, _ in sp.factor_list(poly.as_expr(), u)[1] if f.has(u)]
    degrees = [sp.Poly(f, u).degree() for f in factors]
    if not factors or max(degrees) > 2:
        return [], []
    roots = [(u, root) for f in factors for root in sp.solve(f, u)]
    owners = [f for f in factors for _ in sp.solve(f, u)]
    notes.append(f"the steady state reduces to a polynomial of degree {max(degrees)} in "
                 f"{to_eq.get(u, u)}; the other unknowns follow from it")
    return roots, owners


def _linear_pick(pending, remaining, avoid):
    """An equation linear in one unknown to eliminate next.

    Preference: a coefficient free of other unknowns; an unknown not in ``avoid`` (the
    coordinates the contact quantities depend on stay to the end, as in the paper's
    eqs. (11)-(17)); the equation with the fewest unknowns.
    """
    best = None
    for index, eq in enumerate(pending):
        present = [u for u in remaining if eq.has(u)]
        for unknown in present:
            poly = _polynomial(eq, unknown)
            if poly is None or poly.degree() != 1:
                continue
            a, b = poly.all_coeffs()
            if a == 0:
                continue
            others = [u for u in remaining if u != unknown]
            key = (int(bool(others) and a.has(*others)), int(unknown in avoid), len(present), index)
            if best is None or key < best[0]:
                best = (key, index, unknown, a, b)
    if best is None:
        return None
    _, index, unknown, a, b = best
    return index, unknown, sp.cancel(-b / a)


def _polynomial(expr, unknown):
    try:
        poly = sp.Poly(sp.expand(expr), unknown)
    except sp.PolynomialError:
        return None
    if any(c.has(unknown) for c in poly.all_coeffs()):
        return None
    # coefficients must not contain non-polynomial functions of the unknown
    if not expr.is_polynomial(unknown):
        return None
    return poly


def _sqrt_args(solution: dict) -> list:
    args = []
    for expr in solution.values():
        for power in expr.atoms(sp.Pow):
            if power.exp == sp.Rational(1, 2) or power.exp == -sp.Rational(1, 2):
                if not any(_tidy(power.base - a) == 0 for a in args):
                    args.append(power.base)
    return args


def _choose_branch(solutions, defaults, conditions, to_eq, equations, spec, coords):
    """Index of the solution that is real, solves the equations and meets every validity
    condition at the default parameters (ties: the one closest to the unloaded position)."""
    if len(solutions) == 1:
        return 0, ""
    scored = []
    for index, solution in enumerate(solutions):
        values = {}
        ok = True
        for unknown, expr in solution.items():
            value = complex(sp.N(expr.subs(defaults)))
            if not (math.isfinite(value.real) and abs(value.imag) <= 1e-12 * max(1.0, abs(value.real))):
                ok = False
            values[unknown] = value.real
        if not ok:
            continue
        at = {**defaults, **values}
        scale = 1.0 + max(abs(v) for v in at.values())
        if any(abs(complex(sp.N(eq.subs(at)))) > 1e-9 * scale for eq in equations):
            continue
        if any(float(cond.subs(defaults).subs({to_eq[u]: v for u, v in values.items()})) <= 0
               for _, cond in conditions):
            continue
        scored.append((sum(values[c] ** 2 for c in coords), index))
    if not scored:
        raise ModelFileError(f"none of the {len(solutions)} steady-state branches satisfies the validity "
                             "conditions at the default parameters", source=str(spec.path))
    scored.sort()
    reasons = "; ".join(reason for reason, _ in conditions)
    why = (f"{len(solutions)} roots; the branch used is the one that is real and valid at the default "
           f"parameters (excluded: {reasons})")
    if len(scored) > 1:
        why += "; several are valid there: the one closest to the unloaded position is used"
    return scored[0][1], why


def _linear_guess(residual: sp.Matrix, unknowns) -> dict:
    """Start for Newton: solve the residual linearised at zero (zeros if singular)."""
    zero = {u: 0 for u in unknowns}
    J = residual.jacobian(unknowns).subs(zero)
    r0 = residual.subs(zero)
    try:
        step = J.LUsolve(-r0)
        if any(s.has(sp.nan, sp.zoo, sp.oo) for s in step):
            raise ValueError
        return {u: _tidy(s) for u, s in zip(unknowns, step)}
    except (ValueError, ZeroDivisionError, NonInvertibleMatrixError):
        return zero
