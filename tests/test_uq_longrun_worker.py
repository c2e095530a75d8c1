"""The sequence model with its restricted likelihoods in a worker process
(:func:`modelgen.uq.longrun.long_run_soon`): the same numbers as :func:`long_run` to the last
bit wherever they ran, computed here when the worker fails, and the worker's part needs no
scipy.special (what a worker would otherwise import at the statistics stage)."""

import concurrent.futures
import pickle
import subprocess
import sys
import textwrap

import numpy as np

from modelgen.uq import longrun


def _record(seed=7, n=120):
    rng = np.random.default_rng(seed)
    e = rng.normal(size=n)
    a = np.empty(n)
    a[0] = e[0]
    for t in range(1, n):                          # memory of about 5 applications
        a[t] = 0.8 * a[t - 1] + 0.6 * e[t]
    design = np.column_stack([np.linspace(-1, 1, n), np.cos(np.arange(n) / 7.0)])
    margins = 0.3 * a + 0.2 * design[:, 0] - 0.1
    margins[[3, 40]] = np.nan                      # failed applications are left out
    return margins, design


def _same(a: longrun.LongRun, b: longrun.LongRun) -> bool:
    return pickle.dumps(a.as_dict()) == pickle.dumps(b.as_dict())


def test_likelihoods_in_a_worker_process_give_the_same_long_run():
    from modelgen.runtime.executor import ProcessExecutor

    margins, design = _record()
    here = longrun.long_run(margins, level=0.9, seed=3, design=design)
    with ProcessExecutor(1) as pool:
        pending = longrun.long_run_soon(margins, level=0.9, seed=3, design=design, submit=pool.submit)
        assert pending.future is not None
        got = pending.result()
    assert _same(got, here)
    assert here.available and 0.0 < here.lo < here.hi < 1.0


def test_a_failed_worker_or_none_to_spare_computes_the_likelihoods_here():
    margins, design = _record(seed=11)
    here = longrun.long_run(margins, seed=5, design=design)

    def failed(fn):
        future = concurrent.futures.Future()
        future.set_exception(RuntimeError("worker lost"))
        return future

    assert _same(longrun.long_run_soon(margins, seed=5, design=design, submit=failed).result(), here)
    assert _same(longrun.long_run_soon(margins, seed=5, design=design, submit=lambda fn: None).result(), here)
    short = longrun.long_run_soon(margins[:10], submit=failed).result()     # too few: nothing submitted
    assert not short.available and "fewer than" in short.reason


def test_the_workers_part_does_not_import_scipy_special(tmp_path):
    margins, design = _record(seed=2)
    x = margins[np.isfinite(margins)]
    inputs = longrun._posterior_inputs(x, design[np.isfinite(margins)])
    args = (inputs["u"], inputs["X"], inputs["grid"])
    (tmp_path / "args.pkl").write_bytes(pickle.dumps(args))
    child = textwrap.dedent(f"""
        import pickle, sys
        from modelgen.uq import longrun
        args = pickle.load(open({str(tmp_path / "args.pkl")!r}, "rb"))
        out = longrun.reml_loglik_task(*args)
        pickle.dump((out, "scipy.special" in sys.modules), open({str(tmp_path / "out.pkl")!r}, "wb"))
    """)
    subprocess.run([sys.executable, "-c", child], check=True)
    loglik, imported = pickle.loads((tmp_path / "out.pkl").read_bytes())
    assert not imported
    np.testing.assert_array_equal(loglik, longrun.reml_loglik(*args[:2], *args[2].T)[0])
    assert np.isfinite(loglik).all() and loglik.shape == (inputs["grid"].shape[0],)
