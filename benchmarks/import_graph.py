"""The import graph of modelgen: circles and imports that run back up the layers.

Every ``import`` / ``from ... import`` of a modelgen module, at module level and inside
functions alike (an import moved into a function to dodge a circle is still an arrow), is
read with :mod:`ast` (imports under ``if TYPE_CHECKING:`` are not arrows at run time and
are left out). ``from pkg import name`` is an arrow to the module ``pkg.name`` when that is a
module, else to ``pkg``.

Layers, lowest first (:data:`LAYERS`; a module's layer is that of its longest matching
prefix): a module may import its own layer and the layers below it; an import of a higher
layer is an arrow back up.

====  ==========================  =====================================================
rank  layer                       modules
====  ==========================  =====================================================
0     runtime                     ``runtime``, ``errors``, ``paths``, ``staleness``; the
                                  shipped files (``models``, ``profiles``)
1     symbolic / codegen          models and their evaluators: ``symbolic``, ``codegen``,
                                  ``lawsim``, ``parameters``, ``evaluator``, ``reference``,
                                  ``model``, ``workspace``, ``modeldocs``,
                                  and the matrix model of ``fe`` (spec, matrices, system,
                                  CEA, sparse and reduced evaluators)
2     data                        ``data``
3     identify                    ``identify``
4     uq / fe                     ``uq`` and the FE study (``fe.study``, ``fe.stability``,
                                  ``fe.example``, ``fe.m0``)
5     report                      ``report``, ``docnumbers``
6     commands / cli              ``commands``, ``cli``, ``__main__``, ``modelgen``
                                  (the package: the public API re-exports every layer)
====  ==========================  =====================================================

Run ``python benchmarks/import_graph.py`` (``--list`` prints every arrow back up and every
circle's members; ``--root OTHER/modelgen`` reads another checkout);
``tests/test_import_graph.py`` holds the project to no circle and at most :data:`MAX_UP`
arrows back up.
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "modelgen"

#: (module prefix, layer rank); the longest matching prefix decides
LAYERS: dict[str, int] = {
    "modelgen": 6, "modelgen.__main__": 6, "modelgen.cli": 6, "modelgen.commands": 6,
    "modelgen.report": 5, "modelgen.docnumbers": 5,
    "modelgen.uq": 4, "modelgen.fe.study": 4, "modelgen.fe.stability": 4, "modelgen.fe.example": 4,
    "modelgen.fe.m0": 4,
    "modelgen.identify": 3,
    "modelgen.data": 2,
    "modelgen.symbolic": 1, "modelgen.codegen": 1, "modelgen.lawsim": 1, "modelgen.parameters": 1,
    "modelgen.evaluator": 1, "modelgen.reference": 1, "modelgen.model": 1,
    "modelgen.workspace": 1,
    "modelgen.modeldocs": 1, "modelgen.fe": 1,
    "modelgen.runtime": 0, "modelgen.errors": 0, "modelgen.paths": 0, "modelgen.staleness": 0,
    "modelgen.models": 0, "modelgen.profiles": 0,
    # where two modules stood before modelgen/runtime/ held them (to measure an older checkout with --root)
    "modelgen.atomic": 0, "modelgen.provenance": 0,
}
NAMES = {0: "runtime", 1: "symbolic/codegen", 2: "data", 3: "identify", 4: "uq/fe", 5: "report", 6: "commands/cli"}

#: arrows back up the layers the project allows
MAX_UP = 2


@dataclass(frozen=True)
class Arrow:
    source: str
    target: str
    line: int
    in_function: bool


@dataclass
class Graph:
    modules: dict[str, Path]
    arrows: list[Arrow] = field(default_factory=list)

    def edges(self) -> dict[str, set[str]]:
        out: dict[str, set[str]] = {m: set() for m in self.modules}
        for a in self.arrows:
            if a.target != a.source:
                out[a.source].add(a.target)
        return out


def module_names(root: Path = ROOT) -> dict[str, Path]:
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _package(name: str, path: Path) -> str:
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


def _type_checking(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


#: the nodes an import statement can stand in: statements and the clauses of ``try`` and ``match``
#: (an expression holds no statement, so the walk does not enter one)
_HOLDERS = (ast.stmt, ast.excepthandler, ast.match_case)


def _imports(tree: ast.AST):
    """(node, in_function) for every import, skipping ``if TYPE_CHECKING:`` blocks."""
    stack = [(tree, False)]
    while stack:
        node, inside = stack.pop()
        for child in ast.iter_child_nodes(node):
            if not isinstance(child, _HOLDERS) or _type_checking(child):
                continue
            if isinstance(child, ast.Import | ast.ImportFrom):
                yield child, inside
            stack.append((child, inside or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)))


def _targets(node, package: str, modules: dict[str, Path]) -> list[str]:
    if isinstance(node, ast.Import):
        return [_known(alias.name, modules) for alias in node.names]
    if node.level:
        base = package.split(".")
        base = base[:len(base) - (node.level - 1)]
        stem = ".".join(base + ([node.module] if node.module else []))
    else:
        stem = node.module or ""
    out = []
    for alias in node.names:
        sub = f"{stem}.{alias.name}"
        out.append(sub if sub in modules else _known(stem, modules))
    return out


def _known(name: str, modules: dict[str, Path]) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


#: path -> ((mtime_ns, size), tree) of every module :func:`parse` read in this process
_TREES: dict[Path, tuple[tuple[int, int], ast.Module]] = {}


def parse(path: Path) -> ast.Module:
    """The module at ``path`` parsed, once per process while the file stays the same (the
    graph and ``options_walk.py`` read the same files; neither changes a tree)."""
    st = path.stat()
    stamp = (st.st_mtime_ns, st.st_size)
    hit = _TREES.get(path)
    if hit is None or hit[0] != stamp:
        hit = _TREES[path] = (stamp, ast.parse(path.read_text(), filename=str(path)))
    return hit[1]


def build(root: Path = ROOT) -> Graph:
    modules = module_names(root)
    graph = Graph(modules)
    seen: set[Arrow] = set()
    for name, path in modules.items():
        package = _package(name, path)
        for node, inside in _imports(parse(path)):
            for target in _targets(node, package, modules):
                arrow = Arrow(name, target, node.lineno, inside)
                if target is not None and target.startswith(root.name) and arrow not in seen:
                    seen.add(arrow)
                    graph.arrows.append(arrow)
    return graph


def layer(module: str) -> int:
    best = max((p for p in LAYERS if module == p or module.startswith(p + ".")), key=len)
    return LAYERS[best]


def _pop_component(stack: list[str], on_stack: set[str], root: str) -> list[str]:
    """Pop the strongly connected component whose root is ROOT off Tarjan's stack (ROOT last)."""
    component = []
    while True:
        member = stack.pop()
        on_stack.discard(member)
        component.append(member)
        if member == root:
            return component


def circles(graph: Graph) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    edges = graph.edges()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out = []
    counter = 0
    for start in edges:
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, it = work[-1]
            for nxt in it:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(edges[nxt]))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = _pop_component(stack, on_stack, node)
                    if len(component) > 1:
                        out.append(sorted(component))
    return sorted(out)


def upward(graph: Graph) -> list[Arrow]:
    """Imports from a lower layer to a higher one."""
    return [a for a in graph.arrows if layer(a.target) > layer(a.source)]


def summary(graph: Graph) -> dict:
    up = upward(graph)
    return {"modules": len(graph.modules), "imports": len(graph.arrows),
            "in_functions": sum(a.in_function for a in graph.arrows),
            "circles": circles(graph), "upward": up}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--list", action="store_true", help="print every arrow back up and every circle")
    parser.add_argument("--root", type=Path, default=ROOT,
                        help="the modelgen package folder to read (default: this checkout's)")
    args = parser.parse_args(argv)
    s = summary(build(args.root))
    print(f"{s['modules']} modules, {s['imports']} imports of modelgen modules ({s['in_functions']} inside "
          f"functions); {len(s['circles'])} circle(s) ({sum(map(len, s['circles']))} modules); "
          f"{len(s['upward'])} import(s) back up a layer (allowed: {MAX_UP})")
    if args.list:
        for c in s["circles"]:
            print("circle:", " ".join(c))
        for a in s["upward"]:
            where = "function" if a.in_function else "module"
            print(f"up: {a.source}:{a.line} ({NAMES[layer(a.source)]}) -> {a.target} ({NAMES[layer(a.target)]}) "
                  f"[{where} level]")
    return 0 if not s["circles"] and len(s["upward"]) <= MAX_UP else 1


if __name__ == "__main__":
    sys.exit(main())
