"""Tribometer <-> minimal-model units: the law is invariant under r -> s r."""

from __future__ import annotations

import numpy as np
import pytest

from modelgen.data import synth
from modelgen.data.scaling import (reference_power, scale_factor, steady_state,
                                   to_model_units, to_tribometer_units)
from modelgen.errors import UserError


def test_parameter_map():
    p = {"alpha": 2e-4, "beta": 3000.0, "gamma": 10.0, "delta": 0.1, "epsilon": 0.04,
         "T0": 110.0, "k2": 18.0}
    m = to_model_units(p, 0.01)
    assert m == pytest.approx({"alpha": 2e-2, "beta": 30.0, "gamma": 0.1, "delta": 0.1,
                               "epsilon": 4.0, "T0": 110.0, "k2": 18.0})
    back = to_tribometer_units(m, 0.01)
    assert back == pytest.approx(p, rel=1e-14)


def test_mapped_law_gives_identical_trajectories():
    """Integrating with (model params, s*P) reproduces (tribometer params, P) exactly."""
    from modelgen.data.truthlaw import simulate
    from modelgen.paths import models_dir

    proc = synth.generate(6, seed=5, duration=20.0, schedule="drags")
    force, speed = proc.truth["normal_force"].as_2d(), proc.truth["velocity"].as_2d()
    power = np.abs(force * speed)
    s = scale_factor(7.5, reference_power(power.mean(axis=1)))
    assert 0.005 < s < 0.02
    start = {"mu": proc.truth["mu_law"][:, 0], "T_p": proc.truth["temperature"][:, 0]}
    law = models_dir() / "ostermeyer.toml"
    a = simulate(law, proc.params, {"F_n": force, "v_r": speed}, 0.01, start)
    b = simulate(law, to_model_units(proc.params, s), {"F_n": s * force, "v_r": speed}, 0.01, start)
    np.testing.assert_allclose(b["mu"], a["mu"], rtol=1e-12)
    np.testing.assert_allclose(b["T_p"], a["T_p"], rtol=1e-12)
    np.testing.assert_allclose(a["mu"], proc.truth["mu_law"].as_2d(), rtol=1e-12)
    # steady states agree as well, and differ from an unmapped evaluation
    mu_ss, T_ss = steady_state(proc.params, 700.0)
    mu_m, T_m = steady_state(to_model_units(proc.params, s), 700.0 * s)
    np.testing.assert_allclose(mu_m, mu_ss, rtol=1e-13)
    np.testing.assert_allclose(T_m, T_ss, rtol=1e-13)
    assert not np.allclose(steady_state(proc.params, 700.0 * s)[0], mu_ss, rtol=1e-2)


def test_reference_power_is_median_of_application_means():
    assert reference_power([100.0, 300.0, 200.0, 1000.0]) == pytest.approx(250.0)
    with pytest.raises(UserError):
        scale_factor(7.5, 0.0)
    with pytest.raises(UserError):
        reference_power([float("nan")])
