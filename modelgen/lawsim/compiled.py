"""A friction law of a law file as NumPy functions of (states, inputs, parameters).

The rates and their Jacobian are the law's compiled unit (:func:`.unit.law_unit`, keyed by
the law's content); the coefficient and the definitions are evaluated from the law's
symbolic form (:func:`modelgen.symbolic.derive.friction_law`: parsed expressions → sympy →
``lambdify``; the user's text is never evaluated). Used by :mod:`.integrate` and :mod:`.steady`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class LawFunctions:
    """``rates(x, u, p)`` (n,), ``jacobian(x, u, p)`` (n, n) = d rates / d x, ``outputs(X, U, p)``:
    name -> array for the coefficient and every definition, evaluated along columns
    (``X`` (n_states, T), ``U`` (n_inputs, T)). Names in the law's order; ``coefficient_name``
    is the column of the coefficient (the state or parameter it is, else ``"coefficient"``);
    ``signs``: declared parameter signs; ``defaults``: parameter defaults."""

    name: str
    source: str
    params: tuple
    states: tuple
    inputs: tuple
    definitions: tuple
    coefficient_name: str
    defaults: dict
    units: dict
    measured: dict
    _unit: object
    _out: object

    def rates(self, x, u, p) -> np.ndarray:
        return np.array(self._unit._rates(*x, *u, *p), dtype=np.float64).reshape(len(self.states))

    def jacobian(self, x, u, p) -> np.ndarray:
        n = len(self.states)
        J = self._unit.jacobian(list(x), list(u), list(p))
        return np.array([[0.0 if e is None else e for e in row] for row in J], dtype=np.float64).reshape(n, n)

    def outputs(self, X, U, p) -> dict:
        T = np.shape(X)[1] if len(X) else np.shape(U)[1]
        values = self._out(*X, *U, *p)
        names = (self.coefficient_name, *self.definitions)
        return {name: np.broadcast_to(np.asarray(v, dtype=np.float64), (T,)).copy()
                for name, v in zip(names, values)}


def law_functions(law) -> LawFunctions:
    """The :class:`LawFunctions` of a law-file path, a ``LawSpec``, a ``FrictionLaw`` or its
    :class:`~.facts.LawFacts`."""
    import sympy as sp

    from ..symbolic.derive import FrictionLaw, friction_law
    from ..symbolic.spec import LawSpec, read_law

    from .unit import law_unit

    if "unit_content" in getattr(law, "__dict__", {}):     # a law's facts (.facts.LawFacts): its symbolic law
        law = law.symbolic
    if not isinstance(law, FrictionLaw):
        spec = law if isinstance(law, LawSpec) else read_law(Path(law))
        unit, law = law_unit(spec), friction_law(spec)[0]
    else:
        unit = law_unit(law)
    states, inputs, params = list(law.states), list(law.inputs), list(law.params)
    args = states + inputs + params
    coefficient = law.coefficient
    name = str(coefficient) if coefficient in set(states) | set(params) else "coefficient"
    definitions = [str(d) for d in law.definitions if str(d) not in {str(s) for s in args}]
    outs = [coefficient] + [law.definitions[d] for d in law.definitions if str(d) in definitions]

    def fn(exprs):
        return sp.lambdify(args, exprs, modules="numpy", cse=True)

    return LawFunctions(
        name=law.name, source=str(getattr(law, "source", "")), params=tuple(map(str, params)),
        states=tuple(map(str, states)), inputs=tuple(map(str, inputs)), definitions=tuple(definitions),
        coefficient_name=name, defaults=dict(law.defaults), units=dict(law.units), measured=dict(law.measured),
        _unit=unit, _out=fn(outs))
