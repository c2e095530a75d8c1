"""Code generation: one intermediate form, NumPy and C backends, build cache, evaluators.

``generate_model(model, out_dir)`` renders the model's templates into ``out_dir``;
``check(model, out_dir)`` lists the files there that are missing or stale.
"""

from __future__ import annotations

from pathlib import Path


def generate_model(model, out_dir) -> list[Path]:
    """Derive (if needed), build the IR, render and write ``out_dir/<files>``."""
    from ..errors import ModelFileError
    from .ir import build_ir
    from .render import input_hash, render, write_files

    digest = input_hash(model.spec.files)
    try:
        texts = render(build_ir(model.symbolic), digest)
    except NotImplementedError as exc:  # a function the printers cannot emit
        raise ModelFileError(f"cannot generate code: {str(exc).splitlines()[0]}", source=str(model.path)) from None
    return write_files(texts, Path(out_dir))


def check(model, out_dir) -> list[Path]:
    """Generated files of ``model`` in ``out_dir`` that are missing or out of date."""
    from .render import stale_files

    return stale_files(model.name, model.spec.files, Path(out_dir))


__all__ = ["generate_model", "check"]
