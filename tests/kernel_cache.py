"""A new cache folder holding the session's compiled eigen kernel.

Every model library links the object file of ``csrc/mg_eig.c`` (3 s of CPU to compile,
far more than a model's own source). A test that needs a cache of its own for what it
checks (a corrupted entry, a derivation read back) but not a compile of the kernel starts
its folder with the session cache's object (made there once, verified, copied with its
integrity record): it still builds, verifies and loads every library of its own.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from modelgen import paths
from modelgen.codegen import build
from modelgen.errors import BuildError


def kernel_objects() -> list[Path]:
    """The eigen kernel's object in the current cache (compiled there if missing), with the
    flags a library is built with first (OpenMP), or without them where those fail."""
    csrc = paths.csrc_dir()
    for flags in (build.BASE_FLAGS + build.OPENMP_FLAGS, build.BASE_FLAGS):
        try:
            return [build._object(csrc / "mg_eig.c", [csrc], flags)]
        except BuildError:
            continue
    return []


def seed(folder: Path) -> list[Path]:
    """Copy the current cache's eigen-kernel object (and its record) into ``folder/lib``;
    returns the objects copied (none when no compiler works)."""
    objects = kernel_objects()
    (Path(folder) / "lib").mkdir(parents=True, exist_ok=True)
    for made in objects:
        for path in (made, made.with_name(made.name + ".sha256")):
            shutil.copy(path, Path(folder) / "lib" / path.name)
    return objects
