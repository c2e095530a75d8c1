"""One staleness scheme for everything the project emits from inputs (generated code, docs pages).

An emitted file records ``inputs sha256: <hex>`` near its top: the hash of the exact
inputs it was made from (model files, templates, the generator's own source). It is
*stale* when that recorded hash differs from the hash of the current inputs; judging it
needs only file reads, no symbolic work.

A file may also record ``content sha256: <hex>``, the hash of its own text with that
digest written as zeros (:func:`seal` fills it in). A file whose content no longer
matches (truncated, garbled, edited by hand) is not current either, so a corrupted cache
entry is regenerated rather than loaded.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable
from pathlib import Path

#: how the hash is written into an emitted file (any comment syntax around it)
HASH_LINE = "inputs sha256: {digest}"
_HASH = re.compile(r"inputs sha256: ([0-9a-f]{64})")
#: the file's own hash (see :func:`seal`)
CONTENT_LINE = "content sha256: {digest}"
_CONTENT = re.compile(r"content sha256: ([0-9a-f]{64})")
_UNSEALED = CONTENT_LINE.format(digest="0" * 64)
#: the hashes must appear within this many characters from the start of the file
HEAD_CHARS = 600


def inputs_hash(parts: Iterable[tuple[str, Path]], extra: bytes = b"") -> str:
    """sha256 (hex) over labelled files, in the given order.

    ``parts``: ``(label, path)`` pairs; each contributes its label, its length and its
    bytes, so renaming, reordering or editing any input changes the hash. ``extra``: bytes
    hashed first (e.g. the arguments a cached product was made with).
    """
    digest = hashlib.sha256(extra)
    for label, path in parts:
        data = Path(path).read_bytes()
        digest.update(label.encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
    return digest.hexdigest()


def recorded_hash(path: Path) -> str | None:
    """The inputs hash recorded in an emitted file, or None (missing, unreadable, no hash)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            head = handle.read(HEAD_CHARS)
    except OSError:
        return None
    match = _HASH.search(head)
    return match.group(1) if match else None


def seal(text: str) -> str:
    """``text`` with its ``content sha256`` placeholder (64 zeros) replaced by its hash.

    Text without the placeholder in its head is returned unchanged.
    """
    if _UNSEALED not in text[:HEAD_CHARS]:
        return text
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return text.replace(_UNSEALED, CONTENT_LINE.format(digest=digest), 1)


def content_hash(path: Path) -> str | None:
    """The content hash recorded in ``path`` when the text still matches it, else None.

    None also for a file that records no content hash, or cannot be read.
    """
    try:
        data = Path(path).read_bytes()
    except OSError:
        return None
    head = data[:HEAD_CHARS].decode("utf-8", errors="replace")
    match = _CONTENT.search(head)
    if not match:
        return None
    recorded = match.group(1)
    unsealed = data.replace(CONTENT_LINE.format(digest=recorded).encode(), _UNSEALED.encode(), 1)
    return recorded if hashlib.sha256(unsealed).hexdigest() == recorded else None


def is_intact(path: Path) -> bool:
    """False when ``path`` records a content hash its text no longer matches (or is unreadable)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            head = handle.read(HEAD_CHARS)
    except OSError:
        return False
    return not _CONTENT.search(head) or content_hash(path) is not None


def is_current(path: Path, digest: str) -> bool:
    """True when ``path`` exists, records exactly ``digest`` and its content is intact."""
    return recorded_hash(path) == digest and is_intact(path)
