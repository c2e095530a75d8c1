"""Code generation: one intermediate form, discovered backends (``backends/<name>/``), build cache, evaluators.

``generate_model(model, out_dir)`` renders the model's templates into ``out_dir``;
``check(model, out_dir)`` lists the files there that are missing or stale.
"""

from __future__ import annotations

from pathlib import Path


def generate_model(model, out_dir, backends=None) -> list[Path]:
    """Derive (if needed), build the IR, render and write ``out_dir/<files>`` (every
    discovered backend, or the :class:`~modelgen.codegen.backend.Backend` objects given)."""
    from ..errors import ModelFileError
    from .ir import build_ir
    from .render import digests, render, write_files

    try:
        texts = render(build_ir(model.symbolic), digests(model.spec.files, backends), backends)
    except NotImplementedError as exc:  # a function the printers cannot emit
        raise ModelFileError(f"cannot generate code: {str(exc).splitlines()[0]}", source=str(model.path)) from None
    return write_files(texts, Path(out_dir))


def check(model, out_dir) -> list[Path]:
    """Generated files of ``model`` in ``out_dir`` that are missing or out of date."""
    from .render import stale_files

    return stale_files(model.name, model.spec.files, Path(out_dir))


__all__ = ["generate_model", "check"]
