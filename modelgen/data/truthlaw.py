"""Integrating any friction law of a law file as the truth of a synthetic procedure.

The law's rates ``x' = f(x, u, p)`` come from its symbolic form
(:func:`modelgen.symbolic.derive.friction_law`) and are compiled once into NumPy functions
(``sympy.lambdify`` of the parsed expressions — the user's text is never evaluated).
All applications are integrated at once, component-major (each state, input and
parameter is an array over applications), stepping from sample to sample:

* **laws linear in their states** (``f = A(u, p) x + b(u, p)``; the Jacobian does not
  contain a state): each sample step is exact for the inputs held at their midpoint
  value, ``x_{k+1} = e^{hA} x_k + h phi1(hA) b`` (the affine matrix exponential by
  scaling and squaring with a Taylor polynomial accurate to 1e-16). Stiffness costs
  nothing; against inputs that vary linearly inside a step the error is second order in
  the step (measured against a fine reference in ``tests/test_data_synth.py``).
* **nonlinear laws**: the exponential Rosenbrock-Euler method
  ``x <- x + h phi1(h J) f`` (J the exact Jacobian, inputs interpolated to the
  sub-step midpoint), which is exact for linear laws, stable for stiff ones and second
  order; every sample step is cut into sub-steps chosen by step doubling so that the
  stored states agree with twice as many sub-steps to :data:`NONLINEAR_RTOL`.

Between applications a law's states are carried over: frozen while not sliding, except
the state that is the temperature (it cools towards ambient in the pause) and states
declared ``pause = "law"`` in the law file, which follow the law's own rate with the
sliding inputs at rest (the ageing law of rate-and-state friction heals: theta grows by
the hold time). The start states of
all applications follow from each application's end map: exact affine maps for linear
laws (one sweep with unit start states), Newton iterations on the chain of end maps
with finite-difference Jacobians for nonlinear laws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserError
from ..lawsim import hold as _hold

#: the input convention between samples (shared with the fits: :mod:`modelgen.lawsim.hold`)
INPUT_HOLD = _hold.DEFAULT
#: relative tolerance of the sub-stepped nonlinear integration: the step-doubling estimate of
#: the second-order result's error; the accepted, extrapolated result is third order
NONLINEAR_RTOL = 1e-5
#: most sub-steps per sample step before a law counts as too stiff or unstable
MAX_SUBSTEPS = 4096
#: samples per vectorised time chunk (at least; a small batch takes longer chunks, up to
#: CHUNK_ELEMENTS samples x applications, so that one application is not stepped 32 samples at a time)
CHUNK = 32
CHUNK_ELEMENTS = 4096
_TAYLOR_TOL = 1e-16


# --------------------------------------------------------------------------- compiled law


@dataclass
class CompiledLaw:
    """A friction law as NumPy functions of component arrays.

    ``states``, ``inputs``, ``params``: names in the law's order. ``linear``: the rates
    are affine in the states. ``coefficient(x, u, p)``, ``rates(x, u, p)`` and
    ``jacobian(x, u, p)`` take lists of arrays (states, inputs, parameters) that
    broadcast; ``jacobian`` returns an n x n nested list with ``None`` for structural
    zeros. For a linear law ``affine(u, p)`` returns ``(A, b)`` in the same form.
    """

    name: str
    source: str
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    params: tuple[str, ...]
    linear: bool
    _coefficient: object
    _rates: object
    _jacobian: object
    _structure: tuple
    _b: object = None
    _b_structure: tuple = ()
    _both: object = None

    def coefficient(self, x, u, p):
        return self._coefficient(*x, *u, *p)

    def rates(self, x, u, p):
        return _fill(self._rates(*x, *u, *p), [True] * len(self.states))

    def jacobian(self, x, u, p):
        n = len(self.states)
        flat = _fill(self._jacobian(*x, *u, *p), self._structure)
        return [flat[i * n:(i + 1) * n] for i in range(n)]

    def rates_and_jacobian(self, x, u, p):
        """(rates, Jacobian) from one call (shared subexpressions)."""
        n = len(self.states)
        values = self._both(*x, *u, *p)
        flat = _fill(values[n:], self._structure)
        return values[:n], [flat[i * n:(i + 1) * n] for i in range(n)]

    def affine(self, u, p):
        zeros = [0.0] * len(self.states)
        A = self.jacobian(zeros, u, p)
        b = _fill(self._b(*u, *p), self._b_structure)
        return A, b


def _fill(values, structure):
    """Entries of a lambdified list; structural zeros become None."""
    out, it = [], iter(values)
    for nonzero in structure:
        out.append(next(it) if nonzero else None)
    return out


def compile_law(law, source: str = "") -> CompiledLaw:
    """Compile a :class:`~modelgen.symbolic.derive.FrictionLaw` (sympy) into NumPy functions."""
    import sympy as sp

    states, inputs, params = list(law.states), list(law.inputs), list(law.params)
    args = states + inputs + params
    rates = list(law.rates) if states else []
    J = sp.Matrix(rates).jacobian(states) if states else sp.zeros(0, 0)
    entries = [J[i, j] for i in range(len(states)) for j in range(len(states))]
    structure = tuple(not (e == 0) for e in entries)
    linear = bool(states) and not any(e.has(*states) for e in entries)

    def fn(arguments, exprs):
        return sp.lambdify(arguments, exprs, modules="numpy", cse=True)

    b_fn, b_structure = None, ()
    if linear:
        zero = {s: 0 for s in states}
        b = [sp.expand(r.xreplace(zero)) for r in rates]
        b_structure = tuple(not (e == 0) for e in b)
        b_fn = fn(inputs + params, [e for e, nz in zip(b, b_structure) if nz])
    return CompiledLaw(
        name=law.name, source=source, states=tuple(map(str, states)), inputs=tuple(map(str, inputs)),
        params=tuple(map(str, params)), linear=linear,
        _coefficient=fn(args, law.coefficient), _rates=fn(args, rates),
        _jacobian=fn(args, [e for e, nz in zip(entries, structure) if nz]), _structure=structure,
        _b=b_fn, _b_structure=b_structure,
        _both=fn(args, rates + [e for e, nz in zip(entries, structure) if nz]),
    )


def thermal_model(ambient: float, rise: float, time_constant: float) -> CompiledLaw:
    """The disc thermal model ``T' = (ambient + rise * |F_n v| - T) / time_constant``.

    Used for the temperature column of a law without a temperature state; inputs are
    the normal force (N) and the speed (m/s), ``rise`` in °C/W, ``time_constant`` in s.
    """
    import sympy as sp

    from ..symbolic.derive import FrictionLaw

    T, F, v = sp.symbols("T_disc F_n v", real=True)
    rate = (sp.Float(ambient) + sp.Float(rise) * sp.Abs(F * v) - T) / sp.Float(time_constant)
    law = FrictionLaw(name="disc thermal model", title="", params=(), states=(T,), inputs=(F, v),
                      rates=sp.Matrix([rate]), coefficient=T, measured={})
    return compile_law(law, "disc thermal model")


# --------------------------------------------------------------------------- small matrices


def _mul(a, b):
    if a is None or b is None:
        return None
    return a * b


def _add(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return a + b


def _plus_one(a):
    if isinstance(a, np.ndarray) and a.flags.writeable:
        a += 1.0
        return a
    return a + 1.0


def _matmul(X, Y):
    n = len(X)
    return [[_sum(_mul(X[i][k], Y[k][j]) for k in range(n)) for j in range(n)] for i in range(n)]


def _matvec(X, v):
    n = len(X)
    return [_sum(_mul(X[i][k], v[k]) for k in range(n)) for i in range(n)]


def _sum(terms):
    out = None
    for t in terms:
        out = _add(out, t)
    return out


def _scale(X, c):
    return [[None if e is None else e * c for e in row] for row in X]


def _theta(X) -> float:
    """max over the batch of the infinity norm of X."""
    rows = [_sum(None if e is None else np.abs(e) for e in row) for row in X]
    values = [float(np.max(r)) for r in rows if r is not None]
    return max(values) if values else 0.0


def _taylor_exp(X, degree):
    """Horner for e^X: E <- I + X E / k; the products are fresh arrays, scaled in place."""
    n = len(X)
    E = [[1.0 if i == j else None for j in range(n)] for i in range(n)]
    for k in range(degree, 0, -1):
        E = _matmul(X, E)
        for i in range(n):
            for j in range(n):
                if E[i][j] is not None:
                    E[i][j] *= 1.0 / k
            E[i][i] = 1.0 if E[i][i] is None else _plus_one(E[i][i])
    return E


def _taylor_phi1(X, y, degree):
    """Horner for phi1(X) y = y + X/2 (y + X/3 (y + ...)), to the same degree."""
    w = list(y)
    for k in range(degree + 1, 1, -1):
        Xw = _matvec(X, w)
        for i in range(len(X)):
            if Xw[i] is None:
                Xw[i] = y[i]
                continue
            Xw[i] *= 1.0 / k
            if y[i] is not None:
                Xw[i] += y[i]
        w = Xw
    return w


def expm_affine(X, y):
    """``(e^X, phi1(X) y)`` for a batch: X an n x n nested list of arrays (None = 0),
    y a list of n arrays (or None). phi1(X) = (e^X - I) X^-1, taken as its series."""
    n = len(X)
    theta = _theta(X)
    if not math.isfinite(theta):
        nan = np.full(np.shape(next(e for row in X for e in row if e is not None)), np.nan)
        return [[nan] * n for _ in range(n)], [nan] * n
    squarings = max(0, math.ceil(math.log2(theta / 0.5))) if theta > 0.5 else 0
    if squarings:
        X = _scale(X, 0.5**squarings)
        y = [None if e is None else e * 0.5**squarings for e in y]
    t = theta * 0.5**squarings
    degree, term = 1, t
    while degree < 20 and term * t / (degree + 1) > _TAYLOR_TOL:
        degree += 1
        term *= t / degree
    E, w = _taylor_exp(X, degree), _taylor_phi1(X, y, degree)
    for _ in range(squarings):
        w = [_add(a, b) for a, b in zip(_matvec(E, w), w)]
        E = _matmul(E, E)
    return E, w


def phi_step(J, f, h):
    """``h phi1(h J) f`` for a batch (J n x n nested list, f n arrays, h array or float):
    the exponential Rosenbrock-Euler increment. Closed form for one state."""
    n = len(f)
    if n == 1:
        if f[0] is None:
            return [None]
        x = np.asarray((0.0 if J[0][0] is None else J[0][0]) * h, dtype=float)
        phi = np.array(1.0 + x * (0.5 + x / 6.0))       # series where |x| is small
        np.divide(np.expm1(x), x, out=phi, where=np.abs(x) >= 1e-5)
        return [f[0] * h * phi]
    shape = np.broadcast_shapes(*[np.shape(e) for e in f if e is not None], *[np.shape(e) for row in J for e in row
                                                                                 if e is not None], np.shape(h))
    X = [[None if e is None else np.broadcast_to(e, shape) * h for e in row] for row in J]
    Y = [None if e is None else np.broadcast_to(e, shape) * h for e in f]
    return expm_affine(X, Y)[1]


# --------------------------------------------------------------------------- integration


class Integrator:
    """Integrates one compiled law over applications of a procedure.

    ``n_samples`` (n,) loaded samples per application, ``dt`` s, ``params``: name -> (n,)
    array or scalar, ``inputs(apps, k)`` -> list of (B, K) arrays in the law's input order
    for applications ``apps`` at sample indices ``k`` (K,) (clipped to each application).
    """

    def __init__(self, law: CompiledLaw, n_samples, dt: float, params: dict, inputs):
        self.law = law
        self.n_samples = np.asarray(n_samples, dtype=np.int64)
        self.dt = float(dt)
        self.params = params
        self.inputs = inputs
        self.substeps = 1

    def _p(self, apps, shape_tail=1):
        out = []
        for name in self.law.params:
            value = self.params[name]
            if np.ndim(value):
                value = np.asarray(value)[apps]
                value = value.reshape(value.shape + (1,) * shape_tail)
            out.append(value)
        return out

    def sweep(self, apps, x0, store=None, offsets=None, homogeneous=False):
        """Integrate applications ``apps`` (B,) from ``x0`` (n states, each (C, B)).

        Returns the end states (n, each (C, B)). With ``store`` (n arrays (C', total), C' <= C)
        and ``offsets`` (n_apps + 1,), every sample's states of the first C' columns are
        written at its row.
        ``homogeneous`` (linear laws): columns 1.. follow ``x' = A x`` without ``b``, so
        column 0 is the response to the inputs and columns j the responses to start states.
        Applications are processed longest first so every chunk touches only the active ones.
        """
        if homogeneous and not self.law.linear:
            raise ValueError("homogeneous columns need a law linear in its states")
        apps = np.asarray(apps, dtype=np.int64)
        order = np.argsort(-self.n_samples[apps], kind="stable")
        apps_sorted = apps[order]
        lengths = self.n_samples[apps_sorted]
        y = [np.array(x0[i][:, order], dtype=np.float64) for i in range(len(x0))]
        if store is not None:
            base = offsets[apps_sorted]
            for i in range(len(y)):
                store[i][:, base] = y[i][:store[i].shape[0]]
        k0 = 0
        while True:
            active = int(np.count_nonzero(lengths > k0 + 1))
            if active == 0:
                break
            K = int(min(max(CHUNK, CHUNK_ELEMENTS // active), lengths[0] - 1 - k0))
            sub = apps_sorted[:active]
            ys = [v[:, :active] for v in y]
            ks = np.arange(k0, k0 + K + 1)
            u = self.inputs(sub, ks)
            steps_left = (lengths[:active] - 1 - k0)[:, None]       # (B, 1)
            mask = np.arange(K)[None, :] < steps_left               # (B, K)
            if self.law.linear:
                buf = self._chunk_linear(sub, ys, u, mask, store is not None, homogeneous)
            else:
                buf = self._chunk_nonlinear(sub, ys, u, mask, store is not None)
            for i in range(len(y)):
                y[i][:, :active] = ys[i]
            if store is not None:
                rows, cols = np.nonzero(mask)
                index = base[:active][rows] + k0 + 1 + cols
                for i in range(len(y)):
                    # (K, C, B) -> (C, B, K): the valid samples of each application are then in row order
                    kept = buf[i][:, :store[i].shape[0]]
                    store[i][:, index] = np.ascontiguousarray(kept.transpose(1, 2, 0))[:, mask]
            k0 += K
        back = np.empty_like(order)
        back[order] = np.arange(len(order))
        return [v[:, back] for v in y]

    def _chunk_linear(self, apps, y, u, mask, want_states, homogeneous=False):
        """Exact steps of a linear law over one chunk; y: n arrays (C, B), updated in place.
        Returns n arrays (K, C, B) of the states after each step (or None)."""
        terms, F = self._step_maps(apps, u, mask)
        n, K = len(y), mask.shape[1]
        buf = [np.empty((K,) + y[0].shape) for _ in range(n)] if want_states else None
        for k in range(K):
            y[:] = _affine_step(y, terms, F, k, homogeneous)
            if want_states:
                for i in range(n):
                    buf[i][k] = y[i]
        return buf

    def _step_maps(self, apps, u, mask):
        """The exact step maps ``y -> E y + F`` of a linear law for every step of a chunk
        (inputs held at their interval means, step ``dt`` where ``mask``, 0 after an
        application's end): per state i the terms [(j, E_ij (K, B))] and F_i (K, B) or None."""
        # step-major (K, B) arrays: each step reads contiguous rows
        mid = [np.ascontiguousarray(_hold.interval_mean(a[:, :-1], a[:, 1:], INPUT_HOLD).T) for a in u]
        A, b = self.law.affine(mid, self._p(apps, shape_tail=0))
        h = self.dt * mask.T
        X = [[None if e is None else np.broadcast_to(e, h.shape) * h for e in row] for row in A]
        Y = [None if e is None else np.broadcast_to(e, h.shape) * h for e in b]
        E, F = expm_affine(X, Y)
        n = len(E)
        terms = [[(j, np.broadcast_to(E[i][j], h.shape)) for j in range(n) if E[i][j] is not None]
                 for i in range(n)]
        return terms, [None if e is None else np.broadcast_to(e, h.shape) for e in F]

    def _ere_steps(self, apps, y, u0, u1, h, substeps):
        """``substeps`` exponential Rosenbrock-Euler steps from sample inputs u0 to u1 (B,)."""
        p = self._p(apps, shape_tail=0)
        step = h / substeps
        for j in range(substeps):
            theta = (j + 0.5) / substeps
            u = [_hold.at_fraction(a, b, theta, INPUT_HOLD) for a, b in zip(u0, u1)]
            f, J = self.law.rates_and_jacobian(y, u, p)
            F = phi_step(J, f, step)
            y = [yi if Fi is None else yi + Fi for yi, Fi in zip(y, F)]
        return y

    def _run_nonlinear(self, apps, y, u, mask, substeps):
        n, K = len(y), mask.shape[1]
        states = np.empty((n, K) + y[0].shape)
        for k in range(K):
            h = self.dt * mask[:, k]
            y = self._ere_steps(apps, y, [a[:, k] for a in u], [a[:, k + 1] for a in u], h, substeps)
            for i in range(n):
                states[i, k] = y[i]
        return y, states

    def _chunk_nonlinear(self, apps, y, u, mask, want_states):
        start = [v.copy() for v in y]
        coarse_y, coarse = self._run_nonlinear(apps, start, u, mask, self.substeps)
        while True:
            fine_y, fine = self._run_nonlinear(apps, [v.copy() for v in y], u, mask, 2 * self.substeps)
            with np.errstate(invalid="ignore"):
                scale = np.abs(fine) + np.max(np.abs(fine), axis=(1, 2, 3), keepdims=True) * 1e-6 + 1e-300
                # second-order method: the fine result's error is about (fine - coarse) / 3
                err = float(np.max(np.abs(fine - coarse) / scale)) / 3.0 if fine.size else 0.0
            if not math.isfinite(err):
                raise UserError(f"law {self.law.name!r}: the states diverge (non-finite values) while "
                                f"integrating the procedure", source=self.law.source)
            if err <= NONLINEAR_RTOL:
                break
            if 2 * self.substeps >= MAX_SUBSTEPS:
                raise UserError(f"law {self.law.name!r} needs more than {MAX_SUBSTEPS} sub-steps per sample "
                                f"step for a relative accuracy of {NONLINEAR_RTOL:g} (too stiff or unstable "
                                f"at this sampling rate)", source=self.law.source)
            self.substeps *= 2
            coarse_y, coarse = fine_y, fine
        if err < NONLINEAR_RTOL / 16 and self.substeps > 1:   # halving the sub-steps quadruples it
            self.substeps //= 2
        # Richardson extrapolation of the accepted pair: third order
        for i in range(len(y)):
            y[i][...] = fine_y[i] + (fine_y[i] - coarse_y[i]) / 3.0
        if not want_states:
            return None
        return [fine[i] + (fine[i] - coarse[i]) / 3.0 for i in range(len(y))]

    # ----------------------------------------------------------------- steady start

    def steady_state(self, app: int, fixed: dict[int, float], guess) -> np.ndarray:
        """States of application ``app`` at rest with its first inputs, ``fixed`` states held.

        The shared start-state solver first (:mod:`modelgen.lawsim.steady`: Newton,
        pseudo-transient relaxation, continuation from a nearby steady state), then
        exponential Rosenbrock-Euler steps of growing length (for long steps they become
        Newton steps) until the free rates vanish. Raises UserError if neither settles.
        """
        n = len(self.law.states)
        apps = np.array([app])
        u = [a[:, 0] for a in self.inputs(apps, np.array([0]))]
        p = self._p(apps, shape_tail=0)
        free = [i for i in range(n) if i not in fixed]
        solved = self._steady_shared(u, p, fixed, guess)
        if solved is None:
            solved = self._steady_by_steps(u, p, fixed, guess, free)
        if solved is not None:
            return solved
        names = ", ".join(self.law.states[i] for i in free)
        raise UserError(f"law {self.law.name!r}: no steady state of {names} at the first input of the "
                        f"procedure (neither Newton, relaxation nor continuation settles); give start values "
                        f"in the procedure's [initial] table", source=self.law.source)

    def _steady_by_steps(self, u, p, fixed: dict, guess, free: list):
        """Steady states by exponential Rosenbrock-Euler steps of growing length from
        ``guess`` (``fixed`` states held), or None when they do not settle in 200 steps or
        leave the finite numbers."""
        y = [np.array([[float(g)]]) for g in guess]
        for i, value in fixed.items():
            y[i] = np.array([[value]])
        h = 1e-3
        for _ in range(200):
            f, J = self.law.rates_and_jacobian(y, u, p)
            new = [yi if Fi is None else yi + Fi for yi, Fi in zip(y, phi_step(*_held(J, f, fixed), h))]
            change = max((abs(float(new[i][0, 0] - y[i][0, 0])) / (abs(float(new[i][0, 0])) + 1e-12)
                          for i in free), default=0.0)
            y = new
            if not all(math.isfinite(float(v[0, 0])) for v in y):
                return None
            if change < 1e-14 and h > 1e3:
                return np.array([float(v[0, 0]) for v in y])
            h = min(h * 4.0, 1e9)
        return None

    def _steady_shared(self, u, p, fixed, guess):
        """Steady states by :func:`modelgen.lawsim.steady.steady_state`, or None."""
        from ..lawsim.steady import NoSteadyState, steady_state

        n = len(self.law.states)

        def rates(x):
            f = self.law.rates([np.array([[v]]) for v in x], u, p)
            return np.array([0.0 if e is None else float(np.ravel(e)[0]) for e in f])

        def jacobian(x):
            J = self.law.jacobian([np.array([[v]]) for v in x], u, p)
            return np.array([[0.0 if e is None else float(np.ravel(e)[0]) for e in row] for row in J]).reshape(n, n)

        try:
            return steady_state(rates, jacobian, np.asarray(guess, dtype=float), fixed)[0]
        except NoSteadyState:
            return None


def _affine_step(y: list, terms: list, F: list, k: int, homogeneous: bool) -> list:
    """One exact step ``y_i <- sum_j E_ij[k] y_j + F_i[k]`` of a linear law (``homogeneous``:
    F enters column 0 only)."""
    new = []
    for i, row in enumerate(terms):
        acc = np.zeros_like(y[i]) if not row else row[0][1][k] * y[row[0][0]]
        for j, e in row[1:]:
            acc += e[k] * y[j]
        if F[i] is not None:
            if homogeneous:
                acc[0] += F[i][k]
            else:
                acc += F[i][k]
        new.append(acc)
    return new


def _held(J: list, f: list, fixed: dict) -> tuple[list, list]:
    """Jacobian and rates (each entry (1, 1) or None) with the rows of the ``fixed`` states
    removed (None): those states do not move."""
    f = [None if (i in fixed or e is None) else np.broadcast_to(e, (1, 1)) for i, e in enumerate(f)]
    J = [[None if (i in fixed or e is None) else np.broadcast_to(e, (1, 1)) for e in row]
         for i, row in enumerate(J)]
    return J, f


class PauseMap:
    """What the states do in a pause: the states ``evolving`` (indices) follow the law's
    rates with the inputs at rest (``rest(i)``: the inputs of the pause after application i,
    a list of floats in the law's input order), the others stay frozen.

    Integrated by :data:`PAUSE_SUBSTEPS` exponential Rosenbrock-Euler steps — exact for a
    law linear in its states (the inputs are constant in a pause): the ageing law
    ``theta' = 1 - v_r theta / D_c`` at rest gives ``theta + pause``.
    """

    def __init__(self, integrator: Integrator, evolving, rest):
        self.integrator, self.evolving, self.rest = integrator, tuple(evolving), rest

    def __call__(self, i: int, x: np.ndarray, pause: float) -> np.ndarray:
        if not self.evolving or pause <= 0:
            return x
        law = self.integrator.law
        n = len(law.states)
        p = self.integrator._p(np.array([i]), shape_tail=0)
        u = [np.array([float(v)]) for v in self.rest(i)]
        y = [np.array([float(v)]) for v in x]
        steps = 1 if law.linear else PAUSE_SUBSTEPS
        for _ in range(steps):
            f, J = law.rates_and_jacobian(y, u, p)
            f = [np.broadcast_to(f[k], (1,)) if k in self.evolving else None for k in range(n)]
            J = [[None if (k not in self.evolving or e is None) else np.broadcast_to(e, (1,)) for e in J[k]]
                 for k in range(n)]
            F = phi_step(J, f, pause / steps)
            y = [yi if Fi is None else yi + Fi for yi, Fi in zip(y, F)]
        return np.array([float(v[0]) for v in y])


#: sub-steps of a pause for a law nonlinear in its states
PAUSE_SUBSTEPS = 64


def carry_over(integrator: Integrator, first, pause, temperature_index, ambient: float,
               cooling_rate: float, store=None, offsets=None, max_iterations: int = 12,
               pause_map: PauseMap | None = None) -> np.ndarray:
    """Start states (n_states, n_apps) of every application.

    ``first``: start state of application 1 (n,); after application i its end state
    carries over, the state ``temperature_index`` (or None) cooling towards ``ambient``
    at ``cooling_rate`` 1/s during ``pause[i]`` s; the states of ``pause_map`` follow the
    law at rest (healing), the other states stay frozen.
    With ``store`` (n flat arrays) and ``offsets`` the trajectories from these starts are
    written from the same sweeps: for a linear law by superposition of the input response
    and the responses to unit start states (one sweep), for a nonlinear law from the last
    Newton iteration (whose starts agree with the returned ones to 1e-11).
    """
    n = len(integrator.law.states)
    n_apps = len(integrator.n_samples)
    cool = np.exp(-cooling_rate * np.asarray(pause, dtype=float))
    first = np.asarray(first, dtype=float)
    linear = integrator.law.linear
    guess = np.zeros((n, n_apps)) if linear else np.repeat(first[:, None], n_apps, axis=1)
    columns = None
    if store is not None:
        columns = [np.empty((n + 1 if linear else 1, int(offsets[-1]))) for _ in range(n)]
    for _ in range(1 if linear else max_iterations):
        c, jac = _end_maps(integrator, guess, columns, offsets)
        starts = _chain(first, c, jac, guess, temperature_index, ambient, cool, pause, pause_map)
        if linear:
            guess = starts
            break
        change = float(np.max(np.abs(starts - guess) / (np.abs(starts) + 1e-12))) if n_apps else 0.0
        if change < 1e-11:
            break   # the stored trajectories belong to ``guess``
        guess = starts
    if store is not None:
        if linear:   # input response + sum over j of start_j * response to unit start j
            per_row = [np.repeat(guess[j], np.diff(offsets)) for j in range(n)]
            for i in range(n):
                store[i][:] = columns[i][0]
                for j in range(n):
                    store[i] += per_row[j] * columns[i][j + 1]
        else:
            for i in range(n):
                store[i][:] = columns[i][0]
    return guess


def _end_maps(integrator: Integrator, guess, columns, offsets):
    """End states at ``guess`` (n, n_apps) and their Jacobian (n, n, n_apps) w.r.t. the start.

    Linear laws: unit start columns integrated without the input term (exact); others:
    forward differences."""
    n, n_apps = guess.shape
    linear = integrator.law.linear
    step = np.ones(n) if linear else 1e-6 * np.maximum(np.max(np.abs(guess), axis=1), 1e-6)
    batch = np.repeat(guess[:, None, :], n + 1, axis=1)
    for j in range(n):
        batch[j, j + 1] += step[j]
    ends = np.array(integrator.sweep(np.arange(n_apps), list(batch), store=columns, offsets=offsets,
                                     homogeneous=linear))
    if not np.all(np.isfinite(ends)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(ends), axis=(0, 1)))[0])
        raise UserError(f"law {integrator.law.name!r}: non-finite states in application {bad + 1}",
                        source=integrator.law.source)
    c = ends[:, 0, :]
    if linear:
        return c, ends[:, 1:, :]
    return c, (ends[:, 1:, :] - c[:, None, :]) / step[None, :, None]


def _chain(first, c, jac, guess, temperature_index, ambient, cool, pause=None, pause_map=None):
    """Start states along the procedure from the linearised end maps and the pause map."""
    n, n_apps = c.shape
    starts = np.empty((n, n_apps))
    x = first.copy()
    for i in range(n_apps):
        starts[:, i] = x
        x = c[:, i] + jac[:, :, i] @ (x - guess[:, i])
        if pause_map is not None and i + 1 < n_apps:
            x = pause_map(i, x, float(pause[i]))
        if temperature_index is not None:
            x[temperature_index] = ambient + (x[temperature_index] - ambient) * cool[i]
    return starts


def simulate(law, params: dict, inputs: dict, dt: float, x0: dict) -> dict:
    """Integrate a friction law over B applications of equal length (the generator's scheme).

    ``law``: a law-file path, a :class:`~modelgen.symbolic.spec.LawSpec` or a :class:`CompiledLaw`;
    ``params``: name -> (B,) array or scalar; ``inputs``: input name -> (B, T) sampled
    every ``dt`` s; ``x0``: state name -> (B,) start states. No carry-over between the
    applications. Returns state name -> (B, T) and ``"coefficient"`` -> (B, T).
    """
    law = compiled(law)
    missing = [name for name in (*law.params, *law.inputs, *law.states)
               if name not in params and name not in inputs and name not in x0]
    if missing:
        raise UserError(f"law {law.name!r}: no value for {', '.join(missing)}", source=law.source)
    u_all = [np.atleast_2d(np.asarray(inputs[name], dtype=float)) for name in law.inputs]
    B, T = (u_all[0].shape if u_all else (len(np.atleast_1d(x0[law.states[0]])), 0))
    p = {name: np.broadcast_to(np.asarray(params[name], dtype=float), (B,)) for name in law.params}

    def feed(apps, k):
        k = np.minimum(np.asarray(k), T - 1)
        return [u[apps][:, k] for u in u_all]

    integ = Integrator(law, np.full(B, T), dt, p, feed)
    offsets = np.arange(B + 1) * T
    store = [np.empty((1, B * T)) for _ in law.states]
    start = [np.broadcast_to(np.asarray(x0[name], dtype=float), (B,))[None, :] for name in law.states]
    if law.states:
        integ.sweep(np.arange(B), start, store=store, offsets=offsets)
    out = {name: values.reshape(B, T) for name, values in zip(law.states, store)}
    x = [out[name] for name in law.states]
    out["coefficient"] = np.broadcast_to(law.coefficient(x, u_all, [p[n][:, None] for n in law.params]),
                                         (B, T)).copy()
    return out


_COMPILED: dict[tuple, CompiledLaw] = {}


def compiled(law) -> CompiledLaw:
    """A law file path, LawSpec or CompiledLaw as a CompiledLaw (memoised per file content)."""
    if isinstance(law, CompiledLaw):
        return law
    import hashlib
    from pathlib import Path

    from ..symbolic.spec import LawSpec, read_law
    from ..symbolic.derive import friction_law

    spec = law if isinstance(law, LawSpec) else read_law(Path(law))
    key = (str(spec.path), hashlib.sha256(Path(spec.path).read_bytes()).hexdigest())
    if key not in _COMPILED:
        SYMBOLIC[key] = friction_law(spec)[0]
        _COMPILED[key] = compile_law(SYMBOLIC[key], source=str(spec.path))
    return _COMPILED[key]


#: the symbolic laws behind :data:`_COMPILED` (same keys), for other compilations of the same law
SYMBOLIC: dict = {}
