"""A friction law linearised at its steady state, for coupling with matrix mechanics.

The law (a friction-law file, :class:`modelgen.symbolic.spec.LawSpec`) has states ``s``, inputs
``u`` (contact quantities such as ``F_n``, ``v_r``), parameters ``q``, rates
``s' = f(s, u, q)`` and a coefficient ``mu = c(s, u, q)``. At steady sliding with
inputs ``u0`` the states rest at ``s0`` with ``f(s0, u0, q) = 0``; the perturbations obey

    δs' = A δs + B δu,        δmu = c_s·δs + c_u·δu,

with ``A = ∂f/∂s``, ``B = ∂f/∂u``, ``c_s = ∂c/∂s``, ``c_u = ∂c/∂u`` at ``(s0, u0)``. All
four are sympy derivatives of the law as :func:`modelgen.symbolic.derive.friction_law` builds
it (the one home of a law's symbolic form and facts). Inputs with a declared condition
``Q > 0`` (in the mechanics or the law) are positive on the sliding branch, so
``abs(F_n*v_r)`` is ``F_n*v_r`` there, as in :mod:`modelgen.symbolic.derive`.

The steady state is closed-form when sympy solves ``f = 0`` for ``s`` uniquely, else a
batched Newton iteration from the solution of the rates linearised at ``s = 0``. A root where
the law's own dynamics grow (an eigenvalue of ``A`` with a positive real part: no operating
point a brake stays at) is replaced, per set, by one where they relax — one of sympy's several
closed-form roots, or Newton from other starts — where there is one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..symbolic import expressions
from ..symbolic.numeric import vector_function
from ..symbolic.derive import friction_law
from ..symbolic.spec import LawSpec

NEWTON_MAX_ITERATIONS = 60
NEWTON_TOLERANCE = 1e-13


@dataclass
class LawPoint:
    """The law at steady state for N sets: ``states`` (ns, N), ``coefficient`` (N,),
    ``A`` (N, ns, ns), ``B`` (N, ns, nu), ``c_s`` (N, ns), ``c_u`` (N, nu), ``ok`` bool (N,)."""

    states: np.ndarray
    coefficient: np.ndarray
    A: np.ndarray
    B: np.ndarray
    c_s: np.ndarray
    c_u: np.ndarray
    ok: np.ndarray

    def taken(self, rows: np.ndarray) -> LawPoint:
        """The law at the sets ``rows`` (indices into the N sets)."""
        return LawPoint(self.states[:, rows], self.coefficient[rows], self.A[rows], self.B[rows], self.c_s[rows],
                        self.c_u[rows], self.ok[rows])


class LinearisedLaw:
    """Numeric steady state and linearisation of one friction law (see module doc).

    ``law``: the law file; ``positive_inputs``: inputs with a declared condition ``Q > 0``
    (the steady-sliding branch); ``defaults``: parameter name -> default of the composed
    model (its ``[defaults]`` applied), carried by :attr:`symbolic`.
    """

    def __init__(self, law: LawSpec, positive_inputs=(), defaults: dict | None = None):
        self.spec = law
        symbolic, namespace = friction_law(law)
        if defaults:
            symbolic.defaults = {name: float(defaults.get(name, value)) for name, value in symbolic.defaults.items()}
        #: the law as written, with its facts (:class:`~modelgen.symbolic.derive.FrictionLaw`)
        self.symbolic = symbolic
        self.parameter_names = symbolic.parameter_names
        self.input_names = symbolic.input_names
        self.state_names = symbolic.state_names
        q, u, s = symbolic.params, symbolic.inputs, symbolic.states
        # steady-sliding branch: inputs declared "> 0" are positive there (abs(F_n*v_r) = F_n*v_r)
        branch = {x: sp.Dummy(x.name, positive=True) for x in u if x.name in positive_inputs}
        back = {dummy: x for x, dummy in branch.items()}
        rates_branch = symbolic.rates.subs(branch)
        rates = rates_branch.subs(back)
        coefficient = symbolic.coefficient.subs(branch).subs(back)
        self.n_states, self.n_inputs = len(s), len(u)
        args = list(q) + list(u) + list(s)
        self._rates = vector_function(list(rates), args)
        self._rate_jacobian = vector_function(list(rates.jacobian(s)) if s else [], args)
        self._input_jacobian = vector_function(list(rates.jacobian(u)) if s and u else [], args)
        self._coefficient = vector_function([coefficient], args)
        self._c_s = vector_function([sp.diff(coefficient, x) for x in s], args)
        self._c_u = vector_function([sp.diff(coefficient, x) for x in u], args)
        self.closed_form = None
        self._steady = None
        self._guess = None
        self._branches = []
        if s:
            self._steady_state_functions(rates_branch, q, u, s, back)
        self._conditions = [(c.reason, vector_function([expressions.to_sympy(c.tree, namespace)], args))
                            for c in law.validity]

    def _steady_state_functions(self, rates, q, u, s, back) -> None:
        """Closed-form steady state of ``rates`` (on the sliding branch) when sympy finds a
        unique one, else the start guess of the Newton iteration."""
        try:
            solutions = sp.solve(list(rates), list(s), dict=True)
        except (NotImplementedError, sp.PolynomialError):
            solutions = []
        if len(solutions) == 1 and set(solutions[0]) == set(s):
            solved = {x: solutions[0][x].subs(back) for x in s}
            self.closed_form = {str(x): solved[x] for x in s}
            self._steady = vector_function([solved[x] for x in s], list(q) + list(u))
            return
        if len(solutions) > 1 and all(set(solution) == set(s) for solution in solutions):
            # several roots: per set the one where the law relaxes (:meth:`steady_states`)
            self._branches = [vector_function([solution[x].subs(back) for x in s], list(q) + list(u))
                              for solution in solutions]
        zero = dict.fromkeys(s, 0)
        jacobian = rates.jacobian(s).subs(zero)
        try:
            step = jacobian.LUsolve(-rates.subs(zero))
            if any(item.has(sp.nan, sp.zoo, sp.oo) for item in step):
                raise ValueError
        except (ValueError, ZeroDivisionError, sp.NonInvertibleMatrixError):
            step = sp.zeros(len(s), 1)
        self._guess = vector_function(list(step.subs(back)), list(q) + list(u))

    # ------------------------------------------------------------------ numeric

    def steady_states(self, q: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(states (ns, N), converged bool (N,))`` at parameters ``q`` (nq, N), inputs ``u`` (nu, N)."""
        n = q.shape[1] if q.size else u.shape[1]
        if not self.n_states:
            return np.empty((0, n)), np.ones(n, dtype=bool)
        columns = list(q) + list(u)
        if self._steady is not None:
            states = self._steady(columns, n)
            return states, np.all(np.isfinite(states), axis=0)
        states, converged = self._newton(columns, self._guess(columns, n), n)
        relaxed = self.relaxes(columns, states, n)
        if relaxed.all():
            return states, converged
        # a root where the law grows on its own is no operating point: another root where it
        # relaxes, from the closed-form branches or Newton from other starts, where there is one
        candidates = [branch(columns, n) for branch in self._branches]
        candidates += [self._newton(columns, factor * np.where(np.isfinite(states), states, 1.0), n)[0]
                       for factor in (0.5, 1.5, 2.0, -1.0)]
        for other in candidates:
            better = ~relaxed & self.relaxes(columns, other, n)
            states[:, better], converged[better] = other[:, better], True
            relaxed |= better
        return states, converged

    def relaxes(self, columns: list, states: np.ndarray, n: int) -> np.ndarray:
        """bool (N,): ``states`` is a finite root where every eigenvalue of ``∂f/∂s`` has a
        negative real part (the law's own dynamics relax)."""
        with np.errstate(all="ignore"):
            residual = self._rates(columns + list(states), n)
            A = self._rate_jacobian(columns + list(states), n).reshape(self.n_states, self.n_states, n)
            A = A.transpose(2, 0, 1)
            finite = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(states), axis=0)
            scale = 1.0 + np.max(np.abs(np.where(np.isfinite(states), states, 0.0)), axis=0)
            size = 1.0 + np.max(np.abs(np.where(np.isfinite(A), A, 0.0)), axis=(1, 2))
            root = np.all(np.abs(residual) <= 1e-9 * scale * size, axis=0)
            out = np.zeros(n, dtype=bool)
            if finite.any():
                out[finite] = np.linalg.eigvals(A[finite]).real.max(axis=1) < 0
        return out & root & finite

    def _newton(self, columns: list, states: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Batched Newton on the rates from ``states``: ``(states, converged)``, NaN where not."""
        states = np.array(states, dtype=np.float64)
        converged = np.zeros(n, dtype=bool)
        for _ in range(NEWTON_MAX_ITERATIONS):
            every = columns + list(states)
            residual = self._rates(every, n)
            jacobian = self._rate_jacobian(every, n).reshape(self.n_states, self.n_states, n).transpose(2, 0, 1)
            with np.errstate(all="ignore"):
                try:
                    step = np.linalg.solve(jacobian, -residual.T[..., None])[..., 0].T
                except np.linalg.LinAlgError:
                    step = np.full_like(states, np.nan)
            states = states + step
            scale = 1.0 + np.max(np.abs(states), axis=0)
            converged = np.all(np.abs(step) <= NEWTON_TOLERANCE * scale, axis=0)
            if converged.all():
                break
        states[:, ~converged] = np.nan
        return states, converged

    def at_steady_state(self, q: np.ndarray, u: np.ndarray) -> LawPoint:
        """Steady state, coefficient and linearisation (:class:`LawPoint`) for N sets."""
        n = q.shape[1] if q.size else u.shape[1]
        states, ok = self.steady_states(q, u)
        columns = list(q) + list(u) + list(states)
        ns, nu = self.n_states, self.n_inputs
        A = self._rate_jacobian(columns, n).reshape(ns, ns, n).transpose(2, 0, 1)
        B = self._input_jacobian(columns, n).reshape(ns, nu, n).transpose(2, 0, 1) if ns and nu \
            else np.zeros((n, ns, nu))
        coefficient = self._coefficient(columns, n)[0]
        c_s = self._c_s(columns, n).T
        c_u = self._c_u(columns, n).T
        ok &= np.isfinite(coefficient)
        return LawPoint(states, coefficient, A, B, c_s, c_u, ok)

    def coefficient(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The steady-state coefficient (N,) at inputs ``u`` (NaN where no steady state)."""
        states, _ = self.steady_states(q, u)
        n = states.shape[1]
        return self._coefficient(list(q) + list(u) + list(states), n)[0]

    def validity(self, q: np.ndarray, u: np.ndarray, states: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """``[(reason, holds bool (N,))]`` for the law's own validity conditions."""
        n = states.shape[1]
        columns = list(q) + list(u) + list(states)
        return [(reason, fn(columns, n)[0] > 0) for reason, fn in self._conditions]

