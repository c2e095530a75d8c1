"""Where modelgen finds its templates, shipped models, generated code and cache.

Everything is located through the installed package (``importlib.resources``), never
relative to a checkout, so a non-editable ``pip install .`` works the same as a clone.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path


def _package_dir(package: str) -> Path:
    return Path(str(resources.files(package)))


def templates_dir() -> Path:
    """Root of the docs-page and report templates (``docs/``, ``report/``); a code-generation
    backend keeps its own templates in its folder (``modelgen/codegen/backends/<name>/templates/``)."""
    return _package_dir("modelgen.templates")


def generated_dir() -> Path:
    """Folder holding ``<model>/`` trees of emitted code for the shipped models."""
    return _package_dir("modelgen.generated")


def models_dir() -> Path:
    """Folder of the shipped model-definition files (``*.toml``)."""
    return _package_dir("modelgen.models")


def csrc_dir() -> Path:
    """Hand-written C support code (the small-matrix eigen kernel) shipped with the package."""
    return _package_dir("modelgen") / "csrc"


def checkout_root() -> Path | None:
    """The source checkout this package runs from, or None for an installed copy.

    A checkout is recognised by a ``pyproject.toml`` beside the ``modelgen`` package folder.
    """
    root = _package_dir("modelgen").parent
    return root if (root / "pyproject.toml").is_file() and (root / "generated").is_dir() else None


def docs_models_dir() -> Path | None:
    """``docs/models`` of the checkout (generated equation pages), or None when installed."""
    root = checkout_root()
    return root / "docs" / "models" if root else None


def cache_dir() -> Path:
    """Per-user cache (compiled libraries, derived models, synthetic data).

    ``MODELGEN_CACHE_DIR`` overrides; otherwise ``$XDG_CACHE_HOME/modelgen`` or
    ``~/.cache/modelgen``. Created on first use.
    """
    env = os.environ.get("MODELGEN_CACHE_DIR")
    if env:
        path = Path(env)
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        path = Path(base) / "modelgen"
    path.mkdir(parents=True, exist_ok=True)
    return path
