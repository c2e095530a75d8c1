"""The model files modelgen writes for its FE examples, from TOML templates in ``templates/``.

The text of a written file lives in ``modelgen/fe/templates/<name>`` (``*.toml.j2``: jinja2
with StrictUndefined, so a missing value is an error, not an empty string; ``*.toml``:
plain TOML read as it is); this module only fills in the values a writer computes (matrix
paths, sizes, the region).
"""

from __future__ import annotations

import functools
from pathlib import Path

FOLDER = Path(__file__).parent / "templates"


@functools.lru_cache(maxsize=1)
def _environment():
    import jinja2

    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(FOLDER)), undefined=jinja2.StrictUndefined,
                              keep_trailing_newline=True, autoescape=False)


def render(name: str, **values) -> str:
    """The text of template ``name`` (a ``.toml.j2`` file of :data:`FOLDER`) with ``values``."""
    return _environment().get_template(name).render(**values)


def text(name: str) -> str:
    """The text of the plain TOML file ``name`` of :data:`FOLDER`."""
    return (FOLDER / name).read_text(encoding="utf-8")
