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


walk_spec = importlib.util.spec_from_file_location("options_walk", ROOT / "benchmarks" / "options_walk.py")
options_walk = importlib.util.module_from_spec(walk_spec)
sys.modules.setdefault("options_walk", options_walk)
walk_spec.loader.exec_module(options_walk)


def test_the_options_of_run_study_climb_at_most_three_times_and_are_not_looked_up_by_name():
    """The static walk of ``options`` from run_study (benchmarks/options_walk.py) goes back up a
    layer at most MAX_CLIMBS times; it is a real walk (through the loading, the data, the
    identification, the statistics and the add-ons) and meets one lookup, the study's
    evaluators built in its workspace, and no registry."""
    calls = options_walk.Walk().run()
    n = options_walk.counts(calls)
    assert n["climbs"] <= options_walk.MAX_CLIMBS, [c for c in calls if c.climb]
    assert n["moves"] >= 10 and n["modules"] >= 8 and n["calls"] >= 30
    callees = {c.callee for c in calls}
    assert {"modelgen.uq.addons:run_addons", "modelgen.data.read:open_procedure",
            "modelgen.identify.fit:fit_procedure", "modelgen.uq.bootstrap:bootstrap_p_stable"} <= callees
    assert not any(c.callee.startswith("modelgen.registry:") for c in calls)
    assert n["lookups"] == 1 and "modelgen.workspace:Workspace.evaluator" in callees


def test_the_walk_counts_a_planted_climb_and_not_a_return(tmp_path):
    pkg = tmp_path / "modelgen"
    for sub in ("uq", "data", "report"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "uq" / "study.py").write_text(
        "import functools\nfrom dataclasses import replace\nfrom ..data import low\nfrom ..report import draw\n\n\n"
        "def run_study(options):\n    level = low.level(options.backend)      # down, and its return\n"
        "    opts = replace(options, seed=level)\n    _inner(opts, level)\n    unrelated(level)\n"
        "    step(1, opts)\n\n\n"
        "def _inner(opts, other):\n    draw.figure(style=opts.style)          # up a layer\n\n\n"
        "def unrelated(x):\n    draw.figure(x)\n\n\n"
        "@functools.singledispatch\ndef step(model, opts):\n    return None\n\n\n"
        "@step.register\ndef _(model: int, opts):\n    draw.figure(opts)\n")
    (pkg / "data" / "low.py").write_text("def level(backend):\n    return 1\n")
    (pkg / "report" / "draw.py").write_text("def figure(style=None):\n    return style\n")
    calls = options_walk.Walk(pkg).run()
    assert [(c.caller, c.callee, c.carried, c.move, c.climb) for c in calls] == [
        ("modelgen.uq.study:run_study", "modelgen.data.low:level", ("backend",), True, False),
        ("modelgen.uq.study:run_study", "modelgen.uq.study:_inner", ("opts",), False, False),
        ("modelgen.uq.study:_inner", "modelgen.report.draw:figure", ("style",), True, True),
        ("modelgen.uq.study:run_study", "modelgen.uq.study:step", ("opts",), False, False),
        ("modelgen.uq.study:run_study", "modelgen.uq.study:step.register:29", ("opts",), False, False),
        ("modelgen.uq.study:step.register:29", "modelgen.report.draw:figure", ("style",), True, True)]
