"""Compile cache: atomic concurrent builds, no-compiler fallback, compiler errors surfaced."""

import os
import shutil
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

import kernel_cache
import modelgen
from modelgen import paths
from modelgen.codegen import build, evaluators
from modelgen.errors import BuildError

CHILD = textwrap.dedent("""
    import os, sys, time
    while not os.path.exists(sys.argv[1]):
        time.sleep(0.001)
    import modelgen
    ev = modelgen.load_model("hoffmann_ostermeyer").evaluator("c")
    print(ev.backend, ev.library.path, repr(float(ev.max_real({})[0])))
""")


@pytest.mark.slow
def test_four_processes_build_the_same_library(tmp_path):
    # the processes share a cache without compiled libraries; the derivation is copied in,
    # so what they race for is the build, not sympy
    assert modelgen.load_model("hoffmann_ostermeyer").symbolic.n_finite == 6
    shutil.copytree(paths.cache_dir() / "symbolic", tmp_path / "cache" / "symbolic")
    env = dict(os.environ, MODELGEN_CACHE_DIR=str(tmp_path / "cache"))
    go = tmp_path / "go"
    procs = [subprocess.Popen([sys.executable, "-c", CHILD, str(go)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(4)]
    go.write_text("")
    results = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [err for _, err in results]
    lines = {out.strip() for out, _ in results}
    assert len(lines) == 1  # same backend, same library path, same number
    backend, path, value = lines.pop().split()
    assert backend == "c" and os.path.isabs(path) and np.isfinite(float(value))
    libs = os.listdir(tmp_path / "cache" / "lib")
    assert [name for name in libs if name.endswith(".tmp")] == []  # no half-written leftovers
    assert os.path.basename(path) in libs


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    # a different compiler changes the library hash, so cached builds are never reused here
    monkeypatch.setattr(evaluators, "_warned", set())
    build._compiler_version.cache_clear()
    yield tmp_path
    build._compiler_version.cache_clear()


def test_no_compiler_auto_warns_once_and_uses_numpy(fresh_cache, monkeypatch):
    monkeypatch.setenv("CC", str(fresh_cache / "no-such-compiler"))
    model = modelgen.load_model("hoffmann_ostermeyer")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        first = model.evaluator("auto")
        second = model.evaluator("auto")
    assert first.backend == second.backend == "numpy"
    assert len([w for w in caught if "C backend unavailable" in str(w.message)]) == 1
    ref = model.evaluator("reference")
    params = {"alpha": np.linspace(0.08, 0.12, 7)}
    assert np.allclose(first.max_real(params), ref.max_real(params), rtol=1e-10, atol=1e-12)
    with pytest.raises(BuildError, match="no-such-compiler"):
        model.evaluator("c")


def refusing_compiler(folder, monkeypatch, version: str, message: str) -> None:
    """``CC`` set to a compiler ``fakecc VERSION`` that fails every build with ``message``."""
    fake = folder / "fakecc"
    fake.write_text(f"#!/bin/sh\nif [ \"$1\" = --version ]; then echo fakecc {version}; exit 0; fi\n"
                    f"echo 'fakecc: error: {message}' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))


def test_failed_build_raises_with_compiler_message(fresh_cache, monkeypatch):
    refusing_compiler(fresh_cache, monkeypatch, "1.0", "this compiler refuses everything")
    model = modelgen.load_model("hoffmann_coulomb")
    with pytest.raises(BuildError, match="refuses everything"):
        model.evaluator("c")
    with pytest.warns(RuntimeWarning, match="C backend unavailable"):
        assert model.evaluator("auto").backend == "numpy"


def test_library_name_depends_on_flags_and_source(tmp_path, monkeypatch):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path))
    src = tmp_path / "a.c"
    src.write_text("double f(double x) { return 2 * x; }\n")
    one = build.library_path("a", [src], ("-O2",))
    assert build.library_path("a", [src], ("-O2",)) == one
    assert build.library_path("a", [src], ("-O1",)) != one
    src.write_text("double f(double x) { return 3 * x; }\n")
    assert build.library_path("a", [src], ("-O2",)) != one


def _counting_compiles(monkeypatch) -> list:
    calls = []
    real = build._compile

    def counted(sources, include, flags, target, *args, **kwargs):
        calls.append(target.name)
        return real(sources, include, flags, target, *args, **kwargs)

    monkeypatch.setattr(build, "_compile", counted)
    return calls


def test_a_shared_source_is_compiled_once_and_linked_into_each_library(tmp_path, monkeypatch):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    calls = _counting_compiles(monkeypatch)
    (tmp_path / "k.c").write_text("double twice(double x) { return 2.0 * x; }\n")
    (tmp_path / "a.c").write_text("double twice(double);\ndouble fa(double x) { return twice(x) + 1.0; }\n")
    (tmp_path / "b.c").write_text("double twice(double);\ndouble fb(double x) { return twice(x) - 1.0; }\n")
    import ctypes

    values = {}
    for name in ("a", "b"):
        path = build.build(name, [tmp_path / f"{name}.c"], shared=[tmp_path / "k.c"])
        fn = build.declare(build.load(path), f"f{name}", [ctypes.c_double], ctypes.c_double)
        values[name] = fn(3.0)
    assert values == {"a": 7.0, "b": 5.0}
    objects = [c for c in calls if c.endswith(".o")]
    assert len(objects) == 1 and objects[0].startswith("k-")          # the kernel once, not per library
    assert sorted(c.split("-")[0] for c in calls) == ["a", "b", "k"]
    assert build.build("a", [tmp_path / "a.c"], shared=[tmp_path / "k.c"]) and len(calls) == 3   # all cached
    # a corrupt cached object is rebuilt with a warning, never linked
    obj = next((tmp_path / "cache" / "lib").glob("k-*.o"))
    obj.write_bytes(b"garbage")
    (tmp_path / "a.c").write_text("double twice(double);\ndouble fa(double x) { return twice(x) + 2.0; }\n")
    with pytest.warns(RuntimeWarning, match="is corrupt"):
        path = build.build("a", [tmp_path / "a.c"], shared=[tmp_path / "k.c"])
    assert build.declare(build.load(path), "fa", [ctypes.c_double], ctypes.c_double)(3.0) == 8.0
    assert build.verify(obj) == ""


def test_a_prefetched_build_is_waited_for_and_not_compiled_again(tmp_path, monkeypatch):
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    calls = _counting_compiles(monkeypatch)
    src = tmp_path / "p.c"
    src.write_text("double f(double x) { return x + 1.0; }\n")
    build.prefetch("p", [src])
    build.prefetch("p", [src])            # started once
    path = build.build("p", [src])
    assert path.is_file() and build.verify(path) == "" and len(calls) == 1
    assert build._PENDING == {}


def test_a_failed_prefetch_raises_in_the_build_that_waits(fresh_cache, monkeypatch):
    refusing_compiler(fresh_cache, monkeypatch, "2.0", "refused in the background")
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(fresh_cache / "cache"))
    src = fresh_cache / "q.c"
    src.write_text("double f(double x) { return x; }\n")
    build.prefetch("q", [src])
    with pytest.raises(BuildError, match="refused in the background"):
        build.build("q", [src])


def test_a_workspace_starts_its_libraries_in_the_background_and_each_is_compiled_once(tmp_path, monkeypatch):
    from modelgen.workspace import Workspace

    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    calls = _counting_compiles(monkeypatch)
    ws = Workspace(["hoffmann_coulomb", "hoffmann_ostermeyer"], "auto")
    for name in ("hoffmann_coulomb", "hoffmann_ostermeyer"):
        ws.model(name)
    ws.start_builds()
    evs = [ws.evaluator(name) for name in ("hoffmann_coulomb", "hoffmann_ostermeyer")]
    assert [ev.backend for ev in evs] == ["c", "c"]
    stems = sorted(c.split("-")[0] for c in calls)
    assert stems == ["hoffmann_coulomb", "hoffmann_ostermeyer", "mg_band", "mg_eig", "mg_law"]
    assert [c for c in calls if c.endswith(".o")] == [c for c in calls if c.startswith("mg_eig-")]
    ref = modelgen.load_model("hoffmann_ostermeyer").evaluator("numpy")
    params = {"alpha": np.linspace(0.08, 0.12, 5)}
    assert np.allclose(evs[1].max_real(params), ref.max_real(params), rtol=1e-10, atol=1e-12)


def test_the_eigen_kernel_libraries_link_the_one_compiled_object_of_the_kernel(tmp_path, monkeypatch):
    """The stand-alone eigen kernel (``build.kernel``) and the FE reduced model's own copy
    (``mg_eig_fe``) are linked from the cached object file of ``csrc/mg_eig.c`` that the
    model libraries link (each compiled the kernel again before, 1.8-2.7 s each): in a
    cache holding only that object (the session's, copied), neither compiles ``mg_eig.c``,
    each is a link of the object, and both give the eigenvalues LAPACK gives."""
    from modelgen.fe import reduce

    if shutil.which(build.compiler()[0]) is None:
        pytest.skip("no C compiler on this machine")
    objects = kernel_cache.seed(tmp_path / "cache")      # the session's object (made once)
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(reduce, "_KERNEL", [])
    calls = []
    real = build._compile

    def counted(sources, include, flags, target, *args, **kwargs):
        calls.append((target.name, sorted(Path(s).name for s in sources)))
        return real(sources, include, flags, target, *args, **kwargs)

    monkeypatch.setattr(build, "_compile", counted)
    build.kernel.cache_clear()
    try:
        lib = build.kernel()
        fe = reduce._small_kernel()
        assert not [c for c in calls if "mg_eig.c" in c[1]], calls
        linked = sorted(name.split("-")[0] for name, sources in calls if sources == [objects[0].name])
        assert linked == ["mg_eig", "mg_eig_fe"] and len(calls) == 2, calls
        a = np.random.default_rng(5).normal(size=(7, 6, 6))
        ref = np.sort_complex(np.linalg.eigvals(a))
        for fn in (lib.mg_eigvals_batch, fe):
            wr, wi = np.empty((7, 6)), np.empty((7, 6))
            fn(7, 6, np.ascontiguousarray(a).ctypes.data, wr.ctypes.data, wi.ctypes.data)
            assert np.allclose(np.sort_complex(wr + 1j * wi), ref, rtol=1e-10, atol=1e-10)
    finally:
        build.kernel.cache_clear()
