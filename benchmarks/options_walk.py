"""Where a study's options travel: a static walk of the calls from ``run_study``.

Starting at :func:`modelgen.uq.study.run_study` with its parameter ``options``, the walk
reads every function's source with :mod:`ast` and follows each call that passes
``options`` or a value taken from it into a modelgen function: the callee's parameters
that receive such a value are followed in turn. A value taken from the options is
``options.backend``, ``options.models[0]``, ``replace(options, ...)``, what a call that
receives one returns (``plan = plan_study(options)``, ``n = len(options.models)``), each
element of one a ``for`` or a comprehension takes apart, and the matching element of a
tuple assignment (``a, b = options.seed, 1`` carries ``a``). Callees are resolved
from the names the caller's module defines and imports (``from .x import f``, ``from . import
x`` then ``x.f``, ``import modelgen.x as y``), a class call to its ``__init__`` and
``self.f`` to the enclosing class, a call of a ``functools.singledispatch`` function to
each of its implementations registered in its module, ``obj.f`` to the class ``obj`` is
annotated with; a call on any other object (``executor.map``,
``ms.evaluator.max_real``) is not followed: the walk cannot know its class.

The walk is a trip: its calls in the order the code is written, a callee's calls before
the caller's next one (each function is entered once per set of followed parameters; a
call into one already entered is still a step of the trip). Counted, per call:

* a **move**: the call goes to a module other than the one the trip stands in (the last
  module entered, which after a return is the deepest one the previous call reached);
* a **climb**: the call goes to a module of a higher layer than the one the trip stands in
  (layers of ``benchmarks/import_graph.py``). So a return counts when the caller then
  goes on: ``run`` calling ``load`` (which reads a file in a lower layer) and then its own
  ``summarise`` climbs back up once;
* an **upward call**: the call itself goes from a module of a lower layer into a higher
  one (a lower layer that calls back up; a return is not one);
* a **lookup**: a call from another module into the one that turns a name back into a
  model or an evaluator (``modelgen.workspace``).

Run ``python benchmarks/options_walk.py`` (``--root OTHER/modelgen`` reads another
checkout, ``--quiet`` prints the counts only); ``tests/test_import_graph.py`` holds the
walk to at most :data:`MAX_CLIMBS` climbs and no upward call, and checks that it found a
walk at all.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import sys
from dataclasses import dataclass, field
from pathlib import Path

_HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("import_graph", _HERE / "import_graph.py")
graph = sys.modules.get("import_graph") or importlib.util.module_from_spec(_spec)
if "import_graph" not in sys.modules:
    sys.modules["import_graph"] = graph
    _spec.loader.exec_module(graph)

START = ("modelgen.uq.study", "run_study", ("options",))
#: climbs back up a layer (returns counted) the project allows on the options' way: the
#: number measured now, so that it cannot grow unnoticed (issue 20 asks for 3; not met:
#: each stage of the study that calls a helper of a lower layer and then goes on counts one;
#: 24 since the data and identification stages read the laws' sympy-free facts from
#: ``lawsim.facts``, a lower layer, where they read a sympy attribute before)
MAX_CLIMBS = 24


@dataclass
class Module:
    """One module's functions (``name`` or ``Class.name`` -> def), classes and imported names."""

    name: str
    functions: dict = field(default_factory=dict)
    classes: set = field(default_factory=set)
    imports: dict = field(default_factory=dict)     # local name -> (module, attribute or None)
    variants: dict = field(default_factory=dict)    # singledispatch function -> its registered implementations


@dataclass(frozen=True)
class Call:
    caller: str          # module:function
    callee: str
    line: int
    depth: int
    carried: tuple       # the callee's parameters that receive the options (or values from them)
    move: bool           # to another module than the one the trip stands in
    climb: bool          # to a higher layer than the one the trip stands in (a return counts)
    upward: bool = False  # from the caller's module into a higher layer


def _read(name: str, path: Path, modules: dict) -> Module:
    tree = graph.parse(path)
    out = Module(name)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            base = _registered(node)
            key = node.name if base is None or node.name != "_" else f"{base}.register:{node.lineno}"
            out.functions[key] = node
            if base is not None:
                out.variants.setdefault(base, []).append(key)
        elif isinstance(node, ast.ClassDef):
            out.classes.add(node.name)
            for item in node.body:
                if isinstance(item, ast.FunctionDef | ast.AsyncFunctionDef):
                    out.functions[f"{node.name}.{item.name}"] = item
    out.imports = _imported(tree, package, modules)
    return out


def _registered(fn: ast.AST) -> str | None:
    """The singledispatch function ``fn`` is registered with (``@name.register``), or None."""
    for d in fn.decorator_list:
        d = d.func if isinstance(d, ast.Call) else d
        if isinstance(d, ast.Attribute) and d.attr == "register" and isinstance(d.value, ast.Name):
            return d.value.id
    return None


def _imported(tree: ast.AST, package: str, modules: dict) -> dict:
    """Local name -> (module, None) or (module, attribute) of every import in a module (at
    module level and in functions alike)."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                out[alias.asname or alias.name.split(".")[0]] = (alias.name if alias.asname else
                                                                 alias.name.split(".")[0], None)
        elif isinstance(node, ast.ImportFrom):
            stem = _stem(node, package)
            for alias in node.names:
                sub = f"{stem}.{alias.name}"
                out[alias.asname or alias.name] = (sub, None) if sub in modules else (stem, alias.name)
    return out


def _stem(node: ast.ImportFrom, package: str) -> str:
    if not node.level:
        return node.module or ""
    base = package.split(".")
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _taken(expr: ast.AST, names: set) -> bool:
    """Whether ``expr`` is a carrier itself or a value taken from one: ``options``,
    ``options.fe.values``, ``options.models[0]``, ``replace(options, ...)``, ``f(options)``."""
    while isinstance(expr, ast.Attribute | ast.Subscript | ast.Starred):
        expr = expr.value
    if isinstance(expr, ast.Call):
        return any(_taken(a, names) for a in expr.args) or any(_taken(k.value, names) for k in expr.keywords) \
            or (isinstance(expr.func, ast.Attribute) and _taken(expr.func.value, names))
    return isinstance(expr, ast.Name) and expr.id in names


def _targets(target: ast.AST) -> list[str]:
    return [n.id for n in ast.walk(target) if isinstance(n, ast.Name)]


def _bound(target: ast.AST, value: ast.AST, names: set) -> list[str]:
    """The names of ``target = value`` that ``value`` carries: a tuple assigned a tuple of
    the same length element by element, else every name when the value is taken."""
    if isinstance(target, ast.Tuple | ast.List) and isinstance(value, ast.Tuple | ast.List) \
            and len(target.elts) == len(value.elts):
        return [n for t, v in zip(target.elts, value.elts) for n in _bound(t, v, names)]
    return _targets(target) if _taken(value, names) else []


def _bindings(node: ast.AST, names: set) -> list[str]:
    """The names one statement or comprehension binds to a carrier."""
    if isinstance(node, ast.Assign):
        return [n for t in node.targets for n in _bound(t, node.value, names)]
    if isinstance(node, ast.AnnAssign | ast.NamedExpr) and node.value is not None:
        return _bound(node.target, node.value, names)
    if isinstance(node, ast.For | ast.comprehension):
        return _targets(node.target) if _taken(node.iter, names) else []
    if isinstance(node, ast.withitem) and node.optional_vars is not None:
        return _targets(node.optional_vars) if _taken(node.context_expr, names) else []
    return []


def _carriers(fn: ast.AST, params: set) -> set:
    """The names in ``fn`` bound to the options or to a value taken from them (to a fixed point)."""
    names = set(params)
    while True:
        before = len(names)
        for node in ast.walk(fn):
            names.update(_bindings(node, names))
        if len(names) == before:
            return names


class Walk:
    """The walk over a package folder (see the module doc)."""

    def __init__(self, root: Path = graph.ROOT):
        paths = graph.module_names(root)
        self.modules = {name: _read(name, path, paths) for name, path in paths.items()}
        self.calls: list[Call] = []
        self.unresolved = 0
        self._at = ""            # the module the trip stands in

    def resolve(self, module: str, func: str, call: ast.Call):
        """(module, function) of a call's target in modelgen, or None."""
        f = call.func
        here = self.modules[module]
        if isinstance(f, ast.Name):
            return self._named(module, f.id)
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
            owner = f.value.id
            if owner == "self" and "." in func:
                cls = func.split(".")[0]
                return self._function(module, f"{cls}.{f.attr}")
            typed = self._annotated(module, func, owner)
            if typed is not None:
                return self._function(typed[0], f"{typed[1]}.{f.attr}")
            if owner in here.imports:
                target, attr = here.imports[owner]
                if attr is None and target in self.modules:
                    return self._function(target, f.attr)
                if attr is not None and f"{target}.{attr}" in self.modules:
                    return self._function(f"{target}.{attr}", f.attr)
        return None

    def _annotated(self, module: str, func: str, name: str):
        """(module, class) of a parameter of ``func`` annotated with a modelgen class, or None."""
        fn = self.modules[module].functions.get(func)
        args = fn.args.posonlyargs + fn.args.args + fn.args.kwonlyargs if fn is not None else []
        for a in args:
            if a.arg == name and a.annotation is not None:
                ann = a.annotation
                if isinstance(ann, ast.BinOp):               # Workspace | None
                    ann = ann.left
                if isinstance(ann, ast.Constant) and isinstance(ann.value, str):
                    ann = ast.parse(ann.value.split("|")[0].strip(), mode="eval").body
                if isinstance(ann, ast.Name):
                    found = self._named(module, ann.id)
                    if found is not None and found[1].endswith("__init__"):
                        return found[0], found[1].split(".")[0]
                    if found is not None and found[1] in self.modules[found[0]].classes:
                        return found
        return None

    def _named(self, module: str, name: str, hops: int = 0):
        here = self.modules.get(module)
        if here is None or hops > 4:
            return None
        found = self._function(module, name)
        if found is not None:
            return found
        if name in here.imports:
            target, attr = here.imports[name]
            if attr is not None and target in self.modules:
                return self._named(target, attr, hops + 1)
        return None

    def _function(self, module: str, name: str):
        here = self.modules.get(module)
        if here is None:
            return None
        if name in here.functions:
            return module, name
        if name in here.classes:
            return (module, f"{name}.__init__") if f"{name}.__init__" in here.functions else (module, name)
        return None

    def run(self, start=START) -> list[Call]:
        seen: set = set()
        self._at = start[0]
        self._enter(start[0], start[1], set(start[2]), 0, seen)
        return self.calls

    def _enter(self, module: str, func: str, params: set, depth: int, seen: set) -> None:
        key = (module, func, frozenset(params))
        fn = self.modules[module].functions.get(func)
        if key in seen or fn is None:
            return
        seen.add(key)
        carriers = _carriers(fn, params)
        calls = sorted((n for n in ast.walk(fn) if isinstance(n, ast.Call)), key=lambda n: (n.lineno, n.col_offset))
        for call in calls:
            carried_args = [i for i, a in enumerate(call.args) if _taken(a, carriers)]
            carried_kw = [k.arg for k in call.keywords if k.arg and _taken(k.value, carriers)]
            if not carried_args and not carried_kw:
                continue
            target = self.resolve(module, func, call)
            if target is None:
                self.unresolved += 1
                continue
            variants = self.modules[target[0]].variants.get(target[1], [])   # a singledispatch: each implementation
            for callee in [target, *((target[0], v) for v in variants)]:
                self._call(module, func, call, callee, carried_args, carried_kw, depth, seen)

    def _call(self, module, func, call, target, carried_args, carried_kw, depth, seen) -> None:
        received = self._parameters(target, carried_args, carried_kw)
        if not received:
            return
        move = target[0] != self._at
        climb = graph.layer(target[0]) > graph.layer(self._at)
        upward = graph.layer(target[0]) > graph.layer(module)
        self.calls.append(Call(f"{module}:{func}", f"{target[0]}:{target[1]}", call.lineno, depth,
                               tuple(sorted(received)), move, climb, upward))
        self._at = target[0]
        self._enter(target[0], target[1], received, depth + 1, seen)

    def _parameters(self, target, positional: list[int], keywords: list[str]) -> set:
        fn = self.modules[target[0]].functions.get(target[1])
        if fn is None:
            return set()
        names = [a.arg for a in fn.args.posonlyargs + fn.args.args]
        if "." in target[1] and names and names[0] in ("self", "cls"):
            names = names[1:]
        known = set(names) | {a.arg for a in fn.args.kwonlyargs}
        out = {names[i] for i in positional if i < len(names)}
        out |= {k for k in keywords if k in known}
        return out


#: where a name is turned back into a loaded model or evaluator
LOOKUPS = ("modelgen.workspace:",)


def counts(calls: list[Call]) -> dict:
    """Calls, moves, climbs, upward calls, modules visited and lookups (calls into
    :data:`LOOKUPS`) of a walk."""
    return {"calls": len(calls), "moves": sum(c.move for c in calls), "climbs": sum(c.climb for c in calls),
            "upward": sum(c.upward for c in calls),
            "modules": len({c.callee.split(":")[0] for c in calls} | {c.caller.split(":")[0] for c in calls}),
            "lookups": sum(c.callee.startswith(LOOKUPS) and not c.caller.startswith(LOOKUPS) for c in calls)}


def _short(qualified: str) -> str:
    return qualified.removeprefix("modelgen.")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=graph.ROOT,
                        help="the modelgen package folder to read (default: this checkout's)")
    parser.add_argument("--quiet", action="store_true", help="print the counts only")
    args = parser.parse_args(argv)
    walk = Walk(args.root)
    calls = walk.run()
    if not args.quiet:
        for c in calls:
            mark = " CALL UP" if c.upward else (" CLIMB" if c.climb else (" move" if c.move else ""))
            print(f"{'  ' * c.depth}{_short(c.caller)}:{c.line} -> {_short(c.callee)} "
                  f"({', '.join(c.carried)}){mark}")
    n = counts(calls)
    print(f"options from run_study: {n['calls']} calls carry them through {n['modules']} modules; "
          f"{n['moves']} moves between modules, {n['climbs']} climbs back to a higher layer (returns counted; "
          f"allowed {MAX_CLIMBS}), {n['upward']} calls up from a lower layer, {n['lookups']} model/evaluator "
          f"lookups; {walk.unresolved} calls on objects not followed")
    return 0 if n["climbs"] <= MAX_CLIMBS and not n["upward"] else 1


if __name__ == "__main__":
    sys.exit(main())
