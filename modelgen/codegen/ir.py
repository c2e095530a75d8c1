"""The intermediate form every backend template renders: CSE'd outputs over array slots.

A :class:`ModelIR` holds, per generated function, the common subexpressions (in
evaluation order) and the flattened outputs. Every free symbol is replaced by a
*slot* symbol whose name says which array and which component it reads:

=========  =====================================  ==============================
slot       meaning                                array (component-major)
=========  =====================================  ==============================
``p_j``    model parameter j                      ``p[j*n + i]`` (set i of n)
``e_j``    equilibrium value of MAD coordinate j  per-set local ``e[j]``
``y_j``    first-order state j                    ``y[j*n + i]``
=========  =====================================  ==============================

Printers map slot names to array expressions, so parameters never print as names.
The ordering is deterministic: outputs follow the symbolic model's own order and
``sympy.cse`` runs with canonical ordering on the same input each time.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import sympy as sp

from ..lawsim.steady import NOT_A_ROOT

SLOT = re.compile(r"^(p|e|y|q|s|u)_(\d+)$")


@dataclass(frozen=True)
class Function:
    """One generated routine: ``temps`` then ``outputs`` (flattened row-major to ``shape``).

    ``needs``: the slot kinds its expressions read, e.g. ``{"p", "e"}``.
    """

    name: str
    temps: tuple[tuple[sp.Symbol, sp.Expr], ...]
    outputs: tuple[sp.Expr, ...]
    shape: tuple[int, ...]
    needs: frozenset[str]


@dataclass
class ModelIR:
    """Everything the templates need for one model (names, sizes, functions)."""

    name: str
    parameter_names: tuple[str, ...]
    parameter_defaults: tuple[float, ...]
    mad_names: tuple[str, ...]
    state_names: tuple[str, ...]
    law_name: str
    law_parameter_names: tuple[str, ...]
    law_parameter_index: tuple[int, ...]      # position of each law parameter in parameter_names
    law_state_names: tuple[str, ...]
    law_input_names: tuple[str, ...]
    reasons: tuple[str, ...]   # code k>0 means reasons[k-1]; the last one: no steady state found;
    #                            with Newton the one before it: Newton stopped at a point that is not a root
    n_finite: int
    newton: bool                               # equilibrium by Newton (no closed form)
    functions: dict[str, Function] = field(default_factory=dict)

    @property
    def n_params(self) -> int:
        return len(self.parameter_names)

    @property
    def n_mad(self) -> int:
        return len(self.mad_names)

    @property
    def n_states(self) -> int:
        return len(self.state_names)


def _slots(kind: str, symbols) -> dict:
    return {sym: sp.Symbol(f"{kind}_{j}", real=True) for j, sym in enumerate(symbols)}


def _function(name: str, exprs, shape, prefix: str, pre: tuple = ()) -> Function:
    """CSE ``exprs`` (already in slot symbols) into a :class:`Function`."""
    exprs = [sp.sympify(e) for e in exprs]
    temps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols(prefix), order="canonical")
    temps = tuple(pre) + tuple(temps)
    needs = set()
    for expr in [*reduced, *(value for _, value in temps)]:
        for sym in expr.free_symbols:
            match = SLOT.match(sym.name)
            if match:
                needs.add(match.group(1))
    return Function(name, temps, tuple(reduced), tuple(shape), frozenset(needs))


def _flat(matrix: sp.Matrix) -> list:
    return [matrix[i, j] for i in range(matrix.rows) for j in range(matrix.cols)]


def char_poly_function(A: sp.Matrix, subs: dict) -> Function:
    """Coefficients ``[1, c1, ..., cn]`` of ``det(lambda I - A)`` (monic, descending powers).

    The polynomial is formed over placeholder symbols for the non-constant entries of
    ``A`` (Berkowitz, cheap because ``A`` is sparse), then the entries are bound as
    temporaries, so the expansion never multiplies out the entries' own formulas.
    """
    n = A.rows
    placeholders = sp.zeros(n, n)
    entries = []
    for i in range(n):
        for j in range(n):
            value = sp.sympify(A[i, j]).xreplace(subs)
            if value.is_number:
                placeholders[i, j] = value
            else:
                sym = sp.Symbol(f"ae{i * n + j}", real=True)
                placeholders[i, j] = sym
                entries.append((sym, value))
    lam = sp.Symbol("lambda_")
    coeffs = placeholders.charpoly(lam).all_coeffs()
    # the entries' own subexpressions are shared through a first CSE pass
    entry_temps, entry_reduced = sp.cse([v for _, v in entries], symbols=sp.numbered_symbols("r"),
                                        order="canonical")
    pre = tuple(entry_temps) + tuple((sym, value) for (sym, _), value in zip(entries, entry_reduced))
    return _function("char_poly", [sp.expand(c) for c in coeffs], (n + 1,), "t", pre)


def build_ir(sym) -> ModelIR:
    """Build the :class:`ModelIR` of a :class:`modelgen.symbolic.derive.SymbolicModel`."""
    law = sym.friction_law
    params = tuple(sym.params)
    p = _slots("p", params)
    e = _slots("e", sym.equilibrium_symbols)
    y = _slots("y", sym.states)
    pe = {**p, **e}
    names = tuple(str(s) for s in params)
    defaults = tuple(float(sym.parameter_defaults.get(s, float("nan"))) for s in params)
    law_index = tuple(names.index(str(q)) for q in law.params)
    ir = ModelIR(
        name=sym.name,
        parameter_names=names,
        parameter_defaults=defaults,
        mad_names=tuple(str(s) for s in sym.mad_coords),
        state_names=tuple(str(s) for s in sym.states),
        law_name=law.name,
        law_parameter_names=tuple(str(q) for q in law.params),
        law_parameter_index=law_index,
        law_state_names=tuple(str(s) for s in law.states),
        law_input_names=tuple(str(u) for u in law.inputs),
        reasons=tuple(reason for reason, _ in sym.validity) + (
            (NOT_A_ROOT, "steady state not found (Newton did not converge)") if sym.equilibrium is None
            else ("no real steady state",)),
        n_finite=int(sym.n_finite),
        newton=sym.equilibrium is None,
    )
    nm, ns = len(sym.mad_coords), len(sym.states)
    add = ir.functions.__setitem__
    if sym.equilibrium is not None:
        add("equilibrium", _function(
            "equilibrium", [sp.sympify(sym.equilibrium[s]).xreplace(p) for s in sym.equilibrium_symbols], (nm,), "t"))
    else:
        residual = sp.Matrix(sym.equilibrium_residual)
        add("eq_guess", _function(
            "eq_guess", [sp.sympify(sym.equilibrium_guess.get(s, 0)).xreplace(p) for s in sym.equilibrium_symbols],
            (nm,), "t"))
        add("eq_residual", _function("eq_residual", _flat(residual.xreplace(pe)), (residual.rows,), "t"))
        add("eq_jacobian", _function(
            "eq_jacobian", _flat(residual.jacobian(list(sym.equilibrium_symbols)).xreplace(pe)), (nm, nm), "t"))
    add("validity", _function("validity", [sp.sympify(expr).xreplace(pe) for _, expr in sym.validity],
                              (len(sym.validity),), "t"))
    add("matrices", _function("matrices", _flat(sym.M.xreplace(pe)) + _flat(sym.D.xreplace(pe))
                              + _flat(sym.K.xreplace(pe)), (3, nm, nm), "t"))
    add("state_matrix", _function("state_matrix", _flat(sym.A.xreplace(pe)), (ir.n_finite, ir.n_finite), "t"))
    add("char_poly", char_poly_function(sym.A, pe))
    py = {**p, **y}
    rhs = sp.Matrix(sym.rhs)
    add("rhs", _function("rhs", _flat(rhs.xreplace(py)), (ns,), "t"))
    add("jacobian", _function("jacobian", _flat(rhs.jacobian(list(sym.states)).xreplace(py)), (ns, ns), "t"))
    return ir
