"""The import graph (benchmarks/import_graph.py): no circle, at most MAX_UP imports back up a
layer; and the check itself finds a circle and an upward import where they are."""

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("import_graph", ROOT / "benchmarks" / "import_graph.py")
graph = importlib.util.module_from_spec(spec)
sys.modules.setdefault("import_graph", graph)
spec.loader.exec_module(graph)


def test_no_circle_and_few_imports_back_up():
    s = graph.summary(graph.build())
    assert s["circles"] == []
    assert len(s["upward"]) <= graph.MAX_UP, [(a.source, a.line, a.target) for a in s["upward"]]
    assert s["modules"] > 100 and s["in_functions"] > 0     # function-level imports are read too


def test_every_module_has_a_layer_and_infrastructure_is_lowest():
    for name in graph.build().modules:
        assert graph.layer(name) in graph.NAMES
    assert graph.layer("modelgen.runtime.executor") == 0 < graph.layer("modelgen.identify.fit")
    assert graph.layer("modelgen.fe.study") == graph.layer("modelgen.uq.study")
    assert graph.layer("modelgen.commands.run") == max(graph.NAMES)


def test_the_check_finds_a_planted_circle_and_upward_import(tmp_path):
    pkg = tmp_path / "modelgen"
    (pkg / "runtime").mkdir(parents=True)
    (pkg / "uq").mkdir()
    for init in (pkg, pkg / "runtime", pkg / "uq"):
        (init / "__init__.py").write_text("")
    (pkg / "runtime" / "a.py").write_text("def f():\n    from ..uq import b\n")       # up, inside a function
    (pkg / "uq" / "b.py").write_text("from ..runtime import a\nfrom . import c\n")
    (pkg / "uq" / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                     "    from . import b\nfrom .b import x\n")        # c -> b at run time
    g = graph.build(pkg)
    assert graph.circles(g) == [["modelgen.runtime.a", "modelgen.uq.b", "modelgen.uq.c"]]
    up = graph.upward(g)
    assert [(a.source, a.target, a.in_function) for a in up] == [("modelgen.runtime.a", "modelgen.uq.b", True)]


def test_no_model_kind_switch_outside_the_two_model_implementations():
    """Matrix and symbolic models differ by dispatch on their class (functools.singledispatch
    in the step that needs it), never by comparing a model's ``kind`` string."""
    import re
    from pathlib import Path

    import modelgen

    switch = re.compile(r"""getattr\([^)]*["']kind["']|\.kind\s*[!=]=\s*["']matrices["']""")
    root = Path(modelgen.__file__).parent
    allowed = {root / "model.py", root / "fe" / "model.py", root / "fe" / "spec.py"}
    found = [f"{p.relative_to(root)}:{n}" for p in sorted(root.rglob("*.py")) if p not in allowed
             for n, line in enumerate(p.read_text().splitlines(), 1) if switch.search(line)]
    assert found == []
