"""TV smoothing of many signals at once (one fit task's applications in lockstep, one
compiled step per iteration for all) gives the numbers of the one-at-a-time NumPy loop to
the last bit, stopping rule and errors included."""

import numpy as np
import pytest

from modelgen.errors import UserError
from modelgen.identify import tvr


def _signals():
    rng = np.random.default_rng(7)
    out = []
    for k in range(9):
        n = int(rng.integers(3, 1500)) if k else 3
        t = np.arange(n) * 0.01
        f = np.sin(t * rng.uniform(0.2, 3.0)) + 0.05 * rng.standard_normal(n) + 0.3 * (t > t[n // 2])
        w = None
        if k % 3 == 1:
            w = (rng.random(n) > 0.1).astype(float)
            w[:3] = 1.0
            f = np.where(w > 0, f, np.nan)
        out.append((f, 0.01, float(rng.choice([1e-3, 0.05, 1.0])), {"weights": w, "tol": 1e-4, "return_info": True}))
    out.append((np.full(50, 2.5), 0.01, 1.0, {"return_info": True}))        # constant: no iteration
    out.append((out[2][0], 0.01, 0.05, {"return_info": True, "max_iter": 3}))  # stopped by the guard
    return out


def _numpy_loop(monkeypatch):
    """smooth() with the step in NumPy (only the banded solve compiled), as before."""
    library = dict(tvr._band_library())
    library.pop("mg_tvr_steps", None)
    monkeypatch.setattr(tvr, "_band_library", lambda: library)


def test_many_at_once_equals_one_at_a_time_and_the_numpy_loop(monkeypatch):
    jobs = _signals()
    together = tvr.smooth_many(jobs)
    alone = [tvr.smooth(f, dt, alpha, **opts) for f, dt, alpha, opts in jobs]
    _numpy_loop(monkeypatch)
    reference = [tvr.smooth(f, dt, alpha, **opts) for f, dt, alpha, opts in jobs]
    assert reference[-1][2].iterations == 3 and not reference[-1][2].converged
    assert reference[-2][2].iterations == 0
    assert sum(r[2].iterations for r in reference) > 40
    for a, b, c in zip(together, alone, reference):
        for x, y, z in zip(a[:2], b[:2], c[:2]):
            assert np.array_equal(x, z) and np.array_equal(y, z)
        assert a[2] == c[2] and b[2] == c[2]


def test_a_bad_signal_is_its_own_jobs_error_not_the_others():
    good = (np.sin(np.arange(200) * 0.05), 0.01, 0.05, {})
    out = tvr.smooth_many([good, (np.ones(2), 0.01, 0.05, {}), good])
    assert isinstance(out[1], UserError)
    assert np.array_equal(out[0][0], tvr.smooth(*good[:3])[0]) and np.array_equal(out[2][1], out[0][1])
    with pytest.raises(UserError, match="at least 3 samples"):
        tvr.smooth(np.ones(2), 0.01, 0.05)


def test_a_fit_tasks_applications_smoothed_together_give_the_fits_of_each_alone():
    from modelgen import load_model
    from modelgen.data import Application, synth
    from modelgen.identify.base import Signals
    from modelgen.identify.fit import estimate, prepare

    proc = synth.generate(6, seed=11, duration=30.0)
    m = proc.measured
    apps = [Application(id=i + 1, time=proc.time[i], mu=m["mu"][i].copy(), temperature=m["temperature"][i],
                        normal_force=m["normal_force"][i], velocity=m["velocity"][i], rate_hz=100.0)
            for i in range(proc.time.shape[0])]
    apps[2].mu[100:130] = np.nan          # a dropout: fidelity weights in that application's smoothing
    law = prepare(load_model("hoffmann_ostermeyer").symbolic.friction_law)
    together = Signals.together(apps)
    assert len(together[0]._siblings) > 1
    for app, signals in zip(apps, together):
        a = estimate(app, law, None, signals).result()
        b = estimate(app, law, None, Signals(app)).result()
        assert (a.status, a.reason) == (b.status, b.reason)
        assert np.array_equal(np.array(list(a.params.values())), np.array(list(b.params.values())), equal_nan=True)
        assert a.diagnostics.keys() == b.diagnostics.keys()
        assert {k: v for k, v in a.diagnostics.items() if not isinstance(v, float)} == \
            {k: v for k, v in b.diagnostics.items() if not isinstance(v, float)}
        assert all(np.array_equal(a.diagnostics[k], b.diagnostics[k], equal_nan=True) for k in a.diagnostics
                   if isinstance(a.diagnostics[k], float))
