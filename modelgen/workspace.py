"""The models of one study and everything built from them: a :class:`Workspace`.

A command (``modelgen run``, the Python API's :func:`~modelgen.uq.study.run_study`, a
benchmark) builds one workspace and passes it down; the workspace turns a model name or
model-file path into the loaded :class:`~modelgen.model.Model` (its spec read and checked,
the derivation read from the disk cache when first needed), and keeps per model what is
built from it: its evaluators per backend (generated code, a compiled library) and
whatever else a caller prepares from it once (:meth:`Workspace.kept`, e.g. the friction
law prepared for fitting, :func:`modelgen.uq.tasks.prepared_law`).

Everything kept is keyed by the content hash of the model's files (the composed model
file, its mechanics and law files and, for a matrix model, its matrix files): a lookup
compares each file's ``(mtime, size)`` with the reading it answered from and, when one
changed, reads the model again; a file rewritten with the same content keeps what was
built, a changed one gets a new model and new evaluators. A model loaded by path is
also found by its model name, unless two different models of that name are loaded: then
the bare name is refused (one line) rather than answered with either.

Workers of an executor do not receive a workspace (evaluators hold compiled libraries,
which do not pickle): a task carries the workspace's :attr:`~Workspace.description`
(the model sources and the backend, picklable) and the worker asks
:func:`in_worker` for its own workspace, built once per process from that description
(in the study's own process it is the study's workspace itself).
"""

from __future__ import annotations

import hashlib
import os
import weakref
from dataclasses import dataclass, field
from pathlib import Path

from .errors import UserError


@dataclass(frozen=True)
class Description:
    """What a worker needs to build the same workspace: the model sources as given (shipped
    names or model-file paths) and the evaluator backend. Picklable."""

    sources: tuple[str, ...] = ()
    backend: str = "auto"


@dataclass
class _Entry:
    """One reading of a model: the model, the files' stamps it was read at and their content hash."""

    model: object
    stamp: tuple
    digest: str


@dataclass(eq=False)
class Workspace:
    """The loaded models of one study, their evaluators and what is prepared from them
    (see the module doc). ``sources``: the study's models as given (names or paths; found by
    name once loaded); ``backend``: the default evaluator backend."""

    sources: tuple[str, ...] = ()
    backend: str = "auto"
    _entries: dict = field(default_factory=dict, repr=False)     # lookup key -> _Entry
    _ambiguous: dict = field(default_factory=dict, repr=False)   # model name -> paths of two different models
    _kept: dict = field(default_factory=dict, repr=False)        # (digest, path, what) -> built object
    _adopted: dict = field(default_factory=dict, repr=False)     # id -> _Entry of a model loaded elsewhere
    _sources_read: bool = field(default=False, repr=False)

    def __post_init__(self):
        self.sources = tuple(str(s) for s in self.sources)
        _LIVE[self.description] = self

    @property
    def description(self) -> Description:
        """The picklable description a worker builds its own workspace from (:func:`in_worker`)."""
        return Description(self.sources, self.backend)

    # ------------------------------------------------------------------ models
    def model(self, name_or_path):
        """The loaded model of a shipped name or a model-file path (a model object is returned
        as it is). A changed file is read again; a bare name two different loaded models share
        is refused."""
        if not isinstance(name_or_path, str | os.PathLike):
            return name_or_path
        key = str(name_or_path)
        if key in self._ambiguous:
            raise UserError(f"two different models named {key!r} are loaded "
                            f"({', '.join(sorted(self._ambiguous[key]))}); refer to them by path")
        if key not in self._entries and not self._sources_read and key not in self.sources:
            self._read_sources()              # a worker resolves a bare name as the study did
            return self.model(name_or_path)
        entry = self._entries.get(key)
        if entry is None:
            loaded, stamp, digest = _read(name_or_path)
            entry = self._file(loaded, stamp, digest, [key])
        elif entry.stamp != source_stamp(entry.model):
            entry = self._read_again(entry)
        return entry.model

    def _read_sources(self) -> None:
        self._sources_read = True
        for source in self.sources:
            self.model(source)

    def _read_again(self, stale: _Entry) -> _Entry:
        """A model one of whose files changed on disk, read again from its path: the same
        entry when the content is the same (touched, not changed), else a new one under the
        same keys (nothing built from the old content is used for it)."""
        loaded, stamp, digest = _read(stale.model.path)
        if digest == stale.digest:
            stale.stamp = stamp
            return stale
        keys = self._drop(stale)
        return self._file(loaded, stamp, digest, [k for k in keys if k != stale.model.name])

    def _drop(self, stale: _Entry) -> list:
        """Forget a reading under every key (returned), and what was built from its content
        unless another reading has the same."""
        keys = [k for k, v in self._entries.items() if v is stale]
        for k in keys:
            del self._entries[k]
        if not any(e.digest == stale.digest for e in self._entries.values()):
            self._kept = {k: v for k, v in self._kept.items() if k[0] != stale.digest}
        return keys

    def _file(self, loaded, stamp: tuple, digest: str, keys: list) -> _Entry:
        """File a reading under its lookup ``keys`` and its model name (unless another model
        of that name is loaded: then the bare name is refused from now on)."""
        loaded.loader = Loader(self.description)   # a worker process reads it through its own workspace
        entry = _Entry(loaded, stamp, digest)
        for key in keys:
            self._entries[key] = entry
        if loaded.name in self._ambiguous:
            return entry
        other = self._entries.setdefault(loaded.name, entry)
        if other is not entry and (other.digest, str(other.model.path)) != (digest, str(loaded.path)):
            self._ambiguous[loaded.name] = {str(other.model.path), str(loaded.path)}   # never answer by name
            del self._entries[loaded.name]
        return entry

    # ------------------------------------------------------------------ built from a model
    def kept(self, name_or_model, what: str, build):
        """``build(model)`` once per content of the model's files, kept under ``what``."""
        entry = self._entry(name_or_model)
        key = (entry.digest, str(entry.model.path), what)
        if key not in self._kept:
            self._kept[key] = build(entry.model)
        return self._kept[key]

    def evaluator(self, name_or_model, backend: str | None = None):
        """The model's evaluator for ``backend`` (default: the workspace's), built once."""
        backend = backend or self.backend
        return self.kept(name_or_model, f"evaluator {backend}", lambda m: m.evaluator(backend=backend))

    def start_builds(self, backend: str | None = None) -> None:
        """Start compiling, in background threads, what the evaluators of the models read so
        far will load (each model's ``start_build`` for ``backend``, default the workspace's)
        and the kernels of the identification (:func:`modelgen.codegen.build.prefetch_kernels`),
        so the compilers run while the caller goes on; :meth:`evaluator` then waits for them
        instead of compiling. A no-op for what the cache holds; nothing is raised here."""
        from .codegen.build import prefetch_kernels

        prefetch_kernels()
        for model in {id(e.model): e.model for e in self._entries.values()}.values():
            model.start_build(backend or self.backend)

    def _entry(self, name_or_model) -> _Entry:
        if isinstance(name_or_model, str | os.PathLike):
            self.model(name_or_model)
            return self._entries[str(name_or_model)]
        for entry in self._entries.values():
            if entry.model is name_or_model:
                return entry
        entry = self._adopted.get(id(name_or_model))          # a model loaded elsewhere: kept by its content
        if entry is None or entry.model is not name_or_model:
            stamp = source_stamp(name_or_model)
            entry = self._adopted[id(name_or_model)] = _Entry(name_or_model, stamp, content_hash(stamp))
        return entry


#: the workspaces made in this process, by description (the newest of each; weakly held)
_LIVE: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
#: the workspaces a worker process built for tasks (held for the life of the process)
_WORKER: dict[Description, Workspace] = {}


def in_worker(description: Description) -> Workspace:
    """The workspace of this process for ``description``: the live one made with it (a task
    run in the study's own process), else one built once for this worker process."""
    found = _LIVE.get(description)
    if found is None:
        found = _WORKER.setdefault(description, Workspace(description.sources, description.backend))
    return found


@dataclass(frozen=True)
class Loader:
    """``loader(path)`` -> the model again, in whichever process calls it (picklable): through
    that process's workspace for the description (:func:`in_worker`), so a worker reads a
    model's files once (the loader a matrix model's executor tasks carry)."""

    description: Description

    def __call__(self, path):
        return in_worker(self.description).model(path)


def _read(name_or_path) -> tuple:
    """One reading of a model: the loaded model, the stamp of the files it was read from and
    their content hash."""
    from .model import load_model

    loaded = load_model(name_or_path)
    stamp = source_stamp(loaded)
    return loaded, stamp, content_hash(stamp)


def source_stamp(loaded) -> tuple:
    """``(path, mtime_ns, size)`` of every file ``loaded`` was read from (its
    ``source_files``: the model files and, for a matrix model, its matrix files; ``None``
    entries for a file now missing)."""
    stamp = []
    for path in getattr(loaded, "source_files", ()):
        try:
            status = path.stat()
            stamp.append((str(path), status.st_mtime_ns, status.st_size))
        except OSError:
            stamp.append((str(path), None, None))
    return tuple(stamp)


def content_hash(stamp: tuple) -> str:
    """sha256 hex over the contents of the files of a :func:`source_stamp` (length-prefixed,
    in order; a missing file counts as empty)."""
    digest = hashlib.sha256()
    for path, _, _ in stamp:
        try:
            data = Path(path).read_bytes()
        except OSError:
            data = b""
        digest.update(str(path).encode() + b"\0" + len(data).to_bytes(8, "little"))
        digest.update(data)
    return digest.hexdigest()
