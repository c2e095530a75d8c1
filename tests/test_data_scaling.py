"""Tribometer <-> model similarity, read from the law file: the law is invariant under it."""

from __future__ import annotations

import numpy as np
import pytest

import modelgen
from modelgen import paths
from modelgen.data import synth
from modelgen.data.scaling import (application_quantity, operating_point, reference_power, reference_value,
                                   require_similarity, scale_factor, to_model_units, to_tribometer_units)
from modelgen.errors import ModelFileError, UserError


@pytest.fixture(scope="module")
def law():
    return modelgen.load_model("hoffmann_ostermeyer").law


def test_parameter_map_follows_the_law_file(law):
    p = {"alpha": 2e-4, "beta": 3000.0, "gamma": 10.0, "delta": 0.1, "epsilon": 0.04,
         "T0": 110.0, "k2": 18.0}
    m = to_model_units(p, 0.01, law)
    assert m == pytest.approx({"alpha": 2e-2, "beta": 30.0, "gamma": 0.1, "delta": 0.1,
                               "epsilon": 4.0, "T0": 110.0, "k2": 18.0})
    back = to_tribometer_units(m, 0.01, law)
    assert back == pytest.approx(p, rel=1e-14)
    # rates ten times faster: only the parameters that carry time change, by the factor
    fast = to_model_units(p, 1.0, law, time_factor=10.0)
    assert fast["alpha"] == pytest.approx(2e-3) and fast["delta"] == pytest.approx(1.0)
    assert fast["beta"] == p["beta"] and fast["T0"] == p["T0"]
    # one factor per application broadcasts
    per_app = to_model_units({"beta": np.array([1.0, 2.0])}, np.array([0.5, 2.0]), law)
    np.testing.assert_allclose(per_app["beta"], [0.5, 4.0])


def test_mapped_law_gives_identical_trajectories(law):
    """Integrating with (model params, s*P) reproduces (tribometer params, P) exactly."""
    from modelgen.data.truthlaw import simulate
    from modelgen.paths import models_dir

    proc = synth.generate(6, seed=5, duration=20.0, schedule="drags")
    force, speed = proc.truth["normal_force"].as_2d(), proc.truth["velocity"].as_2d()
    power = np.abs(force * speed)
    s = scale_factor(7.5, reference_power(power.mean(axis=1)))
    assert 0.005 < s < 0.02
    law_file = models_dir() / "ostermeyer.toml"
    start = {"mu": proc.truth["mu_law"][:, 0], "T_p": proc.truth["temperature"][:, 0]}
    a = simulate(law_file, proc.params, {"F_n": force, "v_r": speed}, 0.01, start)
    b = simulate(law_file, to_model_units(proc.params, s, law), {"F_n": s * force, "v_r": speed}, 0.01, start)
    np.testing.assert_allclose(b["mu"], a["mu"], rtol=1e-12)
    np.testing.assert_allclose(b["T_p"], a["T_p"], rtol=1e-12)
    np.testing.assert_allclose(a["mu"], proc.truth["mu_law"].as_2d(), rtol=1e-12)


def test_reference_values_and_operating_point(law):
    assert reference_power([100.0, 300.0, 200.0, 1000.0]) == pytest.approx(250.0)
    assert reference_value([1.0, np.nan, 3.0]) == pytest.approx(2.0)
    with pytest.raises(UserError):
        scale_factor(7.5, 0.0)
    with pytest.raises(UserError):
        reference_power([float("nan")])
    model = modelgen.load_model("hoffmann_ostermeyer")
    ev = model.evaluator("numpy")
    point = operating_point(model, ev)
    eq = ev.equilibrium({})
    assert point["inputs"]["F_n"] == pytest.approx(-18.0 * eq["x2"][0], rel=1e-14)
    assert point["inputs"]["v_r"] == 1.0 and point["q"] == pytest.approx(7.5177, rel=1e-4)
    app = type("A", (), {"status": "ok", "normal_force": np.array([100.0, 300.0]),
                         "velocity": np.array([2.0, -1.0])})()
    assert application_quantity(app, law) == pytest.approx(250.0)   # mean of |F_n v|


def _law_file(tmp_path, exponents: str, quantity: str = "abs(r)"):
    text = (paths.models_dir() / "ostermeyer.toml").read_text()
    text = text[:text.index("[similarity]")] + f'[similarity]\nquantity = "{quantity}"\n\n' \
        f"[similarity.exponents]\n{exponents}\n"
    (tmp_path / "law.toml").write_text(text)
    (tmp_path / "hoffmann.toml").write_text((paths.models_dir() / "hoffmann.toml").read_text())
    (tmp_path / "m.toml").write_text('[model]\nname = "m"\nmechanics = "hoffmann.toml"\nfriction = "law.toml"\n')
    return tmp_path / "m.toml"


GOOD = ("alpha = { quantity = -1, time = -1 }\nbeta = { quantity = 1 }\ngamma = { quantity = 1 }\n"
        "delta = { time = -1 }\nepsilon = { quantity = -1 }\nT0 = {}")


def test_declarations_that_are_no_invariance_are_refused(tmp_path, law):
    from dataclasses import replace

    from modelgen.symbolic.similarity import check_similarity

    def declared(**changes):
        exps = {k: dict(v) for k, v in law.similarity["exponents"].items()}
        for name, value in changes.items():
            exps[name] = {"quantity": 0.0, "time": 0.0, **value}
        return replace(law, similarity={**law.similarity, "exponents": exps})

    check_similarity(law)                                    # the shipped declaration holds
    with pytest.raises(ModelFileError, match="'quantity' exponents do not leave the law invariant when "
                                             r"abs\(r\) is scaled through F_n: the rate of 'mu' changes"):
        check_similarity(declared(beta={}))
    with pytest.raises(ModelFileError, match="'time' exponents"):
        check_similarity(declared(delta={}))
    # parse-level mistakes need no derivation
    with pytest.raises(ModelFileError, match="parameter 'T0' has no exponents"):
        modelgen.load_model(_law_file(tmp_path, GOOD.replace("T0 = {}", "")))
    with pytest.raises(ModelFileError, match="unknown name 'k2'"):
        modelgen.load_model(_law_file(tmp_path, GOOD + "\nk2 = {}"))


def test_a_law_with_inputs_and_no_similarity_is_refused_in_one_line(tmp_path):
    text = (paths.models_dir() / "stribeck.toml").read_text()
    (tmp_path / "law.toml").write_text(text[:text.index("[similarity]")])
    (tmp_path / "hoffmann.toml").write_text((paths.models_dir() / "hoffmann.toml").read_text())
    (tmp_path / "m.toml").write_text('[model]\nname = "m"\nmechanics = "hoffmann.toml"\nfriction = "law.toml"\n')
    law = modelgen.load_model(tmp_path / "m.toml").law
    with pytest.raises(UserError, match=r"law.toml: friction law 'stribeck' has inputs \(v_r\) but declares no "
                                        r"\[similarity\]") as info:
        to_model_units({"v_s": 1.0}, 2.0, law)
    assert "\n" not in str(info.value)
    with pytest.raises(UserError):
        require_similarity(law)
    # a law without inputs needs none: Coulomb passes through
    coulomb = modelgen.load_model("hoffmann_coulomb").law
    assert to_model_units({"mu": 0.4}, 3.0, coulomb) == {"mu": 0.4}
