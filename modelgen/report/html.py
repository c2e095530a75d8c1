"""The self-contained HTML report: figures embedded as base64 PNG, no external files.

:func:`render` fills ``templates/report/report.html.j2`` (jinja2, autoescaped) from the
study summary (the dict written to summary.json), the figures and the model equations.
"""

from __future__ import annotations

import base64
import contextlib
from dataclasses import dataclass

import jinja2

from ..paths import cache_dir, templates_dir


@dataclass(frozen=True)
class FigureItem:
    """One figure of the report: file name (``name.png``), title, caption, PNG bytes and the
    report section it belongs to (``"figures"``: the figures section; ``"similarity"``: the
    section on the operating point and the similarity)."""

    name: str
    title: str
    caption: str
    png: bytes
    section: str = "figures"

    @property
    def data_uri(self) -> str:
        return "data:image/png;base64," + base64.b64encode(self.png).decode("ascii")


def _as_float(value) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return None if v != v else v


def _pct(value, digits: int = 1) -> str:
    """A probability in per cent ("–" for a missing value)."""
    v = _as_float(value)
    return "–" if v is None else f"{100.0 * v:.{digits}f} %"


def _pp(value, digits: int = 1) -> str:
    """A difference of probabilities in percentage points."""
    v = _as_float(value)
    return "–" if v is None else f"{100.0 * v:.{digits}f} percentage points"


def _num(value, digits: int = 4) -> str:
    """A number with ``digits`` significant digits ("–" for a missing value)."""
    v = _as_float(value)
    return "–" if v is None else f"{v:.{digits}g}"


class _CompiledTemplates(jinja2.FileSystemBytecodeCache):
    """The report template compiled once per cache (``templates/`` in the cache folder):
    jinja2 keys an entry by the template's name and file and keeps it only while the
    checksum of the template's source and the Python version match; loading it takes 1 ms
    of CPU where compiling ``report.html.j2`` takes 127 ms, in every process that writes a
    report. An entry that cannot be read or written is compiled again, never an error."""

    def load_bytecode(self, bucket) -> None:
        try:
            super().load_bytecode(bucket)
        except Exception:       # a damaged entry (jinja2 checks the header, not the rest): compiled again
            bucket.reset()

    def dump_bytecode(self, bucket) -> None:
        with contextlib.suppress(OSError):
            super().dump_bytecode(bucket)


def _template_cache() -> _CompiledTemplates | None:
    folder = cache_dir() / "templates"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return _CompiledTemplates(str(folder))


def environment() -> jinja2.Environment:
    """The jinja2 environment of the report templates, with ``pct`` and ``num`` filters
    (compiled templates cached, :class:`_CompiledTemplates`)."""
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(templates_dir() / "report")),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        bytecode_cache=_template_cache(),
    )
    env.filters["pct"] = _pct
    env.filters["num"] = _num
    env.filters["pp"] = _pp
    return env


def render(summary: dict, figures: list[FigureItem], equations: dict[str, list[tuple[str, str]]],
           labels: dict[str, str], failures: list[dict] | None = None,
           coefficients: dict[str, str] | None = None) -> str:
    """The report as one HTML string.

    ``summary``: the summary.json dict; ``figures``: in display order; ``equations``:
    model name -> [(title, preformatted text)]; ``labels``: model name -> display label;
    ``failures``: rows {"model", "application", "reason"} of excluded applications;
    ``coefficients``: model name -> the name of its coefficient among the law's outputs
    (default ``mu``: a law whose coefficient is a state ``z`` has the band ``z``).
    """
    template = environment().get_template("report.html.j2")
    return template.render(summary=summary, figures=figures, equations=equations,
                           labels=labels, failures=failures or [], undetermined=undetermined(summary),
                           coefficients=coefficients or {})


def undetermined(summary: dict) -> set[str]:
    """The models whose P(stable) is not determined (a minority of usable applications): the
    report prints no P(stable) of theirs, in no table or sweep, only that it is not determined."""
    return {name for name, r in summary.get("results", {}).items()
            if (r.get("p_stable") or {}).get("determined", True) is False}
