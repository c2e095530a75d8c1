"""Generic code names no shipped model's symbol: model facts live in the model files.

Every symbol declared in ``modelgen/models/*.toml`` (parameters, coordinates, contact
quantities, definitions, algebraic coordinates, states, inputs) is searched for as a
string literal in the package source outside ``modelgen/models/``; a hit means a model
fact moved back into generic code.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import modelgen

PACKAGE = Path(modelgen.__file__).parent

#: strings that are also generic words of the package, with where and why they occur
ALLOWED = {
    "mu": "the documented measurement column of the COF (data/read.py) and the default column the "
          "coefficient is compared with",
    "alpha": "the alpha-levels of the fuzzy numbers in summary.json (contract of docs/study.md)",
}
#: modules exempt as a whole, with the reason
EXEMPT = {
    "modeldocs.py": "the docs page's line-by-line comparison with the paper's printed eqs. (4), (6)-(17) of "
                    "the Hoffmann/Ostermeyer model is about that paper, not a fact the pipeline uses",
}


def shipped_symbols() -> set[str]:
    names = set()
    for path in (PACKAGE / "models").glob("*.toml"):
        doc = tomllib.loads(path.read_text())
        for table in ("parameters", "definitions", "coordinates", "contact", "algebraic", "states"):
            names |= set(doc.get(table, {}))
        names |= set(doc.get("law", {}).get("inputs", []))
    return names


def literals(path: Path):
    """String literals of a module, without f-string format specs (``:g``)."""
    tree = ast.parse(path.read_text())
    specs = {id(c) for node in ast.walk(tree) if isinstance(node, ast.FormattedValue) and node.format_spec
             for c in ast.walk(node.format_spec)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in specs:
            yield node.lineno, node.value


def test_no_shipped_symbol_in_generic_code():
    # one-letter symbols (m, k, g, a, b) are too generic to search for (colours, file modes)
    symbols = {s for s in shipped_symbols() - set(ALLOWED) if len(s) > 1}
    assert {"k2", "x2", "T_p", "beta", "v_s", "theta", "kp"} <= symbols
    hits = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel.startswith(("models/", "generated/")) or rel in EXEMPT:
            continue
        for line, value in literals(path):
            if value in symbols:
                hits.append(f"{rel}:{line}: {value!r}")
    assert not hits, "model symbols in generic code:\n" + "\n".join(hits)
