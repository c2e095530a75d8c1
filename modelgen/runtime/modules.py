"""Generated Python modules imported from a file, once per process."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path


class UnusableModule(Exception):
    """A generated module that cannot be imported or lacks a name it must define; ``str`` says why."""


def import_generated(name: str, path: Path, required: tuple[str, ...]):
    """The module ``name`` executed from ``path`` and kept in :data:`sys.modules` (the one
    imported earlier in this process under ``name`` if there is one).

    :class:`UnusableModule` when its text does not run (garbled text or bytecode) or it
    defines none of a name in ``required``; nothing is kept then."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # noqa: BLE001 - whatever the text raises, the entry is unusable
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise UnusableModule(f"{path}: {type(exc).__name__}: {first}") from None
    missing = [attr for attr in required if not hasattr(module, attr)]
    if missing:
        raise UnusableModule(f"{path}: defines no {missing[0]!r}")
    sys.modules[name] = module
    return module
