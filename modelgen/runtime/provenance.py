"""Which files modelgen wrote: the provenance marker of output folders, the tag of its figures.

An output folder (``run --out``, ``fit --out``) is replaced as a whole at the end of a
command. To make sure that can never destroy a file of the user's, every output folder
carries :data:`MARKER` (``.modelgen-output.json``): the command that wrote it, the
modelgen version and the SHA-256 of every file written. An existing folder is replaced
only when it is empty, or carries the marker of the same command and holds exactly the
files the marker lists, unchanged (:func:`check_replaceable`). Anything else — a file the
user put there or edited, a hidden file, a folder of another command, a folder without a
marker (also one written by a modelgen older than the marker: it cannot be told from a
user's folder that happens to hold a ``summary.json``) — is refused before any work.

Figures modelgen writes on their own (``data info --plot``) carry a PNG ``tEXt`` chunk
``Software = modelgen`` (:data:`FIGURE_SOFTWARE`); :func:`is_modelgen_figure` reads it,
so an existing file at a ``--plot`` path is replaced only when it is such a figure.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
from pathlib import Path

from ..errors import UserError
from .version import __version__

#: the marker file of an output folder
MARKER = ".modelgen-output.json"
#: PNG ``Software`` text of every figure modelgen writes
FIGURE_SOFTWARE = "modelgen"
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _entries(folder: Path) -> list[str]:
    """Every entry below ``folder`` (files, links, folders with nothing in them), as relative
    POSIX paths, hidden ones included; symbolic links are not followed."""
    out = []
    for root, dirs, files in os.walk(folder, followlinks=False):
        base = Path(root).relative_to(folder)
        for name in sorted(files):
            out.append((base / name).as_posix())
        for name in sorted(dirs):
            sub = Path(root) / name
            if sub.is_symlink() or not any(sub.iterdir()):
                out.append((base / name).as_posix())
    return sorted(out)


def marker_text(folder: Path, command: str) -> str:
    """The marker of ``folder`` as written by ``command``: every regular file below it with
    its SHA-256 (the marker itself excluded)."""
    files = {}
    for rel in _entries(folder):
        path = folder / rel
        if rel != MARKER and path.is_file() and not path.is_symlink():
            files[rel] = sha256_file(path)
    record = {"written_by": "modelgen", "version": __version__, "command": command, "files": files}
    return json.dumps(record, indent=1, sort_keys=True) + "\n"


def _read_marker(path: Path) -> dict | None:
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if (not isinstance(record, dict) or record.get("written_by") != "modelgen"
            or not isinstance(record.get("command"), str) or not isinstance(record.get("files"), dict)):
        return None
    return record


def check_replaceable(folder: Path, command: str, option: str = "--out", shown: str | None = None) -> None:
    """Refuse (:class:`UserError`, one line naming the file) an existing ``folder`` that
    ``command`` may not replace as a whole; return when it is empty or is an unchanged
    output of ``command`` (see the module doc)."""
    shown = shown or str(folder)
    try:
        entries = _entries(folder)
    except OSError as exc:
        raise UserError(f"{option}: cannot read the existing folder {shown!r} ({exc.strerror})") from None
    if not entries:
        return
    advice = "give a new or empty folder"
    marker = folder / MARKER
    if MARKER not in entries or marker.is_symlink() or not marker.is_file():
        raise UserError(f"{option}: {shown!r} holds {entries[0]!r}, which modelgen did not write (no {MARKER}: "
                        f"not a modelgen output folder); the folder is replaced as a whole, so {advice}")
    record = _read_marker(marker)
    if record is None:
        raise UserError(f"{option}: {shown!r} has an unreadable {MARKER}; {advice}")
    if record["command"] != command:
        raise UserError(f"{option}: {shown!r} is the output of `modelgen {record['command']}`, not of "
                        f"`modelgen {command}`; {advice}")
    listed = record["files"]
    for rel in entries:
        if rel == MARKER:
            continue
        path = folder / rel
        if rel not in listed or path.is_symlink() or not path.is_file():
            raise UserError(f"{option}: {shown!r} holds {rel!r}, which modelgen did not write; the folder is "
                            f"replaced as a whole, so move that file or {advice}")
        if sha256_file(path) != listed[rel]:
            raise UserError(f"{option}: {rel!r} in {shown!r} was changed after modelgen wrote it; the folder is "
                            f"replaced as a whole, so move that file or {advice}")


def check_inputs_outside(folder: Path, inputs, option: str = "--out", shown: str | None = None) -> None:
    """Refuse an output ``folder`` that is, or holds, one of ``inputs`` ((option, path) pairs;
    a path that does not exist, e.g. a shipped model's name, is skipped)."""
    shown = shown or str(folder)
    folder = Path(folder).resolve()
    for name, path in inputs:
        if path is None:
            continue
        where = Path(path).expanduser()
        if not where.exists():
            continue
        resolved = where.resolve()
        if resolved == folder or folder in resolved.parents:
            raise UserError(f"{option}: {shown!r} holds the input {os.fspath(path)!r} ({name}); the output folder "
                            "is replaced as a whole, so choose a folder outside the inputs")


# --------------------------------------------------------------------------- figures


def figure_metadata() -> dict:
    """``savefig`` metadata of every figure modelgen writes."""
    return {"Software": FIGURE_SOFTWARE}


def is_modelgen_figure(path: Path) -> bool:
    """True when ``path`` is a PNG whose ``Software`` text chunk is :data:`FIGURE_SOFTWARE`."""
    try:
        with open(path, "rb") as fh:
            if fh.read(8) != _PNG_SIGNATURE:
                return False
            for _ in range(64):
                head = fh.read(8)
                if len(head) < 8:
                    return False
                length, kind = struct.unpack(">I4s", head)
                if kind in (b"IDAT", b"IEND") or length > 1 << 20:
                    return False
                body = fh.read(length)
                fh.read(4)
                if kind == b"tEXt":
                    key, _, value = body.partition(b"\0")
                    if key == b"Software":
                        return value.decode("latin-1") == FIGURE_SOFTWARE
    except OSError:
        return False
    return False


# --------------------------------------------------------------------------- generated files

#: every generated source file and docs page starts with a line holding this text
GENERATED_TAG = b"generated by modelgen"


def check_generated_targets(paths, option: str) -> None:
    """Refuse (one line naming the file) to overwrite an existing file among ``paths`` that
    is not a generated file of modelgen's (:data:`GENERATED_TAG` in its first 400 bytes)."""
    for path in paths:
        path = Path(path)
        if not path.exists() and not path.is_symlink():
            continue
        head = b""
        if path.is_file() and not path.is_symlink():
            try:
                with open(path, "rb") as fh:
                    head = fh.read(400)
            except OSError:
                head = b""
        if GENERATED_TAG not in head:
            raise UserError(f"{option}: {str(path)!r} exists and was not generated by modelgen; it would be "
                            "overwritten, so move it or choose another folder")
