"""Loading a model: ``modelgen.load_model(name_or_path) -> Model``.

Two implementations share one protocol (``kind``, ``load(path)``, ``source_files``, ``content_hash``,
``name``, ``title``, ``path``, ``spec``, ``parameters``, ``parameter_info``, ``law``,
``evaluator``): :class:`Model` for equation mechanics and
:class:`modelgen.fe.model.FEModel` for matrix mechanics. :func:`load_model` is the one
place that chooses between them, by the ``kind`` the composed file's mechanics declare
(:func:`model_kinds`); each implementation then reads its own files.

A :class:`Model` is the checked spec of a composed model file plus, derived lazily, its
:class:`~modelgen.symbolic.derive.SymbolicModel`. Derivations are cached on disk under
``paths.cache_dir()/symbolic`` keyed by the hash of the model files, the symbolic code
(its source hash) and the sympy version, so only the first load of a model pays for sympy.
A cache entry that does not unpickle or holds anything but this model's derivation is
derived again with a warning. Beside it the law's sympy-free facts
(:class:`~modelgen.lawsim.facts.LawFacts`, :attr:`Model.facts`) are cached when the model
is derived: what the data and identification stages read of a law, so that a warm run
imports no sympy at all.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import tomllib
import warnings
from pathlib import Path

from . import paths
from .runtime.atomic import write_bytes
from .runtime.locks import entry_lock
from .errors import NOT_TEXT_NAME, ModelFileError, UserError
from .symbolic.spec import ModelSpec, Parameter, read_model, read_toml


def backends() -> tuple[str, ...]:
    """Evaluator backends: ``auto``, the generated ones (code-generation backends with an
    evaluator, :func:`modelgen.codegen.backend.evaluator_backends`) and ``reference``."""
    from .codegen.backend import evaluator_backends

    return ("auto", *evaluator_backends(), "reference")


_MEMORY: dict[str, object] = {}


class Model:
    """A composed model: mechanics + friction law, ready to derive and evaluate."""

    #: the mechanics this implementation reads (the mechanics file declares no other ``kind``)
    kind = "symbolic"

    @classmethod
    def load(cls, path) -> Model:
        """The model of the composed model file at ``path`` (read and checked)."""
        return cls(read_model(path))

    def __init__(self, spec: ModelSpec):
        self.spec = spec
        self.name = spec.name
        self.title = spec.title
        self.path = spec.path
        self.parameter_info: dict[str, Parameter] = dict(spec.parameters)
        self.parameters: dict[str, float] = {name: p.default for name, p in spec.parameters.items()}
        self._symbolic = None
        self._facts = None

    def __repr__(self) -> str:
        return f"Model({self.name!r}, {self.path})"

    @property
    def source_files(self) -> tuple[Path, ...]:
        """Every file the model was read from: the composed model file, its mechanics and law files."""
        return tuple(Path(f) for f in self.spec.files)

    @property
    def content_hash(self) -> str:
        """sha256 hex over the bytes of :attr:`source_files` (length-prefixed, in order): the spec's hash."""
        return self.spec.hash

    @property
    def symbolic(self):
        """The :class:`~modelgen.symbolic.derive.SymbolicModel` (disk-cached per spec hash)."""
        if self._symbolic is None:
            self._symbolic = _derive_cached(self.spec)
        return self._symbolic

    @property
    def law(self):
        """The friction law (:class:`~modelgen.symbolic.derive.FrictionLaw`)."""
        return self.symbolic.friction_law

    @property
    def facts(self):
        """The friction law's :class:`~modelgen.lawsim.facts.LawFacts` (sympy-free; cached on
        disk beside the derivation, :func:`law_facts`)."""
        if self._facts is None:
            self._facts = law_facts(self.spec)
        return self._facts

    def evaluator(self, backend: str = "auto"):
        """An evaluator of this model's steady state, MAD matrices and eigenvalues.

        ``"reference"``: the lambdified symbolic system. ``"numpy"``, ``"c"``, ``"auto"``:
        the generated evaluators (``modelgen.codegen.evaluators``); while those are not
        installed, the reference evaluator serves.
        """
        if backend not in backends():
            raise UserError(f"unknown backend {backend!r} (choose from {', '.join(backends())})", source="evaluator")
        if backend != "reference":
            try:
                from .codegen.evaluators import make_evaluator
            except ModuleNotFoundError as exc:
                if exc.name not in ("modelgen.codegen", "modelgen.codegen.evaluators"):
                    raise
            else:
                return make_evaluator(self, backend)
        from .reference import ReferenceEvaluator

        return ReferenceEvaluator(self)

    def start_build(self, backend: str = "auto") -> None:
        """Start compiling, in a background thread, the C library that :meth:`evaluator`
        with ``backend`` will load (:func:`modelgen.codegen.evaluators.prefetch_library`);
        :meth:`evaluator` then waits for it. Nothing is raised here."""
        from .codegen.evaluators import prefetch_library

        prefetch_library(self, backend)


def shipped_models() -> list[str]:
    """Names of the composed models shipped in ``modelgen/models``."""
    names = []
    for path in sorted(paths.models_dir().glob("*.toml")):
        try:
            if "model" in tomllib.loads(path.read_text("utf-8")):
                names.append(path.stem)
        except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
            continue
    return names


def resolve(name_or_path) -> Path:
    """Path of a shipped model name or of a user's model file."""
    text = str(name_or_path)
    shown = text if len(text) <= 80 else "…" + text[-79:]   # the file name is at the end
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:   # a Latin-1 name on a mounted share: shown escaped
        raise UserError(f"{os.fsencode(text).decode('utf-8', 'backslashreplace')}: {NOT_TEXT_NAME}") from None
    looks_like_path = isinstance(name_or_path, Path) or text.endswith(".toml") or os.sep in text
    if looks_like_path:
        path = Path(text).expanduser()
        try:
            found = path.is_file()
        except (OSError, ValueError) as exc:  # name too long, NUL character, ...
            raise UserError(f"not a usable model file path ({getattr(exc, 'strerror', None) or exc})",
                            source=shown) from None
        if not found:
            raise UserError("model file not found (or not a regular file)", source=shown)
        return path
    path = paths.models_dir() / f"{text}.toml"
    if text in shipped_models():
        return path
    raise UserError(f"unknown model {shown!r}; shipped models: {', '.join(shipped_models())} "
                    "(or give the path of a .toml model file)")


def model_kinds() -> dict:
    """The model implementations by the mechanics ``kind`` each reads."""
    from .fe.model import FEModel

    return {cls.kind: cls for cls in (Model, FEModel)}


def mechanics_kind(path: Path) -> str:
    """The ``kind`` the mechanics file named by the composed model file at ``path`` declares
    (``[mechanics] kind``, e.g. ``"matrices"``); ``"symbolic"`` when it declares none or
    anything is unreadable (the symbolic reader then reports what is wrong)."""
    try:
        relative = read_toml(Path(path))["model"]["mechanics"]
        kind = read_toml((Path(path).resolve().parent / relative).resolve()).get("mechanics", {}).get("kind")
    except (ModelFileError, KeyError, TypeError, AttributeError, OSError):
        return "symbolic"
    return kind if isinstance(kind, str) else "symbolic"


def load_model(name_or_path) -> Model:
    """Load a shipped model by name (``"hoffmann_ostermeyer"``) or a model file by path.

    A model whose mechanics file has ``kind = "matrices"`` loads as a
    :class:`modelgen.fe.model.FEModel` (finite-element matrices, sparse CEA); any other as
    a :class:`Model` (whose reader reports a kind it does not know).
    """
    path = resolve(name_or_path)
    implementation = model_kinds().get(mechanics_kind(path), Model)
    return implementation.load(path)


#: the symbolic code a derivation depends on (package-relative): part of the derivation's and
#: the law facts' cache keys
SYMBOLIC_SOURCES = ("symbolic/derive.py", "symbolic/expressions.py", "symbolic/spec.py", "symbolic/similarity.py",
                    "symbolic/steady_start.py", "lawsim/steady.py")


def cache_path(spec: ModelSpec) -> Path:
    """Where the derivation of ``spec`` is cached: keyed by the model files' hash, the
    symbolic code's source hash (its ``SYMBOLIC_VERSION`` is in that source) and the sympy
    version (read from its installed metadata, so finding the entry imports no sympy)."""
    from importlib.metadata import version

    from . import staleness

    package = Path(__file__).resolve().parent
    code = staleness.inputs_hash((rel, package / rel) for rel in SYMBOLIC_SOURCES)
    key = f"{spec.name}-{spec.hash[:16]}-{code[:12]}-sympy{version('sympy')}.pickle"
    return paths.cache_dir() / "symbolic" / key


def _read_cached(path: Path, spec: ModelSpec):
    """The cached derivation at ``path``, or None (missing; corrupt: warned about and removed).

    A corrupt entry is one that does not unpickle (truncated, garbled) or holds something
    other than the :class:`SymbolicModel` of this spec (name and parameters compared).
    """
    from .symbolic.derive import SymbolicModel

    if not path.is_file():
        return None
    try:
        with path.open("rb") as handle:
            symbolic = pickle.load(handle)
        why = "" if isinstance(symbolic, SymbolicModel) else f"it holds a {type(symbolic).__name__}"
        if not why and (symbolic.name != spec.name or symbolic.parameter_names != tuple(spec.parameters)):
            why = "it holds the derivation of another model"
    except Exception as exc:  # truncated, garbled, from an incompatible version
        why = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'unreadable'}"
    if not why:
        return symbolic
    warnings.warn(f"modelgen: cache entry {path} is corrupt ({why}); deriving the model again", RuntimeWarning,
                  stacklevel=4)
    with contextlib.suppress(OSError):
        path.unlink()
    return None


def facts_path(spec: ModelSpec) -> Path:
    """Where the :class:`~modelgen.lawsim.facts.LawFacts` of ``spec``'s law are cached: keyed,
    like the derivation, by the model files' hash, the symbolic code's source hash and the
    sympy version (read from its installed metadata: sympy is not imported), and by the code
    that builds and reads the facts."""
    from importlib.metadata import version

    from . import staleness
    from .lawsim.facts import FACTS_VERSION

    package = Path(__file__).resolve().parent
    files = (*SYMBOLIC_SOURCES, "lawsim/facts.py", "lawsim/unit.py", "identify/library.py", "identify/intervals.py")
    code = staleness.inputs_hash((rel, package / rel) for rel in files)
    key = f"{spec.name}-{spec.hash[:16]}-{code[:12]}-sympy{version('sympy')}-facts{FACTS_VERSION}.pickle"
    return paths.cache_dir() / "symbolic" / key


def _memory_key(path: Path, spec: ModelSpec) -> str:
    """The in-memory key of the cache entry at ``path`` for ``spec``: the entry is keyed by
    content, but what was read from it names this spec's files (two identical copies of a
    model in two folders share the entry, not the file names in their messages)."""
    return "\0".join((str(path), *(str(f) for f in spec.files)))


def law_facts(spec: ModelSpec):
    """The :class:`~modelgen.lawsim.facts.LawFacts` of ``spec``'s friction law: read from the
    cache (:func:`facts_path`; no sympy), else built from the derivation (:func:`_derive_cached`,
    which builds them when it derives) and written there. An entry that does not unpickle or
    holds anything but this law's facts is built again, with a warning. The law file they
    name (``source``) is ``spec``'s, whichever copy of the file the entry was built from."""
    path = facts_path(spec)
    key = _memory_key(path, spec)
    if key in _MEMORY:
        return _MEMORY[key]
    facts = _read_facts(path, spec) if path.is_file() else None
    if facts is None:
        facts = _build_facts(spec, path)
    facts.spec, facts.loader, facts.source = spec, friction_law_of, str(spec.law.path)
    _MEMORY[key] = facts
    return facts


def friction_law_of(spec: ModelSpec):
    """The :class:`~modelgen.symbolic.derive.FrictionLaw` of ``spec`` (derived or read from the
    cache; imports sympy): how a law's facts reach their symbolic form."""
    return _derive_cached(spec).friction_law


def store_facts(facts) -> None:
    """Write ``facts`` (:func:`law_facts`'s, with what was added to them since: the
    identification's library) to their cache entry again."""
    if facts.spec is None:
        return
    try:
        data = pickle.dumps(facts, protocol=pickle.HIGHEST_PROTOCOL)
    except (pickle.PicklingError, AttributeError, TypeError):
        return                               # a function kept as lambdify made it: not cached, built again
    with contextlib.suppress(OSError):       # an unwritable cache only costs time
        write_bytes(facts_path(facts.spec), data, fsync=False)


def _read_facts(path: Path, spec: ModelSpec):
    """The facts cached at ``path``, or None (corrupt: warned about, built again)."""
    from .lawsim.facts import LawFacts

    try:
        with path.open("rb") as handle:
            facts = pickle.load(handle)
        why = "" if isinstance(facts, LawFacts) else f"it holds a {type(facts).__name__}"
        if not why and (facts.name != spec.law.name or facts.parameter_names != tuple(spec.law.parameters)):
            why = "it holds the facts of another law"
    except Exception as exc:  # truncated, garbled, from an incompatible version
        why = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'unreadable'}"
    if not why:
        return facts
    warnings.warn(f"modelgen: cache entry {path} is corrupt ({why}); building the law's facts again",
                  RuntimeWarning, stacklevel=4)
    return None


def _build_facts(spec: ModelSpec, path: Path):
    from .lawsim.facts import build

    symbolic = _derive_cached(spec)
    if _memory_key(path, spec) in _MEMORY:        # built by the derivation just made
        return _MEMORY[_memory_key(path, spec)]
    facts = build(symbolic.friction_law, spec, symbolic=symbolic)
    store_facts(facts)
    return facts


def _derive_cached(spec: ModelSpec):
    """The derivation of ``spec``: from memory, the disk cache (keyed by content; the law
    file it names is set to ``spec``'s) or derived and written there, by one process at a
    time (:func:`~modelgen.runtime.locks.entry_lock`: a second process deriving the same
    entry waits for the first and reads its entry)."""
    path = cache_path(spec)
    key = _memory_key(path, spec)
    if key in _MEMORY:
        return _MEMORY[key]
    if key in _REFUSED:
        raise _REFUSED[key].with_traceback(None)
    symbolic = _read_cached(path, spec)
    if symbolic is None:
        with entry_lock(path):                   # another process deriving it: wait, then read its entry
            symbolic = _read_cached(path, spec)
            if symbolic is None:
                return _derive_and_store(spec, path, key)
    symbolic.friction_law.source = str(spec.law.path)
    _MEMORY[key] = symbolic
    return symbolic


#: memory key -> the ModelFileError of a derivation that refused the model (deterministic in the
#: files and names the key holds; a load and a command on the same refused file derived it twice)
_REFUSED: dict[str, ModelFileError] = {}


def _derive_and_store(spec: ModelSpec, path: Path, key: str):
    """Derive ``spec``, write the entry at ``path`` and the law's facts beside it (under the
    entry's lock, :func:`_derive_cached`); a refusal is remembered in this process."""
    from .symbolic.derive import derive

    try:
        symbolic = derive(spec)
    except ModelFileError as exc:
        _REFUSED[key] = exc
        raise
    try:
        write_bytes(path, pickle.dumps(symbolic, protocol=pickle.HIGHEST_PROTOCOL), fsync=False)
    except OSError:
        pass  # an unwritable cache only costs time
    _MEMORY[key] = symbolic
    if not facts_path(spec).is_file():       # the law's facts are built with the derivation
        law_facts(spec)
    return symbolic

