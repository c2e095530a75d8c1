"""Render a model's IR through every backend's jinja2 templates; judge staleness.

Every emitted file starts with a do-not-edit header naming its template and the hash of
its inputs (:mod:`modelgen.staleness`): the model files, the backend templates and the
generator's own source (IR, backends, renderer and the symbolic core). A file is *stale*
when its recorded hash differs from the current inputs; checking needs no symbolic work,
only file reads.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import jinja2

from .. import paths, staleness
from ..runtime.atomic import write_text
from .backends import all_backends, statements

_PACKAGE = Path(__file__).resolve().parent.parent
#: generator source files (relative to the package) that are inputs of every emitted file
_GENERATOR_SOURCES = ("codegen/ir.py", "codegen/render.py", "codegen/backends",
                      "symbolic/derive.py", "symbolic/expressions.py", "symbolic/spec.py")


def _sources(rel: str) -> list[Path]:
    path = _PACKAGE / rel
    if path.is_dir():
        return sorted(p for p in path.rglob("*.py") if "__pycache__" not in p.parts)
    return [path] if path.is_file() else []


def input_hash(spec_files) -> str:
    """sha256 (hex) over model files, templates and generator source, in a fixed order."""
    parts = [("model:" + Path(path).name, Path(path)) for path in spec_files]
    root = paths.templates_dir()
    folders = sorted({template.split("/")[0] for backend in all_backends().values() for template in backend.templates})
    for folder in folders:
        for path in sorted((root / folder).rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                parts.append(("template:" + path.relative_to(root).as_posix(), path))
    for rel in _GENERATOR_SOURCES:
        parts += [("generator:" + p.relative_to(_PACKAGE).as_posix(), p) for p in _sources(rel)]
    return staleness.inputs_hash(parts)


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


def output_names(name: str) -> dict[str, str]:
    """template -> file name for model ``name``, over every backend."""
    return {template: pattern.format(name=name)
            for backend in all_backends().values() for template, pattern in backend.templates.items()}


def environment() -> jinja2.Environment:
    """The one jinja2 environment of code generation (StrictUndefined, no autoescape)."""
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(paths.templates_dir())),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        autoescape=False,
    )
    env.filters["pytuple"] = lambda seq: repr(tuple(seq))
    env.filters["tojson"] = json.dumps
    return env


def render(ir, digest: str) -> dict[str, str]:
    """Render every template of every backend for ``ir``: file name -> text (content-sealed).

    A function a backend's printer does not know raises sympy's
    ``PrintMethodNotImplementedError`` (a ``NotImplementedError``).
    """
    env = environment()
    ident, prefix = c_identifier(ir.name), c_prefix(ir.name)
    texts = {}
    for backend in all_backends().values():
        printer = backend.printer()
        fn = {name: statements(f, printer) for name, f in ir.functions.items()}
        for template, pattern in backend.templates.items():
            context = dict(ir=ir, input_hash=digest, header=backend.header(template, digest), fn=fn,
                           p=prefix, P=prefix.upper(), guard=f"MODELGEN_{ident.upper()}_H")
            texts[pattern.format(name=ir.name)] = staleness.seal(env.get_template(template).render(**context))
    return texts


def write_files(texts: dict[str, str], out_dir: Path) -> list[Path]:
    """Write each file atomically (temp file + rename); returns the written paths."""
    out_dir = Path(out_dir)
    written = []
    for filename, text in sorted(texts.items()):
        written.append(write_text(out_dir / filename, text, fsync=False))
    return written


def stale_files(name: str, spec_files, out_dir: Path) -> list[Path]:
    """Generated files of model ``name`` in ``out_dir`` that are missing or out of date."""
    digest = input_hash(spec_files)
    return [Path(out_dir) / filename for filename in output_names(name).values()
            if not staleness.is_current(Path(out_dir) / filename, digest)]
