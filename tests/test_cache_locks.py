"""Two processes that need the same cache entry at once build it once (modelgen.runtime.locks):
the second waits for the first and reads what it wrote, and gets the same numbers.

Each process is held at a barrier (a file the test creates) so both ask for the entry
together, and the builder is slowed down (a sleep in the counted wrapper), so without the
lock both would build it; each build appends a line to a count file.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import tiny_models
from modelgen.runtime import locks

TESTS = Path(__file__).resolve().parent

DERIVE = """
import os, sys, time
from pathlib import Path
sys.path.insert(0, {tests!r})
count, go, model = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
import numpy as np
import modelgen
import modelgen.symbolic.derive as d
original = d.derive
def counted(spec):
    with count.open("a") as f:
        f.write(f"{{os.getpid()}}\\n")
    time.sleep(float(os.environ.get("HOLD", "0.3")))
    return original(spec)
d.derive = counted
while not go.exists():
    time.sleep(0.01)
ev = modelgen.load_model(model).evaluator("reference")
print(repr(np.sort_complex(ev.eigenvalues({{"k": np.array([4.0, 9.0])}})).tolist()))
"""

COMPILE = """
import ctypes, os, sys, time
from pathlib import Path
count, go, source = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
from modelgen.codegen import build
original = build._compile
def counted(*args, **kwargs):
    with count.open("a") as f:
        f.write(f"{{os.getpid()}}\\n")
    time.sleep(0.5)
    return original(*args, **kwargs)
build._compile = counted
while not go.exists():
    time.sleep(0.01)
lib = build.load(build.build("twice", [source]))
lib.twice.restype = ctypes.c_double
lib.twice.argtypes = [ctypes.c_double]
print(lib.twice(21.0))
"""


def _together(script: str, args: list[str], cache: Path, tmp_path: Path, n: int = 2, **env) -> tuple[list, list]:
    """Start ``n`` processes of ``script`` on one cache, release them at once; their outputs
    and the pids that built."""
    count, go = tmp_path / "count", tmp_path / "go"
    environment = {**os.environ, "MODELGEN_CACHE_DIR": str(cache), **env}
    procs = [subprocess.Popen([sys.executable, "-c", script, str(count), str(go), *args], env=environment,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(n)]
    time.sleep(0.2)
    go.touch()
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), [err[-800:] for _, err in outs]
    built = count.read_text().split() if count.exists() else []
    return [out.strip() for out, _ in outs], built


def test_two_processes_deriving_one_model_derive_it_once_and_agree(tmp_path):
    tiny_models.write(tmp_path)
    script = DERIVE.format(tests=str(TESTS))
    outs, built = _together(script, [str(tmp_path / "model.toml")], tmp_path / "cache", tmp_path)
    assert len(built) == 1, built
    assert outs[0] == outs[1]
    assert np.allclose(np.array(eval(outs[0])), _block_eigenvalues(), rtol=1e-12)   # noqa: S307
    entries = (tmp_path / "cache" / "symbolic").glob("block_coulomb-*.pickle")
    assert len([p for p in entries if "-facts" not in p.name]) == 1


def _block_eigenvalues():
    """x'' + c x' + k x = 0 with m = 1, c = 0.1 (Coulomb friction adds a constant force only):
    -c/2 -+ j sqrt(k - c^2/4) at k = 4 and 9, each pair sorted as np.sort_complex sorts it."""
    return np.array([[complex(-0.05, -np.sqrt(k - 0.0025)), complex(-0.05, np.sqrt(k - 0.0025))] for k in (4.0, 9.0)])


def test_two_processes_compiling_one_library_compile_it_once_and_both_load_it(tmp_path):
    source = tmp_path / "twice.c"
    source.write_text("double twice(double x) { return 2.0 * x; }\n")
    outs, built = _together(COMPILE, [str(source)], tmp_path / "cache", tmp_path)
    assert outs == ["42.0", "42.0"]
    assert len(built) == 1, built
    libraries = [p for p in (tmp_path / "cache" / "lib").glob("twice-*") if not p.name.endswith(".sha256")]
    assert len(libraries) == 1


def test_a_builder_killed_while_it_holds_the_lock_leaves_no_lock_and_no_entry(tmp_path):
    """The lock dies with its holder (flock): the next process derives, and the entry the
    killed one never wrote is not there half-written."""
    tiny_models.write(tmp_path)
    cache = tmp_path / "cache"
    script = DERIVE.format(tests=str(TESTS))
    count, go = tmp_path / "count", tmp_path / "go"
    go.touch()
    env = {**os.environ, "MODELGEN_CACHE_DIR": str(cache), "HOLD": "60"}
    holder = subprocess.Popen([sys.executable, "-c", script, str(count), str(go), str(tmp_path / "model.toml")],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    for _ in range(600):               # until it is inside the derivation, holding the lock
        if count.exists():
            break
        time.sleep(0.05)
    holder.send_signal(signal.SIGKILL)
    holder.wait(timeout=30)
    assert not list((cache / "symbolic").glob("*.pickle"))
    count.unlink()
    outs, built = _together(script, [str(tmp_path / "model.toml")], cache, tmp_path, n=1, HOLD="0")
    assert len(built) == 1 and np.allclose(np.array(eval(outs[0])), _block_eigenvalues(), rtol=1e-12)  # noqa: S307


def test_without_a_usable_lock_folder_the_block_runs_unlocked(tmp_path):
    blocker = tmp_path / "cache"
    blocker.mkdir()
    (blocker / "locks").write_text("a file where the lock folder would be")
    with locks.entry_lock(blocker / "lib" / "x.so") as held:
        assert held is False
    with locks.entry_lock(tmp_path / "other" / "lib" / "x.so") as held:
        assert held is True
    assert locks.lock_path(tmp_path / "c" / "lib" / "x.so") == tmp_path / "c" / "locks" / "lib-x.so.lock"


def test_a_refused_model_is_derived_once_per_process_and_again_once_a_default_changes(tmp_path, monkeypatch):
    """A refusal is remembered under the entry's key (the files' content and names): a load
    and a command on one refused file derive it once; the same file with another default is
    a new key, derived and accepted, with the numbers of its own defaults."""
    import pytest

    import modelgen
    import modelgen.symbolic.derive as derive_module
    from modelgen.errors import ModelFileError

    path = tiny_models.write(tmp_path, name="block_logspring")
    tiny_models.patch(tmp_path, "block.toml", 'K = "k"', 'K = "k*log(10*c - 1)/log(2)"')   # log(0) at c = 0.1
    calls = []
    original = derive_module.derive
    monkeypatch.setattr(derive_module, "derive", lambda spec: calls.append(spec.hash) or original(spec))
    for _ in range(2):
        with pytest.raises(ModelFileError, match="default parameters"):
            modelgen.load_model(path).evaluator("reference")
    assert len(calls) == 1
    tiny_models.patch(tmp_path, "block.toml", 'c = { default = 0.1,', 'c = { default = 0.3,')   # K = k there
    ev = modelgen.load_model(path).evaluator("reference")
    assert len(calls) == 2
    got = np.sort_complex(ev.eigenvalues({"k": np.array([4.0])})[0])
    assert np.allclose(got, [complex(-0.15, -np.sqrt(4 - 0.0225)), complex(-0.15, np.sqrt(4 - 0.0225))], rtol=1e-12)
