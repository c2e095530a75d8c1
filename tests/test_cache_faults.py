"""Corrupted cache entries are detected on load, rebuilt with a warning, and give the numbers of a clean cache.

One cache folder for the module (the tiny one-mass model with a first-order law: fast to
derive and compile); each test corrupts one entry the way a crash, a full disk or a
stray write would, and loads the model again.
"""

import os
import pickle
import subprocess
import sys
import time

import numpy as np
import pytest

import kernel_cache
import tiny_models
from modelgen import staleness


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    previous = os.environ.get("MODELGEN_CACHE_DIR")
    folder = tmp_path_factory.mktemp("faulty-cache")
    kernel_cache.seed(folder)        # the eigen kernel's object: what is damaged here is the model's own
    os.environ["MODELGEN_CACHE_DIR"] = str(folder)
    models = tmp_path_factory.mktemp("tiny")
    tiny_models.write(models)
    path = models / "lagmodel.toml"
    fresh()
    clean = {backend: _numbers(path, backend) for backend in ("numpy", "c", "reference")}
    yield path, clean, folder
    fresh()
    if previous is None:
        os.environ.pop("MODELGEN_CACHE_DIR", None)
    else:
        os.environ["MODELGEN_CACHE_DIR"] = previous


def fresh():
    """Forget everything this process loaded, so the next load reads the cache again."""
    from modelgen import model

    model._MEMORY.clear()


def _numbers(path, backend):
    import modelgen

    ev = modelgen.load_model(path).evaluator(backend)
    params = {"a": np.array([1.0, 2.0, 4.0]), "b": np.array([0.05, 0.1, 0.2])}
    return np.concatenate([ev.eigenvalues(params).ravel(), ev.max_real(params)])


def _module_file(path):
    import modelgen
    from modelgen.codegen.evaluators import cache_folder

    model = modelgen.load_model(path)
    return cache_folder(model) / f"{model.name}_numpy.py"


def _pickle_file(path):
    import modelgen
    from modelgen.model import cache_path

    return cache_path(modelgen.load_model(path).spec)


def reload_warns(path, backend="numpy", match="corrupt"):
    fresh()
    with pytest.warns(RuntimeWarning, match=match):
        return _numbers(path, backend)


@pytest.mark.parametrize("damage", ["dict", "truncated"])
def test_derivation_pickle(cache, damage):
    path, clean, _ = cache
    target = _pickle_file(path)
    data = target.read_bytes()
    target.write_bytes(pickle.dumps({"friction_law": None}) if damage == "dict" else data[: len(data) // 2])
    stale = target.with_name(f".{target.name}.abcd1234.tmp")  # left by a writer killed an hour ago
    stale.write_bytes(b"half a pickle")
    os.utime(stale, (time.time() - 7200, time.time() - 7200))
    # the reference evaluator is built from the derivation itself
    np.testing.assert_array_equal(reload_warns(path, "reference"), clean["reference"])
    from modelgen.symbolic.derive import SymbolicModel

    assert isinstance(pickle.loads(target.read_bytes()), SymbolicModel)  # rewritten whole
    assert not stale.exists()


def _reseal(text: str) -> str:
    import re

    return staleness.seal(re.sub(r"content sha256: [0-9a-f]{64}", "content sha256: " + "0" * 64, text, count=1))


@pytest.mark.parametrize("damage", ["truncated", "garbled-but-sealed", "missing-function"])
def test_generated_numpy_module(cache, damage):
    path, clean, _ = cache
    target = _module_file(path)
    text = target.read_text()
    if damage == "truncated":
        target.write_text(text[: len(text) // 2])
    elif damage == "garbled-but-sealed":  # even a consistent hash does not let a broken module through
        target.write_text(_reseal(text.replace("def state_matrix(", "def state_matrix((", 1)))
    else:
        target.write_text(_reseal(text.replace("def state_matrix(", "def renamed_state_matrix(", 1)))
    np.testing.assert_array_equal(reload_warns(path), clean["numpy"])
    assert staleness.content_hash(target) is not None and "def state_matrix(" in target.read_text()


@pytest.mark.slow
def test_compiled_library_with_a_garbage_header_is_rebuilt_in_a_new_process(cache):
    """A fresh process would have died with 'invalid ELF header'; now it warns, rebuilds and agrees."""
    path, clean, folder = cache
    libraries = [p for p in (folder / "lib").glob("block_lag-*") if not p.name.endswith(".sha256")]
    assert libraries
    for library in libraries:  # a new file: this process still has the old one mapped
        data = library.read_bytes()
        library.unlink()
        library.write_bytes(b"GARBAGE!" + data[8:])
    code = (
        "import warnings, numpy as np, modelgen\n"
        "warnings.simplefilter('always')\n"
        f"ev = modelgen.load_model({str(path)!r}).evaluator('c')\n"
        "assert ev.compiled\n"
        "p = {'a': np.array([1.0, 2.0, 4.0]), 'b': np.array([0.05, 0.1, 0.2])}\n"
        "print(repr(np.concatenate([ev.eigenvalues(p).ravel(), ev.max_real(p)]).tolist()))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                            env={**os.environ, "MODELGEN_CACHE_DIR": str(folder)})
    assert result.returncode == 0, result.stderr
    assert "is corrupt" in result.stderr and "rebuilding" in result.stderr
    np.testing.assert_array_equal(np.array(eval(result.stdout)), clean["c"])  # noqa: S307 (our own repr)
    from modelgen.codegen.build import verify

    assert all(verify(library) == "" for library in libraries if library.exists())


def test_library_without_its_integrity_record_is_not_trusted(cache):
    from modelgen.codegen.build import verify

    _, _, folder = cache
    library = next(p for p in (folder / "lib").glob("block_lag-*") if not p.name.endswith(".sha256"))
    record = library.with_name(library.name + ".sha256")
    saved = record.read_text()
    record.unlink()
    assert verify(library) == "no integrity record"
    record.write_text(saved)
    assert verify(library) == ""


def test_generate_check_names_a_hand_edited_file(tmp_path, capsys):
    from modelgen.cli import main

    assert main(["generate", "hoffmann_coulomb", "--out", str(tmp_path)]) == 0
    source = tmp_path / "hoffmann_coulomb" / "hoffmann_coulomb.c"
    assert main(["generate", "hoffmann_coulomb", "--check", "--out", str(tmp_path)]) == 0
    source.write_text(source.read_text().replace("#include <math.h>", "#include <math.h>\n/* tuned by hand */", 1))
    capsys.readouterr()
    assert main(["generate", "hoffmann_coulomb", "--check", "--out", str(tmp_path)]) == 1
    assert str(source) in capsys.readouterr().err
