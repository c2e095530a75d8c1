"""Simulating a friction law on its own: ``simulate_law(law, inputs, ...)``.

* :mod:`.hold` — the input convention between samples (``linear`` / ``zoh``), shared by
  the generator, the fits and this simulator;
* :mod:`.unit` — a law as a compiled unit (its generated module in the cache, keyed by
  the law file's hash);
* :mod:`.exponential` — the one friction-law integrator at a fixed sample step (exact
  matrix-exponential steps, :mod:`.expm`; :mod:`.stiff` for laws nonlinear in their
  states), used by the generator, the fits and :mod:`modelgen.codegen.simulate`;
* :mod:`.compiled` — the law as NumPy functions for :func:`simulate_law`;
* :mod:`.steady` — start states at the first input;
* :mod:`.integrate` — adaptive integration along any inputs to a stated tolerance;
* :mod:`.api` — :func:`simulate_law` and the inputs file.
"""

from __future__ import annotations

__all__ = ["simulate_law", "read_inputs"]


def __getattr__(name):
    if name in __all__:
        from . import api

        return getattr(api, name)
    raise AttributeError(name)
