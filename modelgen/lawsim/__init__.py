"""Simulating a friction law on its own: ``simulate_law(law, inputs, ...)``.

* :mod:`.hold` — the input convention between samples (``linear`` / ``zoh``), shared by
  the generator, the fits and this simulator;
* :mod:`.compiled` — the law as NumPy functions;
* :mod:`.steady` — start states at the first input;
* :mod:`.integrate` — adaptive integration along the inputs;
* :mod:`.api` — :func:`simulate_law` and the inputs file.
"""

from __future__ import annotations

__all__ = ["simulate_law", "read_inputs"]


def __getattr__(name):
    if name in __all__:
        from . import api

        return getattr(api, name)
    raise AttributeError(name)
