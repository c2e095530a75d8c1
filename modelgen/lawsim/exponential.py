"""The one integrator of a friction law's states: exponential Rosenbrock-Euler steps.

Every place that integrates a friction law along sampled inputs at a fixed sample step
goes through :class:`Integrator` (the synthetic generator, :mod:`modelgen.data.truthlaw`),
or through :func:`integrate`, its array form (the simulation of fits and their bands,
:mod:`modelgen.identify.bands`; ``modelgen.codegen.simulate``). The law is a
:class:`~.unit.LawUnit`; all applications are integrated at once, component-major (each
state, input and parameter an array over applications), stepping from sample to sample:

* **laws linear in their states** (``f = A(u, p) x + b(u, p)``; the Jacobian does not
  contain a state): each sample step is exact for the inputs held at their interval mean
  (the input convention of :mod:`.hold`), ``x_{k+1} = e^{hA} x_k + h phi1(hA) b`` — the
  exponential Rosenbrock-Euler step, exact for such a law — with the matrix exponential of
  :mod:`.expm`. Stiffness costs nothing; against inputs that vary linearly inside a step
  the error is second order in the step.
* **nonlinear laws**: :func:`integrate` and the generator (:mod:`modelgen.data.truthode`)
  integrate each application by LSODA with the exact Jacobian (:mod:`.stiff`); where LSODA
  fails (a trial state outside the law's domain), :func:`integrate` takes the sweep below.
  :meth:`Integrator.sweep` also steps them, all applications at once, by the exponential
  Rosenbrock-Euler method ``x <- x + h phi1(h J) f`` (J the exact Jacobian, inputs at the
  sub-step midpoint; the same step as above, exact for a linear law), every sample step
  cut into sub-steps chosen by step doubling to :data:`NONLINEAR_RTOL` and the accepted
  pair extrapolated (Richardson: third order): the previous generator, kept as the
  reference of ``benchmarks/bench_synth_law.py``, for a law without a file and where
  LSODA fails. The same
  step integrates the pauses (:class:`modelgen.data.truthlaw.PauseMap`) and relaxes
  towards a steady state.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..errors import UserError
from . import hold as _hold
from .expm import expm_affine, phi_step
from .unit import LawUnit, law_unit

#: the input convention between samples (:mod:`.hold`: the fits' and the generator's)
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

class Integrator:
    """Integrates one compiled law over applications of a procedure.

    ``n_samples`` (n,) loaded samples per application, ``dt`` s, ``params``: name -> (n,)
    array or scalar, ``inputs(apps, k)`` -> list of (B, K) arrays in the law's input order
    for applications ``apps`` at sample indices ``k`` (K,) (clipped to each application).
    """

    def __init__(self, law: LawUnit, n_samples, dt: float, params: dict, inputs):
        self.law = law
        self.n_samples = np.asarray(n_samples, dtype=np.int64)
        self.dt = float(dt)
        self.params = params
        self.inputs = inputs
        self.substeps = 1
        self.max_substeps = MAX_SUBSTEPS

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
            if 2 * self.substeps >= self.max_substeps:
                raise UserError(f"law {self.law.name!r} needs more than {self.max_substeps} sub-steps per sample "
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

        The shared start-state solver first (:mod:`.steady`: Newton,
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
        from .steady import NoSteadyState, steady_state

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



# --------------------------------------------------------------------------- array form


#: most Rosenbrock sub-steps per sample step where a fit's simulation falls back to them
#: (LSODA failed): a fitted law that needs more is marked failed rather than integrated for minutes
FIT_SUBSTEPS = 64
#: most (samples x applications) whose step maps are composed at once by :func:`integrate`
SCAN_ELEMENTS = 1 << 16


def integrate(law, params, x0, inputs, dt: float, diverged: str = "raise", compiled: bool = True) -> np.ndarray:
    """States (B, n_states, T) of B applications of equal length, integrated from ``x0``.

    ``law``: anything :func:`~.unit.law_unit` takes; ``params`` (B, n_params) in the law's
    order; ``x0`` (B, n_states); ``inputs`` (B, n_inputs, T) sampled every ``dt`` s.
    A law linear in its states takes :class:`Integrator`'s exact steps: the step maps of
    every sample step (computed at once per time chunk) are composed by a compiled
    sequential sweep (``csrc/mg_law.c``: the generator's order of operations), or without
    a C compiler by prefix products (log2 of the chunk's length vectorised rounds). Any
    other law is integrated per application by the stiff integration of :mod:`.stiff`
    (LSODA with the exact Jacobian, the generator's own for such laws), or where LSODA
    fails by :meth:`Integrator.sweep`'s exponential Rosenbrock sub-steps.
    ``diverged``: ``"raise"`` (a UserError naming the law) or ``"nan"`` (a diverging
    or too stiff law gives NaN states: a fitted law that does not relax). ``compiled``:
    False composes a linear law's steps by the NumPy prefix scan even where C is available.
    """
    unit = law_unit(law)
    u = np.asarray(inputs, dtype=np.float64)
    B, _, T = u.shape
    n = len(unit.states)
    out = np.empty((B, n, T))
    if T == 0 or n == 0:
        return out
    q = np.asarray(params, dtype=np.float64).reshape(B, len(unit.params))
    x = np.asarray(x0, dtype=np.float64).reshape(B, n)
    p = {name: q[:, j] for j, name in enumerate(unit.params)}

    def feed(apps, k):
        k = np.minimum(np.asarray(k), T - 1)
        return [u[apps, i][:, k] for i in range(u.shape[1])]

    if not unit.linear:
        _stiff(unit, q, x, u, dt, diverged, out)
        return out
    with np.errstate(over="ignore", invalid="ignore"):
        _compose(Integrator(unit, np.full(B, T), dt, p, feed), x, out, compiled)
    return out


def _stiff(unit, q, x, u, dt: float, diverged: str, out: np.ndarray) -> None:
    """A nonlinear law: each application by the stiff integration of :mod:`.stiff`; where
    that fails (LSODA does not step back from a trial state outside the law's domain, e.g.
    a negative ``theta`` under a logarithm), by :meth:`Integrator.sweep`'s Rosenbrock sub-steps."""
    from .stiff import ATOL, RTOL, application

    f, jac = unit.scalar()
    for b in range(out.shape[0]):
        try:
            out[b] = application(f, jac, x[b], u[b], list(q[b]), dt, RTOL, ATOL, unit, b).T
            continue
        except UserError:
            pass
        try:     # a fit's simulation gives up sooner (NaN: the fit is marked failed)
            out[b] = _rosenbrock(unit, q[b], x[b], u[b], dt, MAX_SUBSTEPS if diverged == "raise" else FIT_SUBSTEPS)
        except UserError:
            if diverged == "raise":
                raise
            out[b, :, 0], out[b, :, 1:] = x[b], np.nan


def _rosenbrock(unit, q, x, u, dt: float, max_substeps: int) -> np.ndarray:
    """States (n, T) of one application by :meth:`Integrator.sweep` (exponential Rosenbrock
    sub-steps by step doubling, at most ``max_substeps`` per sample step)."""
    n, T = len(unit.states), u.shape[1]
    integ = Integrator(unit, np.array([T]), dt, {name: q[j:j + 1] for j, name in enumerate(unit.params)},
                       lambda apps, k: [u[i][None, np.minimum(k, T - 1)] for i in range(u.shape[0])])
    integ.max_substeps = max_substeps
    store = [np.empty((1, T)) for _ in range(n)]
    with np.errstate(over="ignore", invalid="ignore"):
        integ.sweep(np.arange(1), [np.array([[v]]) for v in x], store=store, offsets=np.array([0, T]))
    return np.stack([s[0] for s in store])


@functools.lru_cache(maxsize=1)
def _sweep_kernel():
    """The compiled composition of the exact steps (``csrc/mg_law.c``), or None without a C compiler."""
    import ctypes

    from ..codegen.build import project_kernels

    fns = project_kernels("mg_law", {"mg_affine_sweep": [ctypes.c_long] * 3 + [ctypes.c_void_p] * 4})
    return fns.get("mg_affine_sweep")


def _step_blocks(terms, F, K: int, B: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The step maps of :meth:`Integrator._step_maps` (``terms``: per state row its ``(column,
    value)`` entries; ``F``: per row the affine part or None) as dense blocks ``E`` (K, B, n,
    n) and ``f`` (K, B, n), zero where no entry is given."""
    E, f = np.zeros((K, B, n, n)), np.zeros((K, B, n))
    for i, row in enumerate(terms):
        for j, e in row:
            E[:, :, i, j] = e
        if F[i] is not None:
            f[:, :, i] = F[i]
    return E, f


def _compose(integ: Integrator, x: np.ndarray, out: np.ndarray, compiled: bool = True) -> None:
    """The exact steps of a linear law composed in time, chunk by chunk: by the compiled
    sequential sweep (``csrc/mg_law.c``), or without a C compiler by prefix products."""
    B, n, T = out.shape
    apps = np.arange(B)
    out[:, :, 0] = x
    kernel = _sweep_kernel() if compiled else None
    z = np.concatenate([x, np.ones((B, 1))], axis=1)[:, :, None]          # (B, n + 1, 1)
    K = max(2, SCAN_ELEMENTS // B)
    for k0 in range(0, T - 1, K):
        ks = np.arange(k0, min(k0 + K, T - 1) + 1)
        terms, F = integ._step_maps(apps, integ.inputs(apps, ks), np.ones((B, len(ks) - 1), dtype=bool))
        E, f = _step_blocks(terms, F, len(ks) - 1, B, n)
        if kernel is not None:
            start = np.ascontiguousarray(out[:, :, k0])
            chunk = np.empty((B, n, len(ks)))
            kernel(B, n, len(ks), E.ctypes.data, f.ctypes.data, start.ctypes.data, chunk.ctypes.data)
            out[:, :, k0 + 1:k0 + len(ks)] = chunk[:, :, 1:]
            continue
        M = np.zeros((len(ks) - 1, B, n + 1, n + 1))       # the augmented step maps [[E, f], [0, 1]]
        M[:, :, :n, :n] = E
        M[:, :, :n, n] = f
        M[:, :, n, n] = 1.0
        step = 1
        while step < M.shape[0]:          # M[k] <- M[k] @ ... @ M[0] (Hillis-Steele)
            M[step:] = M[step:] @ M[:-step]
            step *= 2
        states = M @ z[None]                                               # (K, B, n + 1, 1)
        out[:, :, ks[1:]] = states[:, :, :n, 0].transpose(1, 2, 0)
        z = states[-1]
