"""Simulating a fitted friction law over an application, and its bias band (section 3.2).

The fitted law is integrated with the application's measured inputs, starting from the
measured (smoothed) initial state.  ``bias = measured(smoothed) - simulated`` for each
state; the band of an application is ``[min(bias), max(bias)]`` per state.  The paper's
envelopes shift the measured curves by these constants and refit the law (done cheaply by
:meth:`modelgen.identify.fit.ApplicationFit.refit`).

Integration.  The law is compiled from its own expressions
(:func:`modelgen.lawsim.unit.law_unit`, keyed by their content) and integrated by the
project's one friction-law integrator, :func:`modelgen.lawsim.exponential.integrate`: for
a law linear in its states (Ostermeyer once ``r(t)`` is known, the ageing law) every
sample step is exact with the inputs held at their interval means (the matrix
exponential of :mod:`modelgen.lawsim.expm`), composed in C; other laws are integrated
by LSODA with the exact Jacobian (:mod:`modelgen.lawsim.stiff`). The inputs are read as
linear between samples (:data:`INPUT_HOLD`, the shared convention of
:mod:`modelgen.lawsim.hold`), as the synthetic generator makes them — with the same steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..lawsim import hold as _hold

#: the input convention of the fits' simulations (shared with the generator)
INPUT_HOLD = _hold.DEFAULT

__all__ = ["LawSimulator", "simulator", "bias_band"]


@dataclass
class LawSimulator:
    """Picklable simulator of one friction law (its unit is compiled lazily in each process).

    states, inputs, params: names in the law's order; ``law``: the ``FrictionLaw`` (sympy)
    the unit is generated from.
    """

    name: str
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    params: tuple[str, ...]
    law: object = field(repr=False, compare=False)
    _unit: object = field(default=None, repr=False, compare=False)

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_unit"] = None
        return state

    @property
    def unit(self):
        """The law's :class:`~modelgen.lawsim.unit.LawUnit`."""
        if self._unit is None:
            from ..lawsim.unit import law_unit

            self._unit = law_unit(self.law)
        return self._unit

    def relaxation_rates(self, params, inputs) -> np.ndarray | None:
        """Diagonal of ``A`` (1/s, one per state) at the mean of ``inputs`` (n_in, T).

        A physical friction law relaxes: each state's own rate coefficient is negative.
        ``None`` for a law that is not linear in its states.
        """
        unit = self.unit
        if not unit.linear:
            return None
        mean = [np.float64(m) for m in np.mean(np.atleast_2d(inputs), axis=1)]
        A, _ = unit.affine(mean, [np.float64(v) for v in np.asarray(params, dtype=np.float64)])
        return np.array([0.0 if A[i][i] is None else float(A[i][i]) for i in range(len(A))])

    def simulate(self, params, x0, inputs, dt: float) -> np.ndarray:
        """Integrate the law.

        params: (n_params,) in the law's order; x0: (n_s,) initial state;
        inputs: (n_in, T) sampled every ``dt`` s; returns states (n_s, T), float64.
        A non-finite result (a diverging fitted law) is returned as NaN.
        """
        from ..lawsim.exponential import integrate

        params = np.asarray(params, dtype=np.float64)
        x0 = np.asarray(x0, dtype=np.float64)
        inputs = np.atleast_2d(np.asarray(inputs, dtype=np.float64))
        return integrate(self.unit, params[None], x0[None], inputs[None], dt, diverged="nan")[0]


def simulator(law) -> LawSimulator:
    """Build a :class:`LawSimulator` from a ``FrictionLaw`` (symbolic core) or its
    :class:`~modelgen.lawsim.facts.LawFacts` (then no sympy is needed where the law's unit is cached)."""
    return LawSimulator(name=law.name, states=tuple(law.state_names), inputs=tuple(law.input_names),
                        params=tuple(law.parameter_names), law=law)


def bias_band(measured: np.ndarray, simulated: np.ndarray) -> tuple[float, float]:
    """``(min, max)`` of ``measured - simulated`` (both (T,)); NaN if the simulation failed."""
    bias = np.asarray(measured) - np.asarray(simulated)
    if not np.all(np.isfinite(bias)):
        return (float("nan"), float("nan"))
    return (float(bias.min()), float(bias.max()))
