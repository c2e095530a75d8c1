"""modelgen: symbolic brake-squeal stability analysis under polymorphic friction uncertainty.

Public API (see ``docs/`` and the design contracts)::

    import modelgen
    model = modelgen.load_model("hoffmann_ostermeyer")
    ev = model.evaluator(backend="auto")
    ev.max_real({"alpha": [1.0, 1.2]})
    modelgen.differentiate(signal, dt, alpha)
    modelgen.simulate_law("ratestate.toml", "inputs.csv", input_hold="zoh")   # a law alone
"""

from __future__ import annotations

from .runtime.version import __version__

_LAZY = {
    "load_model": ("modelgen.model", "load_model"),
    "differentiate": ("modelgen.identify.tvr", "differentiate"),
    "UserError": ("modelgen.errors", "UserError"),
    "simulate_law": ("modelgen.lawsim.api", "simulate_law"),
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        module_name, attr = _LAZY[name]
        return getattr(importlib.import_module(module_name), attr)
    raise AttributeError(f"module 'modelgen' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_LAZY))


__all__ = ["load_model", "differentiate", "simulate_law", "UserError", "__version__"]
