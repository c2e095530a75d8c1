"""Atomic output files and folders.

Files: write to a temporary file beside the target, then ``os.replace``. An interrupted
run leaves either the previous file or the complete new one, never half. Folders
(:class:`StagedFolder`): write every file into a staging folder beside the target and
swap it into place at the end, so a folder of outputs is either as it was or complete.
This is the one place that knows how; every writer of the project (outputs, caches,
generated code, docs pages, plots, measurement files) goes through it.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import glob
import os
import re
import shutil
import socket
import stat
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import UserError
from .provenance import MARKER, check_inputs_outside, check_replaceable, marker_text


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
    clean_stale_temporaries(path)


def write_bytes(path: str | os.PathLike, data: bytes, *, fsync: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (parent folder created); returns the path."""
    with atomic_path(path, fsync=fsync) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str, *, fsync: bool = True) -> Path:
    """UTF-8 text version of :func:`write_bytes`."""
    return write_bytes(path, text.encode("utf-8"), fsync=fsync)


# --------------------------------------------------------------------------- stale temporary files

#: temporary files of this module older than this (seconds) belong to dead writers
STALE_AFTER = 3600.0


def clean_stale_temporaries(path: str | os.PathLike, older_than: float = STALE_AFTER) -> int:
    """Remove ``.<name>.*.tmp`` files left beside ``path`` by killed writers; returns how many.

    Only files older than ``older_than`` seconds go: a live writer's file is younger.
    """
    path = Path(path)
    now = time.time()
    removed = 0
    try:
        candidates = list(path.parent.glob(f".{glob.escape(path.name)}.*.tmp"))
    except OSError:
        return 0
    for candidate in candidates:
        with contextlib.suppress(OSError):
            if now - candidate.lstat().st_mtime > older_than:
                candidate.unlink()
                removed += 1
    return removed


# --------------------------------------------------------------------------- output folders


class StagedFolder:
    """An output folder written as a whole: files go into a staging folder beside it, which
    replaces the folder in one step at the end (:meth:`commit`).

    An interrupted run leaves the folder either as it was or complete. Everything that
    could stop the replacement is checked when the object is made, before any work: the
    target is not ``/``, is a folder if it exists, is empty or an unchanged earlier output
    of the same ``command`` (its provenance marker, :mod:`modelgen.runtime.provenance`), holds none
    of ``inputs`` ((option, path) pairs), and its parent takes a new folder (the staging folder
    is created there). :meth:`commit` writes the marker, listing every file staged.
    Staging folders of runs that died (same host, process gone) are removed first; if a
    dead run had already moved the old folder aside, that folder is put back.

    Use as a context manager: the staging folder is committed when the block succeeds and
    removed when it raises (a ``SIGKILL`` leaves it for the next run to clean).
    """

    def __init__(self, target: str | os.PathLike, command: str, option: str = "--out", inputs=()):
        self.option, self.command = option, command
        text = self.text = os.fspath(target)
        if not text.strip():
            raise UserError(f"{option}: empty folder name")
        try:
            self.target = Path(text).expanduser().resolve()
        except (RuntimeError, OSError):   # RuntimeError up to Python 3.12, OSError (ELOOP) after
            raise UserError(f"{option}: {text!r} cannot be an output folder: it is a loop of symbolic links "
                            "(it names no folder)") from None
        if self.target.parent == self.target:
            raise UserError(f"{option}: {text!r} cannot be an output folder (it is the file system root)")
        if self.target == _current_folder():
            raise UserError(f"{option}: {text!r} is the current folder: the output folder is replaced as a whole at "
                            "the end, which would leave this shell (and every program working in it) in a deleted "
                            f"folder; give a folder inside it ({option} study) or run from its parent")
        self.parent = self.target.parent
        self._check_parent(text)
        tag = f".{self.target.name}.staging-{_host()}-{os.getpid()}-"
        self._check_name_length(tag)
        recover_stale(self.target)
        self._check_target(text)
        check_inputs_outside(self.target, inputs, option, text)
        try:
            self.path = Path(tempfile.mkdtemp(prefix=tag, dir=self.parent))
            self.mode = self._mode()
            os.chmod(self.path, self.mode | stat.S_IRWXU)   # its own files are written and listed first
        except OSError as exc:
            raise UserError(f"{option}: cannot write beside {text!r} ({exc.strerror}); the output folder's "
                            "parent must be writable") from None

    def _check_name_length(self, tag: str) -> None:
        """The staging folder's name (``tag`` and 8 random characters) must fit the file
        system beside the target: a name over its limit ended in a traceback (File name too
        long) from the first look at the target."""
        try:
            limit = os.pathconf(self.parent, "PC_NAME_MAX")
        except (OSError, ValueError, AttributeError):
            limit = 255
        need = len(tag.encode("utf-8", "surrogateescape")) + 8
        if need > limit:
            raise UserError(f"{self.option}: the folder name {self.target.name[:40]!r}... is too long: the staging "
                            f"folder beside it needs {need} bytes, the file system takes {limit}; give a shorter name")

    def _mode(self) -> int:
        """The staging folder's mode: that of the folder it replaces (a folder made private,
        0700, or shared with its group, 2770, stays so: it came back 0755, readable by all),
        with its group where this process may give it; else what a plain mkdir gives."""
        if not self.target.is_dir():
            return 0o777 & ~_umask()
        info = self.target.stat()
        with contextlib.suppress(OSError):
            if info.st_gid != self.path.stat().st_gid:
                os.chown(self.path, -1, info.st_gid)
        return stat.S_IMODE(info.st_mode)

    def _check_parent(self, text: str) -> None:
        try:
            self.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"{self.option}: cannot create the folder holding {text!r} ({exc.strerror})") from None
        if not self.parent.is_dir():
            raise UserError(f"{self.option}: {str(self.parent)!r} is not a folder")

    def _check_target(self, text: str) -> None:
        target = self.target
        if not target.exists() and not target.is_symlink():
            return
        if not target.is_dir():
            raise UserError(f"{self.option}: {text!r} exists and is not a folder")
        check_replaceable(target, self.command, self.option, text)
        if not os.access(target, os.W_OK | os.X_OK):
            raise UserError(f"{self.option}: the files of {text!r} cannot be replaced (permission denied)")
        owner = os.geteuid() if hasattr(os, "geteuid") else 0
        if self.parent.stat().st_mode & stat.S_ISVTX and owner not in (0, target.stat().st_uid,
                                                                       self.parent.stat().st_uid):
            raise UserError(f"{self.option}: {text!r} belongs to another user in a sticky folder and cannot be "
                            "replaced")

    def commit(self) -> Path:
        """Write the provenance marker, then put the staged folder in place of the target (one
        rename or an atomic exchange)."""
        write_text(self.path / MARKER, marker_text(self.path, self.command))
        os.chmod(self.path, self.mode)
        if self.target.is_dir() and not self.target.is_symlink():
            try:  # a file saved into the folder while the command ran is not lost either
                check_replaceable(self.target, self.command, self.option, self.text)
            except UserError as exc:
                kept = _free_name(self.target)
                os.rename(self.path, kept)
                raise UserError(f"{exc} (it changed while modelgen ran; the new results are in {str(kept)!r})") \
                    from None
        _replace_folder(self.path, self.target)
        return self.target

    def discard(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)

    def __enter__(self) -> StagedFolder:
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.commit()
        else:
            self.discard()


def _current_folder() -> Path | None:
    try:
        return Path.cwd().resolve()
    except (OSError, RuntimeError):   # the current folder was deleted
        return None


def _free_name(target: Path) -> Path:
    """``<target>-new``, ``<target>-new-2``, ... : the first name beside ``target`` not taken."""
    for i in range(1, 10_000):
        candidate = target.with_name(f"{target.name}-new" + (f"-{i}" if i > 1 else ""))
        if not candidate.exists() and not candidate.is_symlink():
            return candidate
    raise UserError(f"no free name beside {str(target)!r}")


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9]", "_", socket.gethostname())[:40] or "host"


def _alive(pid: int) -> bool:
    if os.name == "nt":  # os.kill would send a signal there, not probe: never clean up on Windows
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return True
    return True


_STAGE = re.compile(r"\.(?P<name>.+)\.(?P<kind>staging|old)-(?P<host>[A-Za-z0-9_]+)-(?P<pid>\d+)-")


def recover_stale(target: str | os.PathLike) -> list[Path]:
    """Remove staging folders of dead runs beside ``target``; restore a folder a dead run moved aside.

    Only entries of this host whose process is gone are touched. Returns what was removed.
    """
    target = Path(target)
    removed = []
    try:
        entries = list(target.parent.glob(f".{glob.escape(target.name)}.*-*-*-*"))
    except OSError:
        return removed
    for entry in sorted(entries):
        match = _STAGE.match(entry.name)
        if not match or match["name"] != target.name or match["host"] != _host() or _alive(int(match["pid"])):
            continue
        if match["kind"] == "old" and not target.exists():
            with contextlib.suppress(OSError):
                os.rename(entry, target)  # the dead run had moved the previous folder aside: put it back
                continue
        shutil.rmtree(entry, ignore_errors=True)
        removed.append(entry)
    return removed


def _exchange(first: Path, second: Path) -> bool:
    """Atomically swap two paths (Linux ``renameat2(RENAME_EXCHANGE)``); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(first), at_fdcwd, os.fsencode(second), rename_exchange) == 0:
        return True
    error = ctypes.get_errno()
    if error in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(error, os.strerror(error), str(second))


def _replace_folder(staged: Path, target: Path) -> None:
    if not target.exists() and not target.is_symlink():
        os.rename(staged, target)
        return
    if _exchange(staged, target):
        shutil.rmtree(staged, ignore_errors=True)  # now holds the previous folder
        return
    aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-{_host()}-{os.getpid()}-", dir=target.parent))
    os.rmdir(aside)
    os.rename(target, aside)  # a kill from here to the next line is undone by recover_stale
    os.rename(staged, target)
    shutil.rmtree(aside, ignore_errors=True)


# --------------------------------------------------------------------------- the environment fails

#: errors of the machine, not of the input or of modelgen: a full disk or quota, a file too
#: large, a file system that turned read-only, permissions changed while the command ran
ENVIRONMENT_ERRNOS = frozenset(getattr(errno, name) for name in (
    "ENOSPC", "EDQUOT", "EFBIG", "EROFS", "EACCES", "EPERM", "EIO", "EMFILE", "ENFILE") if hasattr(errno, name))

#: of those, the ones only a write meets
_FULL_ERRNOS = frozenset(getattr(errno, name) for name in ("ENOSPC", "EDQUOT", "EFBIG", "EROFS")
                         if hasattr(errno, name))

_STAGED_PART = re.compile(r"^\.(?P<name>.+)\.(?:staging|old)-[A-Za-z0-9_]+-\d+-[^/]*$")
_TEMP_PART = re.compile(r"^\.(?P<name>.+)\.(?:tmp-[A-Za-z0-9_]+-\d+-[0-9a-f]+|[A-Za-z0-9_]+\.tmp)$")


def public_path(path: str | os.PathLike) -> str:
    """``path`` as the user named it: a staging folder or temporary file of this module
    (``.<name>.staging-...``, ``.<name>.tmp-...``) shown as the ``<name>`` it stands for."""
    parts = []
    for part in Path(path).parts:
        match = _STAGED_PART.match(part) or _TEMP_PART.match(part)
        parts.append(match["name"] if match else part)
    return str(Path(*parts)) if parts else os.fspath(path)


def environment_failure(exc: OSError) -> str | None:
    """The one line for an :class:`OSError` of the machine (:data:`ENVIRONMENT_ERRNOS`), or
    None for any other error. Every output goes through this module, so what was being
    replaced is as it was."""
    if exc.errno not in ENVIRONMENT_ERRNOS:
        return None
    where = f" {public_path(exc.filename)!r}" if exc.filename else ""
    verb = "cannot write" if exc.errno in _FULL_ERRNOS else "cannot use"   # a permission may be a read's
    return (f"{verb}{where}: {exc.strerror or os.strerror(exc.errno)}; outputs are replaced only when "
            "complete, so the earlier ones are as they were")


# --------------------------------------------------------------------------- streamed files


def _temp_prefix(target: Path) -> str:
    return f".{target.name}.tmp-{_host()}-"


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
        if pid_text.isdigit() and not _alive(int(pid_text)):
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

    Raises :class:`~modelgen.errors.UserError` naming the path: a symbolic link (also one
    that points nowhere: replacing it would delete the link, writing through it would change
    the file it names), a directory, a device, FIFO or socket (``/dev/null``), or a folder
    where no file can be created (read-only, ``/proc``, no permission). Missing parent
    folders are created.
    """
    path = Path(path)
    if path.is_symlink():
        try:
            pointed = f"to {os.readlink(path)!r}"
        except OSError:
            pointed = "unreadable"
        raise UserError(f"is a symbolic link ({pointed}); modelgen neither writes through a link nor replaces it "
                        "(it is yours): give the file's own path or a new file name", source=str(path))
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
