"""The laws' sympy-free facts (:mod:`modelgen.lawsim.facts`): the functions they hold give
exactly the numbers of the law's lambdified expressions, they travel by pickle (the worker's
copy computes the same), anything they do not hold is the symbolic law's, and a bad cache
entry is built again."""

import math
import pickle

import numpy as np
import pytest
import sympy as sp

from modelgen import model as model_module
from modelgen.lawsim.facts import LawFacts, SourceFunction, facts_of
from modelgen.model import load_model

MODELS = ("hoffmann_ostermeyer", "hoffmann_coulomb", "hoffmann_ratestate", "hoffmann_stribeck")


def _same(a, b, n):
    return all(np.array_equal(np.broadcast_to(np.asarray(x, dtype=np.float64), (n,)),
                              np.broadcast_to(np.asarray(y, dtype=np.float64), (n,)), equal_nan=True)
               for x, y in zip(a, b))


@pytest.mark.parametrize("name", MODELS)
def test_the_facts_functions_are_the_lambdified_expressions_exactly(name):
    model = load_model(name)
    law, facts = model.law, model.facts
    assert isinstance(facts, LawFacts)
    assert facts.parameter_names == tuple(str(p) for p in law.params)
    assert facts.state_names == tuple(str(s) for s in law.states)
    assert facts.input_names == tuple(str(s) for s in law.inputs)
    assert facts.coefficient_text == str(law.coefficient)
    args = list(law.params) + list(law.inputs) + list(law.states)
    values = [np.random.default_rng(k).uniform(0.3, 3.0, 9) for k in range(len(args))]
    travelled = pickle.loads(pickle.dumps(facts))
    assert travelled._symbolic is None and travelled.functions["coefficient"] is not facts.functions["coefficient"]
    for f in (facts, travelled):
        if law.states:
            expected = sp.lambdify(args, list(law.rates), modules="numpy")(*values)
            assert _same(f.functions["rates"](*values), expected, 9)
        expected = sp.lambdify(args, law.coefficient, modules="numpy")(*values)
        assert _same([f.functions["coefficient"](*values)], [expected], 9)
        for (reason, fn), (why, expr) in zip(f.functions["conditions"], (law.admissible or {}).get("conditions", [])):
            assert reason == why
            p = values[:len(law.params)]
            assert _same([fn(*p)], [sp.lambdify(list(law.params), expr, modules="numpy")(*p)], 9)
        if law.similarity is not None:
            u = values[len(law.params):len(law.params) + len(law.inputs)]
            expected = sp.lambdify(list(law.inputs), law.similarity["quantity"], modules="numpy")(*u)
            assert _same([f.functions["quantity"](*u)], [expected], 9)
    assert travelled.rates == law.rates        # not held: the symbolic law's, loaded on first use


def test_facts_of_a_symbolic_law_are_built_once_and_a_facts_object_is_its_own():
    law = load_model("hoffmann_ostermeyer").law
    built = facts_of(law)
    assert facts_of(law) is built and facts_of(built) is built
    assert built.parameter_names == law.parameter_names and built.admissible_plain["relax"] == \
        bool((law.admissible or {}).get("relax"))


def test_a_source_function_keeps_a_function_that_refers_to_other_names():
    def uses_math(x):
        return math.sqrt(x)

    assert SourceFunction.of(uses_math) is uses_math
    fn = SourceFunction.of(sp.lambdify([sp.Symbol("x")], sp.sqrt(sp.Symbol("x")) + 1, modules="numpy"))
    assert isinstance(fn, SourceFunction) and pickle.loads(pickle.dumps(fn))(4.0) == 3.0


def test_a_garbled_or_foreign_facts_entry_is_built_again():
    spec = load_model("hoffmann_ostermeyer").spec
    path = model_module.facts_path(spec)
    model_module.law_facts(spec)
    assert path.is_file()
    for bad in (b"not a pickle", pickle.dumps(model_module.law_facts(load_model("hoffmann_coulomb").spec))):
        path.write_bytes(bad)
        model_module._MEMORY.pop(model_module._memory_key(path, spec), None)
        with pytest.warns(RuntimeWarning, match="building the law's facts again"):
            facts = model_module.law_facts(spec)
        assert facts.name == spec.law.name and facts.parameter_names == tuple(spec.law.parameters)
        with path.open("rb") as handle:
            assert pickle.load(handle).parameter_names == facts.parameter_names


def test_the_functions_namespace_is_lambdifys_without_importing_numpys_submodules():
    """The namespace the facts' functions and the law units run in binds every name that
    ``from numpy import *; from numpy.linalg import *`` binds to the same object, less numpy's
    submodules: that star import imports numpy.f2py, numpy.testing, numpy.char, ... (117
    modules, 62 ms of CPU in a fit worker, which imports no scipy); a fresh process that evaluates a law's
    facts and loads its unit (both cached here first) imports none of them."""
    import subprocess
    import sys

    from modelgen.lawsim import facts as facts_module
    from modelgen.lawsim.unit import law_unit
    from modelgen.paths import models_dir

    star: dict = {}
    exec("import numpy\nfrom numpy import *\nfrom numpy.linalg import *\nfrom functools import reduce\n", star)
    ours = facts_module._namespace()
    submodules = set(getattr(np, "__numpy_submodules__", ()))
    assert {k for k in star if k not in ours} <= submodules | {"__builtins__"}
    assert all(ours[k] is v for k, v in star.items() if k in ours and k != "__builtins__")
    assert ours["I"] == 1j and facts_module._namespace() is not ours      # a copy for each function
    law = models_dir() / "ostermeyer.toml"
    law_unit(law)
    assert load_model("hoffmann_ostermeyer").facts.functions["coefficient"] is not None   # cached here first
    code = ("import sys\nimport numpy as np\nfrom modelgen.lawsim.unit import law_unit\n"
            "from modelgen.model import load_model\n"
            f"unit = law_unit({str(law)!r})\n"
            "facts = load_model('hoffmann_ostermeyer').facts\n"
            "p = [np.float64(facts.defaults[n]) for n in facts.parameter_names]\n"
            "mu = facts.functions['coefficient'](*p, *([np.float64(1.0)] * (len(facts.input_names)"
            " + len(facts.state_names))))\n"
            "rates = unit.rates([np.ones(3)] * len(unit.states), [np.ones(3)] * len(unit.inputs), p)\n"
            "print(sorted(m for m in ('numpy.f2py', 'numpy.testing', 'numpy.char', 'numpy.rec')\n"
            "             if m in sys.modules))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[-2] == "[]"
