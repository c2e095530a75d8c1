"""The evaluator protocol every backend implements (reference, generated NumPy and C, ...).

An evaluator answers questions about one model at many parameter sets at once.
Parameters are a mapping name -> scalar or 1-D array (:func:`modelgen.parameters.broadcast`;
missing names take the model's defaults); ``N`` is the number of sets. Sets without a
valid steady state give NaN in every numeric output (see :meth:`Evaluator.validity` for
the reason), never an exception.

Shapes: ``n`` MAD coordinates, ``n_finite`` finite eigenvalues.
"""

from __future__ import annotations

import abc

import numpy as np

from .parameters import broadcast

#: a set whose |max Re| is at most this many eps times ||A||_F (A balanced, :func:`frobenius`) is marginal
#: (:meth:`Evaluator.neutral`)
NEUTRAL_ULPS = 1000.0
NEUTRAL = ("marginal: max Re {value:.3g} 1/s is within the eigenvalues' round-off ({tol:.3g} 1/s) of 0: no mode "
           "grows, counted stable (its stability rests on damping the model does not have, or it is a rigid-body "
           "mode at 0)")


class Evaluator(abc.ABC):
    """Base of every evaluator.

    Subclasses set ``backend``, ``parameter_names`` (ordered), ``defaults``
    (name -> float) and ``n_finite``, and implement the abstract methods.
    """

    backend: str = ""
    parameter_names: tuple[str, ...] = ()
    defaults: dict[str, float] = {}
    n_finite: int = 0
    #: ``(row, name, lower)`` of the friction-law parameters whose declared admissible bound
    #: is a sign (``lower``: the law needs ``>= 0``, else ``<= 0``); see :func:`law_signs`
    law_signs: tuple[tuple[int, str, bool], ...] = ()

    def __repr__(self) -> str:
        name = getattr(getattr(self, "model", None), "name", "?")
        return f"<modelgen evaluator {name!r} backend={self.backend!r}>"

    def parameter_array(self, params) -> np.ndarray:
        """Parameter sets as one component-major float64 array (n_parameters, N)."""
        return broadcast(self.parameter_names, self.defaults, params)

    def parameter_problems(self, p: np.ndarray) -> np.ndarray:
        """Why a parameter set (a column of ``p``, (n_parameters, N)) is not evaluated at
        all: a parameter that is not finite, or a friction-law parameter of the wrong sign
        for the law's declared admissible region. Object array (N,), "" where none."""
        why = np.full(p.shape[1], "", dtype=object)
        finite = np.isfinite(p)
        wrong = [p[row] < 0 if lower else p[row] > 0 for row, _, lower in self.law_signs]
        if finite.all() and not any(w.any() for w in wrong):
            return why                      # the usual case: no per-set strings to compare
        for row, name in enumerate(self.parameter_names):
            why[(why == "") & ~finite[row]] = f"parameter {name} is not finite"
        for (_, name, lower), bad in zip(self.law_signs, wrong):
            why[(why == "") & bad] = (f"outside the friction law's admissible region "
                                      f"({name} {'<' if lower else '>'} 0)")
        return why

    def neutral(self, params, values: np.ndarray) -> np.ndarray:
        """Reasons (object (N,), "" where none) for the *marginal* sets: those whose max Re
        ``values`` lies within the eigenvalues' round-off of 0, :data:`NEUTRAL_ULPS` eps ||A||_F (A balanced).
        An undamped structure below its flutter boundary has max Re = +-3e-16 by round-off: no
        mode grows, and the sign of the round-off is not a verdict. :meth:`max_real` enters
        such a set as minus its bound, so it is counted stable, never unstable by round-off
        (the FE study's marginal modes enter the same way, :func:`modelgen.fe.stability.decisive_max_real`)."""
        values = np.asarray(values, dtype=np.float64)
        why = np.full(values.shape, "", dtype=object)
        hit, tol = self.marginal_sets(params, values)
        why[hit] = [NEUTRAL.format(value=v, tol=t) for v, t in zip(values[hit], tol)]
        return why

    def marginal_sets(self, params, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(indices, bounds)`` of the marginal sets among max Re ``values`` (N,) and their
        round-off bounds in 1/s. Only the sets with |max Re| within 10^4 times the bound at
        the defaults (:meth:`_neutral_screen`) have their state matrix evaluated."""
        near = np.flatnonzero(np.abs(values) <= self._neutral_screen())
        if not near.size:
            return near, np.empty(0)
        P = self.parameter_array(params)
        P = np.broadcast_to(P, (P.shape[0], values.size))[:, near]
        A = np.asarray(self.state_matrix(dict(zip(self.parameter_names, P))), dtype=np.float64)
        tol = NEUTRAL_ULPS * np.finfo(np.float64).eps * frobenius(A)
        hit = np.abs(values[near]) <= tol
        return near[hit], tol[hit]

    def _neutral_screen(self) -> float:
        """|max Re| below which a set's state matrix is looked at by :meth:`neutral`: 10^4 times
        the neutral bound at the default parameters (in the model's own units: a stiffness of
        1e9 N/m has a larger bound than 17.5 N/m), at least 1e-8."""
        screen = getattr(self, "_screen", None)
        if screen is None:
            with np.errstate(all="ignore"):
                A = np.asarray(self.state_matrix({}), dtype=np.float64)
            norm = float(np.sqrt(np.sum(frobenius(A.reshape((-1,) + A.shape[-2:])) ** 2))) \
                if A.size and np.all(np.isfinite(A)) else 0.0
            screen = self._screen = max(1e-8, 1e4 * NEUTRAL_ULPS * np.finfo(np.float64).eps * norm)
        return screen

    def settle_marginal(self, params, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(values, indices, bounds)``: raw max Re ``values`` (N,) with each marginal set at
        minus its round-off bound (a copy when any is), and :meth:`marginal_sets`' indices and
        bounds, for a caller that also records which sets were marginal."""
        values = np.asarray(values, dtype=np.float64)
        hit, tol = self.marginal_sets(params, values)
        if hit.size:
            values = values.copy()
            values[hit] = -tol
        return values, hit, tol

    def _marginal_as_stable(self, params, values: np.ndarray) -> np.ndarray:
        """``values`` (max Re) with each marginal set at minus its round-off bound."""
        return self.settle_marginal(params, values)[0]

    @abc.abstractmethod
    def validity(self, params) -> tuple[np.ndarray, np.ndarray]:
        """``(valid bool (N,), reason str (N,))``, the reason "" where valid."""

    @abc.abstractmethod
    def equilibrium(self, params) -> dict[str, np.ndarray]:
        """Steady state: MAD coordinate name -> (N,) (NaN where invalid)."""

    @abc.abstractmethod
    def matrices(self, params):
        """MAD matrices ``(M, D, K)`` of the paper's eq. (1) at the steady state, each (N, n, n)."""

    @abc.abstractmethod
    def eigenvalues(self, params) -> np.ndarray:
        """Finite eigenvalues, complex (N, n_finite), sorted by descending real part."""

    def max_real(self, params, neutral: bool = True) -> np.ndarray:
        """Largest real part of the finite eigenvalues, (N,); stable iff < 0; NaN for an
        invalid set; with ``neutral`` a :meth:`neutral` (marginal) set enters as minus its
        round-off bound, counted stable (``neutral=False``: the raw value, for root finding)."""
        values = np.ascontiguousarray(self.eigenvalues(params)[:, 0].real)
        return self._marginal_as_stable(params, values) if neutral else values

    def is_stable(self, params) -> np.ndarray:
        """bool (N,): every finite eigenvalue has a negative real part (False where invalid)."""
        with np.errstate(invalid="ignore"):
            return self.max_real(params) < 0

    def modes(self, params) -> tuple[np.ndarray, np.ndarray]:
        """``(frequency Hz, damping ratio)`` per eigenvalue, each (N, n_finite), eigenvalue order."""
        return modal_data(self.eigenvalues(params))

    def set_threads(self, n_threads: int) -> None:  # noqa: B027  (optional hook, no-op by default)
        """Threads for backends that run in parallel; results never depend on it."""


def frobenius(A: np.ndarray, sweeps: int = 8) -> np.ndarray:
    """Frobenius norms (N,) of the matrices ``A`` (N, n, n) after balancing: a diagonal
    similarity ``D^-1 A D`` (powers of 2, Parlett-Reinsch sweeps, as LAPACK balances before
    computing eigenvalues) that leaves the eigenvalues and scales the norm to theirs. The
    state matrix [[0, I], [-K/M, -D/M]] has entries of size omega^2 while its eigenvalues are
    of size omega: unbalanced, the round-off bound 1000 eps ||A||_F of a brake in extreme units
    (omega ~ 1e80 1/s) was 7e148 1/s and called a flutter of +2.3e79 1/s marginal, stable.
    Scaled so that it does not overflow (entries beyond 1e154 squared to inf)."""
    A = np.abs(np.asarray(A, dtype=np.float64))
    scale = A.max(axis=(1, 2), initial=0.0)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        A = np.where(scale[:, None, None] > 0, A / scale[:, None, None], 0.0)
        n = A.shape[-1]
        off = ~np.eye(n, dtype=bool)
        for _ in range(sweeps):
            for i in range(n):
                c = np.sum(A[:, off[i], i], axis=-1)          # column i off the diagonal
                r = np.sum(A[:, i, off[i]], axis=-1)          # row i off the diagonal
                f = np.where((c > 0) & (r > 0), np.exp2(np.round(0.5 * np.log2(np.where(c > 0, c, 1.0)
                                                                                / np.where(r > 0, r, 1.0)))), 1.0)
                A[:, :, i] /= f[:, None]
                A[:, i, :] *= f[:, None]
        peak = A.max(axis=(1, 2), initial=0.0)
        unit = np.where(peak[:, None, None] > 0, A / peak[:, None, None], 0.0)
        return scale * peak * np.sqrt(np.sum(unit * unit, axis=(1, 2)))


def law_signs(model, parameter_names) -> tuple[tuple[int, str, bool], ...]:
    """``(row, name, lower)`` of the parameters whose friction law (``model.spec.law``)
    declares an admissible bound at 0: a sign, which holds in a model's units as in the
    law's (similarity factors are positive)."""
    law = getattr(getattr(model, "spec", None), "law", None)
    bounds = getattr(getattr(law, "admissible", None), "bounds", None) or {}
    names = list(parameter_names)
    return tuple((names.index(name), name, lo == 0.0) for name, (lo, hi) in bounds.items()
                 if name in names and 0.0 in (lo, hi))


#: why a set whose Newton-found steady state is one where the friction law's own dynamics grow is
#: not evaluated (:func:`law_grows`)
LAW_GROWS = ("steady state where the friction law's own dynamics grow (largest eigenvalue of the law's block of "
             "the state matrix {value:+.3g} 1/s), while at the default parameters Newton's start is one where they "
             "relax: Newton followed a root that is no operating point a brake stays at, and a root where the law "
             "relaxes is not known for this set (not evaluated)")


#: the same for a closed-form steady state: the branch chosen at the defaults (one where the law
#: relaxes) is, for this set, one where it grows (:func:`law_grows`)
LAW_GROWS_CLOSED = ("steady state where the friction law's own dynamics grow (largest eigenvalue of the law's block "
                    "of the state matrix {value:+.3g} 1/s), while at the default parameters the closed form's "
                    "branch is one where they relax: for this set the branch is no operating point a brake stays "
                    "at (not evaluated)")


def law_growth_reason(newton: bool) -> str:
    """The reason template of a set whose steady state is one where the law grows."""
    return LAW_GROWS if newton else LAW_GROWS_CLOSED


def law_grows(A: np.ndarray, index) -> np.ndarray:
    """Largest real part (N,) of the eigenvalues of the friction law's own block of the
    first-order state matrices ``A`` (N, n, n) -- the rows and columns ``index`` of the law
    states (``d(rates)/d(states)`` at fixed motion) -- where it is beyond the block's
    round-off (:data:`NEUTRAL_ULPS` eps times its balanced Frobenius norm), else NaN (the law
    relaxes, is marginal, or the block is not finite)."""
    A = np.asarray(A, dtype=np.float64)
    out = np.full(A.shape[0], np.nan)
    index = np.asarray(index, dtype=np.intp)
    if not index.size or not A.shape[0]:
        return out
    block = np.ascontiguousarray(A[:, index[:, None], index[None, :]])
    finite = np.flatnonzero(np.isfinite(block).all(axis=(1, 2)))
    if finite.size:
        largest = np.linalg.eigvals(block[finite]).real.max(axis=1)
        tol = NEUTRAL_ULPS * np.finfo(np.float64).eps * frobenius(block[finite])
        grows = largest > tol
        out[finite[grows]] = largest[grows]
    return out


def sort_descending(lam: np.ndarray) -> np.ndarray:
    """Sort each row of complex ``lam`` (N, n) by descending real part, then imaginary part."""
    order = np.lexsort((-lam.imag, -lam.real), axis=-1)
    return np.take_along_axis(lam, order, axis=-1)


def modal_data(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Modal frequency |Im λ| / 2π (Hz) and damping ratio -Re λ / |λ| for every eigenvalue."""
    with np.errstate(all="ignore"):
        return np.abs(lam.imag) / (2.0 * np.pi), -lam.real / np.abs(lam)
