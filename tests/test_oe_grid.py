"""Output error's comparison grid (modelgen.identify.grid): no window straddles an input's jump.

The records are ``benchmarks/bench_slide_hold_slide.py``'s velocity schedule with the ageing
law integrated by scipy (not the project's simulator), the coefficient with a tiny noise so
that a bias of the grid, which no repetition of the measurement averages away, shows far
beyond the standard error.
"""

from pathlib import Path

import numpy as np
import pytest

from benchmark_module import benchmark
from modelgen import load_model
from modelgen.data import Application
from modelgen.identify import grid, input_resolution
from modelgen.identify.least_squares import OutputError

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    return benchmark('bench_slide_hold_slide')


def _record(noise=1e-5, hold=3.0, d_c=0.5, seed=0):
    bench = _bench()
    t, v = bench.velocity_schedule(hold)
    theta = bench.integrate_theta(t, v, 1.3 * d_c, d_c)
    with np.errstate(divide="ignore"):
        mu = bench.TRUTH["mu_0"] + bench.TRUTH["a"] * np.log(v) + bench.TRUTH["b"] * np.log(theta / d_c)
    mu[v == 0] = 0.37                                  # a static level in the hold (left out)
    rng = np.random.default_rng(seed)
    n = t.size
    app = Application(id=1, time=t, mu=mu + noise * rng.standard_normal(n),
                      temperature=25.0 + 0.3 * rng.standard_normal(n), normal_force=np.full(n, 200.0),
                      velocity=v.copy(), rate_hz=bench.RATE_HZ)
    return app, {**bench.TRUTH, "D_c": d_c}


def test_velocity_steps_inside_a_window_do_not_bias_output_error():
    """One-sample velocity steps (1 -> 3 -> 1 m/s, a hold, 1 m/s) at 100 Hz, fitted on the
    default 0.1 s grid: the four jumps are found and the parameters come back within 2e-4 of
    the truth. On the regular grid, windows across the jumps (before), a was 0.64 % low, b
    0.11 % and D_c 0.19 % (z -15, -5, -4 at this noise); split at the jumps but with each
    window's mean compared with the simulated value at its node, a +0.19 % (z +9)."""
    law = load_model("hoffmann_ratestate").law
    app, truth = _record()
    est = OutputError(law).fit(app)
    assert est.status_ == "ok", est.reason_
    assert est.diagnostics_["n_input_jumps"] == 4
    se = dict(zip(est.params_, np.sqrt(np.diag(est.covariance_))))
    for p in ("mu_0", "a", "b", "D_c"):
        assert abs(est.params_[p] / truth[p] - 1.0) < 2e-4, (p, est.params_[p])
    assert abs(est.params_["a"] - truth["a"]) < 3.0 * se["a"], (est.params_["a"], se["a"])


def test_jumps_are_found_against_the_inputs_own_variation():
    """Steps are jumps whatever the noise; noise, a smooth sweep and a 30-sample ramp are not
    (the ramp's corners are refined instead: test_fast_ramps_are_refined_not_split)."""
    rng = np.random.default_rng(2)
    n = 3000
    k = np.arange(n)
    steps = np.where(k < 1000, 1.0, np.where(k < 2000, 3.0, 0.0))
    noisy = steps * (1.0 + 0.002 * rng.standard_normal(n))
    assert grid.jumps(noisy[None, :], 100).tolist() == [1000, 2000]
    assert grid.jumps(steps[None, :], 100).tolist() == [1000, 2000]
    sweep = 2.0 + np.sin(k / 300.0) + 0.003 * rng.standard_normal(n)
    ramp = 1.0 + np.clip((k - 1500) / 30.0, 0.0, 1.0)
    assert grid.jumps(np.vstack([sweep, ramp]), 100).size == 0
    assert grid.comparison_grid(sweep[None, :], 10).uniform
    assert grid.comparison_grid(np.vstack([sweep, ramp]), 10).n_jumps == 0


def test_the_regular_grid_is_the_block_grid_and_window_means_are_exact_for_quadratics():
    """Without jumps: nodes at every stride-th sample, windows of stride samples centred on
    them (truncated at the ends). With jumps: no window straddles one, two empty nodes at the
    jump, and the window-mean weights reproduce the discrete mean of a quadratic exactly in
    every window, the first and last of a segment too."""
    g = grid.regular(95, 10)
    assert g.time.tolist() == list(range(0, 95, 10))
    assert g.lo[:2].tolist() == [0, 5] and g.hi[:2].tolist() == [5, 15] and g.hi[-1] == 95
    raw = np.concatenate([np.ones(95), 3.0 * np.ones(57)])[None, :]
    g = grid.comparison_grid(raw, 10)
    assert not g.uniform
    empty = np.flatnonzero(g.hi == g.lo)
    assert g.time[0] == 0 and g.hi[0] == g.lo[0] == 0            # the record's start: its initial state
    empty = empty[1:]
    assert empty.size == 2 and np.all(g.lo[empty] == 95) and np.all(g.time[empty] == 94.5)
    assert not np.any((g.lo < 95) & (g.hi > 95))
    assert g.steps(0.01)[0, empty[0]] == pytest.approx(0.0)
    weights = grid.window_weights(g, g.hi > g.lo)
    t = np.arange(152.0)
    f = 0.3 + 0.02 * t - 3e-4 * t ** 2
    value = 0.3 + 0.02 * g.time - 3e-4 * g.time ** 2
    quadrature = sum(w * np.roll(value, -o) for w, o in zip(weights, (-2, -1, 0, 1, 2)))
    real = g.hi > g.lo
    assert np.allclose(quadrature[real], g.means(f)[0][real], rtol=0, atol=1e-12)
    assert np.max(np.abs(value[real] - g.means(f)[0][real])) > 1e-3        # the node's value is not


def test_fast_ramps_are_refined_not_split():
    """A 30-sample ramp on a 10-sample grid: windows of 2-3 samples about its corners (where
    the 10-sample moving mean bends, widened by a stride on each side), the regular
    10-sample windows elsewhere, no jump; a window's residual weight is the root of its
    samples over the stride. A smooth sweep (2 +- 1 m/s over 4 s at 100 Hz, noisy) is not
    refined: its grid is the regular one."""
    k = np.arange(3000)
    ramp = 2.0 + 2.0 * np.clip((k - 1500) / 30.0, 0.0, 1.0)
    g = grid.comparison_grid(ramp[None, :], 10)
    assert not g.uniform and g.n_jumps == 0
    width = g.hi - g.lo
    narrow = np.flatnonzero((width > 0) & (width < 5))
    assert set(width[narrow]) <= {2, 3}
    assert 1500 - 25 <= g.lo[narrow].min() <= 1500 - 10 and 1530 + 10 <= g.hi[narrow].max() <= 1530 + 25
    assert g.n_fine == narrow.size
    assert np.all(np.abs(width[(width >= 5)] - 10) <= 1)
    assert np.allclose(g.weights, np.sqrt(width / 10.0))
    assert np.array_equal(np.concatenate([np.arange(lo, hi) for lo, hi in zip(g.lo, g.hi)]), k)
    rng = np.random.default_rng(3)
    sweep = 2.0 + np.sin(2 * np.pi * k / 400.0) + 0.004 * rng.standard_normal(k.size)
    assert grid.comparison_grid(sweep[None, :], 10).uniform


def test_fast_velocity_ramps_do_not_bias_output_error():
    """Rate-and-state at D_c 0.5 m on 0.3 s velocity ramps between 1 and 4 m/s
    (benchmarks/bench_ramps.py: the ageing law integrated by scipy, theta carried over), the
    coefficient's noise 2.5e-6, fitted on the default 0.1 s grid: every parameter within
    0.3 % of the truth. On the grid of before (no refinement at the ramps' corners) a was
    2.6 % low, b 1.2 % and D_c 2.8 % high."""
    bench = benchmark("bench_ramps")
    law = load_model("hoffmann_ratestate").law
    apps, truth = bench.procedure(0, 0.5, 0.3, apps=2, noise_scale=1e-3)
    est = OutputError(law).fit(apps[1])
    assert est.status_ == "ok", est.reason_
    assert est.grid_.n_fine > 0 and est.grid_.n_jumps == 0
    for p in ("mu_0", "a", "b", "D_c"):
        assert abs(est.params_[p] / truth[p] - 1.0) < 3e-3, (p, est.params_[p], truth[p])


def test_a_grid_coarse_for_the_laws_relaxation_is_refitted_finer(monkeypatch):
    """Rate-and-state at D_c 0.05 m on the ramps of benchmarks/bench_ramps.py: at 4 m/s the
    ageing law relaxes in 12.5 ms, and a 0.1 s RK4 step (8 relaxation times) is unstable. The
    fitted law's relaxation is checked along the record and the fit repeated on the grid
    whose steps it resolves (here 0.02 s, the finest with window means of the inputs): D_c
    within 0.5 % of the truth. On the 0.1 s grid (before) the fit was `ok` with D_c 2.6
    times the truth (+156 %). At this noise (COF / 1000) the ramps' corners between the
    0.02 s nodes move mu_0 by 1.6 standard errors (:mod:`modelgen.identify.input_resolution`:
    not ``ok``); the check is off where the grid's accuracy is measured."""
    bench = benchmark("bench_ramps")
    law = load_model("hoffmann_ratestate").law
    apps, truth = bench.procedure(0, 0.05, 0.3, apps=3, noise_scale=1e-3)
    flagged = OutputError(law).fit(apps[2])
    assert flagged.status_ == "non-identifiable" and flagged.diagnostics_["input_shift_se"] > 1.0
    monkeypatch.setattr(input_resolution, "INPUT_SHIFT_SE", np.inf)
    est = OutputError(law).fit(apps[2])
    assert est.status_ == "ok", est.reason_
    assert est.diagnostics_["oe_step_law"] == pytest.approx(0.02)
    for p in ("mu_0", "a", "b", "D_c"):
        assert abs(est.params_[p] / truth[p] - 1.0) < 5e-3, (p, est.params_[p], truth[p])


def _independent_drags(tmp_path, monkeypatch, n: int, noise: float):
    """Drags of benchmarks/independent_truth.py (seed 21: constant speed, 0.4 s force ramps,
    the Ostermeyer law integrated by scipy) with every sensor noise scaled by ``noise``."""
    it = benchmark("independent_truth")
    for k, v in dict(it.NOISE).items():
        monkeypatch.setitem(it.NOISE, k, v * noise)
    path = tmp_path / "drags.csv"
    truth = it.generate(21, n, path, replicates=0, kinds=("drag",))
    from modelgen.data import open_procedure

    return list(open_procedure(path).applications())[:n], truth["applications"], it.PARAMS


def test_force_ramps_at_constant_speed_are_refined_and_do_not_bias_output_error(tmp_path, monkeypatch):
    """The force is an input of the Ostermeyer law (``r = F_n v``): its 0.4 s ramps on drags
    at constant speed are refined on their own scale (the speed does not change), and the
    noise-free twin of each drag is fitted on the default 0.1 s grid with the ridge α, β, γ
    and δ within 0.03 standard errors of the real noise (the sensor noise scaled by 1e-3,
    z scaled back). Without the refinement (``grid.FINE = 1``: the regular grid) α was
    0.23 and 0.21 se off on two of these four drags (β and γ 0.22 and 0.20). The input check
    (:mod:`modelgen.identify.input_resolution`) is off: at the scaled noise the ramps' corners
    move β by up to 4.3 of these fits' standard errors (0.004 of the real noise's)."""
    from modelgen.identify.fit import estimate

    monkeypatch.setattr(input_resolution, "INPUT_SHIFT_SE", np.inf)

    scale = 1e-3
    apps, truth, params = _independent_drags(tmp_path, monkeypatch, 4, scale)
    law = load_model("hoffmann_ostermeyer").law
    for app in apps:
        est = estimate(app, law, {"strategy": "output-error", "oe_step": 0.1})
        assert est.status_ == "ok", est.reason_
        assert est.grid_.n_fine > 0
        a = truth[app.id - 1]
        se = dict(zip(est.params_, np.sqrt(np.diag(est.covariance_))))
        for p in ("alpha", "beta", "gamma", "delta"):
            z = (est.params_[p] - a[p]) / se[p] * scale
            assert abs(z) < 0.03, (app.id, p, z)
