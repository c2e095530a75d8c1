"""The import graph (benchmarks/import_graph.py): no circle, at most MAX_UP imports back up a
layer; and the check itself finds a circle and an upward import where they are."""

import functools
import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("import_graph", ROOT / "benchmarks" / "import_graph.py")
graph = importlib.util.module_from_spec(spec)
sys.modules.setdefault("import_graph", graph)
spec.loader.exec_module(graph)


@functools.lru_cache(maxsize=1)
def _package_graph():
    """The package's import graph, built once for the tests that read it (1.3 s each)."""
    return graph.build()


def test_no_circle_and_few_imports_back_up():
    s = graph.summary(_package_graph())
    assert s["circles"] == []
    assert len(s["upward"]) <= graph.MAX_UP, [(a.source, a.line, a.target) for a in s["upward"]]
    assert s["modules"] > 100 and s["in_functions"] > 0     # function-level imports are read too


def test_every_module_has_a_layer_and_infrastructure_is_lowest():
    for name in _package_graph().modules:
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


def test_the_options_of_run_study_climb_back_at_most_max_climbs_times_and_never_call_up():
    """The static walk of ``options`` from run_study (benchmarks/options_walk.py), counted the
    issue's way (a return to a higher layer counts when the caller goes on), climbs back at
    most MAX_CLIMBS times and never calls from a lower layer into a higher one; it is a real
    walk (through the plan, the loading, the data, the identification, the statistics and the
    add-ons) and meets three lookups, each by the study's plan or its models stage in its
    workspace, and no registry."""
    calls = options_walk.Walk().run()
    n = options_walk.counts(calls)
    assert n["climbs"] <= options_walk.MAX_CLIMBS, [(c.caller, c.callee) for c in calls if c.climb]
    assert n["upward"] == 0, [c for c in calls if c.upward]
    assert n["moves"] >= 100 and n["modules"] >= 30 and n["calls"] >= 300
    callees = {c.callee for c in calls}
    assert {"modelgen.uq.plan:plan_study", "modelgen.model:load_model", "modelgen.uq.addons:run_addons",
            "modelgen.data.read:open_procedure", "modelgen.identify.fit:fit_procedure",
            "modelgen.uq.bootstrap:bootstrap_p_stable"} <= callees
    assert not any(c.callee.startswith("modelgen.registry:") for c in calls)
    lookups = [(c.caller, c.callee) for c in calls
               if c.callee.startswith(options_walk.LOOKUPS) and not c.caller.startswith(options_walk.LOOKUPS)]
    assert lookups == [("modelgen.uq.plan:_load", "modelgen.workspace:Workspace.model"),
                       ("modelgen.uq.study:prepare_evaluator", "modelgen.workspace:Workspace.evaluator")]


def test_the_walk_counts_a_return_to_a_higher_layer_as_a_climb(tmp_path):
    """Counted the issue's way: ``run_study`` goes down to ``data.low`` and then on to its own
    ``_inner``: one climb back (no call up); ``_inner`` calls up into ``report``: a climb and a
    call up. A call's result, and what a loop takes apart, carry the options on."""
    pkg = tmp_path / "modelgen"
    for sub in ("uq", "data", "report"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "uq" / "study.py").write_text(
        "import functools\nfrom dataclasses import replace\nfrom ..data import low\nfrom ..report import draw\n\n\n"
        "def run_study(options):\n    level = low.level(options.backend)      # down\n"
        "    opts = replace(options, seed=1)\n    _inner(opts)                           # back up: a climb\n"
        "    unrelated(2)                           # carries nothing: not followed\n"
        "    for name in options.models:\n        step(name, opts)\n    return level\n\n\n"
        "def _inner(opts):\n    draw.figure(style=opts.style)          # a call up a layer\n\n\n"
        "def unrelated(x):\n    draw.figure(x)\n\n\n"
        "@functools.singledispatch\ndef step(model, opts):\n    return low.level(model)\n\n\n"
        "@step.register\ndef _(model: int, opts):\n    draw.figure(opts)\n")
    (pkg / "data" / "low.py").write_text("def level(backend):\n    return 1\n")
    (pkg / "report" / "draw.py").write_text("def figure(style=None):\n    return style\n")
    calls = options_walk.Walk(pkg).run()
    study, low, draw = "modelgen.uq.study", "modelgen.data.low:level", "modelgen.report.draw:figure"
    assert [(c.caller, c.callee, c.carried, c.move, c.climb, c.upward) for c in calls] == [
        (f"{study}:run_study", low, ("backend",), True, False, False),
        (f"{study}:run_study", f"{study}:_inner", ("opts",), True, True, False),        # the return counts
        (f"{study}:_inner", draw, ("style",), True, True, True),
        (f"{study}:run_study", f"{study}:step", ("model", "opts"), True, False, False),  # report -> uq: down
        (f"{study}:step", low, ("backend",), True, False, False),
        (f"{study}:run_study", f"{study}:step.register:31", ("model", "opts"), True, True, False),
        (f"{study}:step.register:31", draw, ("style",), True, True, True)]
    assert options_walk.counts(calls)["climbs"] == 4 and options_walk.counts(calls)["upward"] == 2
