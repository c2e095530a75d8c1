"""The symbolic layer: model files -> checked spec -> sympy derivation.

* :mod:`.expressions` — the safe expression language of model files (parsed, never evaluated);
* :mod:`.spec` — reading and checking model-definition files into a ``ModelSpec`` (no sympy);
* :mod:`.derive` — the sympy derivation: nonlinear system, equilibrium, MAD matrices,
  coupling terms (``SymbolicModel``, ``FrictionLaw``);
* :mod:`.numeric` — sympy expressions as vectorised NumPy functions over parameter sets.

Import the submodules directly; this package imports nothing on its own, so that reading a
model file stays fast (sympy is loaded only by :mod:`.derive`).
"""
