"""Render a model's IR through every backend's jinja2 templates; judge staleness.

Every emitted file starts with a do-not-edit header naming its template and the hash of
its inputs (:mod:`modelgen.staleness`): the model files, its backend's folder (config,
printer, templates) and the generator's shared source (IR, renderer, backend discovery
and the symbolic core). Each backend's files carry their own backend's hash, so adding a
backend leaves the others' output current. A file is *stale* when its recorded hash
differs from the current inputs; checking needs no symbolic work, only file reads.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from pathlib import Path

import jinja2

from .. import paths, staleness
from ..runtime.atomic import write_text
from .backend import Backend, discover, evaluator_backends, statements

_PACKAGE = Path(__file__).resolve().parent.parent
#: generator source files (relative to the package) that are inputs of every emitted file
_GENERATOR_SOURCES = ("codegen/ir.py", "codegen/render.py", "codegen/backend.py",
                      "symbolic/derive.py", "symbolic/expressions.py", "symbolic/spec.py")


def _backends(backends=None) -> list[Backend]:
    return list(discover().values()) if backends is None else list(backends)


def input_hash(spec_files, backend: Backend | None = None) -> str:
    """sha256 (hex) over the inputs of ``backend``'s files, in a fixed order: model files,
    the backend's templates and its other files, the generator's shared source. Without
    ``backend``: one hash over those of every backend with an evaluator (the cache key)."""
    if backend is None:
        joined = "".join(input_hash(spec_files, b) for b in _backends() if b.name in evaluator_backends())
        return staleness.inputs_hash((), extra=joined.encode())
    parts = [("model:" + Path(path).name, Path(path)) for path in spec_files]
    templates = backend.folder / "templates"
    own = backend.sources()
    parts += [(f"template:{backend.name}/{p.relative_to(templates).as_posix()}", p)
              for p in own if templates in p.parents]
    parts += [(f"backend:{backend.name}/{p.relative_to(backend.folder).as_posix()}", p)
              for p in own if templates not in p.parents]
    for rel in _GENERATOR_SOURCES:
        path = _PACKAGE / rel
        parts.append(("generator:" + rel, path))
    return staleness.inputs_hash(parts)


def digests(spec_files, backends=None) -> dict[str, str]:
    """backend name -> :func:`input_hash` of its files."""
    return {b.name: input_hash(spec_files, b) for b in _backends(backends)}


def header_hash(path: Path) -> str | None:
    """The inputs hash recorded in a generated file's header, or None."""
    return staleness.recorded_hash(Path(path))


#: prefix of every external C symbol of generated code (``mgm_<model>_max_real``); the
#: eigen kernel's symbols start with ``mg_`` (csrc/mg_eig.h), so the two sets cannot meet
C_PREFIX = "mgm_"


def c_identifier(name: str) -> str:
    """A C identifier made from a model name (non-word characters become ``_``)."""
    ident = re.sub(r"\W", "_", name, flags=re.ASCII)
    return ident if re.match(r"[A-Za-z_]", ident) else "m_" + ident


def c_prefix(name: str) -> str:
    """Prefix of the generated C functions of model ``name``: ``mgm_<identifier>``."""
    return C_PREFIX + c_identifier(name)


def output_names(name: str, backends=None) -> dict[str, str]:
    """``<backend>/<template>`` -> file name for model ``name``, over every backend."""
    return {key: file for b in _backends(backends) for key, file in b.outputs(name).items()}


def environment(backends=None, folders: Mapping[str, Path] | None = None) -> jinja2.Environment:
    """The one jinja2 environment of code generation, the docs pages and the model files
    modelgen writes (StrictUndefined, no autoescape): template ``<backend>/<file>`` is
    ``<file>`` in that backend's ``templates/`` folder, ``docs/<file>`` a docs-page template
    (``templates/docs/``), ``<prefix>/<file>`` a file of ``folders[prefix]``."""
    loaders = {b.name: jinja2.FileSystemLoader(str(b.folder / "templates")) for b in _backends(backends)}
    loaders["docs"] = jinja2.FileSystemLoader(str(paths.templates_dir() / "docs"))
    loaders.update({prefix: jinja2.FileSystemLoader(str(folder)) for prefix, folder in (folders or {}).items()})
    env = jinja2.Environment(
        loader=jinja2.PrefixLoader(loaders),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        autoescape=False,
    )
    env.filters["pytuple"] = lambda seq: repr(tuple(seq))
    env.filters["tojson"] = json.dumps
    return env


def render(ir, digest: str | Mapping[str, str], backends=None) -> dict[str, str]:
    """Render every template of every backend (or of ``backends``) for ``ir``: file name ->
    text (content-sealed). ``digest``: the inputs hash written into the headers, one for all
    or backend name -> hash (:func:`digests`).

    A function a backend's printer does not know raises sympy's
    ``PrintMethodNotImplementedError`` (a ``NotImplementedError``).
    """
    chosen = _backends(backends)
    env = environment(chosen)
    ident, prefix = c_identifier(ir.name), c_prefix(ir.name)
    texts = {}
    for backend in chosen:
        own = digest if isinstance(digest, str) else digest[backend.name]
        printer = backend.printer()
        fn = {name: statements(f, printer) for name, f in ir.functions.items()}
        for template, file in backend.outputs(ir.name).items():
            context = dict(ir=ir, input_hash=own, header=backend.header(template, own), fn=fn,
                           interface=backend.interface, p=prefix, P=prefix.upper(),
                           guard=f"MODELGEN_{ident.upper()}_H")
            texts[file] = staleness.seal(env.get_template(template).render(**context))
    return texts


def write_files(texts: dict[str, str], out_dir: Path) -> list[Path]:
    """Write each file atomically (temp file + rename); returns the written paths."""
    out_dir = Path(out_dir)
    written = []
    for filename, text in sorted(texts.items()):
        written.append(write_text(out_dir / filename, text, fsync=False))
    return written


def stale_files(name: str, spec_files, out_dir: Path, backends=None) -> list[Path]:
    """Generated files of model ``name`` in ``out_dir`` that are missing or out of date."""
    out = []
    for backend in _backends(backends):
        digest = input_hash(spec_files, backend)
        out += [Path(out_dir) / file for file in backend.outputs(name).values()
                if not staleness.is_current(Path(out_dir) / file, digest)]
    return out
