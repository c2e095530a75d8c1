"""Output error with a slow level trend per output: the effective law of one application.

A friction level that moves slowly *within* one application — a pad memory that goes from
its value at the start of the application to another at its end, a drifting COF or
temperature sensor — is not part of any friction law, and an output-error fit absorbs what
of it resembles the law's own response into the law's parameters (on velocity steps
rate-and-state ``b`` and ``D_c``; on a brake schedule the Ostermeyer ``alpha``, ``beta``,
``gamma`` and ``delta``). The part it absorbs leaves no trace in the residual (the residual
is orthogonal to the Jacobian at the solution), so no standard error computed from the
residual can contain it.

:class:`TrendOutputError` fits, beside the law, per output a trend
``sum_{j=1..degree} c_j P_j(t)`` (Legendre polynomials of degree 1 … ``degree`` over the
application's comparison grid, without the constant: the application's mean level stays in
the law's parameters, which then describe its *effective law*). The trend's coefficients
are nuisance unknowns: the parameters' covariance is the same sandwich as output error's
(:func:`.covariance.noise_meat`), marginal over them, so a parameter that the data cannot
tell from a slow trend gets the standard error that ambiguity deserves. Without a trend in
the data the estimate is the law's own, at the price of that ambiguity (wider intervals).
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import legendre

from .least_squares import OutputError

__all__ = ["TrendOutputError", "trend_basis"]


def trend_basis(n: int, degree: int) -> np.ndarray:
    """(n, degree): Legendre polynomials of degree 1 … ``degree`` on n equally spaced nodes
    of [-1, 1]."""
    t = np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)
    return np.stack([legendre.legval(t, np.eye(degree + 1)[j]) for j in range(1, degree + 1)], axis=1)


class TrendOutputError(OutputError):
    """Output error with a level trend of ``degree`` Legendre polynomials per output
    (module docstring); ``trend_`` after a fit: output -> (n_nodes,) the fitted trend."""

    strategy = "output-error"

    def __init__(self, law, options=None, start: dict | None = None, weights=None, degree: int = 1):
        super().__init__(law, options, start, weights)
        if degree < 1:
            raise ValueError(f"trend degree must be >= 1, got {degree}")
        self.degree = int(degree)

    def _n_law(self) -> int:
        return len(self.transform_.names) + self.n_free_states_

    def _extra0(self) -> np.ndarray:
        self.basis_ = trend_basis(self.nodes_.size, self.degree)
        return np.concatenate([super()._extra0(), np.zeros(len(self.law.outputs) * self.degree)])

    def _residual(self, theta, shift=None):
        n = self._n_law()
        r, J = super()._residual(theta[:n], shift)
        n_out = len(self.law.outputs)
        c = np.asarray(theta[n:], dtype=np.float64).reshape(n_out, self.degree)
        T = np.zeros((r.size, n_out * self.degree))
        for o in range(n_out):
            cols = self.basis_ * self.W_[o][:, None]          # rows of output o: weighted basis
            T[o::n_out, o * self.degree:(o + 1) * self.degree] = cols
        return r + T @ c.ravel(), np.hstack([J, T])

    def _z0(self):
        if not self.n_free_states_:
            return np.zeros(0)
        k = len(self.transform_.names)
        return self.solution_.theta[k:k + self.n_free_states_]

    def _finish(self, signals):
        super()._finish(signals)
        if self.solution_ is not None:
            c = self.solution_.theta[self._n_law():].reshape(len(self.law.outputs), self.degree)
            self.trend_ = {name: self.basis_ @ c[o] for o, name in enumerate(self.law.outputs)}
