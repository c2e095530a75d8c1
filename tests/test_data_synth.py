"""Synthetic procedure: determinism, ground truth, calibration against the targets."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from modelgen.cli import main
from modelgen.data import open_procedure, read_truth, synth, synthesize
from modelgen.data.scaling import reference_power, scale_factor, to_model_units
from modelgen.data.synth import steady_state

COULOMB_CRITICAL_MU = 0.39


@pytest.fixture(scope="module")
def full():
    """The default procedure (461 applications, seed 0) in memory."""
    return synth.generate(461, seed=0)


def test_deterministic_and_seeded():
    a = synth.generate(5, seed=7, duration=10.0)
    b = synth.generate(5, seed=7, duration=10.0)
    c = synth.generate(5, seed=8, duration=10.0)
    for col in synth.COLUMNS:
        np.testing.assert_array_equal(a.measured[col], b.measured[col])
    assert not np.allclose(a.measured["mu"], c.measured["mu"])


def test_no_model_error_keeps_parameters_and_noise():
    a = synth.generate(6, seed=2, duration=10.0)
    b = synth.generate(6, seed=2, duration=10.0, model_error_on=False)
    for name in synth.PARAMETER_NAMES:
        np.testing.assert_array_equal(a.params[name], b.params[name])
    np.testing.assert_array_equal(a.truth["mu_law"], b.truth["mu_law"])
    np.testing.assert_array_equal(b.truth["mu"], b.truth["mu_law"])
    assert np.abs(a.truth["patch"]).max() > 0.005
    # same noise realisation: the measured difference is exactly the patch term
    np.testing.assert_allclose(a.measured["mu"] - b.measured["mu"],
                               a.truth["mu_law"] * a.truth["patch"], atol=1e-15)


def test_truth_file(tmp_path):
    path = tmp_path / "p.parquet"
    truth = synthesize(path, n_applications=8, seed=4, duration=10.0, rate=50.0)
    assert truth == tmp_path / "p.truth.parquet"
    ref = synth.generate(8, seed=4, duration=10.0, rate=50.0)
    t = read_truth(path)
    np.testing.assert_array_equal(t["application"], np.arange(1, 9))
    for name in synth.PARAMETER_NAMES:
        np.testing.assert_array_equal(t[name], ref.params[name])
    np.testing.assert_array_equal(t["set_power"], ref.schedule.power)
    assert t["metadata"]["seed"] == 4 and t["metadata"]["n_applications"] == 8
    signals = pq.read_table(truth, columns=["mu", "mu_law", "temperature"])
    np.testing.assert_array_equal(signals.column("mu_law").to_numpy(), ref.truth["mu_law"].ravel())
    # the measured file is the truth plus noise and drift, nothing more
    proc = open_procedure(path)
    app = list(proc.applications())[3]
    resid = app.mu - ref.truth["mu"][3]
    assert abs(resid.std() - synth.NOISE["mu"]) < 0.2 * synth.NOISE["mu"]
    assert abs(resid.mean()) < 3 * synth.MU_DRIFT_SIGMA
    assert reference_power(truth) == pytest.approx(reference_power(proc), rel=1e-3)


def test_law_integration_is_exact_for_constant_power():
    """Against the closed-form solution of the linear law at constant |r|."""
    p = {k: np.array([v]) for k, v in synth.NOMINAL.items()}
    P, dt, n = 900.0, 0.01, 3001
    power = np.full((1, n), P)
    mu, T = synth.integrate_law(p, power, dt, np.array([0.3]), np.array([90.0]))
    t = np.arange(n) * dt
    a = p["alpha"][0] * (p["beta"][0] + P)
    d = p["delta"][0]
    T_inf = p["T0"][0] + p["epsilon"][0] * P
    T_exact = T_inf + (90.0 - T_inf) * np.exp(-d * t)
    b = p["alpha"][0] * p["gamma"][0]
    mu_exact = (0.3 * np.exp(-a * t) + b * T_inf * (1 - np.exp(-a * t)) / a
                + b * (90.0 - T_inf) * (np.exp(-d * t) - np.exp(-a * t)) / (a - d))
    np.testing.assert_allclose(T[0], T_exact, rtol=1e-12)
    np.testing.assert_allclose(mu[0], mu_exact, rtol=1e-11)


def test_synth_cli(tmp_path, capsys):
    out = tmp_path / "s.csv"
    code = main(["data", "synth", "--out", str(out), "--applications", "4", "--duration", "5",
                 "--seed", "9", "--no-model-error"])
    assert code == 0
    assert "wrote" in capsys.readouterr().out
    t = read_truth(out)
    assert t["metadata"]["model_error"] is False and len(t["alpha"]) == 4
    assert main(["data", "synth", "--out", str(tmp_path / "s.txt")]) == 2
    assert "unknown file type '.txt'" in capsys.readouterr().err


# --- calibration of the default procedure ---------------------------------------------

def test_mean_cof_and_spread(full):
    means = full.measured["mu"].mean(axis=1)
    assert 0.38 < means.mean() < 0.42
    assert 0.015 < means.std() < 0.045          # spread of the paper's Fig. 8a
    assert 0.2 < np.mean(means < COULOMB_CRITICAL_MU) < 0.8


def test_band_of_application_1(full):
    mu1 = full.truth["mu"][0]
    assert 0.03 < mu1.max() - mu1.min() < 0.055  # paper section 3.3: 0.043


def test_temperature_range(full):
    T = full.truth["temperature"]
    assert 90.0 < T.min() and T.max() < 300.0
    first, last = T[full.schedule.block == 0].mean(), T[full.schedule.block == synth.N_BLOCKS - 1].mean()
    assert last - first > 50.0                  # rises with the power schedule
    # carried over: each application starts near where the previous one ended
    jump = np.abs(T[1:, 0] - T[:-1, -1])
    assert jump.max() < 0.1 * T.max()


def test_power_schedule_in_blocks(full):
    s = full.schedule
    assert s.block.max() == synth.N_BLOCKS - 1
    assert np.all(np.diff(s.block) >= 0)
    level = np.array([s.power[s.block == b].mean() for b in range(synth.N_BLOCKS)])
    assert np.all(np.diff(level) > 0)
    for b in range(synth.N_BLOCKS):             # one power level per block ...
        np.testing.assert_allclose(s.power[s.block == b], level[b], rtol=1e-12)
    assert len(np.unique(s.pressure_mpa)) == 3  # ... reached with cycling pressures
    assert s.normal_force.min() == pytest.approx(100.0)  # 0.5 MPa on 2 cm^2
    f = full.truth["normal_force"][0]          # ramp-in from 10 % of the set force
    assert f[0] == pytest.approx(0.1 * s.normal_force[0]) and f[-1] == pytest.approx(s.normal_force[0])


def test_steady_state_at_model_operating_point_straddles_critical(full):
    power = np.abs(full.truth["normal_force"] * full.truth["velocity"]).mean(axis=1)
    p_ref = reference_power(power)
    mu_ref, _ = steady_state(full.params, p_ref)
    assert 0.38 < np.median(mu_ref) < 0.42
    assert 0.2 < np.mean(mu_ref < COULOMB_CRITICAL_MU) < 0.8
    # mapped to model units the steady state at r_ref is the same number
    import modelgen

    s = scale_factor(7.53, p_ref)
    law = modelgen.load_model("hoffmann_ostermeyer").law
    mu_model, _ = steady_state(to_model_units(full.params, s, law), 7.53)
    np.testing.assert_allclose(mu_model, mu_ref, rtol=1e-12)


def test_nominal_stability_probability_both_models(full):
    """Nominal P(stable) between 0.2 and 0.8 for Coulomb and Ostermeyer on the minimal model."""
    import modelgen

    coulomb = modelgen.load_model("hoffmann_coulomb").evaluator("reference")
    means = full.measured["mu"].mean(axis=1)
    p_coulomb = np.mean(coulomb.max_real({"mu": means}) < 0)

    model = modelgen.load_model("hoffmann_ostermeyer")
    ev = model.evaluator("reference")
    r_ref = float(np.abs(-model.parameters["k2"] * coulomb.equilibrium({"mu": COULOMB_CRITICAL_MU})["x2"][0]
                         * model.parameters["v_belt"]))
    assert 7.3 < r_ref < 7.8
    power = np.abs(full.truth["normal_force"] * full.truth["velocity"]).mean(axis=1)
    s = scale_factor(r_ref, reference_power(power))
    p_oster = np.mean(ev.max_real(to_model_units(full.params, s, model.law)) < 0)
    assert 0.2 < p_coulomb < 0.8
    assert 0.2 < p_oster < 0.8
