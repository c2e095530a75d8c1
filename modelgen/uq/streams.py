"""The seed words of the study's per-model random streams.

A per-model random stream (the identification draws of :func:`.checks.identification`,
the posterior draws of ``P(stable | data)`` in :func:`.pooled.stability_probabilities`,
the ``--mc`` parameter sets of the study) is seeded by
``numpy.random.SeedSequence((study seed, tag, *model_key(model), ...))``: the study's
``--seed``, a constant naming the stream, and four 32-bit words of the model's own
content. A model's draws, and so its numbers, depend on the study's seed and on the model
alone, never on which other models run or in which order (``--models A,B`` and
``--models B,A`` and ``--models A`` give A the same numbers to the last digit; they were
keyed by the model's position in ``--models`` before).

The key is the **content** of the model's files, not its name or path: sha256 over the
bytes of every file the model was read from (:attr:`source_files`: the composed model
file, its mechanics and law files and, for a matrix model, its matrix files), each
length-prefixed, in that order; neither file names nor folders enter. So a shipped name
and the path to the same file, or a renamed copy of a model file, give the same numbers
(the same model, the same draws), and any change to a file the model is read from (a
default, a comment) gives new draws, as it may give a new model. Two models of identical
content in one study share their draws, as they share every other number. Python's
``hash()`` is not used (it is salted per process).

The streams that are not per model (the bootstrap of P(stable), the sequence model's
threshold correction, the decomposition's intervals) are seeded by ``(study seed, tag)``
alone: the same resampling for every model (common random numbers), which no other model
can change either.
"""

from __future__ import annotations

import hashlib

#: how many 32-bit words of the content hash enter a seed (128 bits)
KEY_WORDS = 4


def model_key(model) -> tuple[int, ...]:
    """Four 32-bit words (ints) of the model's ``content_hash`` (sha256 over the bytes of its
    ``source_files``; an object without files, the hash of no bytes). See the module doc for
    why the content and not the name."""
    raw = bytes.fromhex(getattr(model, "content_hash", None) or hashlib.sha256().hexdigest())
    return tuple(int.from_bytes(raw[4 * k:4 * k + 4], "little") for k in range(KEY_WORDS))


def seed_words(seed: int, tag: int, model, *more: int) -> tuple[int, ...]:
    """The entropy of one per-model stream: ``(seed, tag, *model_key(model), *more)``."""
    return (int(seed), int(tag), *model_key(model), *(int(m) for m in more))
