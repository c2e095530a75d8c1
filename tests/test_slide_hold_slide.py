"""Fits on records where the law's output is not defined at some samples (a hold, v = 0).

The slide-hold-slide records are ``benchmarks/bench_slide_hold_slide.py``'s: the ageing
law integrated by scipy's ``solve_ivp`` (not the project's simulator), theta carried over
and healing in the holds and pauses, the coefficient during a hold a static level the law
does not describe. The full table (20 seeds, two D_c) is the benchmark's.
"""

import csv
from pathlib import Path

import numpy as np
import pytest

from benchmark_module import benchmark
from modelgen.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    return benchmark('bench_slide_hold_slide')


def _fit(tmp_path, data, model="hoffmann_ratestate"):
    main(["fit", "--data", str(data), "--model", model, "--out", str(tmp_path / "fit"), "--jobs", "1"])
    with open(tmp_path / "fit" / "parameters.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_slide_hold_slide_recovers_the_truth_within_its_standard_errors(tmp_path):
    """One test of five slide-hold-slide applications (holds 1-100 s) at the law file's
    default D_c = 0.5 m: every application ok, every parameter within 3 standard errors of
    the truth and within 10 % of it, and the samples left out are exactly the held ones."""
    bench = _bench()
    data = tmp_path / "shs.csv"
    info = bench.write(data, [3], 0.5)
    fits = _fit(tmp_path, data)
    truth = {**bench.TRUTH, "D_c": 0.5}
    assert len(fits) == 5
    for f in fits:
        assert f["status"] == "ok", f
        hold = info[int(f["application"])][1]
        assert int(f["n_undefined"]) == round(hold * bench.RATE_HZ)
        assert float(f["undefined_s"]) == pytest.approx(hold)
        for p in bench.PARAMS:
            est, se = float(f[p]), float(f[f"se_{p}"])
            assert abs(est - truth[p]) <= 3.0 * se, (p, est, se, f["application"])
            assert abs(est / truth[p] - 1.0) < 0.10, (p, est)


def test_too_few_defined_samples_fail_with_where_the_law_is_undefined(tmp_path):
    """A record held at v = 0 but for its first 15 samples: not enough samples where the law
    is defined — failed, with the count and where the law is not defined."""
    bench = _bench()
    t = np.arange(400) * 0.01
    v = np.where(np.arange(400) < 15, 1.0, 0.0)
    with open(tmp_path / "held.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", "application", "mu", "temperature", "normal_force", "velocity"])
        rng = np.random.default_rng(0)
        for k in range(t.size):
            w.writerow([f"{t[k]:.2f}", 1, 0.4 + 0.0025 * rng.standard_normal(), 25.0, 200.0, v[k]])
    assert bench  # the same reader columns as the benchmark's records
    (f,) = _fit(tmp_path, tmp_path / "held.csv")
    assert f["status"] == "failed", f
    assert "samples where the law is defined (need >= 20)" in f["reason"], f
    assert "the law is not defined at 385 of 400 samples" in f["reason"] and "v_r = 0" in f["reason"], f


STEADY_LAW = """
[law]
name = "steadyrs"
inputs = ["v_r"]
coefficient = "mu_0 + c*log(v_r/v_0)"

[parameters]
mu_0 = { default = 0.4, unit = "-", description = "level at v_0", sign = "positive" }
c = { default = 0.01, unit = "-", description = "steady speed dependence" }
v_0 = { default = 1.0, unit = "m/s", description = "reference speed", sign = "positive" }

[measured]
v_r = "velocity"
coefficient = "mu"

[fit]
fixed = ["v_0"]
"""


def test_a_law_without_states_leaves_out_the_samples_where_it_is_undefined(tmp_path):
    """The algebraic strategy (no states): the steady rate-and-state curve on records with
    holds is fitted on the sliding samples alone (the truth 0.4 + 0.006 ln v recovered),
    the held samples counted, not failed as "the residual is not finite"."""
    from modelgen.models import __file__ as models_init

    rng = np.random.default_rng(1)
    t = np.arange(3000) * 0.01
    v = np.select([t < 10, t < 20], [1.0 + 0.2 * t, 0.0], 0.5 + 0.1 * (t - 20))
    mu = np.where(v > 0, 0.4 + 0.006 * np.log(np.where(v > 0, v, 1.0)), 0.37)
    with open(tmp_path / "holds.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", "application", "mu", "temperature", "normal_force", "velocity"])
        for k in range(t.size):
            w.writerow([f"{t[k]:.2f}", 1, f"{mu[k] + 0.002 * rng.standard_normal():.6f}", 25.0, 200.0, v[k]])
    mechanics = Path(models_init).parent / "hoffmann.toml"
    (tmp_path / "hoffmann.toml").write_text(mechanics.read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "steadyrs.toml").write_text(STEADY_LAW, encoding="utf-8")
    model = tmp_path / "hoffmann_steadyrs.toml"
    model.write_text('[model]\nname = "hoffmann_steadyrs"\nmechanics = "hoffmann.toml"\nfriction = "steadyrs.toml"\n')
    (f,) = _fit(tmp_path, tmp_path / "holds.csv", str(model))
    assert f["strategy"] == "algebraic" and f["status"] == "ok", f
    assert int(f["n_undefined"]) == int(np.count_nonzero(v == 0)), f
    assert abs(float(f["c"]) - 0.006) <= 3.0 * float(f["se_c"]) and abs(float(f["c"]) / 0.006 - 1) < 0.1, f
    assert abs(float(f["mu_0"]) - 0.4) <= 3.0 * float(f["se_mu_0"]), f


def test_a_hold_whose_speed_reads_noise_is_left_out_like_one_that_reads_zero(tmp_path):
    """The speed sensor reads 0.5 mm/s of noise in the holds (the reader takes its magnitude):
    the law is defined at those speeds, and before the noise band every application was ok
    with a about 60 % off (z -36). Now nearly all held samples are left out (those whose
    reading lies within 3 noise levels of 0) and the parameters are within 10 % again."""
    bench = _bench()
    data = tmp_path / "noisy_holds.csv"
    info = bench.write(data, [3], 0.5, hold_noise=0.0005)
    fits = _fit(tmp_path, data)
    truth = {**bench.TRUTH, "D_c": 0.5}
    for f in fits:
        assert f["status"] == "ok", f
        held = round(info[int(f["application"])][1] * bench.RATE_HZ)
        assert 0.9 * held <= int(f["n_undefined"]) <= held, (f["n_undefined"], held)
        assert 0 < int(f["n_at_rest"]) <= int(f["n_undefined"]), f     # their speed taken as 0 for theta
        for p in bench.PARAMS:
            assert abs(float(f[p]) / truth[p] - 1.0) < 0.10, (p, f[p], f["application"])


def test_discovery_of_the_coefficient_leaves_the_holds_out_of_its_regressions(tmp_path):
    """``fit --discover`` regresses the coefficient on speed terms (``log(v)``, the ageing
    ``log(theta)``): with the holds' rows in it (the speed clamped to 1e-6 of its maximum,
    the static coefficient as a target) it called these rate-and-state records "outside the
    library" (25 % unexplained). The holds are no rows now, theta heals through them, and
    the ageing structure is found with its slip distance near D_c."""
    bench = _bench()
    data = tmp_path / "shs.csv"
    bench.write(data, [0], 0.5)
    main(["fit", "--data", str(data), "--model", "hoffmann_ratestate", "--discover", "--out", str(tmp_path / "fit"),
          "--jobs", "1"])
    with open(tmp_path / "fit" / "discovery_coefficient.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    (chosen,) = [r for r in rows if r["chosen"] == "True"]
    assert "log(theta)" in chosen["terms"] and chosen["verdict"] != "outside the library", chosen
    assert float(chosen["unexplained"]) < 0.05, chosen
    assert abs(float(chosen["scanned_median"]) / 0.5 - 1.0) < 0.05, chosen


@pytest.mark.slow
def test_a_study_on_slide_hold_slide_records_evaluates_every_application(tmp_path):
    """``modelgen run`` on the records: every application ok and evaluated (finite max Re),
    the samples each fit left out in applications.csv."""
    bench = _bench()
    data = tmp_path / "shs.csv"
    info = bench.write(data, [1], 0.5)
    main(["run", "--data", str(data), "--models", "hoffmann_ratestate", "--out", str(tmp_path / "study")])
    with open(tmp_path / "study" / "applications.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 5
    for r in rows:
        assert r["status"] == "ok" and np.isfinite(float(r["max_re_nominal"])), r
        assert int(float(r["n_undefined"])) == round(info[int(r["application"])][1] * bench.RATE_HZ), r
