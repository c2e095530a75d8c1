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
a positive symbol (a :class:`sympy.Dummy`, so it can never meet a user's name), so
``abs(F_n*v_r)`` becomes ``F_n*v_r`` and ``sign(...)`` becomes 1. The nonlinear ``rhs``
keeps the expressions as written.

Checks, each a one-line :class:`ModelFileError` naming the file and the key: an
expression that is not finite as written (``1/(k-k)``, ``log(k-k)``); at the default
parameters, a definition or mass that is complex or not finite, a mass that is not
positive, a steady state that is complex or not finite, and a non-finite or complex
entry of M, D, K or A (named by the equation of its row); an equation that reduces to a
condition on the parameters alone at rest (``rate = "alpha + 0*mu"``: no steady state)
or an unknown that no equation fixes. Anything sympy raises on a model is reported the
same way instead of a traceback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from . import expressions
from ..errors import ModelFileError
from .similarity import check_similarity
from .spec import FitSpec, LawSpec, ModelSpec

#: bump when the derivation changes; part of the on-disk cache key
SYMBOLIC_VERSION = 4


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
    ``units``: parameter and state name -> unit text; ``source``: the law file's path;
    ``admissible``: where the law is physical (``[admissible]``): {"bounds": name -> (lo, hi),
    "conditions": [(reason, sympy expression in the parameters that must be > 0)],
    "relax": bool, "jacobian": d(rates)/d(states) (n_states, n_states) sympy Matrix}.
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
    #: parameter name -> declared sign (+1 positive, -1 negative); undeclared parameters absent
    signs: dict = field(default_factory=dict)
    source: str = ""
    admissible: dict = field(default_factory=dict)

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
    # the closed form's relaxing steady states at the defaults when there are several: the one
    # used first, then the others; each {"states": law state -> value, "max_real": 1/s}
    steady_alternatives: list = field(default_factory=list)
    parameter_defaults: dict = field(default_factory=dict)  # Symbol -> default value
    # contact quantity -> expression in params and equilibrium symbols (velocities zero)
    # at the mechanics' declared operating point; None when it declares none
    operating_point: dict | None = None
    operating_point_description: str = ""

    @property
    def steady_ambiguity(self) -> str:
        """:func:`modelgen.lawsim.roots.steady_ambiguity` of :attr:`steady_alternatives`."""
        from ..lawsim.roots import steady_ambiguity

        return steady_ambiguity(self.steady_alternatives)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(str(p) for p in self.params)

    def at_equilibrium(self) -> dict:
        """Substitution mad coord -> equilibrium symbol, velocities -> 0."""
        sub = dict(zip(self.mad_coords, self.equilibrium_symbols))
        sub.update({v: 0 for v in self.velocities})
        return sub


#: expressions whose full expansion would have more terms than this are not expanded
#: (cancel, expand): (x + y + z + ...)**n grows combinatorially and would stall the derivation
MAX_EXPANSION = 400
#: the reason of a set whose steady state lies on a kink (a max/min/abs/sign switching exactly there)
KINK = ("the steady state lies on a kink of the model (a max, min, abs or sign switches exactly there): "
        "its one-sided linearisations differ")
#: the reason of a set whose closed-form steady state has a square root of an argument <= 0
DEGENERATE_ROOT = "no real steady state (discriminant < 0) or a degenerate one (= 0: a double root or a branch point)"


def expansion_terms(expr, cap: int = 10**9) -> int:
    """Upper estimate of the number of terms of ``expand(expr)`` (iterative, capped at ``cap``).

    Sums add, products multiply, a power of a sum with integer exponent ``e`` gives the
    multinomial count ``C(n + |e| - 1, |e|)``; everything else counts as one term.
    """
    order, stack = [], [expr]
    while stack:
        node = stack.pop()
        order.append(node)
        if isinstance(node, (sp.Add, sp.Mul, sp.Pow)):
            stack.extend(node.args)
    size: dict = {}
    for node in reversed(order):
        if isinstance(node, sp.Add):
            value = sum(size[a] for a in node.args)
        elif isinstance(node, sp.Mul):
            value = math.prod(size[a] for a in node.args)
        elif isinstance(node, sp.Pow) and node.exp.is_Integer and size[node.base] > 1:
            e = abs(int(node.exp))
            value = math.comb(size[node.base] + e - 1, e) if e < 10**4 else cap
        else:
            value = 1
        size[node] = min(value, cap)
    return size[expr]


def _tidy(expr):
    """Cheap canonical form: cancel rational structure (no trig/hyperbolic simplification).

    Expressions that would expand to more than :data:`MAX_EXPANSION` terms are left as they are,
    and so is one whose cancelled form has more than twice its operations (+10): cancel puts a
    rational rate's derivative over one denominator and expands it (``d/dv_r`` of ``-a N/(1 +
    (z - z2 v_r)^4)`` became polynomials of degree 8 whose terms, 4e13 at z2 = 50, cancel to
    about 100 in double precision: the state matrix entry -85 instead of -94.1).
    """
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(_tidy)
    if expansion_terms(expr) > MAX_EXPANSION:
        return expr
    try:
        tidy = sp.factor_terms(sp.cancel(expr))
    except (sp.PolynomialError, TypeError, NotImplementedError):
        return expr
    if sp.count_ops(tidy) > 2 * sp.count_ops(expr) + 10:
        return expr
    return tidy


def _real(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


def friction_law(law: LawSpec, check=None) -> tuple[FrictionLaw, dict]:
    """The friction law of a law file alone in sympy, and its namespace (name -> expression).

    Parameters, inputs and states are real symbols named as in the file; definitions are
    expanded in place; the law file's facts (outputs, bands, similarity, fit settings,
    units, defaults) come along, and the similarity declaration is checked. Used by
    :func:`derive` (which applies a composed model's default overrides) and by anything
    that needs the law without a mechanics (e.g. the synthetic procedure generator). ``check(tree, namespace, key)``,
    when given, builds each expression instead of :func:`expressions.to_sympy` (the
    derivation passes one that refuses non-finite and complex values, naming the key).
    """
    build = check or (lambda tree, namespace, key: expressions.to_sympy(tree, namespace))
    params = tuple(_real(name) for name in law.parameters)
    inputs = tuple(_real(name) for name in law.inputs)
    states = tuple(_real(s.name) for s in law.states)
    namespace = dict(zip(law.parameters, params))
    namespace.update(dict(zip(law.inputs, inputs)))
    namespace.update({s.name: sym for s, sym in zip(law.states, states)})
    law_defs = {}
    for name, q in law.definitions.items():
        namespace[name] = law_defs[name] = build(q.tree, namespace, f"definitions.{name}")
    rates = sp.Matrix([build(s.rate, namespace, f"states.{s.name}.rate") for s in law.states]) if states \
        else sp.zeros(0, 1)
    coefficient = build(law.coefficient, namespace, "law.coefficient")
    law_obj = FrictionLaw(
        name=law.name, title=law.title, params=params, states=states, inputs=inputs, rates=rates,
        coefficient=coefficient, measured=dict(law.measured), definitions=law_defs,
        outputs=_outputs(law, namespace, coefficient), bands=tuple(law.bands), similarity=_similarity(law, namespace),
        fit=law.fit, defaults={name: p.default for name, p in law.parameters.items()},
        units={**{n: p.unit for n, p in law.parameters.items()}, **{s.name: s.unit for s in law.states}},
        source=str(law.path), signs={n: p.sign for n, p in law.parameters.items() if p.sign},
        admissible=_admissible(law, namespace, rates, states),
    )
    check_similarity(law_obj)
    return law_obj, namespace


def _admissible(law: LawSpec, namespace: dict, rates: sp.Matrix, states: tuple) -> dict:
    """The law's admissible region in sympy (see :class:`FrictionLaw`)."""
    spec = law.admissible
    return {"bounds": dict(spec.bounds),
            "conditions": [(c.reason, expressions.to_sympy(c.tree, namespace)) for c in spec.conditions],
            "relax": bool(spec.relax),
            "jacobian": rates.jacobian(states) if states else sp.zeros(0, 0)}


class _Where:
    """Where each expression of a model comes from: (file, key) for messages."""

    def __init__(self, spec: ModelSpec):
        mech, law = spec.mechanics, spec.law
        self.mech, self.law = str(mech.path), str(law.path)
        self.coordinate = {c.name: (self.mech, f"coordinates.{c.name}.force") for c in mech.coordinates}
        self.coordinate.update({a.name: (self.mech, f"algebraic.{a.name}.residual") for a in mech.algebraic})
        self.coordinate.update({st.name: (self.law, f"states.{st.name}.rate") for st in law.states})

    def of(self, name) -> tuple[str, str]:
        """(file, key) of the equation of MAD coordinate or state ``name``."""
        return self.coordinate[str(name)]


def _fail(where: tuple[str, str], message: str) -> ModelFileError:
    return ModelFileError(f"key {where[1]!r}: {message}", source=where[0])


def _short(expr, limit: int = 80) -> str:
    text = str(expr)
    return text if len(text) <= limit else text[:limit - 1] + "…"


def _finite(expr, where: tuple[str, str]):
    """``expr`` itself, or a one-line error when sympy made it infinite or undefined."""
    if isinstance(expr, sp.MatrixBase):
        for entry in expr:
            _finite(entry, where)
        return expr
    if expr.has(sp.zoo, sp.nan, sp.oo, -sp.oo):
        raise _fail(where, f"the expression is not finite for any parameters ({_short(expr)}: a division by "
                           "zero, log(0) or similar)")
    return expr


def _number(expr, values: dict):
    """Complex value of ``expr`` at ``values`` (symbol -> number), or None when symbols remain."""
    value = sp.sympify(expr).xreplace(values)
    if value.free_symbols:
        return None
    try:
        return complex(sp.N(value))
    except OverflowError:                  # beyond double precision (exp(2000)): not finite for the evaluators
        return complex(float("inf"))
    except (TypeError, ValueError, ZeroDivisionError):
        return complex(float("nan"))


def _bad(value: complex | None) -> str:
    """"" for a finite real number (or None: not evaluable), else what is wrong with it."""
    if value is None:
        return ""
    if not (math.isfinite(value.real) and math.isfinite(value.imag)):
        return "not finite"
    if abs(value.imag) > 1e-12 * max(1.0, abs(value.real)):
        return f"complex ({value.real:.6g}{value.imag:+.6g}j)"
    return ""


def derive(spec: ModelSpec) -> SymbolicModel:
    """Derive the :class:`SymbolicModel` of a composed model spec.

    Raises :class:`ModelFileError` (one line, file and key) for a model that cannot be
    derived; an unexpected failure inside sympy is reported the same way.
    """
    try:
        return _derive(spec)
    except ModelFileError:
        raise
    except RecursionError:
        raise ModelFileError("the model's expressions are too deeply nested to derive", source=str(spec.path)) \
            from None
    except Exception as exc:  # sympy on unusual input: a message, not a traceback
        raise ModelFileError(f"the derivation failed: {type(exc).__name__}: {_short(exc, 160)}",
                             source=str(spec.path)) from exc


def _derive(spec: ModelSpec) -> SymbolicModel:
    """The derivation in its steps (:class:`_Derivation`), in this order."""
    d = _Derivation(spec)
    d.read_mechanics()
    d.read_law()
    d.equations_of_motion()
    d.steady_state_equations()
    d.validity_conditions()
    d.steady_state()
    d.linearisation()
    d.steady_coefficient()
    return d.result()


class _Derivation:
    """The steps of :func:`_derive`, sharing the model's symbols and namespaces.

    Each step reads what the earlier ones set: the mechanics' definitions and contact
    quantities, the friction law, the equations of motion (as written and in the assumed
    steady-sliding form), the steady-state equations, the validity conditions, the steady
    state (closed form or Newton's start) and the linearisation (MAD matrices, state
    matrix, coupling terms).
    """

    def __init__(self, spec: ModelSpec):
        mech, law = spec.mechanics, spec.law
        self.spec, self.mech, self.law = spec, mech, law
        self.where = _Where(spec)
        self.params = tuple(_real(name) for name in spec.parameters)
        psym = dict(zip(spec.parameters, self.params))
        self.coords = tuple(_real(c.name) for c in mech.coordinates)
        self.velocities = tuple(_real(f"{c.name}_dot") for c in mech.coordinates)
        self.vel_of = {c.name: v for c, v in zip(mech.coordinates, self.velocities)}
        self.algebraic = tuple(_real(a.name) for a in mech.algebraic)
        self.fstates = tuple(_real(s.name) for s in law.states)
        self.inputs = tuple(_real(name) for name in law.inputs)
        self.placeholder = _real(mech.coefficient)
        # mechanics namespace: definitions expand in place
        self.ns_mech = {name: psym[name] for name in mech.parameters}
        self.ns_mech.update({c.name: s for c, s in zip(mech.coordinates, self.coords)})
        self.defaults = {psym[name]: p.default for name, p in spec.parameters.items()}
        self.at_defaults = {symbol: sp.Float(value) for symbol, value in self.defaults.items()}

    def checked(self, tree, namespace, source, key, velocities=None):
        """The sympy form of a tree; finite as written, and finite and real at the defaults."""
        expr = _finite(expressions.to_sympy(tree, namespace, velocities), (source, key))
        problem = _bad(_number(expr, self.at_defaults))
        if problem:
            raise _fail((source, key), f"the value at the default parameters is {problem}")
        return expr

    # ------------------------------------------------------------------ the model files

    def read_mechanics(self) -> None:
        """Definitions (expanded in place) and contact quantities; positive stand-ins for
        contact quantities declared "> 0" (the steady-sliding branch)."""
        mech, file = self.mech, self.where.mech
        self.definitions = {}
        for name, q in mech.definitions.items():
            self.ns_mech[name] = self.definitions[name] = self.checked(q.tree, self.ns_mech, file,
                                                                       f"definitions.{name}", self.vel_of)
        self.contact = {name: self.checked(q.tree, self.ns_mech, file, f"contact.{name}", self.vel_of)
                        for name, q in mech.contact.items()}
        self.positive = {name: sp.Dummy(name, positive=True) for name in _positive_contact(mech, self.law)}

    def read_law(self) -> None:
        law_obj, self.ns_law = friction_law(
            self.law, lambda tree, namespace, key: self.checked(tree, namespace, self.where.law, key))
        law_obj.defaults = {name: self.spec.parameters[name].default for name in self.law.parameters}
        self.law_obj = law_obj
        self.definitions.update(law_obj.definitions)

    def mech_expr(self, tree, contact_values):
        ns = dict(self.ns_mech)
        ns.update(contact_values)
        ns.update({a.name: s for a, s in zip(self.mech.algebraic, self.algebraic)})
        ns[self.mech.coefficient] = self.placeholder
        return expressions.to_sympy(tree, ns, self.vel_of)

    def compose(self, contact_values):
        """Forces, residuals, rates and coefficient with the law plugged in."""
        mech = self.mech
        input_values = {sym: contact_values[name] for name, sym in zip(self.law.inputs, self.inputs)}
        coefficient = self.law_obj.coefficient.subs(input_values)
        forces = [self.mech_expr(c.force, contact_values).subs(self.placeholder, coefficient)
                  for c in mech.coordinates]
        residuals = [self.mech_expr(a.residual, contact_values).subs(self.placeholder, coefficient)
                     for a in mech.algebraic]
        rates = [rate.subs(input_values) for rate in self.law_obj.rates]
        return forces, residuals, rates, coefficient

    # ------------------------------------------------------------------ equations

    def equations_of_motion(self) -> None:
        """Masses, the equations as written and in the assumed (steady-sliding) form, the
        algebraic unknowns eliminated, the first-order right-hand side."""
        mech, file, contact = self.mech, self.where.mech, self.contact
        self.masses = [self.checked(c.mass, self.ns_mech, file, f"coordinates.{c.name}.mass")
                       for c in mech.coordinates]
        _check_masses(mech, self.masses, self.at_defaults)
        for c in mech.coordinates:
            _finite(self.mech_expr(c.force, contact), (file, f"coordinates.{c.name}.force"))
        for a in mech.algebraic:
            _finite(self.mech_expr(a.residual, contact), (file, f"algebraic.{a.name}.residual"))
        self.forces, self.residuals, self.rates, self.coefficient = self.compose(contact)
        # assumed (steady-sliding) form: contact quantities positive, then expanded
        forces_p, residuals_p, rates_p, _ = self.compose({**contact, **self.positive})
        self.back = {self.positive[name]: contact[name] for name in self.positive}
        self.forces_a = [f.subs(self.back) for f in forces_p]
        self.residuals_a = [r.subs(self.back) for r in residuals_p]
        self.rates_a = [r.subs(self.back) for r in rates_p]

        eliminated = _solve_algebraic(mech, self.algebraic, self.residuals)
        eliminated_a = _solve_algebraic(mech, self.algebraic, self.residuals_a)
        accel = [_tidy(f.subs(eliminated) / m) for f, m in zip(self.forces, self.masses)]
        self.rhs = sp.Matrix(list(self.velocities) + accel + [r.subs(eliminated) for r in self.rates])
        self.rhs_a = sp.Matrix(list(self.velocities)
                               + [_tidy(f.subs(eliminated_a) / m) for f, m in zip(self.forces_a, self.masses)]
                               + [r.subs(eliminated_a) for r in self.rates_a])

    def steady_state_equations(self) -> None:
        """The MAD coordinates, their steady-state symbols and the equations at rest."""
        self.mad = self.coords + self.algebraic + self.fstates
        self.eq_syms = tuple(_real(f"{s}_0") for s in self.mad)
        self.at_rest = {v: 0 for v in self.velocities}
        at_rest = self.at_rest
        self.equations = [f.subs(at_rest) for f in self.forces_a] + [r.subs(at_rest) for r in self.residuals_a] + \
                         [r.subs(at_rest) for r in self.rates_a]
        self.to_eq = dict(zip(self.mad, self.eq_syms))

    def validity_conditions(self) -> None:
        """``(reason, expression)`` of the mechanics' and the law's conditions, at steady state."""
        mech, law, contact = self.mech, self.law, self.contact
        self.conditions = []
        keyed = [(self.where.mech, f"validity[{i}].condition") for i in range(len(mech.validity))] + \
                [(self.where.law, f"validity[{i}].condition") for i in range(len(law.validity))]
        for cond, cond_where in zip(list(mech.validity) + list(law.validity), keyed):
            ns = dict(self.ns_mech)
            ns.update(contact)
            ns.update(self.ns_law)
            ns.update({name: sym for name, sym in zip(law.inputs, self.inputs)})
            expr = expressions.to_sympy(cond.tree, ns, self.vel_of)
            expr = expr.subs({sym: contact[name] for name, sym in zip(law.inputs, self.inputs)})
            self.conditions.append((cond.reason, _finite(_tidy(expr.subs(self.at_rest).subs(self.to_eq)),
                                                         cond_where)))
        # a mass is positive in every set, not only at the defaults (_check_masses): a set with
        # m <= 0 is invalid with the reason, never a verdict (m = -1 gave max Re +3.6, "unstable")
        for c, mass in zip(mech.coordinates, self.masses):
            mass = _tidy(mass.subs(self.at_rest).subs(self.to_eq))
            if not (mass.is_number and mass.is_positive):
                self.conditions.append((f"mass of coordinate {c.name} is not positive", mass))

    # ------------------------------------------------------------------ steady state

    def steady_state(self) -> None:
        """The closed-form steady state (and its chain), or Newton's start without one."""
        to_eq, mad = self.to_eq, self.mad
        equation_keys = [self.where.of(u) for u in mad]
        solution, chain, self.notes, extra, self.polynomial, gauges, self.alternatives = _solve_equilibrium(
            self.equations, list(mad), self.defaults, self.conditions, to_eq, self.spec, self.coords,
            _contact_coords(self.contact, self.coords, self.velocities), equation_keys, self.rigid, self.physical)
        self.residual = sp.Matrix(self.equations).subs(to_eq)
        for unknown, row in gauges:  # Newton's residual: the equation that fell away fixes the gauge
            self.residual[row, 0] = to_eq[unknown]
        if solution is not None:
            self.chain = [(to_eq[u], _tidy(value.subs(to_eq))) for u, value in chain]
            equilibrium = {}
            for symbol, value in self.chain:  # params only; repeated subexpressions are left for CSE
                equilibrium[symbol] = value.subs(equilibrium)
            self.equilibrium = {to_eq[s]: equilibrium[to_eq[s]] for s in mad}
            self.guess = dict(self.equilibrium)
        else:
            self.equilibrium = None
            self.chain = []
            frictionless = _frictionless(self.mech, self.mech_expr, self.contact, self.positive, self.back,
                                         self.placeholder, self.at_rest, to_eq)
            back = {s: u for u, s in to_eq.items()}
            self.guess, self.steady_defaults = _default_guess(
                self.spec, self.where, self.residual, self.eq_syms, self.at_defaults,
                len(self.coords) + len(self.algebraic), frictionless, self.fstates,
                lambda root: self.physical({back[s]: v for s, v in root.items()}))
            self.alternatives = self._newton_alternatives(back)
        self.validity = self.conditions + extra

    def _newton_alternatives(self, back: dict) -> list:
        """Without a closed form: every relaxing valid root at the defaults, the evaluators' one
        (Newton's from the model's start) first, when there are several (else []), MAD symbol ->
        value (:func:`.steady_start.relaxing_roots`)."""
        from .steady_start import relaxing_roots

        def valid(root):
            at = {**self.at_defaults, **{s: sp.Float(v) for s, v in root.items()}}
            try:
                return all(float(sp.sympify(cond).xreplace(at)) > 0 for _, cond in self.conditions)
            except (TypeError, ValueError):
                return False

        roots = relaxing_roots(self.residual, self.eq_syms, self.at_defaults, self.steady_defaults,
                               len(self.coords) + len(self.algebraic),
                               lambda root: self.physical({back[s]: v for s, v in root.items()}), valid)
        self.chosen = "the one Newton reaches at the defaults from the model's start"
        return [{back[s]: v for s, v in root.items()} for root in roots] if len(roots) > 1 else []

    def physical(self, values: dict) -> bool:
        """Whether a steady state ``values`` (MAD symbol -> value at the defaults) is one a brake
        can slide at: the law relaxes there (:meth:`relaxes`) and its coefficient of friction lies
        within the law's range (``[fit] ranges coefficient``, else [0, 2]; True where it is not a
        number). Newton's start without a closed form is such a root when there is one:
        ``-kr*(sin(wn*(q - cc)) + 0.5*(q - cc)*v_r)`` (``wn = 20, cc = 0.4``) went from the
        linearisation at zero to the relaxing root q = -0.5186 and was refused at load for its
        negative coefficient while q = 1.0128 (and others in [0, 2]) relax too."""
        from .spec import COEFFICIENT_KEY, COEFFICIENT_RANGE

        if not self.relaxes(values):
            return False
        value = _number(self.coefficient.subs(self.at_rest),
                        {**self.at_defaults, **{k: sp.Float(v) for k, v in values.items()}})
        if value is None or _bad(value):
            return True
        lo, hi = self.law.fit.ranges.get(COEFFICIENT_KEY, COEFFICIENT_RANGE)
        return bool(lo <= value.real <= hi)

    def relaxes(self, values: dict) -> bool:
        """Whether the friction law's own dynamics relax at a steady state ``values`` (MAD
        symbol -> value at the defaults): every eigenvalue of d(rates)/d(states) at fixed
        inputs has a negative real part (True for a law without states)."""
        if not self.fstates:
            return True
        J = sp.Matrix(self.rates_a).jacobian(self.fstates).subs(self.at_rest)
        try:
            J = np.array(J.xreplace({**self.at_defaults, **{k: sp.Float(v) for k, v in values.items()}}).evalf(),
                         dtype=complex)
        except (TypeError, ValueError):
            return True   # not a number there: no preference
        return bool(np.all(np.isfinite(J)) and np.linalg.eigvals(J).real.max() < 0)

    def rigid(self, unknown, order) -> bool:
        """Whether ``unknown``, which no steady-state equation fixes, is a **rigid-body
        coordinate**: a coordinate along whose steady family (the unknowns eliminated so far
        moving with it by constant amounts, no algebraic coordinate or law state moving)
        nothing of the model changes — no force, residual, rate, contact quantity, mass,
        coefficient or validity condition. Its steady position is then a choice (0) and its
        mode has eigenvalue 0 (marginal, as an FE model's rigid-body mode); otherwise the
        steady state is not determined and the model is refused."""
        if unknown not in self.coords:
            return False
        family = {unknown: unknown}
        for eliminated, value in reversed(order):
            family[eliminated] = value.subs(family)
        direction = {}
        for symbol, value in family.items():
            step = _tidy(sp.diff(value, unknown))
            if step.free_symbols & set(self.mad):
                return False  # the family is not a translation
            if step != 0:
                direction[symbol] = step
        if set(direction) - set(self.coords):
            return False
        at_eq = {c: self.to_eq[c] for c in direction}
        exprs = [*self.forces_a, *self.residuals_a, *self.rates_a, *self.contact.values(), *self.masses,
                 self.coefficient]
        shifted = [(e, direction) for e in exprs] + \
                  [(cond, {at_eq[c]: n for c, n in direction.items()}) for _, cond in self.conditions]
        return all(_tidy(sum(sp.diff(e, x) * n for x, n in d.items())) == 0 for e, d in shifted)

    # ------------------------------------------------------------------ linearisation

    def linearisation(self) -> None:
        """MAD matrices, the state matrix and the coupling terms at the steady state; all
        checked finite and real at the defaults."""
        M, D, K = _mad_matrices(self.masses, self.forces_a, self.residuals_a, self.rates_a, self.coords,
                                self.velocities, self.algebraic, self.fstates)
        self.sub_eq = dict(self.to_eq)
        self.sub_eq.update(self.at_rest)
        self.M, self.D, self.K = (_tidy(mat.subs(self.sub_eq)) for mat in (M, D, K))
        self.states = self.coords + self.velocities + self.fstates
        self.A = _tidy(self.rhs_a.jacobian(self.states).subs(self.sub_eq))
        self.coupling = self._coupling()
        self.validity = self.validity + _kinks(self.A)
        _check_at_defaults(self.where, self.at_defaults, self.equilibrium, self.eq_syms, self.mad, self.validity,
                           (self.M, self.D, self.K), self.A, len(self.coords))

    def steady_coefficient(self) -> None:
        """The coefficient of friction at the steady state at the default parameters is finite
        and within the law's coefficient range (``[fit] ranges coefficient``, else [0, 2]),
        whatever the law file declares; a steady state that violates a validity condition
        at the defaults is left to the evaluators (NaN with the reason)."""
        from .spec import COEFFICIENT_KEY, COEFFICIENT_RANGE

        if self.equilibrium is not None:
            values = {s: _number(self.equilibrium[s], self.at_defaults) for s in self.eq_syms}
            if any(v is None or _bad(v) for v in values.values()):
                return
            values = {s: sp.Float(v.real) for s, v in values.items()}
        else:
            values = {s: sp.Float(v) for s, v in self.steady_defaults.items()}
        values.update(self.at_defaults)
        value = _number(self.coefficient.subs(self.sub_eq), values)
        violated = _violated(self.validity, values)
        if violated:
            self._diverging_coefficient(values, value, violated)
            return
        lo, hi = self.law.fit.ranges.get(COEFFICIENT_KEY, COEFFICIENT_RANGE)
        if value is None or (not _bad(value) and lo <= value.real <= hi):
            return
        shown = _bad(value) or f"{value.real:.6g}"
        where = _where_taken(self.spec, self.contact, {str(x) for x in self.law_obj.inputs}, self.sub_eq, values)
        raise _fail((self.where.law, "law.coefficient"),
                    f"the steady coefficient of friction is {shown} {where}, outside [{lo:g}, {hi:g}] where a "
                    "coefficient of friction lies")

    def _diverging_coefficient(self, values: dict, value, violated: list[str]) -> None:
        """Refuse at load a closed-form steady state at the defaults that violates only
        conditions on the steady-state unknowns while the coefficient of friction is not finite
        there: it is not a steady state but the limit where the coefficient diverges. A
        coefficient ``... + 0.01*log(v_r/v_s - 2)`` at v_r = 1, v_s = 0.5 made the Hoffmann
        steady force ``x2 = A/(B + C*log(0)) = 0``: the model loaded, every evaluation at the
        defaults said "contact open (F_n <= 0)", and the study ran on the mapped law. A
        condition on the parameters alone (``v_belt <= 0``: not sliding) is a real invalid
        default and stays the evaluators' (NaN with its reason). ``violated``: the reasons of the
        conditions violated at ``values`` (:func:`_violated`)."""
        if value is None or _bad(value) != "not finite":
            return
        on_parameters = [reason for reason, condition in self.validity
                         if not (sp.sympify(condition).free_symbols & set(self.eq_syms))
                         and reason in _violated([(reason, condition)], values)]
        if on_parameters:
            return
        where = _where_taken(self.spec, self.contact, {str(x) for x in self.law_obj.inputs}, self.sub_eq, values)
        raise _fail((self.where.law, "law.coefficient"),
                    f"the steady coefficient of friction is not finite {where}: no steady state there (the "
                    f"closed form's limit, {'; '.join(violated)}, is where the coefficient "
                    "diverges)")

    def _coupling(self) -> dict:
        mech, sub_eq, fstates = self.mech, self.sub_eq, self.fstates
        values = {**self.contact, **self.positive}
        rates_m = sp.Matrix(self.rates_a) if fstates else sp.zeros(0, 1)
        forces_mu = sp.Matrix([self.mech_expr(c.force, values) for c in mech.coordinates])
        forces_mu = forces_mu.subs(_solve_algebraic(mech, self.algebraic, [self.mech_expr(a.residual, values)
                                                                           for a in mech.algebraic])).subs(self.back)
        coupling = {
            "df_mu_dxdot": _jac(rates_m, self.velocities, len(fstates)).subs(sub_eq),
            "df_mu_dx": _jac(rates_m, self.coords, len(fstates)).subs(sub_eq),
            "df_mu_dmu": _jac(rates_m, fstates, len(fstates)).subs(sub_eq),
            "df_x_dmu": forces_mu.jacobian([self.placeholder]).subs(self.placeholder, self.coefficient).subs(sub_eq),
        }
        return {key: _tidy(value) for key, value in coupling.items()}

    def _alternatives(self) -> list:
        """:attr:`SymbolicModel.steady_alternatives`: per relaxing root at the defaults (the
        used one first) the law states there and the brake's max Re (eigenvalues of A); the
        first also says how it was chosen (``chosen``)."""
        from ..lawsim.roots import CLOSEST

        out = []
        for values in getattr(self, "alternatives", []):
            at = {**self.defaults, **{self.to_eq[u]: sp.Float(v) for u, v in values.items()}}
            try:
                A = np.array(self.A.xreplace(at).evalf(), dtype=complex)
                max_real = float(np.linalg.eigvals(A).real.max()) if np.all(np.isfinite(A)) else float("nan")
            except (TypeError, ValueError):
                max_real = float("nan")
            out.append({"states": {str(u): float(values[u]) for u in values if self.to_eq[u] in self.fstates_eq()},
                        "max_real": max_real})
        if out:     # how the used root (the first) was chosen among them
            out[0]["chosen"] = getattr(self, "chosen", CLOSEST)
        return out

    def fstates_eq(self) -> set:
        """The steady-state symbols of the friction law's states."""
        return {self.to_eq[u] for u in self.fstates if u in self.to_eq}

    def result(self) -> SymbolicModel:
        mech, spec = self.mech, self.spec
        operating_point = None
        if mech.operating_point is not None:
            operating_point = {name: _tidy(self.contact[name].subs(self.at_rest).subs(self.to_eq))
                               for name in mech.operating_point.quantities}
        return SymbolicModel(
            name=spec.name, params=self.params, coords=self.coords, velocities=self.velocities,
            algebraic=self.algebraic, friction_states=self.fstates, mad_coords=self.mad, states=self.states,
            rhs=self.rhs, equilibrium_symbols=self.eq_syms, equilibrium=self.equilibrium,
            equilibrium_residual=self.residual, equilibrium_guess=self.guess, validity=self.validity,
            M=self.M, D=self.D, K=self.K, A=self.A, coupling=self.coupling, n_finite=len(self.states),
            friction_law=self.law_obj, contact=self.contact, definitions=self.definitions,
            equations={"masses": self.masses, "forces": self.forces, "residuals": self.residuals,
                       "coefficient": self.coefficient, "rates": self.rates},
            equilibrium_notes=self.notes, equilibrium_chain=self.chain, equilibrium_polynomial=self.polynomial,
            steady_alternatives=self._alternatives(),
            parameter_defaults=self.defaults, operating_point=operating_point,
            operating_point_description=mech.operating_point.description if mech.operating_point else "",
        )


def _where_taken(spec, contact: dict, inputs: set, sub_eq: dict, values: dict) -> str:
    """Where the steady coefficient at the defaults is taken, in words: the model, its
    operating point (the law's inputs there) and the composed file's ``[defaults]``."""
    point = [(name, _number(expr.subs(sub_eq), values)) for name, expr in contact.items() if name in inputs]
    point = ", ".join(f"{name} = {v.real:.6g}" for name, v in point if v is not None and not _bad(v))
    overrides = ", ".join(f"{k} = {v:g}" for k, v in spec.overrides.items())
    return (f"at the steady state of {spec.name!r} at the default parameters"
            + (f" (operating point {point})" if point else "")
            + (f" (with the [defaults] of {spec.path}: {overrides})" if overrides else ""))


def _check_masses(mech, masses, at_defaults) -> None:
    """Every mass is positive at the default parameters."""
    for c, mass in zip(mech.coordinates, masses):
        value = _number(mass, at_defaults)
        if value is not None and not value.real > 0:
            raise _fail((str(mech.path), f"coordinates.{c.name}.mass"),
                        f"the mass is {value.real:g} at the default parameters; a mass must be positive")


def _violated(validity, values) -> list[str]:
    """Reasons of the validity conditions that evaluate to a finite number <= 0 at ``values``."""
    out = []
    for reason, condition in validity:
        value = _number(condition, values)
        if value is not None and not _bad(value) and not value.real > 0:
            out.append(reason)
    return out


def _check_at_defaults(where: _Where, at_defaults: dict, equilibrium, eq_syms, mad, validity, mdk, A, n_coords):
    """The steady state (closed form) and the matrices at the default parameters are finite and real.

    A failing validity condition at the defaults is allowed (those sets are invalid, with
    their reason); a complex or infinite value is an error naming the equation's key.
    """
    if equilibrium is None:
        return
    values = dict(at_defaults)
    for mad_coord, symbol in zip(mad, eq_syms):
        value = _number(equilibrium[symbol], at_defaults)
        problem = _bad(value)
        if problem:
            reasons = _violated(validity, at_defaults)
            why = f" ({reasons[0]})" if reasons else ""
            raise _fail(where.of(mad_coord), f"the steady state {symbol} is {problem} at the default "
                                             f"parameters{why}")
        if value is not None:
            values[symbol] = sp.Float(value.real)
    if _violated(validity, values):
        return  # invalid at the defaults: the evaluators give NaN with the reason there
    # rows of A: coordinates (dx/dt = v), velocities (the coordinates' forces), law states (their rates)
    a_rows = list(mad[:n_coords]) * 2 + list(mad[len(mad) - (A.rows - 2 * n_coords):])
    checks = [(label, matrix, mad, "linearised") for label, matrix in zip("MDK", mdk)] + \
             [("A", A, a_rows, "first-order")]
    for label, matrix, rows, system in checks:
        for (i, j), entry in _entries(matrix):
            problem = _bad(_number(entry, values))
            if problem:
                raise _fail(where.of(rows[i]), f"{label}[{i}, {j}] of the {system} system is {problem} at the "
                                               "default parameters")


def _entries(matrix):
    for i in range(matrix.rows):
        for j in range(matrix.cols):
            if matrix[i, j] != 0:
                yield (i, j), matrix[i, j]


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


def _solve_equilibrium(equations, unknowns, defaults, conditions, to_eq, spec, coords, avoid, keys, rigid=None,
                       relaxes=None):
    """Closed-form steady state by eliminating linear unknowns, then one polynomial of degree <= 2.

    Returns ``(solution, chain, notes, extra_validity, polynomial, gauges)``: ``solution``
    maps every unknown to an expression in the parameters (None -> numeric fallback);
    ``chain`` is the same solution as ordered steps ``(unknown, expr in params and earlier
    unknowns)``; ``gauges`` the rigid-body coordinates held at 0 (:func:`_eliminate_linear`);
    ``relaxes(values)`` whether the law's own dynamics relax at a root (:func:`_choose_branch`);
    ``alternatives``: the values at the defaults of every valid root where the law relaxes, the
    one used first, when there are several (else empty).
    """
    notes: list[str] = []
    order, remaining, pending, gauges, pending_keys = _eliminate_linear(equations, unknowns, avoid, keys, to_eq,
                                                                        rigid)
    notes += [f"{to_eq.get(u, u)} = 0: {u} is a rigid-body coordinate (the model does not depend on its "
              "position, so its steady position is a choice; its mode has eigenvalue 0, marginal)"
              for u, _ in gauges]
    roots: list = [None]
    owners: list = [None]
    if not remaining and not pending:
        notes.append("every unknown follows by eliminating linear equations: the steady state is unique")
    if remaining or pending:
        roots, owners, note = _low_degree_roots(pending, remaining, to_eq)
        notes += [note] if note else []
    if not roots:
        notes.append("no closed form: the steady state is found by Newton iteration on the residual")
        return None, None, notes, [], None, gauges, []

    solutions, chains = [], []
    for root in roots:
        chain = ([root] if root else []) + list(reversed(order))
        solution = {}
        for unknown, value in chain:
            solution[unknown] = value.subs(solution)
        solutions.append(solution)
        chains.append(chain)
    index, why, alternatives = _choose_branch(solutions, defaults, conditions, to_eq, equations, spec, coords,
                                              relaxes, pending_keys[0] if pending_keys else None)
    if why:
        notes.append(why)
    chosen = solutions[index]
    # a square root of the closed form must have a positive argument: below 0 the steady state
    # is complex; at 0 it is a double root or a branch point (sqrt(v_r - v0) at v_r = v0, its
    # slope infinite), where neither the steady state's Jacobian nor the linearisation exists
    extra = [(DEGENERATE_ROOT, sp.factor(arg)) for arg in _sqrt_args(chosen)]
    polynomial = None
    if roots[index] is not None:
        u = roots[index][0]
        polynomial = (to_eq[u], [_tidy(c.subs(to_eq)) for c in sp.Poly(owners[index], u).all_coeffs()])
    return chosen, chains[index], notes, extra, polynomial, gauges, alternatives


def _eliminate_linear(equations, unknowns, avoid, keys, to_eq, rigid=None):
    """Eliminate unknowns that appear linearly, one equation at a time.

    Returns ``(order, remaining, pending, gauges, keys)``: ``order`` the eliminated ``(unknown,
    expression in the unknowns still remaining)`` in elimination order, the unknowns left,
    the equations left (numerators, none identically zero) and ``gauges``: ``(unknown,
    row)`` of each rigid-body coordinate held at 0 and the index of the equation that
    became identically zero in its place (:func:`_undetermined`), and the keys of the
    equations left. ``keys``: (file, key) of
    each equation's source, for the one-line error when an equation fixes no unknown or an
    unknown is fixed by no equation (:func:`_check_determined`). ``rigid(unknown, order)``
    says whether an unknown no equation fixes is a rigid-body coordinate (the model does
    not depend on its position); without it such an unknown is an error.
    """
    order: list[tuple] = []
    remaining = list(unknowns)
    unknown_keys = dict(zip(unknowns, keys))
    dropped: list[int] = []
    # (equation numerator, its key, its row in the residual)
    pending = _nonzero([(sp.numer(sp.together(e)), key, row) for row, (e, key) in enumerate(zip(equations, keys))],
                       dropped, lambda e: e != 0)
    gauges: list[tuple] = []
    while True:
        _undetermined([e for e, _, _ in pending], [k for _, k, _ in pending], remaining, to_eq, unknown_keys,
                      order, rigid, gauges, dropped)
        pick = _linear_pick([e for e, _, _ in pending], remaining, avoid)
        if pick is None:
            return order, remaining, [e for e, _, _ in pending], gauges, [k for _, k, _ in pending]
        index, unknown, value = pick
        order.append((unknown, value))
        remaining.remove(unknown)
        pending = _nonzero([(sp.numer(sp.together(e.subs(unknown, value))), key, row)
                            for k, (e, key, row) in enumerate(pending) if k != index], dropped,
                           lambda e: _tidy(e) != 0)


def _nonzero(pending: list, dropped: list, nonzero) -> list:
    """The ``(equation, key, row)`` entries whose equation is ``nonzero``; the rows of the
    others (equations that became identically zero) are appended to ``dropped``."""
    dropped += [row for e, _, row in pending if not nonzero(e)]
    return [entry for entry in pending if nonzero(entry[0])]


def _undetermined(pending, keys, remaining, to_eq, unknown_keys, order, rigid, gauges, dropped) -> None:
    """:func:`_check_determined`, with an unknown that no equation fixes held at 0 when it is
    a rigid-body coordinate (``rigid``) and an equation fell away in its place: appended to
    ``order`` as ``(unknown, 0)`` and to ``gauges`` as ``(unknown, row)``."""
    free = [u for u in remaining if not any(e.has(u) for e in pending)]
    for unknown in free:
        if rigid is not None and len(dropped) > len(gauges) and rigid(unknown, order):
            gauges.append((unknown, dropped[len(gauges)]))
            order.append((unknown, sp.Integer(0)))
            remaining.remove(unknown)
    _check_determined(pending, keys, remaining, to_eq, unknown_keys)


def _low_degree_roots(pending, remaining, to_eq):
    """Roots of the one remaining polynomial equation when its factors have degree <= 2.

    Returns ``(roots, owners, note)``: ``roots`` as (unknown, root) pairs and the factor
    each comes from; empty lists when there is no such closed form (sympy failing to
    factor counts as none: Newton iteration takes over).
    """
    if len(remaining) != 1 or len(pending) != 1:
        return [], [], ""
    u = remaining[0]
    poly = _polynomial(pending[0], u)
    if poly is None or poly.degree() < 1:
        return [], [], ""
    expr, back = _opaque_atoms(poly.as_expr(), u)
    try:
        factors = [f for f, _ in sp.factor_list(expr, u)[1] if f.has(u)]
        degrees = [sp.Poly(f, u).degree() for f in factors]
        if not factors or max(degrees) > 2:
            return [], [], ""
        # the factors have degree <= 2: their roots need no simplify pass (the roots are _tidy'd later)
        pairs = [(f.xreplace(back), root.xreplace(back)) for f in factors
                 for root in sp.solve(f, u, simplify=False)]
    except (TypeError, ValueError, NotImplementedError, sp.PolynomialError):
        return [], [], ""
    note = (f"the steady state reduces to a polynomial of degree {max(degrees)} in {to_eq.get(u, u)}; the other "
            "unknowns follow from it")
    return [(u, root) for _, root in pairs], [f for f, _ in pairs], note


def _opaque_atoms(expr, u):
    """``expr`` with every function of the parameters (``tanh(v_belt/v0)``, ``sqrt(k)``) as a
    plain symbol, and the map back.

    A polynomial whose coefficients hold such a function has sympy's expression domain, in
    which the quadratic formula runs a full ``simplify`` on its discriminant (minutes for a
    15-term quadratic); over plain symbols it factors it instead (milliseconds).
    """
    atoms = [a for a in expr.atoms(sp.Function, sp.Pow)
             if not a.has(u) and (isinstance(a, sp.Function) or not a.exp.is_Integer)]
    if not atoms:
        return expr, {}
    forward = {a: sp.Dummy(positive=bool(a.is_positive)) for a in atoms}
    return expr.xreplace(forward), {v: k for k, v in forward.items()}


def _check_determined(pending, keys, remaining, to_eq, unknown_keys) -> None:
    """Every remaining equation still contains an unknown, and every unknown is in one of them."""
    for equation, key in zip(pending, keys):
        if (not remaining or not equation.has(*remaining)) and sp.simplify(equation) != 0:
            raise _fail(key, f"at rest this equation reduces to {_short(equation.subs(to_eq))} = 0, a condition on "
                             "the parameters alone: the model has no steady state")
    for unknown in remaining:
        if not any(equation.has(unknown) for equation in pending):
            raise _fail(unknown_keys[unknown], f"no equation fixes the steady-state value "
                                               f"{to_eq.get(unknown, unknown)}: the steady state is not determined")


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
    if expansion_terms(expr) > MAX_EXPANSION:
        return None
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


def _kinks(A: sp.Matrix) -> list:
    """Validity conditions ``|u| > 0`` for every switch ``u`` of the linearisation: the
    argument of a ``Heaviside`` (the derivative of ``max``/``min``), ``sign`` (of ``abs``) or
    ``DiracDelta`` (of ``sign``) in the state matrix. Where ``u = 0`` at the steady state it
    lies on a kink of the model: the one-sided linearisations differ, and the derivative
    sympy takes there (``Heaviside(0) = 1/2``, ``sign(0) = 0``) is the slope of neither side."""
    args: list = []
    for entry in A:
        for atom in entry.atoms(sp.Heaviside, sp.sign, sp.DiracDelta):
            u = atom.args[0]
            if u.free_symbols and not any(_tidy(u - a) == 0 or _tidy(u + a) == 0 for a in args):
                args.append(u)
    return [(KINK, sp.Abs(u)) for u in args]


def _sqrt_args(solution: dict) -> list:
    args = []
    for expr in solution.values():
        for power in expr.atoms(sp.Pow):
            if power.exp == sp.Rational(1, 2) or power.exp == -sp.Rational(1, 2):
                if not any(_tidy(power.base - a) == 0 for a in args):
                    args.append(power.base)
    return args


def _choose_branch(solutions, defaults, conditions, to_eq, equations, spec, coords, relaxes=None, where=None):
    """Index of the solution that is real, solves the equations and meets every validity
    condition at the default parameters; among several, one where the friction law's own
    dynamics relax (``relaxes(values)``: every eigenvalue of d(rates)/d(states) at fixed inputs
    has a negative real part — a root where the law grows on its own is no operating point a
    brake stays at), then the one closest to the unloaded position. None valid: one line naming
    ``where`` (the equation the roots come from) and why each root fails."""
    if len(solutions) == 1:
        return 0, "", []
    scored, failed, at = [], [], {}
    for index, solution in enumerate(solutions):
        values = _real_values(solution, defaults)
        if values is None or not _branch_valid(values, defaults, conditions, to_eq, equations):
            failed.append(_branch_failure(values, defaults, conditions, to_eq))
            continue
        grows = int(relaxes is not None and not relaxes(values))
        scored.append((grows, sum(values[c] ** 2 for c in coords), index))
        at[index] = values
    if not scored:
        why = "; ".join(f"root {i + 1}: {text}" for i, text in enumerate(failed))
        message = (f"none of the {len(solutions)} steady-state branches is real and satisfies the validity "
                   f"conditions at the default parameters ({why}): the model has no steady state there")
        raise _fail(where, message) if where else ModelFileError(message, source=str(spec.path))
    scored.sort()
    relaxing = [at[index] for grows, _, index in scored if not grows] if relaxes is not None else []
    return scored[0][-1], _branch_why(len(solutions), conditions, len(scored),
                                      sum(1 for grows, _, _ in scored if not grows)), \
        relaxing if len(relaxing) > 1 else []


def _branch_failure(values, defaults: dict, conditions, to_eq: dict) -> str:
    """Why a root is not a steady state at the defaults, in words."""
    if values is None:
        return "complex or not finite"
    at = {to_eq[u]: v for u, v in values.items()}
    for reason, cond in conditions:
        try:
            if float(cond.subs(defaults).subs(at)) <= 0:
                return reason
        except (TypeError, ValueError):
            continue
    return "does not solve the equations"


def _real_values(solution: dict, defaults: dict) -> dict | None:
    """The solution's unknowns at the default parameters as floats; None if any is not real and finite."""
    values = {}
    ok = True
    for unknown, expr in solution.items():
        try:
            value = complex(sp.N(expr.xreplace(defaults)))   # numbers for symbols: no subs machinery
        except (TypeError, ValueError, ZeroDivisionError):
            value = complex(float("nan"))
        if not (math.isfinite(value.real) and abs(value.imag) <= 1e-12 * max(1.0, abs(value.real))):
            ok = False
        values[unknown] = value.real
    return values if ok else None


def _branch_valid(values: dict, defaults: dict, conditions, to_eq: dict, equations) -> bool:
    """Whether a branch's values at the defaults solve the equations and meet every validity condition."""
    at = {**defaults, **values}
    scale = 1.0 + max(abs(v) for v in at.values())
    if any(abs(complex(sp.N(eq.subs(at)))) > 1e-9 * scale for eq in equations):
        return False
    return not any(float(cond.subs(defaults).subs({to_eq[u]: v for u, v in values.items()})) <= 0
                   for _, cond in conditions)


def _branch_why(n_solutions: int, conditions, n_valid: int, n_relaxing: int | None = None) -> str:
    """The sentence saying how the branch was chosen among ``n_solutions`` roots
    (``n_relaxing`` of the ``n_valid`` valid ones where the law's own dynamics relax)."""
    reasons = "; ".join(reason for reason, _ in conditions)
    why = (f"{n_solutions} roots; the branch used is the one that is real and valid at the default "
           f"parameters (excluded: {reasons})")
    if n_valid > 1 and n_relaxing is not None and 0 < n_relaxing < n_valid:
        why += (f"; several are valid there, {n_relaxing} where the friction law's own dynamics relax (the others "
                "grow on their own: no operating point): of those, the one closest to the unloaded position is used")
    elif n_valid > 1:
        why += "; several are valid there: the one closest to the unloaded position is used"
    return why


def _frictionless(mech, mech_expr, contact, positive, back, placeholder, at_rest, to_eq) -> sp.Matrix:
    """The mechanics' steady-state rows (forces, then algebraic residuals) with the friction
    coefficient set to zero, in the steady-state symbols."""
    values = {**contact, **positive}
    rows = [mech_expr(c.force, values) for c in mech.coordinates] + \
           [mech_expr(a.residual, values) for a in mech.algebraic]
    return sp.Matrix([r.subs(placeholder, 0).subs(back).subs(at_rest).subs(to_eq) for r in rows])


def _default_guess(spec, where, residual, eq_syms, at_defaults, n_mechanics, frictionless,
                   fstates, relaxes=None) -> tuple[dict, dict]:
    """Newton's start for every parameter set: the residual's linearisation at zero where
    Newton converges from it at the defaults (to a root where the law relaxes, ``relaxes``),
    else the steady state at the defaults found from the model's operating point
    (:mod:`.steady_start`). A model whose steady state is
    not finite at its defaults is refused here, at load, naming the law's rate (or
    coefficient). Returns ``(guess, steady state at the defaults {symbol: float})``."""
    from .steady_start import default_steady_state

    linear = _linear_guess(residual, eq_syms)
    found, why, from_linear = default_steady_state(residual, eq_syms, at_defaults, linear, n_mechanics,
                                                   frictionless, relaxes)
    if found is None:
        key = where.of(fstates[0]) if fstates else (where.law, "law.coefficient")
        raise _fail(key, why)
    guess = linear if from_linear else {symbol: sp.Float(value) for symbol, value in found.items()}
    return guess, found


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
    except (ValueError, ZeroDivisionError):  # sympy's NonInvertibleMatrixError is a ValueError
        return zero
