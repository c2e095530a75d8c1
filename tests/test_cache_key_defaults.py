"""The derivation's cache key holds the composed file's ``[defaults]``, and must: the
derivation chooses at the defaults which steady-state branch it keeps (the root where the
law relaxes), checks finiteness and validity there, and the generated code carries the
defaults (Newton's start, a marginal set's fill-in). Two models that differ in their
``[defaults]`` alone get two entries, each with its own branch; a key without the defaults
would hand the second model the first one's branch, the root where its law grows.

mu' = -a (mu - mu_a)(mu - mu_b) on the tiny one-mass block: d mu'/d mu = -a (2 mu - mu_a - mu_b),
so the root that relaxes is the larger of mu_a and mu_b. Independent numbers: the block's
friction force is constant in the motion, so the eigenvalues are -c/2 -+ j sqrt(k/m - c^2/4)
plus the law's own -a |mu_a - mu_b|.
"""

import numpy as np
import pytest

import modelgen
import tiny_models
from modelgen import model as model_module

LAW = """\
[law]
name = "tworoot"
inputs = ["v_r"]
coefficient = "mu"

[parameters]
a = { default = 2.0, unit = "1/s", description = "rate", sign = "positive" }
mu_a = { default = 0.3, unit = "-", description = "first root" }
mu_b = { default = 0.5, unit = "-", description = "second root" }

[states.mu]
rate = "-a*(mu - mu_a)*(mu - mu_b)"
"""


def _models(folder):
    tiny_models.write(folder)
    (folder / "tworoot.toml").write_text(LAW)
    plain = folder / "plain.toml"
    plain.write_text('[model]\nname = "block_tworoot"\nmechanics = "block.toml"\nfriction = "tworoot.toml"\n')
    swapped = folder / "swapped.toml"
    swapped.write_text(plain.read_text() + "\n[defaults]\nmu_a = 0.5\nmu_b = 0.3\n")
    return modelgen.load_model(plain), modelgen.load_model(swapped)


def _expected(mu_a, mu_b, a=2.0, c=0.1, k=4.0):
    law = -a * abs(mu_a - mu_b)
    return np.sort_complex(np.array([complex(-c / 2, -np.sqrt(k - c * c / 4)), complex(-c / 2, np.sqrt(k - c * c / 4)),
                                     law]))


def test_models_differing_only_in_defaults_get_their_own_entries_and_branches(tmp_path):
    plain, swapped = _models(tmp_path)
    assert model_module.cache_path(plain.spec) != model_module.cache_path(swapped.spec)
    at = {"mu_a": np.array([0.3]), "mu_b": np.array([0.5])}        # the same parameter set for both
    p, s = plain.evaluator("reference"), swapped.evaluator("reference")
    # each keeps the root that relaxes at its own defaults: mu_b (0.5) for the plain file, mu_a
    # for the swapped one; at one parameter set the two branches give the two roots -- the
    # swapped one's (0.3) is where the law grows there, so that set is invalid for it (below)
    assert p.equilibrium(at)["mu"][0] == pytest.approx(0.5, rel=1e-14)
    assert np.isnan(s.equilibrium(at)["mu"][0])
    # at its own defaults each is the relaxing root 0.5 with the law's eigenvalue -a |mu_a - mu_b|
    for ev in (p, s):
        assert ev.equilibrium({})["mu"][0] == pytest.approx(0.5, rel=1e-14)
        assert np.allclose(np.sort_complex(ev.eigenvalues({})[0]), _expected(0.3, 0.5), atol=1e-12)
    # the swapped branch at the plain defaults is the root where the law grows, +a |mu_a - mu_b|
    # = +0.4 1/s: invalid with that reason (it was read as the brake's max Re), NaN
    assert np.isnan(s.eigenvalues(at)[0]).all()
    reason = s.validity(at)[1][0]
    assert "friction law's own dynamics grow" in reason and "+0.4 1/s" in reason, reason
