"""The lookups by name the friction-law simulator still makes (:mod:`modelgen.codegen.simulate`,
:mod:`modelgen.identify.bands`), through one :class:`~modelgen.workspace.Workspace` of
their own; everything else is given its model and evaluator by the command's workspace."""

from __future__ import annotations

from .workspace import Workspace

_SIMULATOR = Workspace()


def model(name_or_path):
    """The simulator's model of a shipped name or model-file path (:meth:`Workspace.model`)."""
    return _SIMULATOR.model(name_or_path)


def evaluator(name_or_model, backend: str = "auto"):
    """The simulator's evaluator of a model (:meth:`Workspace.evaluator`)."""
    return _SIMULATOR.evaluator(name_or_model, backend)


def model_with_law(law_name: str):
    """A shipped model whose friction law is named ``law_name`` and has states, or None."""
    return _SIMULATOR.model_with_law(law_name)
