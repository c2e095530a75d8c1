"""A friction law as a casadi expression graph: simulation, outputs and exact derivatives.

The symbolic law (:class:`~modelgen.symbolic.derive.FrictionLaw`, sympy) is converted
node by node into casadi ``SX`` expressions (:func:`to_casadi`), so the same graph serves
the output-error fit, the algebraic least-squares fit and the steady states; nothing
depends on the model-file parser's tree format.

Simulation. One RK4 step from sample ``k`` to ``k+1`` uses the inputs at ``k``, their mean
(the half step) and ``k+1``: the inputs are linear between samples (:data:`INPUT_HOLD`, the
shared convention of :mod:`modelgen.lawsim.hold`, also that of the generated simulator
:mod:`modelgen.codegen.simulate` and of the synthetic generator); the step is one per
function or, on output error's grid split at input jumps (:mod:`.grid`), one per interval
(0 between the two nodes at a jump). ``mapaccum`` unrolls the step over the ``N`` intervals
of an application; the residual function and its Jacobian with respect to the parameters
and the free initial states are one casadi ``Function`` per length ``N`` (cached), so a fit
costs a few evaluations of compiled graphs with exact derivatives.

Initial states. Measured states start at their (smoothed) measured value. An unmeasured
state starts at its steady state for the first input (closed form from sympy when the
rate equations can be solved for it, else casadi's Newton ``rootfinder`` on the same
graph, differentiable through the implicit function theorem) or is a free unknown.

Objects of this module hold casadi functions and are rebuilt per process
(:func:`compiled`); what travels between processes is the sympy law.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import sympy as sp

from ..lawsim import hold as _hold
from ..lawsim.steady import RELAX_STEPS, ROOT_STEP_TOLERANCE

#: the input convention of the fits' simulations (shared with the generator)
INPUT_HOLD = _hold.DEFAULT

__all__ = ["to_casadi", "CasadiLaw", "compiled"]

_UNARY = {
    sp.exp: ca.exp, sp.log: ca.log, sp.tanh: ca.tanh, sp.sin: ca.sin, sp.cos: ca.cos,
    sp.Abs: ca.fabs, sp.sign: ca.sign, sp.sqrt: ca.sqrt,
}


def _fold(args, op):
    out = args[0]
    for a in args[1:]:
        out = op(out, a)
    return out


def _power(expr, base, exponent):
    if expr.exp == sp.Rational(1, 2):
        return ca.sqrt(base)
    if expr.exp.is_Integer and int(expr.exp) == -1:
        return 1.0 / base
    return base ** exponent


def to_casadi(expr, symbols: dict):
    """casadi expression of a sympy ``expr``; ``symbols`` maps sympy Symbol -> casadi symbol."""
    if expr in symbols:
        return symbols[expr]
    if expr.is_Number or expr.is_NumberSymbol:
        return float(expr)
    args = [to_casadi(a, symbols) for a in expr.args]
    if expr.is_Add:
        return _fold(args, lambda a, b: a + b)
    if expr.is_Mul:
        return _fold(args, lambda a, b: a * b)
    if expr.is_Pow:
        return _power(expr, *args)
    unary = next((_UNARY[kind] for kind in type(expr).__mro__ if kind in _UNARY), None)
    if unary is not None:   # by class or base class: a model file's sign() subclasses sympy's
        return unary(args[0])
    if isinstance(expr, (sp.Max, sp.Min)):
        return _fold(args, ca.fmax if isinstance(expr, sp.Max) else ca.fmin)
    raise NotImplementedError(f"no casadi counterpart for {expr.func.__name__} in {expr}")





def _relaxed(flow: ca.Function, others, n: int):
    """The states (n,) reached from 1 by following the law's own rates at fixed inputs and
    parameters, ``x += h r / (1 + h |dr_i/dx_i|)`` per state over :data:`modelgen.lawsim.steady.RELAX_STEPS` (the
    steps of :func:`modelgen.lawsim.steady.limited_relaxation`, here as casadi expressions): small
    ``h`` follows the flow, large ``h`` is the diagonal Newton step where the law relaxes
    (``dr/dx < 0``) and a step limited to ``r / |dr/dx|`` along the flow where it does not
    (a flat tail, where Newton from 1 runs away: ``z' = -a (z + tanh(z)/2 - z2 v_r)/(1 + (z -
    z2 v_r)^4)`` at ``z2 v_r`` above about 1.5). A step that is not finite is not taken. The
    guess of the steady-state Newton, whose root test decides (its sensitivity does not pass
    through the guess)."""
    x = ca.DM.ones(n)
    for h in RELAX_STEPS:
        r, d = flow(x, others)
        trial = x + h * r / (1 + h * ca.fabs(d))
        total = ca.sum1(trial)
        x = ca.if_else(ca.logic_and(total == total, ca.fabs(total) < ca.inf), trial, x)
    return x


class CasadiLaw:
    """casadi functions of one friction law.

    ``law``: the ``FrictionLaw``; ``measured_states``: names of the states whose measured
    values give the initial state; ``free_states``: unmeasured states whose initial value is
    an unknown (the other unmeasured states start at their steady state).
    Orders: parameters, states, inputs and outputs as in the law.
    """

    def __init__(self, law, measured_states=(), free_states=()):
        self.name = law.name
        self.params = tuple(p.name for p in law.params)
        self.states = tuple(s.name for s in law.states)
        self.inputs = tuple(s.name for s in law.inputs)
        self.outputs = tuple(law.outputs)
        self.measured_states = tuple(s for s in self.states if s in measured_states)
        self.free_states = tuple(s for s in self.states if s in free_states and s not in self.measured_states)
        self.steady_states = tuple(s for s in self.states
                                   if s not in self.measured_states and s not in self.free_states)
        self.n_p, self.n_x, self.n_u = len(self.params), len(self.states), len(self.inputs)
        p = ca.SX.sym("p", self.n_p)
        x = ca.SX.sym("x", self.n_x)
        u = ca.SX.sym("u", self.n_u)
        table = {}
        for symbols, vector, count in ((law.params, p, self.n_p), (law.states, x, self.n_x),
                                       (law.inputs, u, self.n_u)):
            if count:
                table.update(zip(symbols, ca.vertsplit(vector)))
        rates = [to_casadi(sp.sympify(r), table) for r in list(law.rates)]
        outs = [to_casadi(sp.sympify(law.outputs[name][1]), table) for name in self.outputs]
        self.rate = ca.Function("rate", [x, u, p], [ca.vertcat(*rates) if rates else ca.SX(0, 1)])
        self.output = ca.Function("output", [x, u, p], [ca.vertcat(*outs)])
        self._initial = self._initial_state_function(law, table, p, x, u)
        self._cache: dict = {}

    # ------------------------------------------------------------------ initial state
    def _initial_state_function(self, law, table, p, x, u):
        """``x0(p, z, xm, u0)``: the full initial state from parameters, free initial states
        ``z``, measured initial states ``xm`` and the first input."""
        z = ca.SX.sym("z", len(self.free_states))
        xm = ca.SX.sym("xm", len(self.measured_states))
        values = dict(zip(self.free_states, ca.vertsplit(z) if z.numel() else []))
        values.update(zip(self.measured_states, ca.vertsplit(xm) if xm.numel() else []))
        if self.steady_states:
            values.update(self._steady(law, table, p, u, values))
        full = ca.vertcat(*[values[s] for s in self.states]) if self.states else ca.SX(0, 1)
        return ca.Function("x0", [p, z, xm, u], [full])

    def _steady(self, law, table, p, u, known: dict) -> dict:
        """Steady values of the unmeasured, non-free states (closed form or rootfinder)."""
        unknown = [s for s in law.states if s.name in self.steady_states]
        rows = [r for s, r in zip(law.states, list(law.rates)) if s.name in self.steady_states]
        try:
            solutions = sp.solve(rows, unknown, dict=True)
        except NotImplementedError:
            solutions = []
        sub = dict(table)
        sub.update({s: known[s.name] for s in law.states if s.name in known})
        if solutions and all(set(solution) == set(unknown) for solution in solutions):
            candidates = [[to_casadi(solution[s], sub) for s in unknown] for solution in solutions]
            chosen = _relaxing_choice(candidates, sp.Matrix(rows).jacobian(unknown), unknown, sub)
            return dict(zip([s.name for s in unknown], chosen))
        w = ca.SX.sym("w", len(unknown))
        sub.update(dict(zip(unknown, ca.vertsplit(w))))
        residual = ca.vertcat(*[to_casadi(r, sub) for r in rows])
        others = ca.vertcat(p, u, *[known[n] for n in sorted(known)])
        g = ca.Function("g", [w, others], [residual])
        solver = ca.rootfinder("steady", "newton", g, {"error_on_fail": False})
        # Newton from the law's relaxed state: its own dynamics followed from 1 (below), so
        # the start is the root the law relaxes to for any parameters, not only near 1
        jacobian = ca.jacobian(residual, w)
        guess = _relaxed(ca.Function("flow", [w, others], [residual, ca.diag(jacobian)]), others,
                         len(unknown))
        solved = solver(guess, others)
        # error_on_fail=False returns where Newton stopped: it is a steady state only where the
        # full Newton step there vanishes (a root, not an asymptote: modelgen.lawsim.steady's rule)
        step = ca.solve(jacobian, residual)
        step = ca.Function("step", [w, others], [step])(solved, others)
        root = ca.norm_inf(step) <= ROOT_STEP_TOLERANCE * (1 + ca.norm_inf(solved))
        solved = ca.if_else(root, solved, ca.DM.nan(len(unknown)))
        return dict(zip([s.name for s in unknown], ca.vertsplit(solved)))

    def initial_state(self, p, z, xm, u0) -> np.ndarray:
        """The initial state (n_x,) as numbers."""
        return np.asarray(self._initial(p, z, xm, u0), dtype=np.float64).ravel()

    # ------------------------------------------------------------------ trajectories
    def _step(self, substeps: int = 1):
        """One interval: ``substeps`` RK4 steps of ``dt / substeps``, the inputs linear
        between the interval's ends (held at its start with a ``zoh`` hold)."""
        x = ca.SX.sym("x", self.n_x)
        u01 = ca.SX.sym("u01", 2 * self.n_u)
        p = ca.SX.sym("p", self.n_p)
        dt = ca.SX.sym("dt")
        u0, u1 = u01[:self.n_u], u01[self.n_u:]
        h, y = dt / substeps, x

        def at(f):       # the inputs at a fraction f of the interval (the ends exactly)
            return u0 if f == 0 else u1 if f == 1 else u0 + (u1 - u0) * f

        for j in range(substeps):
            ua, um, ub = _hold.rk4_stages(at(j / substeps), at((j + 1) / substeps), INPUT_HOLD)
            if INPUT_HOLD == "zoh":
                ua = um = ub = u0
            k1 = self.rate(y, ua, p)
            k2 = self.rate(y + 0.5 * h * k1, um, p)
            k3 = self.rate(y + 0.5 * h * k2, um, p)
            k4 = self.rate(y + h * k3, ub, p)
            y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function("step", [x, u01, p, dt], [y])

    def residual_function(self, n: int, varying: bool = False, means: bool = False,
                          substeps: int = 1) -> ca.Function:
        """``(p, z, xm, U, Y, W, dt) -> (r, J)`` for ``n`` samples (``varying``: ``dt`` (1, n-1)
        is the step of each interval, 0 for an input jump between two nodes at one time;
        ``means``: last inputs ``A``, ``M`` of :func:`stencil_matrix`, below).

        U (n_u, n) inputs, Y (n_out, n) targets, W (n_out, n) weights per output and sample
        (zero: a missing sample, or one where the law's output is not defined); ``r =
        vec(W*(h - Y))`` (n_out*n,) column-major by sample, exactly 0 where ``W`` is 0 even
        where ``h`` is not finite (an output such as ``log(v_r)`` in a hold, whose states
        integrate through it), and so is its row of ``J`` (n_out*n, n_p + n_z) = dr/d(p, z).
        With ``means``, ``h`` at node ``k`` is ``sum_j G[j, k] H[:, k + STENCIL[j]]`` over the
        usable nodes (``M``; the others count 0 even where ``H`` is not finite): a window mean
        of the simulated outputs by quadrature of the nodes about ``k``
        (:func:`modelgen.identify.grid.window_weights` gives ``G``). ``substeps``: RK4 steps
        per interval (:meth:`_step`).
        """
        key = ("residual", n, varying, means, substeps)
        if key not in self._cache:
            p, z, xm, U, dt, X, H = self._trajectory(n, varying, substeps)
            Y = ca.MX.sym("Y", len(self.outputs), n)
            W = ca.MX.sym("W", len(self.outputs), n)
            args = [p, z, xm, U, Y, W, dt]
            if means:
                H, A, M = _stencil(H, len(self.outputs), n)
                args += [A, M]
            r = ca.vec(ca.if_else(W != 0, (H - Y) * W, 0))   # not 0 * inf: masked rows are 0
            theta = ca.vertcat(p, z)
            self._cache[key] = ca.Function("residual", args, [r, ca.jacobian(r, theta)])
        return self._cache[key]

    def _trajectory(self, n: int, varying: bool = False, substeps: int = 1):
        """Symbols ``p, z, xm, U, dt`` and the graph of the states ``X`` (n_x, n) and outputs
        ``H`` (n_out, n) over ``n`` samples (RK4 steps unrolled with ``mapaccum``); ``dt`` one
        step, or with ``varying`` one per interval (1, n-1), which ``mapaccum`` splits."""
        p = ca.MX.sym("p", self.n_p)
        z = ca.MX.sym("z", len(self.free_states))
        xm = ca.MX.sym("xm", len(self.measured_states))
        U = ca.MX.sym("U", self.n_u, n)
        dt = ca.MX.sym("dt", 1, n - 1) if varying and n > 1 else ca.MX.sym("dt")
        x0 = self._initial(p, z, xm, U[:, 0])
        if self.n_x:
            acc = self._step(substeps).mapaccum("trajectory", n - 1)
            X = ca.horzcat(x0, acc(x0, ca.vertcat(U[:, :-1], U[:, 1:]), p, dt))
        else:
            X = ca.MX(0, n)
        return p, z, xm, U, dt, X, self.output.map(n)(X, U, p)

    def simulate_function(self, n: int, varying: bool = False, substeps: int = 1) -> ca.Function:
        """``(p, z, xm, U, dt) -> (X (n_x, n), H (n_out, n))`` (``varying``, ``substeps``: as
        :meth:`residual_function`)."""
        key = ("simulate", n, varying, substeps)
        if key not in self._cache:
            p, z, xm, U, dt, X, H = self._trajectory(n, varying, substeps)
            self._cache[key] = ca.Function("simulate", [p, z, xm, U, dt], [X, H])
        return self._cache[key]


#: node offsets of the window-mean quadrature (:meth:`CasadiLaw.residual_function` ``means``)
STENCIL = (-2, -1, 0, 1, 2)


def _relaxing_choice(candidates: list, jacobian: sp.Matrix, unknown: list, sub: dict) -> list:
    """Of several closed-form steady states (each a list of casadi values of ``unknown``),
    the first finite one where the law's own dynamics relax (``jacobian`` = d(rates)/d(unknown)
    with every eigenvalue's real part negative: one state ``J < 0``, two ``tr J < 0 < det J``;
    more states are not ranked), else the first finite one, else the first: the root
    :func:`modelgen.lawsim.steady.steady_state` and the model derivation start from
    (``-a*(z - 0.2)*(z - 3)``: 3, where the rootfinder's order gave 0.2, a root the law leaves)."""
    def finite(values):
        return _all([v == v for v in values] + [ca.fabs(v) < np.inf for v in values])

    def relaxes(values):
        at = dict(sub)
        at.update(zip(unknown, values))
        J = [[to_casadi(jacobian[i, j], at) for j in range(len(unknown))] for i in range(len(unknown))]
        if len(unknown) == 1:
            return J[0][0] < 0
        if len(unknown) == 2:
            return ca.logic_and(J[0][0] + J[1][1] < 0, J[0][0] * J[1][1] - J[0][1] * J[1][0] > 0)
        return ca.SX(0)

    chosen = candidates[0]
    if len(candidates) == 1:
        return chosen
    for test in (finite, lambda values: ca.logic_and(finite(values), relaxes(values))):
        for values in reversed(candidates):
            ok = test(values)
            chosen = [ca.if_else(ok, v, c) for v, c in zip(values, chosen)]
    return chosen


def _all(conditions: list):
    out = conditions[0]
    for c in conditions[1:]:
        out = ca.logic_and(out, c)
    return out


def stencil_matrix(G: np.ndarray, usable: np.ndarray):
    """The arguments ``A`` (banded (n, n): ``A[k + STENCIL[j], k] = G[j, k]``) and ``M``
    (1, n) of a residual function with ``means``."""
    n = G.shape[1]
    half = len(STENCIL) // 2
    rows = np.arange(n)[None, :] + np.array(STENCIL)[:, None]
    valid = (rows >= 0) & (rows < n)
    A = ca.DM(ca.Sparsity.banded(n, half), G.T[valid.T])
    return A, ca.DM(np.asarray(usable, dtype=np.float64)[None, :])


def _stencil(H, n_out: int, n: int):
    """``H`` masked to the usable nodes ``M`` (0 elsewhere, not ``0 * inf``) times the banded
    ``A`` (:func:`stencil_matrix`), and the symbols ``A``, ``M``."""
    A = ca.MX.sym("A", ca.Sparsity.banded(n, len(STENCIL) // 2))
    M = ca.MX.sym("M", 1, n)
    safe = ca.if_else(ca.repmat(M, n_out, 1) != 0, H, 0)
    return ca.mtimes(safe, A), A, M


_COMPILED: dict = {}


def compiled(law, measured_states=(), free_states=()) -> CasadiLaw:
    """The :class:`CasadiLaw` of ``law`` for this process (built once per law and setting)."""
    key = (law.name, str(law.rates), str(law.coefficient), tuple(law.outputs), tuple(measured_states),
           tuple(free_states))
    if key not in _COMPILED:
        _COMPILED[key] = CasadiLaw(law, measured_states, free_states)
    return _COMPILED[key]
