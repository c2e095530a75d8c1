"""Simulating a fitted friction law over an application, and its bias band (section 3.2).

The fitted law is integrated with the application's measured inputs, starting from the
measured (smoothed) initial state.  ``bias = measured(smoothed) - simulated`` for each
state; the band of an application is ``[min(bias), max(bias)]`` per state.  The paper's
envelopes shift the measured curves by these constants and refit the law (done cheaply by
:meth:`modelgen.identify.fit.ApplicationFit.refit`).

Integration.  The generated C simulator ``modelgen.codegen.simulate.simulate_law`` is used
when it is available (``backend="auto"``).  Otherwise, for laws whose rates are linear in
the states for given inputs (Coulomb has no states; Ostermeyer is linear in ``(mu, T_p)``
once ``r(t)`` is known), ``y' = A(u) y + b(u)`` is discretised *exactly* with the inputs
held at their interval means: the augmented matrix ``[[A, b], [0, 0]] * dt`` is
exponentiated for all intervals at once (scaling and squaring, Taylor order 12), and the
trajectory is the prefix product of these matrices, computed in ``log2(n)`` vectorised
rounds.  Laws that are not linear in their states fall back to a classic RK4 loop.
Every path reads the inputs as linear between samples (:data:`INPUT_HOLD`, the shared
convention of :mod:`modelgen.lawsim.hold`: interval means, RK4 stages at the ends and the
mean), as the synthetic generator makes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..lawsim import hold as _hold

#: the input convention of the fits' simulations (shared with the generator)
INPUT_HOLD = _hold.DEFAULT

__all__ = ["LawSimulator", "simulator", "bias_band"]


def _expm_stack(M: np.ndarray) -> np.ndarray:
    """``expm`` of each matrix in a stack (T, p, p), scaling and squaring with Taylor(12)."""
    norm = np.max(np.sum(np.abs(M), axis=-1)) if M.size else 0.0
    s = int(max(0, np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    X = M / (2.0**s)
    eye = np.broadcast_to(np.eye(M.shape[-1]), M.shape)
    E = eye.copy()
    for k in range(12, 0, -1):
        E = eye + (X @ E) / k
    for _ in range(s):
        E = E @ E
    return E


def _prefix_products(E: np.ndarray) -> np.ndarray:
    """P[k] = E[k] @ E[k-1] @ ... @ E[0] for a stack (T, p, p) (Hillis-Steele scan)."""
    P = E.copy()
    step = 1
    while step < P.shape[0]:
        P[step:] = P[step:] @ P[:-step]
        step *= 2
    return P


@dataclass
class LawSimulator:
    """Picklable simulator of one friction law (sympy expressions; compiled lazily).

    states, inputs, params: names in the law's order; symbols: the law's sympy symbols
    (states, inputs, params).
    A, b: for a law linear in its states, ``rates = A @ states + b`` as sympy expressions
        (A: n_s x n_s, b: n_s), in inputs and params; ``None`` for a nonlinear law.
    rates: the rates themselves, used by the RK4 fallback.
    """

    name: str
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    params: tuple[str, ...]
    symbols: tuple
    rates: tuple
    A: tuple | None
    b: tuple | None
    _fns: object = field(default=None, repr=False, compare=False)
    _generated: object = field(default=None, repr=False, compare=False)

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_fns"] = None
        state["_generated"] = None
        return state

    def _generated_simulator(self):
        """(simulate_law, model) of the code generator, or False when unavailable."""
        if self._generated is None:
            from modelgen import registry
            from modelgen.codegen import simulate as generated
            from modelgen.errors import UserError

            try:
                model = generated.resolve_model(self.name)
            except UserError:  # a law no shipped model carries: NumPy path
                self._generated = False
                return self._generated
            compiled = getattr(registry.evaluator(model, "auto"), "compiled", False)
            # without the compiled loop the exact NumPy discretisation below is faster
            self._generated = (generated.simulate_law, model) if compiled else False
        return self._generated

    def _compile(self):
        if self._fns is None:
            import sympy

            syms = list(self.symbols)
            rates = sympy.lambdify(syms, list(self.rates), modules="numpy")
            lin = None
            if self.A is not None:
                args = syms[len(self.states):]
                lin = (sympy.lambdify(args, [list(row) for row in self.A], modules="numpy"),
                       sympy.lambdify(args, list(self.b), modules="numpy"))
            self._fns = (rates, lin)
        return self._fns

    def relaxation_rates(self, params, inputs) -> np.ndarray | None:
        """Diagonal of ``A`` (1/s, one per state) at the mean of ``inputs`` (n_in, T).

        A physical friction law relaxes: each state's own rate coefficient is negative.
        ``None`` for a law that is not linear in its states.
        """
        _, lin = self._compile()
        if lin is None:
            return None
        mean = np.mean(np.atleast_2d(inputs), axis=1)
        A = np.array(lin[0](*mean, *np.asarray(params, dtype=np.float64)), dtype=np.float64)
        return np.diag(A)

    def simulate(self, params, x0, inputs, dt: float, backend: str = "auto") -> np.ndarray:
        """Integrate the law.

        params: (n_params,) in the law's order; x0: (n_s,) initial state;
        inputs: (n_in, T) sampled every ``dt`` s; returns states (n_s, T), float64.
        A non-finite result (a diverging fitted law) is returned as it is.
        """
        params = np.asarray(params, dtype=np.float64)
        x0 = np.asarray(x0, dtype=np.float64)
        inputs = np.atleast_2d(np.asarray(inputs, dtype=np.float64))
        if backend in ("auto", "c"):
            generated = self._generated_simulator()
            if generated:
                simulate_law, model = generated
                return np.asarray(simulate_law(model, params, x0, inputs, dt), dtype=np.float64)
            if backend == "c":
                raise RuntimeError(f"no generated simulator for friction law {self.name!r}")
        rates, lin = self._compile()
        T = inputs.shape[1]
        ns = len(self.states)
        if lin is not None:
            mid = _hold.interval_mean(inputs[:, :-1], inputs[:, 1:], INPUT_HOLD)
            args = list(mid) + list(params)
            Afn, bfn = lin
            A = np.array([[np.broadcast_to(np.asarray(a, dtype=np.float64), (T - 1,)) for a in row]
                          for row in Afn(*args)])
            b = np.array([np.broadcast_to(np.asarray(v, dtype=np.float64), (T - 1,)) for v in bfn(*args)])
            M = np.zeros((T - 1, ns + 1, ns + 1))
            M[:, :ns, :ns] = np.moveaxis(A, -1, 0) * dt
            M[:, :ns, ns] = b.T * dt
            with np.errstate(over="ignore", invalid="ignore"):
                P = _prefix_products(_expm_stack(M))
                z0 = np.append(x0, 1.0)
                out = np.empty((ns, T))
                out[:, 0] = x0
                out[:, 1:] = (P @ z0)[:, :ns].T
            return out
        out = np.empty((ns, T))
        y = x0.copy()
        out[:, 0] = y
        f = lambda y, u: np.array(rates(*y, *u, *params), dtype=np.float64)  # noqa: E731
        for i in range(T - 1):
            ua, um, ub = _hold.rk4_stages(inputs[:, i], inputs[:, i + 1], INPUT_HOLD)
            k1 = f(y, ua)
            k2 = f(y + 0.5 * dt * k1, um)
            k3 = f(y + 0.5 * dt * k2, um)
            k4 = f(y + dt * k3, ub)
            y = y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            out[:, i + 1] = y
        return out


def simulator(law) -> LawSimulator:
    """Build a :class:`LawSimulator` from a ``FrictionLaw`` (symbolic core)."""
    import sympy

    states = list(law.states)
    rates = [sympy.sympify(r) for r in list(law.rates)]
    A = b = None
    if states:
        J = sympy.Matrix(rates).jacobian(states)
        if not any(J.has(s) for s in states):
            zero = {s: 0 for s in states}
            A = tuple(tuple(J[i, j] for j in range(len(states))) for i in range(len(states)))
            b = tuple(sympy.simplify(r.xreplace(zero)) for r in rates)
    return LawSimulator(
        name=law.name,
        states=tuple(s.name for s in states),
        inputs=tuple(s.name for s in law.inputs),
        params=tuple(p.name for p in law.params),
        symbols=tuple(states) + tuple(law.inputs) + tuple(law.params),
        rates=tuple(rates),
        A=A, b=b,
    )


def bias_band(measured: np.ndarray, simulated: np.ndarray) -> tuple[float, float]:
    """``(min, max)`` of ``measured - simulated`` (both (T,)); NaN if the simulation failed."""
    bias = np.asarray(measured) - np.asarray(simulated)
    if not np.all(np.isfinite(bias)):
        return (float("nan"), float("nan"))
    return (float(bias.min()), float(bias.max()))
