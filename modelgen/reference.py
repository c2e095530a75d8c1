"""Reference evaluator: the symbolic model lambdified with NumPy (the oracle for codegen).

Implements the evaluator API shared with the generated evaluators::

    ev.parameter_names, ev.n_finite
    ev.equilibrium(params)  -> {mad coord name: (N,)}
    ev.matrices(params)     -> (M, D, K), each (N, n, n)
    ev.state_matrix(params) -> (N, n_finite, n_finite)
    ev.eigenvalues(params)  -> complex (N, n_finite), descending real part
    ev.max_real(params)     -> (N,)
    ev.validity(params)     -> (valid bool (N,), reason str (N,), "" where valid)

``params`` maps names to scalars or 1-D arrays (:func:`modelgen.parameters.broadcast`).
Sets whose steady state is invalid give NaN in every numeric output, never an exception.
When the model has no closed-form equilibrium, it is found by a batched damped Newton
iteration on the equilibrium residual, started from the model's guess; a point where the
residual is small is accepted only where it is a root (:func:`modelgen.lawsim.steady.is_root_batch`:
the full Newton step vanishes and the Jacobian is conditioned), otherwise the set is invalid
with the reason :data:`modelgen.lawsim.steady.NOT_A_ROOT`.
"""

from __future__ import annotations

import numpy as np

from .evaluator import Evaluator, law_growth_reason, law_grows, law_signs, sort_descending
from .lawsim.steady import NOT_A_ROOT, is_root_batch, limited_relaxation
from .symbolic.numeric import vector_function

NEWTON_MAX_ITERATIONS = 60
NEWTON_TOLERANCE = 1e-12


class ReferenceEvaluator(Evaluator):
    """Lambdified evaluator of one :class:`modelgen.model.Model`'s symbolic system."""

    backend = "reference"

    def __init__(self, model):
        sym = model.symbolic
        self.model = model
        self.model_name = model.name
        self.parameter_names = tuple(model.parameters)
        self.defaults = dict(model.parameters)
        self.law_signs = law_signs(model, self.parameter_names)
        self.n_finite = sym.n_finite
        self.state_names = tuple(str(s) for s in sym.mad_coords)
        self._n_mad = len(sym.mad_coords)
        params, eqs = sym.params, sym.equilibrium_symbols
        both = list(params) + list(eqs)
        if sym.equilibrium is not None:
            self._closed = vector_function([sym.equilibrium[e] for e in eqs], params)
        else:
            self._closed = None
            residual = sym.equilibrium_residual
            self._residual = vector_function(list(residual), both)
            self._jacobian = vector_function(list(residual.jacobian(eqs)), both)
            self._guess = vector_function([sym.equilibrium_guess[e] for e in eqs], params)
        self._mdk = vector_function(list(sym.M) + list(sym.D) + list(sym.K), both)
        self._A = vector_function(list(sym.A), both)
        self._reasons = [reason for reason, _ in sym.validity]
        self._conditions = vector_function([expr for _, expr in sym.validity], both)
        self._law_index = [list(sym.states).index(s) for s in sym.friction_states]
        self._n_law = len(sym.friction_states)
        # each set's steady state (Newton's root or the closed form's branch) checked for a law
        # that grows, when at the defaults it is one where the law relaxes (GeneratedEvaluator)
        self._tracks = False
        self._grows_reason = law_growth_reason(self._closed is None)
        if self._law_index:
            d = np.array([[self.defaults[name]] for name in self.parameter_names])
            X, valid, _ = self._steady(d)
            A = self._A(np.vstack([d, X]), 1).reshape(self.n_finite, self.n_finite, 1).transpose(2, 0, 1)
            self._tracks = bool(valid[0] and np.isfinite(A).all() and np.isnan(law_grows(A, self._law_index)[0]))

    # ------------------------------------------------------------------ internals

    def _steady(self, P: np.ndarray):
        """Equilibrium (n_mad, N) with NaN columns where invalid, plus (valid, reason)."""
        n = P.shape[1]
        reason = self.parameter_problems(P)
        if self._closed is not None:
            X = self._closed(P, n)
        else:
            X, converged, root = self._newton(P)
            for i in np.flatnonzero(~(converged & root)):     # continued from the defaults
                found = self._continued(P[:, i:i + 1])
                if found is None or not found[1]:         # across a flat tail: the law's own flow
                    found = self._relaxed(P[:, i:i + 1]) or found
                if found is not None:
                    converged[i] = True
                    if found[1]:
                        X[:, i], root[i] = found[0][:, 0], True
            reason[~converged] = "steady state not found (Newton did not converge)"
            reason[converged & ~root & (reason == "")] = NOT_A_ROOT
            X[:, converged & ~root] = np.nan
        bad = ~np.all(np.isfinite(X), axis=0) & (reason == "")
        reason[bad] = "no real steady state"
        conditions = self._conditions(np.vstack([P, X]), n)
        for text, values in zip(self._reasons, conditions):
            failing = (reason == "") & ~(values > 0)
            reason[failing] = text
        if self._tracks and (reason == "").any():
            idx = np.flatnonzero(reason == "")
            A = self._A(np.vstack([P[:, idx], X[:, idx]]), idx.size)
            grows = law_grows(A.reshape(self.n_finite, self.n_finite, idx.size).transpose(2, 0, 1), self._law_index)
            hit = np.isfinite(grows)
            reason[idx[hit]] = [self._grows_reason.format(value=v) for v in grows[hit]]
        valid = reason == ""
        X[:, ~valid] = np.nan
        return X, valid, reason.astype(str)

    def _continued(self, Q: np.ndarray):
        """``(X, root)`` of the one set ``Q`` (n_params, 1) by continuation from the default
        parameters, as the generated evaluators' ``continued``: Newton from the previous root
        along the path from the defaults to ``Q`` (geometric for a parameter whose default and
        value have the same sign, else linear), in steps of at most 1/4, halved where Newton
        fails (down to 1/1024; at most 64 steps); None where it does not get there."""
        d = np.array([[self.defaults[name]] for name in self.parameter_names])
        same = d * Q > 0

        def at(t):
            return np.where(same, np.abs(d) ** (1.0 - t) * np.abs(Q) ** t * np.sign(Q), d + t * (Q - d))
        X, ok, root = self._newton(d)
        t, dt = 0.0, 0.125
        for _ in range(64):
            if not ok[0] or t == 1.0:
                break
            u = min(t + dt, 1.0)
            trial, ok, root = self._newton(at(u), X.copy())
            if ok[0]:
                t, X, dt = u, trial, min(2.0 * dt, 0.25)
            else:
                dt = (u - t) / 2.0
                ok = np.array([dt >= 1.0 / 1024])
        return (X, bool(root[0])) if ok[0] and t == 1.0 else None

    def _relaxed(self, Q: np.ndarray):
        """``(X, root)`` of the one set ``Q`` (n_params, 1) where Newton and the continuation do
        not reach a root, as the generated evaluators' ``relaxed``: the law states (the last
        unknowns; their rows are the law's rates) follow the limited relaxation from the guess,
        ``z += h r / (1 + h |dr_i/dz_i|)`` (:func:`modelgen.lawsim.steady.limited_relaxation`), the
        mechanics held at the guess, then Newton on the whole residual; None where Newton does
        not converge from there. Newton runs along a flat tail of the rate (``-a (z + tanh(z)/2
        - z2 v_r)/(1 + (z - z2 v_r)^4)`` from the root at z2 = 5 to z2 = 20: its basin is
        about 0.7 wide and the residual falls towards the tail); the relaxation follows the
        law's own flow across it."""
        k, n_law = self._n_mad, self._n_law
        if not n_law:
            return None
        X = self._guess(Q, 1)
        law = slice(k - n_law, k)

        def at(z):
            X[law, 0] = z
            return np.vstack([Q, X])

        z, _ = limited_relaxation(lambda z: self._residual(at(z), 1)[law, 0],
                                  lambda z: self._jacobian(at(z), 1).reshape(k, k)[law, law], X[law, 0])
        X[law, 0] = z
        X, ok, root = self._newton(Q, X)
        return (X, bool(root[0])) if ok[0] else None

    def _newton(self, P: np.ndarray, X: np.ndarray | None = None):
        n, k = P.shape[1], self._n_mad
        X = self._guess(P, n) if X is None else X
        norm = lambda R: np.max(np.abs(R), axis=0)  # noqa: E731
        R = self._residual(np.vstack([P, X]), n)
        scale = 1.0 + np.max(np.abs(P), axis=0)
        for _ in range(NEWTON_MAX_ITERATIONS):
            active = ~(norm(R) <= NEWTON_TOLERANCE * scale)
            if not active.any():
                break
            J = self._jacobian(np.vstack([P, X]), n).reshape(k, k, n).transpose(2, 0, 1)
            step = np.zeros_like(X)
            idx = np.flatnonzero(active & np.all(np.isfinite(J), axis=(1, 2)))
            if idx.size:
                with np.errstate(all="ignore"):
                    try:
                        step[:, idx] = -np.linalg.solve(J[idx], R[:, idx].T[..., None])[..., 0].T
                    except np.linalg.LinAlgError:
                        step[:, idx] = -np.einsum("nij,jn->in", np.linalg.pinv(J[idx]), R[:, idx])
            t = np.ones(n)
            for _ in range(12):  # backtracking: accept when the residual norm decreases
                trial = X + t * step
                R_trial = self._residual(np.vstack([P, trial]), n)
                better = norm(R_trial) < norm(R)
                if better.all() or not active.any():
                    break
                t = np.where(better | ~active, t, t / 2)
            accept = active & (norm(R_trial) <= norm(R))
            X[:, accept] = trial[:, accept]
            R[:, accept] = R_trial[:, accept]
        converged = norm(R) <= 1e-9 * scale
        root = np.zeros(n, dtype=bool)
        if converged.any():          # a small residual is not enough: a root, not an asymptote
            J = self._jacobian(np.vstack([P, X]), n).reshape(k, k, n).transpose(2, 0, 1)
            idx = np.flatnonzero(converged)
            root[idx] = is_root_batch(X[:, idx], R[:, idx], J[idx])
        return X, converged, root

    # ------------------------------------------------------------------ API

    def equilibrium(self, params=None) -> dict[str, np.ndarray]:
        """Steady state per set: mad coord name -> (N,); NaN where invalid."""
        X, _, _ = self._steady(self.parameter_array(params))
        return {name: X[i].copy() for i, name in enumerate(self.state_names)}

    def validity(self, params=None):
        """(valid bool (N,), reason str (N,)) -- the first failed condition, "" where valid."""
        _, valid, reason = self._steady(self.parameter_array(params))
        return valid, reason

    def matrices(self, params=None):
        """MAD matrices (M, D, K) at the steady state, each (N, n, n) with n = len(mad coords)."""
        P = self.parameter_array(params)
        X, valid, _ = self._steady(P)
        n, k = P.shape[1], self._n_mad
        values = self._mdk(np.vstack([P, X]), n)
        values[:, ~valid] = np.nan
        M, D, K = (values[i * k * k:(i + 1) * k * k].reshape(k, k, n).transpose(2, 0, 1) for i in range(3))
        return M.copy(), D.copy(), K.copy()

    def state_matrix(self, params=None) -> np.ndarray:
        """First-order state matrix A (N, n_finite, n_finite) of the linearised system."""
        P = self.parameter_array(params)
        X, valid, _ = self._steady(P)
        n, f = P.shape[1], self.n_finite
        values = self._A(np.vstack([P, X]), n)
        values[:, ~valid] = np.nan
        return values.reshape(f, f, n).transpose(2, 0, 1).copy()

    def eigenvalues(self, params=None) -> np.ndarray:
        """Finite eigenvalues, complex (N, n_finite), sorted by descending real part."""
        A = self.state_matrix(params)
        out = np.full(A.shape[:2], np.nan + 0j)
        ok = np.all(np.isfinite(A), axis=(1, 2))
        if ok.any():
            out[ok] = sort_descending(np.linalg.eigvals(A[ok]))
        return out
