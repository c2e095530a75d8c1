"""Figures already drawn, by the content of their drawing: a warm run of an unchanged study
draws none.

A figure's PNG bytes are a function of its drawing function, that function's module code,
its arguments, the versions of matplotlib, Pillow and NumPy that draw and encode it and the
user's matplotlibrc files. The key of a drawing is the SHA-256 of all of these (the
arguments by their pickled bytes, what a figure worker receives); a figure is drawn once
per key and read back from the cache folder afterwards (``figures/<key>.png`` in
:func:`modelgen.paths.cache_dir`). An entry that is not a PNG file is drawn again; the
folder keeps the :data:`MAX_ENTRIES` most recently used entries.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import pickle
import sys
from pathlib import Path

#: bump when the key's recipe changes
VERSION = 1
#: entries kept (about 50 kB each); the oldest go first
MAX_ENTRIES = 2000
_PNG = b"\x89PNG\r\n\x1a\n"


def folder() -> Path:
    from .. import paths

    return paths.cache_dir() / "figures"


@functools.lru_cache(maxsize=1)
def _versions() -> bytes:
    """The key's part that is the same for every figure of a process: the versions that draw
    and encode a figure and the user's matplotlibrc files (they change its defaults)."""
    import importlib.metadata

    out = [f"v{VERSION}"]
    for dist in ("matplotlib", "pillow", "numpy"):
        try:
            out.append(f"{dist}={importlib.metadata.version(dist)}")
        except importlib.metadata.PackageNotFoundError:
            out.append(f"{dist}=none")
    for path in _rc_files():
        try:
            out.append(f"{path}={hashlib.sha256(path.read_bytes()).hexdigest()}")
        except OSError:
            continue
    return ";".join(out).encode()


def _rc_files() -> list[Path]:
    """The matplotlibrc files matplotlib may read (``$MATPLOTLIBRC``, the working folder's,
    ``$MPLCONFIGDIR``'s, the user's configuration folder's) that exist."""
    env = os.environ
    places = [Path(env["MATPLOTLIBRC"]) if env.get("MATPLOTLIBRC") else None, Path("matplotlibrc"),
              Path(env["MPLCONFIGDIR"]) / "matplotlibrc" if env.get("MPLCONFIGDIR") else None,
              Path(env.get("XDG_CONFIG_HOME") or Path.home() / ".config") / "matplotlib" / "matplotlibrc"]
    out = []
    for p in places:
        if p is not None and p.is_dir():
            p = p / "matplotlibrc"
        if p is not None and p.is_file():
            out.append(p.resolve())
    return out


@functools.lru_cache(maxsize=32)
def _module_code(module: str) -> bytes:
    """The SHA-256 of a module's source (b"" when it has no file: never cached then)."""
    path = getattr(sys.modules.get(module), "__file__", None)
    if not path:
        return b""
    try:
        return hashlib.sha256(Path(path).read_bytes()).digest()
    except OSError:
        return b""


def key(drawing) -> str | None:
    """The cache key of a drawing (``fn(*args)``), or None when it cannot have one (its
    arguments do not pickle, its function has no module file)."""
    code = _module_code(getattr(drawing.fn, "__module__", ""))
    if not code:
        return None
    try:
        data = pickle.dumps(drawing, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # a lambda, a local function: drawn every time
        return None
    return hashlib.sha256(_versions() + code + data).hexdigest()


def get(name: str | None) -> bytes | None:
    """The cached PNG bytes of key ``name``, or None (none, or not a PNG file)."""
    if name is None:
        return None
    path = folder() / f"{name}.png"
    try:
        data = path.read_bytes()
    except OSError:
        return None
    if not data.startswith(_PNG):
        with contextlib.suppress(OSError):
            path.unlink()
        return None
    with contextlib.suppress(OSError):
        os.utime(path)   # recently used: kept longest
    return data


def has(name: str | None) -> bool:
    return name is not None and (folder() / f"{name}.png").is_file()


def put(name: str | None, png: bytes) -> None:
    """Cache ``png`` under key ``name`` (atomically); an unwritable cache only costs time."""
    if name is None or not png.startswith(_PNG):
        return
    from ..runtime.atomic import write_bytes

    try:
        folder().mkdir(parents=True, exist_ok=True)
        write_bytes(folder() / f"{name}.png", png, fsync=False)
    except OSError:
        return
    _prune()


def any_cached() -> bool:
    """Whether the cache holds any figure (a study drew figures with this cache before)."""
    try:
        return any(p.suffix == ".png" for p in folder().iterdir())
    except OSError:
        return False


def _prune() -> None:
    """Keep the :data:`MAX_ENTRIES` most recently used entries."""
    try:
        entries = [p for p in folder().iterdir() if p.suffix == ".png"]
        if len(entries) <= MAX_ENTRIES:
            return
        entries.sort(key=lambda p: p.stat().st_mtime)
        for p in entries[:len(entries) - MAX_ENTRIES]:
            p.unlink()
    except OSError:
        pass
