"""Per-application fits on the synthetic procedure: accuracy vs ground truth, refits, flags."""

import pickle

import numpy as np
import pytest

import modelgen
from modelgen.data import Application
from modelgen.data import synth
from modelgen.identify.bands import simulator
from modelgen.identify.fit import ApplicationFit, BatchRefit, fit_application, fit_procedure, prepare

NAMES = ("alpha", "beta", "gamma", "delta", "epsilon", "T0")


@pytest.fixture(scope="module")
def law():
    return modelgen.load_model("hoffmann_ostermeyer").symbolic.friction_law


@pytest.fixture(scope="module")
def coulomb():
    return modelgen.load_model("hoffmann_coulomb").symbolic.friction_law


@pytest.fixture(scope="module")
def prepared(law):
    return prepare(law)


def applications(proc, shift=(0.0, 0.0)):
    m = proc.measured
    return [Application(id=i + 1, time=proc.time[i], mu=m["mu"][i] + shift[0],
                        temperature=m["temperature"][i] + shift[1], normal_force=m["normal_force"][i],
                        velocity=m["velocity"][i], rate_hz=100.0)
            for i in range(proc.time.shape[0])]


def relative_errors(fits, proc):
    return np.array([[f.params[k] / proc.params[k][i] - 1.0 for k in NAMES] for i, f in enumerate(fits)])


@pytest.fixture(scope="module")
def clean(prepared):
    proc = synth.generate(40, seed=3, model_error_on=False)
    return proc, [fit_application(a, prepared) for a in applications(proc)]


def test_recovers_true_parameters_without_model_error(clean):
    proc, fits = clean
    err = np.abs(relative_errors(fits, proc))
    ok = [f.status == "ok" for f in fits]
    assert np.mean(ok) >= 0.8                       # measured 0.9 (the rest flagged, not guessed)
    median = np.nanmedian(err, axis=0)
    # bar: 10 % for each parameter; measured ~0.01-0.02
    assert np.all(median <= 0.05), dict(zip(NAMES, median))
    for f in fits:
        assert f.status in ("ok", "non-identifiable")
        if f.status == "ok":
            assert f.strategy == "equation-error" and list(f.bands) == ["mu", "T_p"]
            assert np.isfinite(f.bands["mu"]).all() and f.bands["mu"][0] < 0 < f.bands["mu"][1]
            assert f.bands["T_p"][0] < 0 < f.bands["T_p"][1]
            assert f.covariance.shape == (6, 6) and np.all(np.diag(f.covariance) > 0)
            assert f.diagnostics["rmse_sim_mu"] < 0.01
        else:
            assert "not" in f.reason and any(np.isnan(v) for v in f.params.values())


def test_same_options_work_at_half_the_sampling_rate(clean, prepared):
    proc, _ = clean
    half = [Application(id=a.id, time=a.time[::2], mu=a.mu[::2], temperature=a.temperature[::2],
                        normal_force=a.normal_force[::2], velocity=a.velocity[::2], rate_hz=50.0)
            for a in applications(proc)[:20]]
    fits = [fit_application(a, prepared) for a in half]
    sub = type("P", (), {"params": {k: v[:20] for k, v in proc.params.items()}})
    median = np.nanmedian(np.abs(relative_errors(fits, sub)), axis=0)
    assert np.all(median <= 0.1), dict(zip(NAMES, median))      # measured 0.006-0.061


def test_model_error_inflates_friction_parameters_only(prepared):
    proc = synth.generate(30, seed=4, model_error_on=True)
    fits = [fit_application(a, prepared) for a in applications(proc)]
    median = np.nanmedian(np.abs(relative_errors(fits, proc)), axis=0)
    assert np.all(median[3:] <= 0.05)               # thermal law untouched: measured ~0.01-0.02
    assert np.all(median[:3] <= 0.3)                # measured ~0.05-0.1 (patch process in mu)
    bands = np.array([f.bands["mu"] for f in fits if f.status == "ok"])
    assert np.median(bands[:, 1] - bands[:, 0]) > 0.004


def test_refit_is_the_fit_of_shifted_data(prepared):
    proc = synth.generate(2, seed=5, model_error_on=True)
    app = applications(proc)[1]
    fit = fit_application(app, prepared)
    assert fit.status == "ok"
    np.testing.assert_allclose(fit.refit(np.zeros((1, 2)))[0], [fit.params[k] for k in NAMES], rtol=1e-8)
    shifts = np.array([[0.01, -3.0], [-0.02, 5.0]])
    got = fit.refit(shifts)
    se = np.sqrt(np.diag(fit.covariance))
    for k, d in enumerate(shifts):
        direct = fit_application(applications(proc, shift=d)[1], prepared)
        # the regression is refitted exactly; its bias corrections (the smoothers' bias on the
        # fitted law's signal, errors in variables) are those of the unshifted fit, which the
        # direct fit re-evaluates: measured 0.012 standard errors at most
        np.testing.assert_array_less(np.abs(got[k] - [direct.params[n] for n in NAMES]), 0.02 * se)
    corners = fit.corners()
    assert corners.shape == (4, 2) and fit.refit(corners).shape == (4, 6)
    # a higher temperature envelope moves the base temperature up by the same amount
    np.testing.assert_allclose(got[1, 5] - got[0, 5], 8.0, rtol=0.05)


def test_batch_refit_equals_refit_per_application(clean, prepared):
    _, fits = clean
    n = 3000                                             # plus a flat application: all parameters blocked
    flat = Application(id=99, time=np.arange(n) * 0.01, mu=np.full(n, 0.4), temperature=np.full(n, 100.0),
                       normal_force=np.full(n, 300.0), velocity=np.full(n, 2.0), rate_hz=100.0)
    fits = fits[:10] + [fit_application(flat, prepared)] + fits[10:20]
    rng = np.random.default_rng(2)
    apps = rng.integers(0, len(fits), 60)
    shifts = np.column_stack([rng.normal(0, 0.01, 60), rng.normal(0, 2.0, 60)])
    batch = BatchRefit(fits)(apps, shifts)
    single = np.vstack([fits[i].refit(shifts[k:k + 1]) for k, i in enumerate(apps)])
    assert np.array_equal(np.isnan(batch), np.isnan(single))
    assert np.all(np.isnan(batch[apps == 10])) and np.isfinite(batch[apps != 10]).all()
    # the same normal equations, multiplied in another order: equal to rounding of an
    # ill-conditioned solve (measured 2e-11 relative; the fit's own standard errors are ~1e-2)
    assert np.allclose(batch, single, rtol=1e-9, equal_nan=True)


def test_parameter_covariance_carries_the_reported_standard_errors(clean):
    _, fits = clean
    for f in fits:
        ok = np.isfinite(list(f.params.values()))
        se = np.sqrt(np.diag(f.covariance))
        rel = np.array([f.diagnostics[f"rel_se_{k}"] for k in f.params])
        assert np.allclose((se / np.abs(list(f.params.values())))[ok], rel[ok], rtol=1e-12)
        assert np.all(np.isnan(f.covariance[~ok])) and np.all(np.isnan(f.covariance[:, ~ok]))
        c = f.covariance[np.ix_(ok, ok)]
        assert np.allclose(c, c.T) and np.all(np.linalg.eigvalsh(c) > -1e-9 * se[ok].max() ** 2)


def test_flat_application_is_flagged_not_invented(prepared):
    n = 3000
    t = np.arange(n) * 0.01
    rng = np.random.default_rng(0)
    noisy = Application(id=7, time=t, mu=0.4 + 0.002 * rng.standard_normal(n),
                        temperature=100 + 0.3 * rng.standard_normal(n),
                        normal_force=300 * (1 + 0.003 * rng.standard_normal(n)),
                        velocity=2.0 * (1 + 0.002 * rng.standard_normal(n)), rate_hz=100.0)
    exact = Application(id=8, time=t, mu=np.full(n, 0.4), temperature=np.full(n, 100.0),
                        normal_force=np.full(n, 300.0), velocity=np.full(n, 2.0), rate_hz=100.0)
    reasons = []
    for app in (noisy, exact):
        fit = fit_application(app, prepared)
        assert fit.status == "non-identifiable"
        assert all(np.isnan(v) for v in fit.params.values())      # nothing fitted to noise
        assert "epsilon" in fit.reason and "T0" in fit.reason
        assert np.all(np.isnan(fit.refit(np.zeros((2, 2)))))
        reasons.append(fit.reason)
    assert "explains less than 10%" in reasons[0]
    assert "collinear" in reasons[1] and "F_n*v_r" in reasons[1]


def test_a_law_that_does_not_relax_is_rejected(prepared):
    n = 4000
    t = np.arange(n) * 0.01
    rng = np.random.default_rng(0)
    app = Application(id=5, time=t, mu=0.4 - 0.02 * np.exp(-t / 5) + 0.002 * rng.standard_normal(n),
                      temperature=100 + 2 * np.exp(t / 15) + 0.3 * rng.standard_normal(n),   # runs away
                      normal_force=300 * (0.3 + 0.7 * np.clip(t / 10, 0, 1)), velocity=np.full(n, 2.0),
                      rate_hz=100.0)
    fit = fit_application(app, prepared)
    assert fit.status == "non-identifiable"
    assert fit.diagnostics["relaxation_rate_T_p"] > 0
    assert "T_p' does not relax" in fit.reason
    assert np.isnan(fit.params["delta"]) and np.isnan(fit.params["T0"])


def test_coulomb_uses_the_smoothed_coefficient(coulomb):
    proc = synth.generate(1, seed=1)
    app = applications(proc)[0]
    fit = fit_application(app, coulomb)
    c = fit.coulomb
    assert fit.params["mu"] == c["mu_mean"]
    assert c["mu_min"] < c["mu_mean"] < c["mu_max"]
    # the smoothed extremes are inside the raw ones (sensor noise removed)
    assert app.mu.min() < c["mu_min"] and c["mu_max"] < app.mu.max()
    np.testing.assert_allclose(fit.bands["mu"], (c["mu_min"] - c["mu_mean"], c["mu_max"] - c["mu_mean"]))
    np.testing.assert_allclose(fit.refit([[0.01, 0.0], [-0.02, 3.0]])[:, 0], c["mu_mean"] + np.array([0.01, -0.02]))


def test_failed_application_is_kept_with_its_reason(prepared):
    app = Application(id=3, time=np.arange(10.0), mu=np.zeros(10), temperature=np.zeros(10),
                      normal_force=np.zeros(10), velocity=np.zeros(10), rate_hz=1.0,
                      status="failed", reason="time not monotonic at row 12")
    fit = fit_application(app, prepared)
    assert fit.status == "failed" and fit.reason == "time not monotonic at row 12"
    assert all(np.isnan(v) for v in fit.params.values())


def test_fits_pickle_and_map_over_an_executor(prepared, law):
    from modelgen.runtime.executor import Executor

    proc = synth.generate(3, seed=2)

    class P:
        def applications(self):
            return iter(applications(proc))

    seq = fit_procedure(P(), law)
    mapped = fit_procedure(P(), prepared, executor=Executor())
    assert [f.params for f in seq] == [f.params for f in mapped]
    back = pickle.loads(pickle.dumps(seq[0]))
    assert isinstance(back, ApplicationFit)
    np.testing.assert_array_equal(back.refit(back.corners()), seq[0].refit(seq[0].corners()))
    assert set(back.trace) == {"time", "measured", "simulated"} and back.trace["time"].size == 500
    assert set(back.trace["measured"]) == set(back.trace["simulated"]) == {"mu", "T_p"}


def test_exact_discretisation_matches_a_fine_step(law):
    sim = simulator(law)
    dt = 0.01
    t = np.arange(0, 30, dt)
    Fn = 300 * (0.2 + 0.8 * np.clip(t / 3, 0, 1))
    v = np.full_like(t, 2.0)
    p = np.array([1e-4, 3000.0, 10.7, 0.08, 0.04, 110.0])
    fast = sim.simulate(p, [0.35, 90.0], np.array([Fn, v]), dt)
    fine_t = np.arange(0, t[-1] + 1e-9, dt / 10)
    fine = sim.simulate(p, [0.35, 90.0], np.array([np.interp(fine_t, t, Fn), np.full_like(fine_t, 2.0)]),
                        dt / 10)[:, ::10]
    np.testing.assert_allclose(fast, fine, rtol=2e-6)


def test_compiled_composition_agrees_with_the_prefix_scan(law, monkeypatch):
    from modelgen.lawsim import exponential

    sim = simulator(law)
    if exponential._sweep_kernel() is None:
        pytest.skip("no C compiler on this machine")
    dt = 0.01
    t = np.arange(5000) * dt
    u = np.array([300 * (0.1 + 0.9 * np.clip(t / 3, 0, 1)), np.full_like(t, 2.0)])
    p = np.array([1e-4, 3000.0, 10.7, 0.08, 0.04, 110.0])
    compiled = sim.simulate(p, [0.35, 90.0], u, dt)
    monkeypatch.setattr(exponential, "_sweep_kernel", lambda: None)
    np.testing.assert_allclose(compiled, sim.simulate(p, [0.35, 90.0], u, dt), rtol=1e-12)


def test_output_error_refinement_never_worsens_the_simulation(prepared):
    proc = synth.generate(2, seed=6, model_error_on=True)
    app = applications(proc)[1]
    base = fit_application(app, prepared)
    refined = fit_application(app, prepared, {"refine": True})
    assert refined.diagnostics["output_error_cost"] <= refined.diagnostics["equation_error_cost"]
    assert refined.diagnostics["rmse_sim_mu"] <= base.diagnostics["rmse_sim_mu"] * (1 + 1e-9)


@pytest.mark.slow
def test_an_output_error_fit_whose_start_overflows_on_the_coarse_grid_warns_nothing_and_fits(capfd, recwarn):
    """Ostermeyer 10-s stop brakings with a quarter of the default gamma: on the 0.1-s
    comparison grid the output-error simulation from the start diverges (residuals of ~1e154
    and beyond: the explicit RK4 steps are 11-19 of the law's relaxation times there). Such a
    point is a rejected step, silently; and the start itself is judged on a grid refined for
    the law (before, applications whose start overflowed were failed, though the start lay
    within 10 % of the truth): every fit ends with finite values near the truth, no warning.
    Where no grid helps, the failure keeps its reason (``tests/test_oe_start_grid.py``)."""
    import warnings

    from lawdata import law_procedure
    from modelgen.identify.fit import FitOptions

    model = modelgen.load_model("hoffmann_ostermeyer")
    apps, truth = law_procedure("hoffmann_ostermeyer", "stop", n_apps=4, seed=2, duration=10.0, speeds=(3.0, 8.0),
                                nominal={"gamma": model.law.defaults["gamma"] / 4})
    prep = prepare(model.law)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        fits = [fit_application(app, prep, FitOptions(strategy="output-error")) for app in apps]
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in recwarn]
    captured = capfd.readouterr()
    assert "overflow" not in captured.err and "RuntimeWarning" not in captured.err, captured.err
    for i, f in enumerate(fits):   # never a finite-looking verdict on non-finite numbers
        assert f.status in ("ok", "non-identifiable"), f.reason
        assert f.status != "ok" or all(np.isfinite(v) for v in f.params.values())
        for name in ("alpha", "beta", "gamma"):
            if np.isfinite(f.params[name]):
                assert f.params[name] == pytest.approx(truth[name][i], rel=0.05), (i, name)


def test_the_damped_step_rejects_a_trial_whose_cost_overflows():
    """A residual that overflows away from the minimum: the loop raises its damping and
    still reaches the minimum, silently."""
    import warnings

    from modelgen.identify import gauss_newton

    def fun(theta):
        x = theta[0]
        with np.errstate(over="ignore"):
            big = np.exp(np.float64(400.0) * (x - 1.5)) if x > 1.5 else 0.0
        r = np.array([x - 1.0 + big, 0.1 * (x - 1.0)])
        J = np.array([[1.0 + 400.0 * big], [0.1]])
        return r, J

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = gauss_newton.solve(fun, np.array([1.4]), step=lambda r, J, lam: np.array([10.0]) / (1.0 + lam)
                                 if lam < 1.0 else gauss_newton.marquardt_step(r, J, lam))
    assert np.isfinite(sol.cost) and abs(sol.theta[0] - 1.0) < 1e-6, sol
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        start = gauss_newton.solve(fun, np.array([3.0]))
    assert start.converged is False and "overflow" in start.message and start.cost == np.inf
