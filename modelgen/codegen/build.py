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

One process at a time builds a library or object (:func:`~modelgen.runtime.locks.entry_lock`):
two processes that need the same one at once (two pytest-xdist workers, a study's worker
processes) compiled it twice; the second now waits for the first and loads its file.

A source every model library links (the eigen kernel ``csrc/mg_eig.c``) is passed as
``shared``: it is compiled once into a cached object file (``<name>-<hash>.o``, keyed and
recorded like a library) and linked into each library, instead of being compiled again
for every model. Each translation unit is compiled with the same flags either way, so the
machine code is the same.

:func:`prefetch` starts a build in a background thread: the compiler is a subprocess, so
the caller goes on with Python work (a symbolic derivation, reading data) while it runs,
and several libraries compile side by side on a multi-core machine. The next
:func:`build` of that library waits for it instead of compiling again; a failed
background build is simply repeated in the caller, which then raises its error.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import ctypes
import functools
import hashlib
import os
import platform
import shlex
import subprocess
import sys
import threading
import warnings
from pathlib import Path

from .. import paths
from ..runtime.atomic import atomic_path, write_text
from ..runtime.locks import entry_lock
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


def library_path(name: str, sources: list[Path], flags: tuple[str, ...], include: list[Path] = (),
                 suffix: str | None = None) -> Path:
    """Cache path of the library built from ``sources`` (headers in their folders count too);
    ``suffix`` (e.g. ``".o"``) instead of the platform's shared-library suffix."""
    command = tuple(compiler())
    digest = hashlib.sha256()
    for part in (*command, _compiler_version(command), *flags, platform.machine(), sys.platform):
        digest.update(part.encode())
        digest.update(b"\0")
    for source in sorted(_inputs(sources, include)):
        digest.update(source.name.encode())
        digest.update(source.read_bytes())
    suffix = suffix or (".dll" if sys.platform == "win32" else ".so")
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


def _compile(sources: list[Path], include: list[Path], flags: tuple[str, ...], target: Path,
             libs: tuple[str, ...] = LIBS) -> None:
    with atomic_path(target, fsync=False) as tmp:
        args = [*compiler(), *flags, *[f"-I{p}" for p in include], *map(str, sources), "-o", str(tmp), *libs]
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


def build(name: str, sources: list[Path], include: list[Path] = (), shared: list[Path] = ()) -> Path:
    """Compile ``sources`` into a cached shared library and return its absolute path.

    ``shared``: further sources compiled once into cached object files and linked in (see
    the module's text). A cached library or object that fails :func:`verify` is rebuilt
    (with a warning). Tries with OpenMP first, then without. Raises :class:`BuildError`
    (with the compiler's message) when no compiler is usable or both attempts fail. A
    build of the same library started by :func:`prefetch` is waited for first.
    """
    sources = [Path(s).resolve() for s in sources]
    include = [Path(p).resolve() for p in include]
    shared = [Path(s).resolve() for s in shared]
    with _LOCK:
        pending = _PENDING.pop(_key(name, sources, include, shared), None)
    if pending is not None:
        with contextlib.suppress(Exception):   # its error, if any, is raised by the build below
            pending.result()
    return _build_now(name, sources, include, shared)


def _build_now(name: str, sources, include, shared) -> Path:
    sources, include, shared = list(sources), list(include), list(shared)
    errors = []
    for flags in (BASE_FLAGS + OPENMP_FLAGS, BASE_FLAGS):
        target = library_path(name, sources + shared, flags, include)
        try:
            with _target_lock(target), entry_lock(target):
                if _cached(target):
                    return target
                objects = [_object(source, include, flags) for source in shared]
                _compile(sources + objects, include, flags, target)
            return target
        except BuildError as exc:
            errors.append(str(exc))
    raise BuildError(errors[-1] if len(set(errors)) == 1 else "\n".join(errors))


def _cached(target: Path) -> bool:
    """True when ``target`` is in the cache and verifies; a corrupt one is discarded (warned)."""
    if not target.is_file():
        return False
    why = verify(target)
    if not why:
        return True
    discard(target, why)
    return False


def _object(source: Path, include: list[Path], flags: tuple[str, ...]) -> Path:
    """The cached object file of one shared ``source``, compiled with a library's ``flags``."""
    flags = (*(f for f in flags if f != "-shared"), "-c")
    target = library_path(source.stem, [source], flags, include, suffix=".o")
    with _target_lock(target), entry_lock(target):
        if not _cached(target):
            _compile([source], include, flags, target, libs=())
    return target


#: background builds by (name, sources, include, shared), see :func:`prefetch`
_PENDING: dict[tuple, concurrent.futures.Future] = {}
_LOCK = threading.Lock()
_TARGET_LOCKS: dict[Path, threading.Lock] = {}
_POOL: list = []


def _key(name: str, sources, include, shared) -> tuple:
    return (name, *(tuple(Path(p).resolve() for p in group) for group in (sources, include, shared)))


def _target_lock(target: Path) -> threading.Lock:
    """One lock per cache file: two threads of this process never compile the same file at
    once. Between processes :func:`~modelgen.runtime.locks.entry_lock` does the same (each
    compiles to its own temporary file, so none needs it to stay whole: the second one only
    waits instead of compiling the same library again)."""
    with _LOCK:
        return _TARGET_LOCKS.setdefault(target, threading.Lock())


def prefetch(name: str, sources: list[Path], include: list[Path] = (), shared: list[Path] = ()) -> None:
    """Start :func:`build` of this library in a background thread (at most two compilers at
    once) unless it is started already; the next :func:`build` with the same arguments
    waits for it. Nothing is raised here."""
    key = _key(name, sources, include, shared)
    with _LOCK:
        if key in _PENDING:
            return
        if not _POOL:
            _POOL.append(concurrent.futures.ThreadPoolExecutor(max_workers=2, thread_name_prefix="modelgen-cc"))
        _PENDING[key] = _POOL[0].submit(_build_now, *key)


def load_checked(name: str, sources: list[Path], include: list[Path], symbols: dict[str, list],
                 shared: list[Path] = ()):
    """Build (or find) and load a library and declare ``symbols`` (name -> argtypes).

    A library that verifies but still fails to load or lacks a symbol is discarded and
    built once more. Returns ``(path, lib, functions)``.
    """
    for attempt in (1, 2):
        path = build(name, sources, include, shared)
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


def project_kernels(name: str, symbols: dict[str, list]) -> dict:
    """The functions ``symbols`` (name -> argtypes) of the project's own C source
    ``csrc/<name>.c``, built (or found) and loaded; {} without a usable C compiler, where the
    caller runs the same steps in NumPy."""
    csrc = paths.csrc_dir()
    try:
        return load_checked(name, [csrc / f"{name}.c"], [csrc], symbols)[2]
    except Exception:  # noqa: BLE001 - no usable compiler: the caller's NumPy steps
        return {}


@functools.lru_cache(maxsize=1)
def kernel() -> ctypes.CDLL:
    """The stand-alone eigen kernel (``csrc/mg_eig.c``) with its batch entry points declared:
    linked from the cached object file every model library links (as :func:`kernel_library`)."""
    csrc = paths.csrc_dir()
    symbols = {"mg_eigvals_batch": [_LONG, _INT, _VOID, _VOID, _VOID], "mg_max_real_batch": [_LONG, _INT, _VOID, _VOID],
               "mg_max_real2_batch": [_LONG, _INT, _VOID, _VOID],
               "mg_max_real4_batch": [_LONG, _INT, _VOID, _VOID], "mg_max_real8_batch": [_LONG, _INT, _VOID, _VOID],
               "mg_hurwitz_batch": [_LONG, _INT, _VOID, _VOID],
               "mg_poly_roots_batch": [_LONG, _INT, _VOID, _VOID, _VOID], "mg_set_threads": [_INT]}
    _, lib, _ = load_checked("mg_eig", [], [csrc], symbols, shared=[csrc / "mg_eig.c"])
    declare(lib, "mg_get_threads", [], _INT)
    declare(lib, "mg_lanes", [], _INT)
    return lib


def kernel_library(name: str) -> Path:
    """A library of its own (its own OpenMP thread setting) of the eigen kernel alone, linked
    from the cached object file of ``csrc/mg_eig.c`` that every model library links: the
    same translation unit with the same flags, so the same machine code, and the kernel is
    compiled once per cache, not once more for each such library (1.8-2.7 s each)."""
    csrc = paths.csrc_dir()
    return build(name, [], [csrc], shared=[csrc / "mg_eig.c"])


def prefetch_kernels() -> None:
    """Start compiling, in the background, the small kernels a study loads later: ``mg_band``
    (the banded solves of :mod:`modelgen.identify.tvr`) and ``mg_law`` (the exact steps of
    :mod:`modelgen.lawsim.exponential`), with the arguments those modules build them with."""
    csrc = paths.csrc_dir()
    for name in ("mg_band", "mg_law"):
        prefetch(name, [csrc / f"{name}.c"], [csrc])
