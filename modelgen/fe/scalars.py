"""The scalar side of a matrix mechanics file, evaluated for N parameter sets at once.

Every scalar expression of the file (definitions, contact operating values, coefficients
of the affine terms, validity conditions) becomes a function of the mechanics parameters
and the friction coefficient ``mu``: definitions and contact quantities are expanded in
place, then sympy builds the expressions from the parsed trees and lambdifies them
(NumPy, common subexpressions shared). User text is never evaluated.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..symbolic import expressions
from ..symbolic.numeric import vector_function
from .spec import MatrixMechanicsSpec


class ScalarFunctions:
    """Compiled scalar expressions of one matrix mechanics file.

    ``parameter_names``: the mechanics parameters (row order of ``p``); every function
    takes ``p`` (n_mech, N) and ``mu`` (N,) and returns (k, N) float64.
    """

    def __init__(self, mechanics: MatrixMechanicsSpec):
        self.parameter_names = tuple(mechanics.parameters)
        self.symbols = tuple(sp.Symbol(name, real=True) for name in self.parameter_names)
        self.mu = sp.Symbol(mechanics.coefficient, real=True)
        namespace = dict(zip(self.parameter_names, self.symbols))
        namespace[mechanics.coefficient] = self.mu
        for name, quantity in mechanics.definitions.items():
            namespace[name] = expressions.to_sympy(quantity.tree, namespace)
        self.contact_names = tuple(mechanics.contact)
        self.contact_exprs = []
        for name, quantity in mechanics.contact.items():
            namespace[name] = expressions.to_sympy(quantity.value, namespace)
            self.contact_exprs.append(namespace[name])
        self.namespace = namespace
        self.args = list(self.symbols) + [self.mu]
        self._contact = vector_function(self.contact_exprs, self.args)
        self.depends_on_mu = any(expr.has(self.mu) for expr in self.contact_exprs)
        self.conditions = [(c.reason, c.text, expressions.to_sympy(c.tree, namespace)) for c in mechanics.validity]
        self._conditions = vector_function([expr for *_, expr in self.conditions], self.args)

    def sympy(self, tree) -> sp.Expr:
        """The sympy expression of a scalar tree of this file (parameters and ``mu``)."""
        return expressions.to_sympy(tree, self.namespace)

    def compile(self, trees) -> callable:
        """``f(p, mu) -> (len(trees), N)`` for a list of scalar trees."""
        fn = vector_function([self.sympy(tree) for tree in trees], self.args)
        return lambda p, mu: fn(list(p) + [np.asarray(mu, dtype=np.float64)], _n(p, mu))

    def contact_values(self, p: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """Operating values of the contact quantities (n_contact, N), declaration order."""
        return self._contact(list(p) + [np.asarray(mu, dtype=np.float64)], _n(p, mu))

    def validity(self, p: np.ndarray, mu: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """``[(reason, holds bool (N,))]`` of the file's ``[[validity]]`` conditions."""
        values = self._conditions(list(p) + [np.asarray(mu, dtype=np.float64)], _n(p, mu))
        return [(reason, row > 0) for (reason, _, _), row in zip(self.conditions, values)]


def _n(p: np.ndarray, mu) -> int:
    return p.shape[1] if p.ndim == 2 and p.shape[0] else np.asarray(mu).reshape(-1).shape[0]
