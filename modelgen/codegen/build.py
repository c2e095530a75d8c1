"""Compile C sources into a shared library in the cache and load it with ctypes.

The library name is keyed by a hash of the sources, the compiler's version text and
the flags, so a changed input never reuses a stale build. Each attempt compiles to its
own temporary file and is moved into place with :func:`os.replace`, so concurrent
processes never load a half-written library. Loading is by absolute path.

Beside every library ``<lib>.sha256`` records its size and sha256, written before the
library is moved into place. A cached library whose bytes no longer match (truncated,
garbage, written by something else) or that lacks its record is rebuilt with a warning,
never loaded; so is one that fails to load or lacks an entry point (:func:`load_checked`).

The compiler is ``$CC`` (default ``cc``); OpenMP is used when the compiler accepts
``-fopenmp`` and silently dropped otherwise.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shlex
import subprocess
import sys
import warnings
from pathlib import Path

from .. import paths
from ..runtime.atomic import atomic_path, write_text
from ..errors import BuildError

BASE_FLAGS = ("-O2", "-fPIC", "-shared", "-fno-math-errno", "-std=c99", "-D_DEFAULT_SOURCE")
OPENMP_FLAGS = ("-fopenmp",)
LIBS = ("-lm",)


def compiler() -> list[str]:
    """The compiler command as a list (``$CC`` split like a shell would, default ``cc``)."""
    return shlex.split(os.environ.get("CC", "cc")) or ["cc"]


@functools.lru_cache(maxsize=8)
def _compiler_version(command: tuple[str, ...]) -> str:
    try:
        result = subprocess.run([*command, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError) as exc:
        raise BuildError(f"C compiler {' '.join(command)!r} is not usable: {exc}") from exc
    if result.returncode != 0:
        raise BuildError(f"C compiler {' '.join(command)!r} failed to report its version: {result.stderr.strip()}")
    return result.stdout + result.stderr


def library_path(name: str, sources: list[Path], flags: tuple[str, ...], include: list[Path] = ()) -> Path:
    """Cache path of the library built from ``sources`` (headers in their folders count too)."""
    command = tuple(compiler())
    digest = hashlib.sha256()
    for part in (*command, _compiler_version(command), *flags, platform.machine(), sys.platform):
        digest.update(part.encode())
        digest.update(b"\0")
    for source in sorted(_inputs(sources, include)):
        digest.update(source.name.encode())
        digest.update(source.read_bytes())
    suffix = ".dll" if sys.platform == "win32" else ".so"
    return paths.cache_dir() / "lib" / f"{name}-{digest.hexdigest()[:20]}{suffix}"


def _inputs(sources: list[Path], include: list[Path]) -> set[Path]:
    """Source files plus every header in their folders and in the include folders."""
    found = {Path(s).resolve() for s in sources}
    for folder in {s.parent for s in found} | {Path(p).resolve() for p in include}:
        found.update(p.resolve() for p in folder.glob("*.h"))
    return found


def _record_path(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def _fingerprint(path: Path) -> str:
    data = Path(path).read_bytes()
    return f"{len(data)} {hashlib.sha256(data).hexdigest()}"


def verify(library: Path) -> str:
    """"" when ``library`` matches its size-and-hash record, else what is wrong with it."""
    try:
        recorded = _record_path(library).read_text().strip()
    except OSError:
        return "no integrity record"
    try:
        actual = _fingerprint(library)
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    return "" if actual == recorded else "size or sha256 differs from its record"


def _compile(sources: list[Path], include: list[Path], flags: tuple[str, ...], target: Path) -> None:
    with atomic_path(target, fsync=False) as tmp:
        args = [*compiler(), *flags, *[f"-I{p}" for p in include], *map(str, sources), "-o", str(tmp), *LIBS]
        try:
            result = subprocess.run(args, capture_output=True, text=True, timeout=300)
        except (OSError, subprocess.SubprocessError) as exc:
            raise BuildError(f"cannot run the C compiler ({' '.join(args)}): {exc}") from exc
        if result.returncode != 0:
            raise BuildError(f"compiling {', '.join(s.name for s in sources)} failed:\n{result.stderr.strip()}")
        write_text(_record_path(target), _fingerprint(tmp) + "\n", fsync=False)


def discard(library: Path, why: str) -> None:
    """Warn that a cached library is corrupt and remove it (and its record)."""
    warnings.warn(f"modelgen: cached library {library} is corrupt ({why}); rebuilding it", RuntimeWarning,
                  stacklevel=3)
    for path in (library, _record_path(library)):
        try:
            path.unlink()
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise BuildError(f"cannot remove the corrupt cached library {path}: {exc.strerror}") from None


def build(name: str, sources: list[Path], include: list[Path] = ()) -> Path:
    """Compile ``sources`` into a cached shared library and return its absolute path.

    A cached library that fails :func:`verify` is rebuilt (with a warning). Tries with
    OpenMP first, then without. Raises :class:`BuildError` (with the compiler's
    message) when no compiler is usable or both attempts fail.
    """
    sources = [Path(s).resolve() for s in sources]
    include = [Path(p).resolve() for p in include]
    errors = []
    for flags in (BASE_FLAGS + OPENMP_FLAGS, BASE_FLAGS):
        target = library_path(name, sources, flags, include)
        if target.is_file():
            why = verify(target)
            if not why:
                return target
            discard(target, why)
        try:
            _compile(sources, include, flags, target)
            return target
        except BuildError as exc:
            errors.append(str(exc))
    raise BuildError(errors[-1] if len(set(errors)) == 1 else "\n".join(errors))


def load_checked(name: str, sources: list[Path], include: list[Path], symbols: dict[str, list]):
    """Build (or find) and load a library and declare ``symbols`` (name -> argtypes).

    A library that verifies but still fails to load or lacks a symbol is discarded and
    built once more. Returns ``(path, lib, functions)``.
    """
    for attempt in (1, 2):
        path = build(name, sources, include)
        try:
            lib = load(path)
            return path, lib, {symbol: declare(lib, symbol, argtypes) for symbol, argtypes in symbols.items()}
        except (BuildError, AttributeError) as exc:
            if attempt == 2:
                raise BuildError(f"cannot load the freshly built library {path}: {exc}") from None
            discard(path, str(exc).splitlines()[0])
    raise AssertionError("unreachable")


def load(path: Path) -> ctypes.CDLL:
    """Load a shared library by absolute path."""
    try:
        return ctypes.CDLL(str(Path(path).resolve()))
    except OSError as exc:
        raise BuildError(f"cannot load compiled library {path}: {exc}") from exc


_VOID = ctypes.c_void_p
_LONG = ctypes.c_long
_INT = ctypes.c_int


def declare(lib: ctypes.CDLL, name: str, argtypes: list, restype=None):
    """Set the signature of ``lib.name`` (raw pointers are passed as ``c_void_p``)."""
    fn = getattr(lib, name)
    fn.argtypes = argtypes
    fn.restype = restype
    return fn


@functools.lru_cache(maxsize=1)
def kernel() -> ctypes.CDLL:
    """The stand-alone eigen kernel (``csrc/mg_eig.c``) with its batch entry points declared."""
    csrc = paths.csrc_dir()
    symbols = {"mg_eigvals_batch": [_LONG, _INT, _VOID, _VOID, _VOID], "mg_max_real_batch": [_LONG, _INT, _VOID, _VOID],
               "mg_max_real2_batch": [_LONG, _INT, _VOID, _VOID],
               "mg_max_real4_batch": [_LONG, _INT, _VOID, _VOID], "mg_max_real8_batch": [_LONG, _INT, _VOID, _VOID],
               "mg_hurwitz_batch": [_LONG, _INT, _VOID, _VOID],
               "mg_poly_roots_batch": [_LONG, _INT, _VOID, _VOID, _VOID], "mg_set_threads": [_INT]}
    _, lib, _ = load_checked("mg_eig", [csrc / "mg_eig.c"], [csrc], symbols)
    declare(lib, "mg_get_threads", [], _INT)
    declare(lib, "mg_lanes", [], _INT)
    return lib
