"""``data synth`` of one 50 s application at 100 Hz with a law that is not linear in its states.

The law is the two-state spring-slider of rsfmodel's test cases
(tests/data/rsfmodel/spring_dieterich2.toml, mapped to the rig's velocity column): stiff
(the slider speed is an exponential of the friction) and nonlinear. The new generator
(one LSODA integration per application, :mod:`modelgen.data.truthode`; start states by
:mod:`modelgen.lawsim.steady`; long time chunks for a small batch) is timed against the
previous one kept as the reference function :func:`reference` (all applications at once by
exponential Rosenbrock sub-steps, Newton on the end maps, relaxation to the start state,
32-sample chunks), in the same process after one warm-up call of each (the law's derivation
and compilation are cached, as in a second call of a session). Prints both times, their
ratio, the target (<= 0.5 s) and the largest difference between the two truths (the
reference integrates to 1e-5 relative). The shipped laws that are linear in their states
(ratestate, ostermeyer; exact steps, unchanged method) are timed the same way. A fresh
``modelgen data synth`` process adds the imports and the law's derivation (seconds). Usage::

    python benchmarks/bench_synth_law.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import timed  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TARGET_S = 0.5


def law_file(folder: Path) -> Path:
    text = (ROOT / "tests" / "data" / "rsfmodel" / "spring_dieterich2.toml").read_text()
    path = folder / "spring2.toml"
    path.write_text(text + '\n[measured]\nv_lp = "velocity"\ncoefficient = "mu"\n')
    return path


def current(law: Path, seed: int = 0):
    from modelgen.data import synth

    return synth.generate(1, seed=seed, duration=50.0, rate=100.0, law=law)


@contextlib.contextmanager
def _previous_generator():
    from modelgen.data import synth
    from modelgen.lawsim import exponential

    saved = synth.NONLINEAR_METHOD, exponential.CHUNK_ELEMENTS, exponential.Integrator._steady_shared
    synth.NONLINEAR_METHOD, exponential.CHUNK_ELEMENTS = "ere", 0
    exponential.Integrator._steady_shared = lambda self, *args: None
    try:
        yield
    finally:
        synth.NONLINEAR_METHOD, exponential.CHUNK_ELEMENTS, exponential.Integrator._steady_shared = saved


def reference(law: Path, seed: int = 0):
    """The previous generator (exponential Rosenbrock sweeps, relaxation start, 32-sample chunks)."""
    with _previous_generator():
        return current(law, seed)


def _compare(law: Path, repeat: int) -> None:
    current(law), reference(law)                      # warm-up: derivation and compilation
    t_new, new = timed(lambda: current(law, 1), repeat)
    t_old, old = timed(lambda: reference(law, 1), 1)
    mu_new, mu_old = new.truth["mu_law"].values, old.truth["mu_law"].values
    print(f"law {law.name}: {np.count_nonzero(np.isfinite(mu_new))} loaded samples")
    print(f"  current generator   {t_new:8.3f} s (best of {repeat})   target <= {TARGET_S} s: "
          f"{'met' if t_new <= TARGET_S else 'NOT met'}")
    print(f"  previous generator  {t_old:8.3f} s")
    print(f"  ratio previous / current: {t_old / t_new:.1f}")
    print(f"  largest difference of the truth: mu {np.nanmax(np.abs(mu_new - mu_old)):.2e}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print("one application, 50 s at 100 Hz, in-process after a warm-up call")
    with tempfile.TemporaryDirectory() as tmp:
        _compare(law_file(Path(tmp)), args.repeat)
    for name in ("ratestate.toml", "ostermeyer.toml"):   # laws linear in their states (exact steps)
        _compare(ROOT / "modelgen" / "models" / name, args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
