"""The model files modelgen writes for its FE examples, from TOML templates in ``templates/``.

The text of a written file lives in ``modelgen/fe/templates/<name>`` (``*.toml.j2``: rendered by the project's
one jinja2 environment, StrictUndefined, so a missing value is an error, not an empty string; ``*.toml``:
plain TOML read as it is); this module only fills in the values a writer computes (matrix
paths, sizes, the region).
"""

from __future__ import annotations

from pathlib import Path

FOLDER = Path(__file__).parent / "templates"


def render(name: str, **values) -> str:
    """The text of template ``name`` (a ``.toml.j2`` file of :data:`FOLDER`) with ``values``,
    through the project's one jinja2 environment (:func:`modelgen.codegen.render.environment`)."""
    from ..codegen.render import environment

    return environment(folders={"fe": FOLDER}).get_template(f"fe/{name}").render(**values)


def text(name: str) -> str:
    """The text of the plain TOML file ``name`` of :data:`FOLDER`."""
    return (FOLDER / name).read_text(encoding="utf-8")
