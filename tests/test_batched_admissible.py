"""The admissibility check's steady states of several applications solved together
(:func:`modelgen.identify.admissible.steady_coefficients_many`, used by the fit of a group of
applications) give the numbers of each alone, and the records of a group are those of each
application fitted alone, failures included."""

import numpy as np
import modelgen
from modelgen.identify import admissible
from modelgen.identify import fit as fit_module


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    assert np.array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a[~np.isnan(a)], b[~np.isnan(b)], rtol=1e-12, atol=0.0)
    assert np.array_equal(a, b, equal_nan=True)      # the same operations per point: the same bits


def test_ostermeyer_steady_coefficients_of_several_parameter_sets_equal_each_alone_and_the_closed_form():
    law = modelgen.load_model("hoffmann_ostermeyer").law
    d = dict(law.defaults)
    jobs = [(d, {"F_n": np.full(4, 300.0), "v_r": np.geomspace(1e-3, 0.2, 4)}, {"mu": 0.4, "T_p": 90.0}),
            ({**d, "alpha": 0.03, "gamma": 0.1}, {"F_n": np.array([120.0, 800.0]), "v_r": np.array([0.5, 0.01])},
             {"mu": 0.3}),
            ({**d, "beta": 2.0, "T0": 45.0}, {"F_n": np.linspace(50.0, 900.0, 7), "v_r": np.full(7, 0.05)}, None)]
    together = admissible.steady_coefficients_many(law, jobs)
    assert len(together) == 3
    for (p, inputs, states), got in zip(jobs, together):
        _same(got, admissible.steady_coefficients(law, p, inputs, states))
        r = inputs["F_n"] * inputs["v_r"]      # mu' = 0, T_p' = 0: gamma (T0 + epsilon r) / (beta + r)
        np.testing.assert_allclose(got, p["gamma"] * (p["T0"] + p["epsilon"] * r) / (p["beta"] + r), rtol=1e-10)


def test_rate_and_state_jobs_that_stop_at_different_iterations_and_undefined_points_equal_each_alone():
    """Rate-and-state's ageing law is nonlinear (Newton takes several steps, more from a far
    start) and undefined at rest (v_r = 0: NaN, a point that fails); one job's steady
    coefficient is not finite anywhere."""
    law = modelgen.load_model("hoffmann_ratestate").law
    q = dict(law.defaults)
    v0 = q["v_0"]
    jobs = [(q, {"v_r": np.array([v0, 0.0, v0 / 10])}, None),
            ({**q, "a": 0.01, "b": 0.51}, {"v_r": np.geomspace(v0 / 100, v0 * 10, 5)}, {"theta": 1e3}),
            (q, {"v_r": np.array([v0 * 3])}, {"theta": 1e-6}),
            ({**q, "v_0": -1.0}, {"v_r": np.array([v0, v0 * 2])}, None)]
    together = admissible.steady_coefficients_many(law, jobs)
    alone = [admissible.steady_coefficients(law, p, inputs, states) for p, inputs, states in jobs]
    for got, want in zip(together, alone):
        _same(got, want)
    assert np.isnan(together[0][1]) and np.all(np.isfinite(together[1]))
    np.testing.assert_allclose(together[1], q["mu_0"] + (0.01 - 0.51) * np.log(np.geomspace(v0 / 100, v0 * 10, 5)
                                                                               / v0), rtol=1e-9)


def test_a_singular_newton_matrix_takes_the_pseudo_inverse_for_its_own_job_only():
    """delta = 0 makes the Ostermeyer law's state Jacobian singular (and so does v_r = 0 in
    rate-and-state's ageing law): alone, Newton takes the pseudo-inverse for every point of
    that problem; in a batch, for that job's points only, so every job's numbers are still
    those it has alone."""
    law = modelgen.load_model("hoffmann_ostermeyer").law
    d = dict(law.defaults)
    inputs = {"F_n": np.array([300.0, 500.0]), "v_r": np.array([0.02, 0.05])}
    jobs = [(d, inputs, None), ({**d, "delta": 0.0}, inputs, {"T_p": 50.0}), ({**d, "alpha": 0.5}, inputs, None)]
    together = admissible.steady_coefficients_many(law, jobs)
    for (p, inputs, states), got in zip(jobs, together):
        _same(got, admissible.steady_coefficients(law, p, inputs, states))
    r = inputs["F_n"] * inputs["v_r"]
    np.testing.assert_allclose(together[2], d["gamma"] * (d["T0"] + d["epsilon"] * r) / (d["beta"] + r), rtol=1e-10)


def _apps():
    from modelgen.data import Application, synth

    proc = synth.generate(6, seed=11, duration=30.0)
    m = proc.measured
    apps = [Application(id=i + 1, time=proc.time[i], mu=m["mu"][i].copy(), temperature=m["temperature"][i].copy(),
                        normal_force=m["normal_force"][i].copy(), velocity=m["velocity"][i].copy(), rate_hz=100.0)
            for i in range(proc.time.shape[0])]
    apps[1].temperature[:] = 20.0          # flat: non-identifiable
    apps[3].mu[:] += 5.0                   # outside [0, 2]: failed
    return apps


def _key(rec):
    params = np.array([rec.params[k] for k in sorted(rec.params)])
    return rec.status, rec.reason, tuple(sorted(rec.params)), params


def test_a_groups_records_equal_each_application_fitted_alone_failures_included(monkeypatch):
    """One group of six applications (its steady states solved together) against each
    application as a group of one (solved alone): the same status, reason and parameters to
    the last bit, including a flat application, one outside the coefficient's range and one
    whose fit raises; and the batch was used."""
    from modelgen.identify.equation_error import EquationError

    plain_fit = EquationError.fit

    def raising(self, application, signals=None):
        if int(application.id) == 5:
            raise RuntimeError("a fit that raises")
        return plain_fit(self, application, signals)

    monkeypatch.setattr(EquationError, "fit", raising)
    plain_many, batches = admissible.steady_coefficients_many, []

    def counted(law, jobs):
        batches.append(len(jobs))
        return plain_many(law, jobs)

    monkeypatch.setattr(admissible, "steady_coefficients_many", counted)
    apps = _apps()
    laws = {n: fit_module.prepare(modelgen.load_model(n).symbolic.friction_law)
            for n in ("hoffmann_ostermeyer", "hoffmann_coulomb")}
    together = fit_module.fit_applications(apps, laws)
    assert batches and max(batches) >= 2
    batches.clear()
    alone = [fit_module.fit_applications([app], laws)[0] for app in apps]
    assert not batches                      # one application: no batch
    statuses = []
    for a, b in zip(together, alone):
        for name in laws:
            ka, kb = _key(a[name]), _key(b[name])
            assert ka[:3] == kb[:3]
            assert np.array_equal(ka[3], kb[3], equal_nan=True)
            statuses.append((name, a[name].status, a[name].reason or ""))
    assert ("hoffmann_ostermeyer", "ok", "") in statuses
    assert any(s == "failed" and "a fit that raises" in r for _, s, r in statuses)
    assert any(s == "failed" and "outside its range" in r for _, s, r in statuses)
    assert any(n == "hoffmann_ostermeyer" and s == "non-identifiable" for n, s, _ in statuses)
