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


def trend_basis(n: int, degree: int, times=None, constant: bool = False) -> np.ndarray:
    """(n, degree): Legendre polynomials of degree 1 … ``degree`` on n equally spaced nodes
    of [-1, 1], or on the nodes' ``times`` mapped onto [-1, 1] (output error's grid split at
    input jumps, whose nodes are not equally spaced); ``constant``: (n, degree + 1), the
    constant first."""
    t = np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)
    if times is not None and n > 1 and np.ptp(times) > 0:
        t = 2.0 * (np.asarray(times, dtype=np.float64) - times[0]) / np.ptp(times) - 1.0
    first = 0 if constant else 1
    return np.stack([legendre.legval(t, np.eye(degree + 1)[j]) for j in range(first, degree + 1)], axis=1)


class TrendOutputError(OutputError):
    """Output error with a level trend of ``degree`` Legendre polynomials per output
    (module docstring; ``degree``: one for every output, or output -> degree, 0 for none;
    ``constant``: True, or the outputs, whose trend includes its constant — a sensor offset,
    which the data cannot tell from the law's parameters: measured, docs/identification.md
    *Drifting sensors*); ``trend_`` after a fit: output -> (n_nodes,) the fitted trend."""

    strategy = "output-error-trend"

    def __init__(self, law, options=None, start: dict | None = None, weights=None, degree=1,
                 constant=()):
        super().__init__(law, options, start, weights)
        outputs = list(law.outputs) if hasattr(law, "outputs") else []
        degrees = dict(degree) if isinstance(degree, dict) else {name: int(degree) for name in outputs}
        #: the outputs whose trend includes their constant (a sensor offset: True for every
        #: output with a trend): their mean level is then not the effective law's
        self.constant = ({name for name in outputs if degrees.get(name, 0)} if constant is True
                         else set(constant or ()))
        unknown = sorted((set(degrees) | self.constant) - set(outputs)) if outputs else []
        # an offset needs a trend to sit in (degree 0 has no columns): it would be dropped unsaid
        unknown += sorted(name for name in self.constant if name in outputs and not degrees.get(name, 0))
        if unknown or any(d < 0 for d in degrees.values()) or not any(degrees.values()):
            raise ValueError(f"trend degrees {degrees} (offsets of {sorted(self.constant)}): per output of {outputs}, "
                             ">= 0, one at least >= 1")
        #: output -> degree of its trend (0: none)
        self.degree = degrees

    def _n_law(self) -> int:
        return len(self.transform_.names) + self.n_free_states_

    def _degrees(self) -> list:
        """Columns per output: its degree (+ 1 with the constant, where it has a trend)."""
        return [d + (name in self.constant) if d else 0
                for name, d in ((name, self.degree.get(name, 0)) for name in self.law.outputs)]

    def _extra0(self) -> np.ndarray:
        top = max(self.degree.get(name, 0) for name in self.law.outputs)
        grid = getattr(self, "grid_", None)
        self.basis_ = trend_basis(self.nodes_.size, top, None if grid is None or grid.uniform else grid.time, True)
        return np.concatenate([super()._extra0(), np.zeros(sum(self._degrees()))])

    def _trend_columns(self, m: int) -> np.ndarray:
        """The trend's weighted columns (m, sum of degrees): fixed for a fit's grid and weights,
        so built once per (m, W_) and reused by every residual evaluation."""
        cached = getattr(self, "_trend_cache", None)
        if cached is not None and cached[0] == m and cached[1] is self.W_:
            return cached[2]
        n_out = len(self.law.outputs)
        T = np.zeros((m, sum(self._degrees())))
        j = 0
        for o, d in enumerate(self._degrees()):
            B = self._basis(o, d)
            T[o::n_out, j:j + d] = B * self.W_[o][:, None]   # rows of output o
            j += d
        self._trend_cache = (m, self.W_, T)
        return T

    def _basis(self, o: int, d: int) -> np.ndarray:
        """Output ``o``'s ``d`` trend columns on the nodes (the constant first where it has one)."""
        first = 0 if self.law.outputs and list(self.law.outputs)[o] in self.constant else 1
        return self.basis_[:, first:first + d]

    def _residual(self, theta, shift=None):
        n = self._n_law()
        r, J = super()._residual(theta[:n], shift)
        T = self._trend_columns(r.size)
        return r + T @ np.asarray(theta[n:], dtype=np.float64), np.hstack([J, T])

    def _z0(self):
        if not self.n_free_states_:
            return np.zeros(0)
        k = len(self.transform_.names)
        return self.solution_.theta[k:k + self.n_free_states_]

    def _finish(self, signals):
        super()._finish(signals)
        if self.solution_ is not None:
            c, j, self.trend_ = self.solution_.theta[self._n_law():], 0, {}
            for o, (name, d) in enumerate(zip(self.law.outputs, self._degrees())):
                self.trend_[name] = self._basis(o, d) @ c[j:j + d]
                j += d
