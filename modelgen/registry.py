"""The per-process registry of loaded models and their evaluators.

Loading a model (reading its files, deriving it or reading the derivation cache) and
building its evaluator (generating code, compiling or loading the library) are done once
per process and kept here; every caller (the study, its executor tasks, the law
simulator, the CLI) asks this module instead of keeping a cache of its own. Workers of
an executor fill their own registry on first use, so tasks carry names or paths only.
"""

from __future__ import annotations

import os
from pathlib import Path

_MODELS: dict[str, object] = {}
_EVALUATORS: dict[tuple, object] = {}
#: lookup key -> (path, mtime_ns, size) of every file the model was read from
_STAMPS: dict[str, tuple] = {}
#: model names two different loaded models share -> their paths (looking them up by name is an error)
_AMBIGUOUS: dict[str, set[str]] = {}


def model(name_or_path):
    """The loaded :class:`~modelgen.model.Model` of a shipped name or a model-file path.

    A model loaded by path is afterwards also found by its model name, unless a different
    model of the same name is loaded too: then the bare name is refused (one line) rather
    than answered with either. A model object passed in is returned as it is.
    """
    from .errors import UserError
    from .model import load_model

    if not isinstance(name_or_path, str | os.PathLike):  # already a loaded model
        return name_or_path
    key = str(name_or_path)
    if key in _AMBIGUOUS:
        raise UserError(f"two different models named {key!r} are loaded ({', '.join(sorted(_AMBIGUOUS[key]))}); "
                        "refer to them by path")
    if key in _MODELS and _STAMPS.get(key) != source_stamp(_MODELS[key]):
        _forget(_MODELS[key])                        # a file it was read from changed on disk: read it again
    if key not in _MODELS:
        loaded = load_model(name_or_path)
        loaded.loader = model                        # a worker process gets it again through its own registry
        _MODELS[key] = loaded
        _STAMPS[key] = source_stamp(loaded)
        other = _MODELS.setdefault(loaded.name, loaded)
        if other is not loaded and (other.spec.hash, other.path) != (loaded.spec.hash, loaded.path):
            _AMBIGUOUS[loaded.name] = {str(other.path), str(loaded.path)}  # never answer by name for either
            del _MODELS[loaded.name]
        elif other is loaded:
            _STAMPS[loaded.name] = _STAMPS[key]
    return _MODELS[key]


def source_stamp(loaded) -> tuple:
    """``(path, mtime_ns, size)`` of every file ``loaded`` was read from: its model files
    and, for a matrix model, its matrix files (``None`` entries for a file now missing)."""
    spec = getattr(loaded, "spec", None)
    files = [Path(f) for f in getattr(spec, "files", ())]
    mechanics = getattr(spec, "mechanics", None)
    matrices = getattr(mechanics, "matrices", None) or {}
    if matrices:
        from .fe.matrices import split_reference

        base = Path(mechanics.path).parent
        files += sorted({(base / split_reference(str(ref))[0]).expanduser() for ref in matrices.values()})
    stamp = []
    for path in files:
        try:
            status = path.stat()
            stamp.append((str(path), status.st_mtime_ns, status.st_size))
        except OSError:
            stamp.append((str(path), None, None))
    return tuple(stamp)


def _forget(stale) -> None:
    """Drop a loaded model under every key, and its evaluators."""
    for key in [k for k, v in _MODELS.items() if v is stale]:
        del _MODELS[key]
        _STAMPS.pop(key, None)
    for key in [k for k in _EVALUATORS if k[2] == str(Path(stale.path))]:
        del _EVALUATORS[key]


def evaluator(name_or_model, backend: str = "auto"):
    """The model's evaluator for ``backend`` (built, generated or compiled once per process)."""
    loaded = model(name_or_model)
    key = (loaded.name, loaded.spec.hash, str(Path(loaded.path)), backend)
    if key not in _EVALUATORS:
        _EVALUATORS[key] = loaded.evaluator(backend=backend)
    return _EVALUATORS[key]


def model_with_law(law_name: str):
    """A shipped model whose friction law is named ``law_name`` and has states, or None."""
    from . import paths
    from .model import shipped_models

    for name in shipped_models():
        candidate = model(paths.models_dir() / f"{name}.toml")  # by path: never ambiguous
        if candidate.spec.law.name == law_name and candidate.spec.law.states:
            return candidate
    return None


def clear() -> None:
    """Forget every loaded model and evaluator (tests). Files changed on disk need no
    call: a lookup compares the files' stamps and reads a changed model again."""
    _MODELS.clear()
    _EVALUATORS.clear()
    _AMBIGUOUS.clear()
    _STAMPS.clear()
