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
    proc = synth.generate(6, seed=5, duration=20.0)
    power = np.abs(proc.truth["normal_force"] * proc.truth["velocity"])
    s = scale_factor(7.5, reference_power(power.mean(axis=1)))
    assert 0.005 < s < 0.02
    mu0, T0 = proc.truth["mu_law"][:, 0], proc.truth["temperature"][:, 0]
    mu_a, T_a = synth.integrate_law(proc.params, power, 0.01, mu0, T0)
    mu_b, T_b = synth.integrate_law(to_model_units(proc.params, s), s * power, 0.01, mu0, T0)
    np.testing.assert_allclose(mu_b, mu_a, rtol=1e-12)
    np.testing.assert_allclose(T_b, T_a, rtol=1e-12)
    np.testing.assert_allclose(mu_a, proc.truth["mu_law"], rtol=1e-12)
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
