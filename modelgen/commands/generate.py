"""``modelgen generate [MODEL...] [--check]``: re-emit generated code (and the model docs pages)."""

from __future__ import annotations

import click


@click.command("generate")
@click.argument("models", nargs=-1)
@click.option("--check", is_flag=True,
              help="Do not write; exit 1 naming every generated file that is missing or stale.")
@click.option("--out", "out", type=click.Path(file_okay=False), default=None,
              help="Root folder for <model>/ trees (default: the package's generated/ folder).")
@click.option("--docs-out", "docs_out", type=click.Path(file_okay=False), default=None,
              help="Folder for the <model>.md pages (default: the checkout's docs/models, "
                   "or none when --out is given).")
def command(models, check, out, docs_out):
    """Re-emit generated/<model>/ (NumPy module, C source and header) for MODELS (default: all shipped).

    MODEL is a shipped name or the path of a model file. Without --out, code goes to the
    checkout's generated/ (shipped models) or to the cache (model files, installed
    copies). The docs pages of shipped models are rewritten too.
    """
    from pathlib import Path

    from .. import paths
    from ..codegen import check as check_model
    from ..codegen import generate_model
    from ..codegen.evaluators import cache_folder, is_shipped
    from ..model import shipped_models
    from .options import load_distinct

    names = list(models) or shipped_models()
    loaded = load_distinct(names)

    def folder(model) -> Path:
        # only a checkout's generated/ is written; model files and installed copies use the cache.
        # --check of a shipped model always judges the shipped files (also in an installed copy).
        if out:
            return Path(out) / model.name
        if is_shipped(model) and (check or paths.checkout_root() is not None):
            return paths.generated_dir() / model.name
        return cache_folder(model)

    if not check:  # before any derivation
        _check_targets(loaded, folder, out, docs_out)
    if check:
        stale = [path for model in loaded for path in check_model(model, folder(model))]
        stale += _docs(loaded, out, docs_out, check=True)
        if stale:
            listing = "\n".join(f"  {path}" for path in stale)
            raise click.ClickException(f"stale generated files (run `modelgen generate`):\n{listing}")
        click.echo(f"generated code is up to date for {', '.join(m.name for m in loaded)}")
        return
    for model in loaded:
        for path in generate_model(model, folder(model)):
            click.echo(f"wrote {path}")
    for path in _docs(loaded, out, docs_out, check=False):
        click.echo(f"wrote {path}")


def _check_targets(loaded, folder, out, docs_out) -> None:
    """Folders writable, no file overwritten that modelgen did not generate (before any derivation)."""
    from . import options as opt
    from ..codegen.render import output_names
    from .docs import docs_targets
    from ..runtime.provenance import check_generated_targets

    for folder_option, value in (("--out", out), ("--docs-out", docs_out)):
        if value:
            opt.writable_folder(value, folder_option)
    check_generated_targets([folder(m) / f for m in loaded for f in output_names(m.name).values()], "--out")
    if docs_out or not out:
        check_generated_targets(docs_targets(_docs_models(loaded, docs_out), docs_out), "--docs-out")


def _docs(models, out, docs_out, check: bool) -> list:
    """Docs pages of ``models``: stale ones (``check``) or the ones written.

    Delegates to ``modelgen.modeldocs.write_docs``; with ``--out`` and no
    ``--docs-out`` the docs pages are left alone.
    """
    if out and not docs_out:
        return []
    from ..modeldocs import write_docs

    return list(write_docs(_docs_models(models, docs_out), out_dir=docs_out, check=check) or [])


def _docs_models(models, docs_out) -> list:
    """The models whose docs page is written: all with --docs-out, else the shipped ones."""
    from ..codegen.evaluators import is_shipped

    return list(models) if docs_out else [model for model in models if is_shipped(model)]
