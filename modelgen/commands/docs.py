"""``modelgen docs [MODEL...] [--out DIR] [--check]``: the derived-equations page of each model.

The rendering lives in :mod:`modelgen.modeldocs`.
"""

from __future__ import annotations

from pathlib import Path

import click


def docs_targets(models, out_dir=None) -> list[Path]:
    """The pages ``write_docs`` would write (none without a checkout and ``out_dir``)."""
    from .. import paths

    out_dir = out_dir if out_dir is not None else paths.docs_models_dir()
    return [] if out_dir is None else [Path(out_dir) / f"{model.name}.md" for model in models]


@click.command("docs")
@click.argument("models", nargs=-1)
@click.option("--out", "out", type=click.Path(file_okay=False), default=None,
              help="Folder for <model>.md (default: docs/models of the checkout, else ./docs/models).")
@click.option("--check", is_flag=True, help="Do not write; exit 1 naming every page that is missing or stale.")
def command(models, out, check):
    """Render the derived-equations page of MODELS (names or .toml paths; default: all shipped)."""
    from ..model import shipped_models
    from ..modeldocs import default_out_dir, write_docs
    from . import options as opt

    loaded = opt.load_distinct(models or shipped_models())
    out_dir = Path(out) if out else default_out_dir()
    if not check:
        from ..runtime.provenance import check_generated_targets

        opt.writable_folder(out_dir)  # before any derivation
        check_generated_targets(docs_targets(loaded, out_dir), "--out")
    paths = write_docs(loaded, out_dir, check=check)
    if check:
        if paths:
            click.echo("stale docs pages (run `modelgen docs`):", err=True)
            for path in paths:
                click.echo(f"  {path}", err=True)
            raise click.exceptions.Exit(1)
        click.echo(f"docs pages are up to date for {', '.join(m.name for m in loaded)}")
        return
    for path in paths:
        click.echo(f"wrote {path}")
