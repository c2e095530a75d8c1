"""`modelgen generate`: headers, staleness check, determinism, Newton fallback, user models."""

import dataclasses
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import modelgen
from modelgen import paths
from modelgen.cli import main
from modelgen.codegen import generate_model, render
from modelgen.codegen.evaluators import CEvaluator, CLibrary, NumpyEvaluator
from modelgen.codegen.ir import build_ir


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """``modelgen generate`` of every shipped model into a new folder, once for the module
    (2-3 s of CPU); a test that edits it works on its own copy."""
    out = tmp_path_factory.mktemp("generated")
    assert main(["generate", "--out", str(out)]) == 0
    return out


def test_generate_then_check_is_clean(generated, capsys):
    files = sorted(p.relative_to(generated).as_posix() for p in generated.rglob("*.*") if "__pycache__" not in p.parts)
    assert "hoffmann_ostermeyer/hoffmann_ostermeyer.c" in files
    assert "hoffmann_coulomb/hoffmann_coulomb_numpy.py" in files
    for name in files:
        head = (generated / name).read_text()[:400]
        assert "DO NOT EDIT" in head and "from template" in head and "inputs sha256: " in head
    assert main(["generate", "--check", "--out", str(generated)]) == 0


def test_check_fails_after_template_edit(generated, tmp_path, monkeypatch, capsys):
    from modelgen.codegen import backend

    out = tmp_path / "generated"
    shutil.copytree(generated, out, ignore=shutil.ignore_patterns("__pycache__"))
    backends = tmp_path / "backends"
    shutil.copytree(backend.SHIPPED, backends, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(backend, "SHIPPED", backends)
    assert main(["generate", "--check", "--out", str(out)]) == 0
    capsys.readouterr()
    c_template = backends / "c" / "templates" / "model.c.j2"
    c_template.write_text(c_template.read_text() + "/* edited */\n")
    assert main(["generate", "--check", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "stale" in err and "hoffmann_ostermeyer.c" in err and "hoffmann_coulomb.h" in err
    assert "_numpy.py" not in err      # each backend's files carry their own backend's inputs hash
    assert main(["generate", "--out", str(out)]) == 0
    assert main(["generate", "--check", "--out", str(out)]) == 0
    assert (out / "hoffmann_coulomb" / "hoffmann_coulomb.c").read_text().endswith("/* edited */\n")


def copy_model(tmp_path):
    for name in ("hoffmann_ostermeyer.toml", "hoffmann.toml", "ostermeyer.toml"):
        shutil.copy(paths.models_dir() / name, tmp_path / name)
    return tmp_path / "hoffmann_ostermeyer.toml"


def test_model_file_edit_makes_generated_code_stale(tmp_path):
    path = copy_model(tmp_path)
    model = modelgen.load_model(path)
    out = tmp_path / "gen"
    generate_model(model, out)
    assert modelgen.codegen.check(model, out) == []
    (tmp_path / "ostermeyer.toml").write_text((tmp_path / "ostermeyer.toml").read_text() + "\n# note\n")
    stale = modelgen.codegen.check(modelgen.load_model(path), out)
    assert sorted(p.name for p in stale) == sorted(render.output_names(model.name).values())


def test_user_model_goes_to_cache_and_matches_shipped(tmp_path):
    user = modelgen.load_model(copy_model(tmp_path))
    ev = user.evaluator("c")
    assert paths.cache_dir() in ev.folder.parents
    shipped_model = modelgen.load_model("hoffmann_ostermeyer")
    shipped = shipped_model.evaluator("c")
    committed = paths.generated_dir() / "hoffmann_ostermeyer"
    # committed code is used exactly when it is current; otherwise a fresh copy in the cache
    assert (shipped.folder == committed) == (modelgen.codegen.check(shipped_model, committed) == [])
    params = {"alpha": np.linspace(0.05, 1.0, 9)}
    assert np.array_equal(ev.max_real(params), shipped.max_real(params))


RENDER = """
import sys, modelgen
from modelgen.codegen import render
from modelgen.codegen.ir import build_ir
model = modelgen.load_model(sys.argv[1])
texts = render.render(build_ir(model.symbolic), "0" * 64)
sys.stdout.write("".join(texts[k] for k in sorted(texts)))
"""


def test_output_is_deterministic_across_hash_seeds():
    outputs = set()
    for seed in ("1", "2"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        result = subprocess.run([sys.executable, "-c", RENDER, "hoffmann_ostermeyer"], env=env,
                                capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        outputs.add(result.stdout)
    assert len(outputs) == 1


def test_parameters_print_as_slots_never_names():
    text = (paths.generated_dir() / "hoffmann_ostermeyer" / "hoffmann_ostermeyer.c").read_text()
    body = text.split("static int point", 1)[1]
    assert "p[13*n + i]" in body
    for name in ("alpha", "v_belt", "epsilon"):
        assert name not in body


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_newton_equilibrium_matches_closed_form(tmp_path, backend):
    """With no closed form, the generated code solves the residual by Newton."""
    model = modelgen.load_model("hoffmann_ostermeyer")
    sym = dataclasses.replace(model.symbolic, equilibrium=None)
    ir = build_ir(sym)
    assert ir.newton and "eq_residual" in ir.functions
    render.write_files(render.render(ir, render.digests(model.spec.files)), tmp_path)
    if backend == "c":
        newton = CEvaluator(model, tmp_path, CLibrary(tmp_path, model.name))
    else:
        newton = NumpyEvaluator(model, tmp_path)
    closed = model.evaluator("c")
    rng = np.random.default_rng(0)
    params = {k: v * rng.uniform(0.8, 1.2, 200) for k, v in model.parameters.items()}
    a, b = newton.equilibrium(params), closed.equilibrium(params)
    for name in a:
        assert np.allclose(a[name], b[name], rtol=1e-10, atol=1e-12)
    assert np.allclose(newton.max_real(params), closed.max_real(params), rtol=1e-9, atol=1e-12)


def test_ir_has_every_generated_function_with_its_output_shape():
    model = modelgen.load_model("hoffmann_ostermeyer")
    ir = build_ir(model.symbolic)
    n_mad, n_states = ir.n_mad, ir.n_states
    expected = {"equilibrium": (n_mad,), "matrices": (3, n_mad, n_mad), "state_matrix": (ir.n_finite, ir.n_finite),
                "char_poly": (ir.n_finite + 1,), "rhs": (n_states,), "jacobian": (n_states, n_states)}
    assert set(ir.functions) >= set(expected) | {"validity"}
    for name, shape in expected.items():
        function = ir.functions[name]
        assert function.shape == shape, name
        assert len(function.outputs) == int(np.prod(shape)), name


def test_generate_user_model_file_goes_to_cache(tmp_path, capsys):
    path = copy_model(tmp_path)
    assert main(["generate", str(path)]) == 0
    written = [line.split(" ", 1)[1] for line in capsys.readouterr().out.splitlines()]
    assert written and all(str(paths.cache_dir()) in w for w in written)
    assert main(["generate", "--check", str(path)]) == 0
