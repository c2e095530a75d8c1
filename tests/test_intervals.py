"""95 % intervals of parameters that are nonlinear functions of what a fit estimates
(:mod:`modelgen.identify.intervals`): calibration against known truth, and the
equation-error path's intervals."""

from __future__ import annotations

import numpy as np
import pytest

from modelgen.identify.intervals import Q95, Z95, Form, form_interval, from_estimator, profile_distance, ratio_interval


def _binomial(n: int, p: float = 0.95, k: float = 3.0) -> float:
    return k * np.sqrt(p * (1 - p) / n)


def _ratio_draws(n: int, seed: int):
    """(numerator, denominator) ~ N((3, 1), C): the denominator's relative standard error 20 %,
    numerator and denominator correlated +0.8 (equation error's beta = c_0_1/c_0_2: both move
    with the fit's alpha)."""
    sa, sb, rho = 0.06, 0.20, 0.8
    C = np.array([[sa * sa, rho * sa * sb], [rho * sa * sb, sb * sb]])
    return np.random.default_rng(seed).multivariate_normal([3.0, 1.0], C, size=n), C, 3.0


def test_fieller_interval_covers_a_ratio_with_a_noisy_denominator_where_the_symmetric_one_does_not():
    """4000 Gaussian replications of a ratio whose denominator has a 20 % standard error:
    Fieller's interval covers 95 % within 3 binomial standard errors with its misses on both
    sides alike; estimate ± 1.96 se (delta method) covers clearly less, its misses all on
    one side (measured 95.25 % with 91 / 99 misses below / above, against 93.5 % with 0 / 260)."""
    draws, C, truth = _ratio_draws(4000, 7)
    n = len(draws)
    low = high = s_low = s_high = unbounded = 0
    for a, b in draws:
        lo, hi = ratio_interval(a, b, C[0, 0], C[0, 1], C[1, 1])
        unbounded += np.isinf(lo)
        low, high = low + (truth < lo), high + (truth > hi)
        r = a / b
        g = np.array([1.0 / b, -a / b**2])
        se = np.sqrt(g @ C @ g)
        s_low, s_high = s_low + (truth < r - Z95 * se), s_high + (truth > r + Z95 * se)
    fieller = 1 - (low + high) / n
    symmetric = 1 - (s_low + s_high) / n
    assert abs(fieller - 0.95) < _binomial(n)
    assert symmetric < 0.95 - _binomial(n)
    # Fieller: 2.5 % on each side (each tail is exact); symmetric: the truth above it, nearly always
    tail = 3 * np.sqrt(0.025 * 0.975 / n)
    assert abs(low / n - 0.025) < tail and abs(high / n - 0.025) < tail
    assert s_high > 5 * max(s_low, 1)
    assert unbounded < 0.01 * n


def test_an_unbounded_fieller_set_is_reported_unbounded():
    """A denominator within 1.96 standard errors of 0: no finite interval."""
    assert ratio_interval(3.0, 0.3, 0.01, 0.0, 0.04) == (-np.inf, np.inf)        # 0.3 / 0.2 = 1.5 < 1.96
    lo, hi = ratio_interval(3.0, 0.5, 0.01, 0.0, 0.04)                            # 2.5 > 1.96: bounded
    assert np.isfinite(lo) and np.isfinite(hi) and lo < 6.0 < hi


def test_a_constant_denominator_gives_the_symmetric_interval():
    lo, hi = ratio_interval(-2.0, -1.0, 0.25, 0.0, 0.0)
    assert lo == pytest.approx(2.0 - Z95 * 0.5, rel=1e-12) and hi == pytest.approx(2.0 + Z95 * 0.5, rel=1e-12)


def _product_ratio_form():
    import sympy

    from modelgen.identify.intervals import _form

    c = sympy.symbols("c_0_0 c_0_1 c_0_2")
    return _form(c[0] * c[1] / c[2], list(c))


def test_the_numerical_profile_agrees_with_fieller_on_a_ratio():
    """The numerical profile (any form) reproduces the closed form where both apply."""
    form = Form(True, 0.0, np.array([1.0, 0.0]), 0.0, np.array([0.0, 1.0]))
    c = np.array([3.0, 1.0])
    C = np.array([[0.04, 0.01], [0.01, 0.0225]])
    exact = form_interval(form, c, C, 3.0, 0.5)
    numeric = form_interval(form, c, C, 3.0, 0.5, numeric=True)
    assert numeric == pytest.approx(exact, rel=1e-8)
    for end in exact:
        assert profile_distance(form, c, C, end) == pytest.approx(Q95, rel=1e-9)


def test_the_profile_of_a_curved_form_is_calibrated():
    """p = c0 c1 / c2 (not a ratio of affine forms: the numerical profile), the denominator's
    standard error 20 %, 400 replications: coverage within 3 binomial standard errors of 95 %
    with misses on both sides; estimate ± 1.96 se misses on one side only (measured on 600:
    94.3 % with 15 / 19 misses, against 92.5 % with 0 / 45)."""
    form = _product_ratio_form()
    assert not form.affine
    sd = np.array([0.1, 0.1, 0.2])
    R = np.array([[1.0, 0.3, 0.5], [0.3, 1.0, 0.0], [0.5, 0.0, 1.0]])
    C = R * np.outer(sd, sd)
    truth = 3.0
    draws = np.random.default_rng(3).multivariate_normal([2.0, 1.5, 1.0], C, size=400)
    low = high = s_low = s_high = 0
    for c in draws:
        v = c[0] * c[1] / c[2]
        g = np.array([c[1] / c[2], c[0] / c[2], -v / c[2]])
        se = np.sqrt(g @ C @ g)
        lo, hi = form_interval(form, c, C, v, se)
        assert lo < v < hi
        low, high = low + (truth < lo), high + (truth > hi)
        s_low, s_high = s_low + (truth < v - Z95 * se), s_high + (truth > v + Z95 * se)
    n = len(draws)
    assert abs(1 - (low + high) / n - 0.95) < _binomial(n)
    assert low >= 2 and high >= 2
    assert s_low == 0 and s_high >= 10


def _loud_ostermeyer_applications(seed: int):
    """The calibration table's Ostermeyer ``noise`` generator (COF noise x3)."""
    from modelgen.identify.calibration import Generator, applications
    from modelgen.paths import models_dir

    params = {"alpha": (1.0e-4, 0.15), "beta": (3000.0, 0.06), "gamma": (10.7, 0.04), "delta": (0.08, 0.10),
              "epsilon": (0.04, 0.08), "T0": (110.0, 0.04)}
    noise = {"mu_drift": 0.0, "temperature_drift": 0.0, "mu": 0.0075, "temperature": 1.5, "velocity": 0.006}
    g = Generator("noise", str(models_dir() / "ostermeyer.toml"), "ak_master", params, noise, False, applications=8)
    return applications(g.generate(seed))


def test_equation_error_intervals_are_fieller_intervals_of_the_coefficients():
    """On the real path (COF noise x3, where beta's symmetric intervals missed low): alpha =
    -c_0_2 gets estimate ± 1.96 se exactly; beta = c_0_1 / c_0_2 an interval that contains
    the estimate, with its upper arm the longer one (dividing by a noisy coefficient skews
    the estimate's distribution towards large values; measured 1.05-8.6x the lower arm),
    whose ends are where the Wald statistic of ``c_0_1 - theta c_0_2 = 0`` in the
    coefficients' own covariance (with the corrections' noise) is 1.96² — and
    parameters.csv carries them."""
    from modelgen import load_model
    from modelgen.identify.base import prepare
    from modelgen.identify.equation_error import EquationError
    from modelgen.identify.fit import parameter_rows

    law = prepare(load_model("hoffmann_ostermeyer").law)
    lib = law.library
    fits = []
    for app in _loud_ostermeyer_applications(1000)[:2]:
        est = EquationError(law).fit(app)
        assert est.status_ == "ok", est.reason_
        fit = est.result()
        fits.append(fit)
        se = np.sqrt(np.diag(est.covariance_))
        a = law.params.index("alpha")
        lo, hi = fit.intervals["alpha"]
        assert lo == pytest.approx(est.params_["alpha"] - Z95 * se[a], rel=1e-9)
        assert hi == pytest.approx(est.params_["alpha"] + Z95 * se[a], rel=1e-9)
        beta = est.params_["beta"]
        lo, hi = fit.intervals["beta"]
        assert lo < beta < hi
        assert hi - beta > 1.02 * (beta - lo)
        # independent check of the ends: the coefficients' likelihood (estimate, covariance)
        c, C = est.likelihood_["estimate"], est.likelihood_["covariance"]
        offsets = np.cumsum([0] + [r.size for r in lib.rates])
        num, den = offsets[0] + 1, offsets[0] + 2          # c_0_1, c_0_2
        assert lib.parameter_map["beta"] == "c_0_1/c_0_2"
        for theta in (lo, hi):
            w = np.zeros(c.size)
            w[num], w[den] = 1.0, -theta
            assert (w @ c) ** 2 / (w @ C @ w) == pytest.approx(Q95, rel=1e-6)
        assert "unbounded" not in est.diagnostics_
    rows = parameter_rows(fits)
    for row, fit in zip(rows, fits):
        assert (row["lo_beta"], row["hi_beta"]) == fit.intervals["beta"]
        assert row["unbounded"] == ""


def test_least_squares_intervals_come_from_the_covariance_and_the_joint_standard_error():
    """Output error / algebraic least squares: p ± 1.96 se; a shared parameter from its
    joint standard error (not the per-application covariance); a fixed one (p, p); one not
    determined NaN."""
    from types import SimpleNamespace

    law = SimpleNamespace(params=("a", "b", "s", "f"), fixed=("f",), shared=("s",))
    est = SimpleNamespace(law=law, covariance_=np.diag([0.04, 0.09, 1.0, 0.0]),
                          params_={"a": 2.0, "b": np.nan, "s": -5.0, "f": 1.0}, diagnostics_={"se_shared_s": 0.5})
    iv = from_estimator(est)
    assert iv["a"] == pytest.approx((2.0 - Z95 * 0.2, 2.0 + Z95 * 0.2))
    assert np.all(np.isnan(iv["b"]))
    assert iv["s"] == pytest.approx((-5.0 - Z95 * 0.5, -5.0 + Z95 * 0.5))
    assert iv["f"] == (1.0, 1.0)


def test_a_declared_law_whose_parameter_is_not_a_ratio_gets_its_profile_from_its_own_coefficients():
    """Any library map: p = c_0_0 c_0_1 / c_0_3 uses the numerical profile on the three
    coefficients it depends on (an unrelated coefficient without a finite variance does not
    matter); q = c_0_0 / c_0_3 the closed form; the two agree with form_interval on the
    restricted coefficients."""
    from modelgen.identify.intervals import coefficient_intervals, parameter_forms
    from modelgen.identify.library import Library, RateTerms

    rate = RateTerms("x", ((1, 0), (0, 1), (1, 1), (0, 0)), ("", "", "", ""))
    lib = Library("test", ("x", "u"), ("x",), (rate,), ("p", "q"),
                  {"p": "c_0_0*c_0_1/c_0_3", "q": "c_0_0/c_0_3"})
    c = np.array([2.0, 1.5, 7.0, 1.0])
    C = np.diag([0.01, 0.01, np.inf, 0.04])
    C[0, 3] = C[3, 0] = 0.01
    values = np.array([3.0, 2.0])
    out = coefficient_intervals(lib, [c], C, values, np.array([0.7, 0.4]))
    p_form, q_form = parameter_forms(lib)
    assert not p_form.affine and q_form.affine
    used = [0, 1, 3]
    sub = C[np.ix_(used, used)]
    assert tuple(out[0]) == pytest.approx(form_interval(p_form, c[used], sub, 3.0, 0.7))
    assert tuple(out[1]) == pytest.approx(ratio_interval(2.0, 1.0, 0.01, 0.01, 0.04))
    assert out[0, 0] < 3.0 < out[0, 1] and out[1, 0] < 2.0 < out[1, 1]
    # the denominator's standard error is 20 %: the upper arm is the longer one for both
    assert out[0, 1] - 3.0 > 3.0 - out[0, 0] and out[1, 1] - 2.0 > 2.0 - out[1, 0]


def test_a_parameter_whose_interval_is_unbounded_is_not_determined():
    """Temperature noise x10 on the loud generator's applications: the coefficient that beta
    and gamma (or epsilon and T0) are divided by falls within 1.96 standard errors of 0.
    Such a parameter was reported ``ok`` with a finite standard error beside an interval of
    (-inf, inf); it is now not determined (NaN, the fit non-identifiable, the sentence in its
    reason), and its interval stays (-inf, inf)."""
    import copy

    from modelgen import load_model
    from modelgen.identify.base import prepare
    from modelgen.identify.equation_error import EquationError

    law = prepare(load_model("hoffmann_ostermeyer").law)
    hits = 0
    for app in _loud_ostermeyer_applications(1000)[:4]:
        noisy = copy.copy(app)
        temperature = np.asarray(app.temperature, dtype=float)
        noisy.temperature = temperature + np.random.default_rng(0).normal(0.0, 10.0, temperature.size)
        est = EquationError(law).fit(noisy)
        names = [n for n in est.diagnostics_.get("unbounded", "").split(", ") if n]
        fit = est.result()
        for name in names:
            hits += 1
            assert np.isnan(est.params_[name]), name
            assert fit.intervals[name] == (-np.inf, np.inf)
        if names:
            assert est.status_ == "non-identifiable"
            assert "not determined at 95 % by the data, the interval is unbounded" in est.reason_
    assert hits >= 4
