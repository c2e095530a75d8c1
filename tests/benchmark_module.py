"""A script of ``benchmarks/`` imported as a module by the tests that reuse its generators."""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@functools.cache
def benchmark(name: str):
    """``benchmarks/<name>.py`` as a module (loaded once per process)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
