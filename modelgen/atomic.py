"""Atomic output files: write to a temporary file beside the target, then ``os.replace``.

An interrupted run leaves either the previous file or the complete new one, never half.
This is the one place that knows how; every writer of the project (outputs, caches,
generated code, docs pages, plots, measurement files) goes through it.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, fsync: bool = True) -> Iterator[Path]:
    """A temporary path beside ``path`` that replaces ``path`` when the block succeeds.

    For writers that want a file name (a compiler, ``savefig``, a Parquet writer). The
    parent folder is created. On any exception (KeyboardInterrupt included) the temporary
    file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        yield Path(tmp)
        if fsync:
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_bytes(path: str | os.PathLike, data: bytes, *, fsync: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (parent folder created); returns the path."""
    with atomic_path(path, fsync=fsync) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str, *, fsync: bool = True) -> Path:
    """UTF-8 text version of :func:`write_bytes`."""
    return write_bytes(path, text.encode("utf-8"), fsync=fsync)


# --------------------------------------------------------------------------- streamed files


def _host() -> str:
    import socket

    return "".join(c for c in socket.gethostname() if c.isalnum())[:32] or "host"


def _temp_prefix(target: Path) -> str:
    return f".{target.name}.tmp-{_host()}-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def remove_stale(target: str | os.PathLike) -> list[Path]:
    """Delete temporary files of ``target`` left by dead processes of this host; returns them.

    Temporary names are ``.<name>.tmp-<host>-<pid>-<random>`` (a process killed by SIGKILL
    cannot clean up; this is how the next run does it).
    """
    target = Path(target)
    prefix = _temp_prefix(target)
    removed = []
    try:
        entries = list(target.parent.iterdir())
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(prefix):
            continue
        pid_text = entry.name[len(prefix):].split("-", 1)[0]
        if pid_text.isdigit() and not _pid_alive(int(pid_text)):
            try:
                entry.unlink()
                removed.append(entry)
            except OSError:
                pass
    return removed


def _named_temp(target: Path) -> Path:
    return target.with_name(f"{_temp_prefix(target)}{os.getpid()}-{os.urandom(4).hex()}")


_LINKABLE: dict[str, bool] = {}


def _unnamed(folder: Path, flags: int) -> int | None:
    """An unnamed file in ``folder`` (Linux ``O_TMPFILE``), or None where unsupported."""
    if not hasattr(os, "O_TMPFILE"):
        return None
    try:
        return os.open(folder, flags | os.O_TMPFILE, 0o666 & ~_umask())
    except OSError:
        return None


def _link_fd(fd: int, name: Path) -> None:
    """Name the unnamed file open as ``fd``: linkat of its /proc/self/fd entry, following it."""
    folder = os.open("/proc/self/fd", os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.link(str(fd), name, src_dir_fd=folder, follow_symlinks=True)
    finally:
        os.close(folder)


def _can_link_unnamed(folder: Path) -> bool:
    """Whether an unnamed file in ``folder`` can be given a name later (probed once per folder)."""
    key = str(folder.resolve())
    if key not in _LINKABLE:
        fd = _unnamed(folder, os.O_WRONLY)
        ok = False
        if fd is not None:
            name = _named_temp(folder / "probe")
            try:
                os.close(os.open(f"/proc/self/fd/{fd}", os.O_WRONLY))
                _link_fd(fd, name)
                os.unlink(name)
                ok = True
            except OSError:
                ok = False
            finally:
                os.close(fd)
        _LINKABLE[key] = ok
    return _LINKABLE[key]


class _Staged:
    """One temporary file for ``target``: unnamed (Linux ``O_TMPFILE``) where possible."""

    def __init__(self, target: Path):
        self.target = target
        self.name: Path | None = None
        flags = os.O_WRONLY | getattr(os, "O_CLOEXEC", 0)
        fd = _unnamed(target.parent, flags) if _can_link_unnamed(target.parent) else None
        if fd is None:
            remove_stale(target)
            self.name = _named_temp(target)
            fd = os.open(self.name, flags | os.O_CREAT | os.O_EXCL, 0o666 & ~_umask())
        self.file = os.fdopen(fd, "wb", buffering=1 << 20)
        #: a path other libraries can open to write the same file (native I/O, no Python file object)
        self.path = str(self.name) if self.name is not None else f"/proc/self/fd/{fd}"

    def link(self) -> None:
        """Give the finished file a (temporary) name beside its target."""
        self.file.flush()
        os.fsync(self.file.fileno())
        if self.name is None:
            name = _named_temp(self.target)
            _link_fd(self.file.fileno(), name)
            self.name = name
        self.file.close()

    def discard(self) -> None:
        try:
            self.file.close()
        except OSError:
            pass
        if self.name is not None:
            try:
                os.unlink(self.name)
            except FileNotFoundError:
                pass


def check_target(path: str | os.PathLike) -> None:
    """Refuse, before any work, a path that cannot become a regular file by :func:`replacing`.

    Raises :class:`~modelgen.errors.UserError` naming the path: a directory, a device,
    FIFO or socket (``/dev/null``), or a folder where no file can be created (read-only,
    ``/proc``, no permission). Missing parent folders are created.
    """
    from .errors import UserError

    path = Path(path)
    if path.is_dir():
        raise UserError("is a directory, not a file name", source=str(path))
    if path.exists() and not path.is_file():
        raise UserError("is not a regular file (a device, FIFO or socket); choose a file name", source=str(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        limit = os.pathconf(path.parent, "PC_NAME_MAX") if hasattr(os, "pathconf") else 255
        if len(_named_temp(path).name.encode()) > limit:
            raise UserError(f"file name too long for a temporary name beside it ({limit} bytes at most)",
                            source=str(path))
        probe = _Staged(path)
        probe.discard()
    except OSError as exc:
        raise UserError(f"cannot write here: {exc.strerror or exc}", source=str(path)) from None


@contextmanager
def replacing(*targets: str | os.PathLike):
    """Binary files that replace ``targets`` (in the given order) only when the block succeeds.

    Yields one staged file per target: ``.file`` an open binary file, ``.path`` a path
    that other libraries may open to write it (e.g. pyarrow writers). Until the end of the block they are temporary —
    unnamed on Linux (``O_TMPFILE``), so even SIGKILL leaves nothing; elsewhere named
    ``.<name>.tmp-<host>-<pid>-<random>`` and removed by the next call if their process
    died. Any exception (Ctrl-C included) and SIGTERM (turned into ``SystemExit(143)``
    inside the block, in the main thread) discard them: the targets stay as they were.
    """
    paths = [Path(t) for t in targets]
    staged: list[_Staged] = []
    with _terminate_as_exit():
        try:
            for path in paths:
                path.parent.mkdir(parents=True, exist_ok=True)
                staged.append(_Staged(path))
            yield staged
            for s in staged:
                s.link()
            for s in staged:
                os.replace(s.name, s.target)
                s.name = None
        finally:
            for s in staged:
                s.discard()


@contextmanager
def _terminate_as_exit():
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
