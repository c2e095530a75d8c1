"""One staleness scheme for everything the project emits from inputs (generated code, docs pages).

An emitted file records ``inputs sha256: <hex>`` near its top: the hash of the exact
inputs it was made from (model files, templates, the generator's own source). It is
*stale* when that recorded hash differs from the hash of the current inputs; judging it
needs only file reads, no symbolic work.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable
from pathlib import Path

#: how the hash is written into an emitted file (any comment syntax around it)
HASH_LINE = "inputs sha256: {digest}"
_HASH = re.compile(r"inputs sha256: ([0-9a-f]{64})")
#: the hash must appear within this many characters from the start of the file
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


def is_current(path: Path, digest: str) -> bool:
    """True when ``path`` exists and records exactly ``digest``."""
    return recorded_hash(path) == digest
