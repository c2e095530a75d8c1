"""A friction law as a compiled unit: its own generated module, keyed by the law's content.

:func:`law_unit` turns a law file (path or :class:`~modelgen.symbolic.spec.LawSpec`) or a
:class:`~modelgen.symbolic.derive.FrictionLaw` into a :class:`LawUnit`: the law's rates,
their Jacobian in the states (structural zeros known), for a law linear in its states the
affine split ``rates = A(u, p) x + b(u, p)``, and the coefficient, as NumPy functions of
component arrays (each state, input and parameter an array that broadcasts). The unit is
integrated by :mod:`.exponential` (the project's one friction-law integrator).

The functions are generated from the law's symbolic form (``sympy.lambdify`` of the parsed
expressions — the user's text is never evaluated) and written as one Python module into
the cache (``<cache>/law/<law>-<key>.py``, content-sealed like the other generated code,
:mod:`modelgen.staleness`). The key is the sha256 of the law file's bytes (for a
``FrictionLaw``: of its expressions) and of the generator's source, so an edited law file
named like a shipped one gets a unit of its own, and a warm process loads the module
without any symbolic work. Within a process the units are held by that key.
"""

from __future__ import annotations

import inspect
import sys
from dataclasses import dataclass, field
from pathlib import Path

from .. import paths, staleness
from ..runtime.modules import UnusableModule, import_generated

#: generator source files (relative to the package) whose text is part of every unit's key
_GENERATOR_SOURCES = ("lawsim/unit.py", "symbolic/derive.py", "symbolic/expressions.py", "symbolic/spec.py")
_PACKAGE = Path(__file__).resolve().parent.parent
#: the namespace the generated functions run in: that of ``sympy.lambdify(modules="numpy")``
#: (``import numpy; from numpy import *; from numpy.linalg import *``, the same objects) less
#: the names of numpy's submodules (``numpy.__numpy_submodules__``), which the star import
#: imports: numpy.f2py, numpy.testing, numpy.char, ... (117 modules, 62 ms of CPU against 8 ms in
#: a fresh fit worker, benchmarks/bench_worker_start.py; lambdify's code names them ``numpy.<module>``)
_PRELUDE = ("import numpy\n"
            "globals().update((_name, getattr(numpy, _name)) for _name in numpy.__all__\n"
            "                 if _name not in getattr(numpy, '__numpy_submodules__', ()))\n"
            "from numpy.linalg import *  # noqa: F403\nI = 1j\n")
#: the functions of a unit's module, in order
_FUNCTIONS = ("coefficient", "rates", "jacobian", "both", "b")
#: the scalar functions (of float lists ``x, u, p``) for the stiff integration, and their namespaces
_SCALAR = ("rates_scalar", "jacobian_scalar")
_SCALAR_PRELUDE = {"math": "from math import *  # noqa: F403\nceiling = ceil  # noqa: F405\nE = e  # noqa: F405\n"
                           "ln = log  # noqa: F405\n", "numpy": _PRELUDE}


@dataclass
class LawUnit:
    """A friction law as NumPy functions of component arrays.

    ``states``, ``inputs``, ``params``: names in the law's order. ``linear``: the rates
    are affine in the states. ``coefficient(x, u, p)``, ``rates(x, u, p)`` and
    ``jacobian(x, u, p)`` take lists of arrays (states, inputs, parameters) that
    broadcast; ``jacobian`` returns an n x n nested list with ``None`` for structural
    zeros. For a linear law ``affine(u, p)`` returns ``(A, b)`` in the same form.
    ``scalar()``: ``(rates, jacobian)`` as functions of float lists ``(x, u, p) -> list``
    (the ``math`` module where the law's functions have a counterpart there; the stiff
    integration's, :mod:`.stiff`). ``key``: the content hash the unit is generated under;
    ``path``: its module in the cache (None when it is held in memory only).
    """

    name: str
    source: str
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    params: tuple[str, ...]
    linear: bool
    _coefficient: object
    _rates: object
    _jacobian: object
    _structure: tuple
    _b: object = None
    _b_structure: tuple = ()
    _both: object = None
    _rates_scalar: object = None
    _jacobian_scalar: object = None
    key: str = ""
    path: Path | None = field(default=None, compare=False)

    def scalar(self):
        return self._rates_scalar, self._jacobian_scalar

    def coefficient(self, x, u, p):
        return self._coefficient(*x, *u, *p)

    def rates(self, x, u, p):
        return _fill(self._rates(*x, *u, *p), [True] * len(self.states))

    def jacobian(self, x, u, p):
        n = len(self.states)
        flat = _fill(self._jacobian(*x, *u, *p), self._structure)
        return [flat[i * n:(i + 1) * n] for i in range(n)]

    def rates_and_jacobian(self, x, u, p):
        """(rates, Jacobian) from one call (shared subexpressions)."""
        n = len(self.states)
        values = self._both(*x, *u, *p)
        flat = _fill(values[n:], self._structure)
        return values[:n], [flat[i * n:(i + 1) * n] for i in range(n)]

    def affine(self, u, p):
        zeros = [0.0] * len(self.states)
        A = self.jacobian(zeros, u, p)
        b = _fill(self._b(*u, *p), self._b_structure)
        return A, b


def _fill(values, structure):
    """Entries of a lambdified list; structural zeros become None."""
    out, it = [], iter(values)
    for nonzero in structure:
        out.append(next(it) if nonzero else None)
    return out


# --------------------------------------------------------------------------- generation


def _lambdified(law) -> tuple[dict, dict]:
    """The unit's functions of a ``FrictionLaw`` (name -> lambdified function) and its facts."""
    import sympy as sp

    states, inputs, params = list(law.states), list(law.inputs), list(law.params)
    args = states + inputs + params
    rates = list(law.rates) if states else []
    J = sp.Matrix(rates).jacobian(states) if states else sp.zeros(0, 0)
    entries = [J[i, j] for i in range(len(states)) for j in range(len(states))]
    structure = tuple(not (e == 0) for e in entries)
    linear = bool(states) and not any(e.has(*states) for e in entries)

    def fn(arguments, exprs):
        return sp.lambdify(arguments, exprs, modules="numpy", cse=True)

    nonzero = [e for e, nz in zip(entries, structure) if nz]
    functions = {"coefficient": fn(args, law.coefficient), "rates": fn(args, rates),
                 "jacobian": fn(args, nonzero), "both": fn(args, rates + nonzero), "b": None}
    b_structure = ()
    if linear:
        zero = {s: 0 for s in states}
        b = [sp.expand(r.xreplace(zero)) for r in rates]
        b_structure = tuple(not (e == 0) for e in b)
        functions["b"] = fn(inputs + params, [e for e, nz in zip(b, b_structure) if nz])
    (functions["rates_scalar"], functions["jacobian_scalar"]), scalar_module = _scalar(law)
    facts = dict(name=law.name, states=tuple(map(str, states)), inputs=tuple(map(str, inputs)),
                 params=tuple(map(str, params)), linear=linear, structure=structure, b_structure=b_structure,
                 scalar_module=scalar_module)
    return functions, facts


def _scalar(law):
    """``((rates, jacobian), module)``: the law as functions of float lists (``x``, ``u``, ``p``
    indexed), lambdified with ``math``, or with NumPy where a function has no ``math`` counterpart."""
    import sympy as sp

    states, inputs, params = list(law.states), list(law.inputs), list(law.params)
    args = [sp.Symbol("x"), sp.Symbol("u"), sp.Symbol("p")]
    vec = {s: sp.Indexed(sp.IndexedBase("x"), i) for i, s in enumerate(states)}
    vec.update({s: sp.Indexed(sp.IndexedBase("u"), i) for i, s in enumerate(inputs)})
    vec.update({s: sp.Indexed(sp.IndexedBase("p"), i) for i, s in enumerate(params)})
    rates = [r.xreplace(vec) for r in law.rates]
    J = sp.Matrix(list(law.rates)).jacobian(states).xreplace(vec) if states else sp.zeros(0, 0)
    rows = [[J[i, j] for j in range(len(states))] for i in range(len(states))]
    f = sp.lambdify(args, rates, modules="math", cse=True)
    jac = sp.lambdify(args, rows, modules="math", cse=True)
    try:
        f([1.0] * len(states), [1.0] * len(inputs), [1.0] * len(params))
    except (NameError, TypeError, AttributeError):   # a function without a math counterpart
        return (sp.lambdify(args, rates, modules="numpy", cse=True),
                sp.lambdify(args, rows, modules="numpy", cse=True)), "numpy"
    except (ArithmeticError, ValueError):              # outside the law's domain at 1: fine
        pass
    return (f, jac), "math"


def _unit(functions: dict, facts: dict, source: str, key: str, path: Path | None) -> LawUnit:
    return LawUnit(name=facts["name"], source=source, states=facts["states"], inputs=facts["inputs"],
                   params=facts["params"], linear=facts["linear"], _coefficient=functions["coefficient"],
                   _rates=functions["rates"], _jacobian=functions["jacobian"], _structure=facts["structure"],
                   _b=functions["b"], _b_structure=facts["b_structure"], _both=functions["both"],
                   _rates_scalar=functions["rates_scalar"], _jacobian_scalar=functions["jacobian_scalar"],
                   key=key, path=path)


def _global_names(code) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if inspect.iscode(const):
            names |= _global_names(const)
    return names


def module_text(functions: dict, facts: dict, source: str, key: str) -> str | None:
    """The unit's module (sealed text): the lambdified functions' own source under the
    unit's names, in the namespace lambdify runs them in. None when a function refers to a
    name that namespace does not bind to the same object (the unit is then held in memory)."""
    parts = _sources(functions, _FUNCTIONS, _PRELUDE)
    scalar_prelude = _SCALAR_PRELUDE[facts["scalar_module"]]
    scalar = _sources(functions, _SCALAR, scalar_prelude)
    if parts is None or scalar is None:
        return None
    parts.append("# the scalar functions run in the namespace lambdify gave them\n"
                 f"_SCALAR_NAMESPACE = {{}}\nexec({scalar_prelude!r}, _SCALAR_NAMESPACE)\n"
                 f"exec({''.join(scalar)!r}, _SCALAR_NAMESPACE)\n"
                 + "".join(f"{name} = _SCALAR_NAMESPACE[{name!r}]\n" for name in _SCALAR))
    head = "\n".join([
        f"# DO NOT EDIT: the friction law {facts['name']!r} generated by modelgen ({source or 'in memory'}).",
        "# " + staleness.HASH_LINE.format(digest=key),
        "# " + staleness.CONTENT_LINE.format(digest="0" * 64) + " (this file's own text; checked on load)",
        ""])
    facts_text = "".join(f"{k.upper()} = {v!r}\n" for k, v in facts.items())
    return staleness.seal(head + _PRELUDE + facts_text + "\n\n" + "\n\n".join(parts))


def _sources(functions: dict, names, prelude: str) -> list[str] | None:
    """The source of each function under its unit name, or None when one refers to a name
    the prelude's namespace does not bind to the same object."""
    namespace: dict = {}
    exec(prelude, namespace)       # noqa: S102 - a fixed prelude of this module, no user text
    parts = []
    for name in names:
        fn = functions[name]
        if fn is None:
            parts.append(f"{name} = None\n")
            continue
        for ref in _global_names(fn.__code__):
            if ref in fn.__globals__ and namespace.get(ref, None) is not fn.__globals__[ref]:
                return None
        parts.append(inspect.getsource(fn).replace("def _lambdifygenerated(", f"def {name}(", 1))
    return parts


def _load(path: Path, key: str):
    """The cached module at ``path`` when it is intact and generated under ``key``, else None."""
    if not staleness.is_current(path, key):
        return None
    name = f"modelgen_law.{path.stem.replace('-', '_')}"
    try:
        return import_generated(name, path, (*_FUNCTIONS, *_SCALAR, "NAME", "STRUCTURE"))
    except UnusableModule:  # an unusable cache entry is regenerated
        return None


def _from_module(module, source: str, key: str, path: Path) -> LawUnit:
    facts = {k: getattr(module, k.upper()) for k in ("name", "states", "inputs", "params", "linear", "structure",
                                                     "b_structure")}
    return _unit({name: getattr(module, name) for name in (*_FUNCTIONS, *_SCALAR)}, facts, source, key, path)


def _key(content: bytes) -> str:
    from importlib.metadata import version

    parts = [("generator:" + rel, _PACKAGE / rel) for rel in _GENERATOR_SOURCES]
    return staleness.inputs_hash(parts, extra=content + b"\0sympy " + version("sympy").encode())


def _identifier(name: str) -> str:
    import re

    return re.sub(r"\W", "_", name, flags=re.ASCII)[:40] or "law"


_UNITS: dict[str, LawUnit] = {}


def law_unit(law) -> LawUnit:
    """The :class:`LawUnit` of a law-file path, a ``LawSpec``, a ``FrictionLaw`` or a unit.

    Generated once per content (see the module docstring): found in this process, else
    loaded from the cache, else generated from the law's symbolic form and written there.
    """
    if isinstance(law, LawUnit):
        return law
    derive = sys.modules.get("modelgen.symbolic.derive")      # not imported: law is no FrictionLaw
    if "unit_content" in getattr(law, "__dict__", {}):
        # a law's facts (modelgen.lawsim.facts.LawFacts): their content key kept, no sympy here
        source, content, symbolic = str(law.source or ""), law.unit_content, law
    elif derive is not None and isinstance(law, derive.FrictionLaw):
        source = str(law.source or "")
        content = law_content(law)
        symbolic = law
    else:
        from ..symbolic.spec import LawSpec, read_law

        spec = law if isinstance(law, LawSpec) else read_law(Path(law))
        source = str(spec.path)
        content = b"law file\0" + Path(spec.path).read_bytes()
        symbolic = spec
    key = _key(content)
    if key not in _UNITS:
        _UNITS[key] = _build(symbolic, source, key)
    return _UNITS[key]


def law_content(law) -> bytes:
    """The content a ``FrictionLaw``'s unit is keyed by (its printed expressions)."""
    return b"law expressions\0" + _srepr(law).encode()


def _srepr(law) -> str:
    import sympy as sp

    return sp.srepr((law.name, tuple(law.states), tuple(law.inputs), tuple(law.params), sp.Matrix(law.rates),
                     law.coefficient))


def _build(symbolic, source: str, key: str) -> LawUnit:
    """Load the unit's module from the cache, or generate it (and write it there)."""
    from ..symbolic.spec import LawSpec

    folder = paths.cache_dir() / "law"
    for path in sorted(folder.glob(f"*-{key[:20]}.py")) if folder.is_dir() else ():
        module = _load(path, key)
        if module is not None:
            return _from_module(module, source, key, path)
    if not isinstance(symbolic, LawSpec) and hasattr(symbolic, "unit_content"):
        symbolic = symbolic.symbolic        # LawFacts: the symbolic law, only to generate the unit
    if isinstance(symbolic, LawSpec):
        from ..symbolic.derive import friction_law

        symbolic = friction_law(symbolic)[0]
    functions, facts = _lambdified(symbolic)
    text = module_text(functions, facts, source, key)
    if text is None:
        return _unit(functions, facts, source, key, None)
    from ..runtime.atomic import write_text

    path = write_text(folder / f"{_identifier(facts['name'])}-{key[:20]}.py", text, fsync=False)
    module = _load(path, key)
    if module is None:        # the cache cannot hold it: the functions in memory serve
        return _unit(functions, facts, source, key, None)
    return _from_module(module, source, key, path)
